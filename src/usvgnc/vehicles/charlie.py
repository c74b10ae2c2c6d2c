"""The Charlie USV "practical model" (paper Sec. 2.1, 2.3, eqs. 1, 5, 6).

Kinematics (eq. 1), NED, with a sea current ``(x_c', y_c')``::

    x'   = u_r cos psi - v_r sin psi + x_c'
    y'   = u_r sin psi + v_r cos psi + y_c'
    psi' = r

Dynamics (eqs. 5-6), normalised so that the thrust term ``n^2`` has unit gain::

    m_u u_r' = k_u u_r + k_uu u_r^2 + k_nndd n^2 delta^2 + n^2
    I_r r'   = k_r r + k_rr r|r| + k_n n^2 + n^2 delta

The practical model neglects sway. As an option (``sway = True``) a first-order leeway
model adds the sliding the paper blames for the real boat leaving sharp curves::

    tau_v v_r' = -k_v u_r r - v_r

(in a starboard turn, r > 0, the hull slides to port, v_r < 0). The model is valid for
``n > n_min > 0``: steering torque goes as ``n^2 delta``, so the vehicle must keep a
minimum speed to steer. Actuators: ``|delta| <= delta_max`` with a rate limit, ``n`` in
``[0, n_max]`` (the controller keeps ``n >= n_min`` while underway).

Actuator chain (:func:`actuator_step`; each stage is neutral at its default, see
``docs/fidelity.md``): the commands ``(delta_c, n_c)`` (after the loop's transport delay,
``[control] delay_s``, :mod:`usvgnc.sim.kernel`) drive the rudder servo, a first-order lag
of time constant ``servo_tau_s`` inside the rate limit, and the propeller-speed dynamics,
a first-order lag ``prop_tau_s``::

    delta' = sat_{+-delta_rate_max}((sat_{+-delta_max}(delta_c) - delta) / tau_servo)
    n'     = (sat_{[0, n_max]}(n_c) - n) / tau_n

discretised exactly over a step held constant (``1 - exp(-dt / tau)``); ``tau = 0`` is an
ideal stage (the rudder then moves at its rate limit, ``n`` follows at once).

The identified coefficients (Caccia, Bruzzone, Bono, IEEE JOE 2008) are not printed in the
paper; :data:`CHARLIE_DEFAULT` is our parameter set, see ``docs/charlie-model.md``.
"""

import math
from typing import NamedTuple

from pydantic import BaseModel, ConfigDict, Field

from usvgnc._jit import kernel
from usvgnc.geo.angles import rotate, wrap_angle
from usvgnc.vehicles.plant import PlantSpec, register_plant

__all__ = [
    "CHARLIE",
    "CHARLIE_DEFAULT",
    "CharlieModel",
    "CharlieOverrides",
    "CharlieParams",
    "VehicleState",
    "actuator_step",
    "charlie_derivatives",
    "charlie_initial_state",
    "charlie_rk4_step",
    "steady_n_for_surge",
    "surge_acceleration",
    "surge_acceleration_du",
    "yaw_acceleration",
    "yaw_acceleration_dr",
]


class CharlieModel(NamedTuple):
    """The manoeuvring model of eqs. 5-6 (normalised units, see the module doc): the one
    record that the plant, the controller design and the EKF process model share.

    Attributes
    ----------
    m_u : float, s (normalised), > 0
        Surge inertia.
    k_u : float, 1 (normalised), <= 0
        Linear surge drag.
    k_uu : float, s/m (normalised), <= 0
        Quadratic surge drag.
    k_nndd : float, 1/rad^2, <= 0
        Rudder resistance (``k_{n^2 delta^2}``).
    I_r : float, normalised, > 0
        Yaw inertia.
    k_r : float, normalised, <= 0
        Linear yaw drag.
    k_rr : float, normalised, <= 0
        Quadratic yaw drag.
    k_n : float, normalised
        Yaw bias from longitudinal asymmetries (``k_{n^2}``).
    """

    m_u: float
    k_u: float
    k_uu: float
    k_nndd: float
    I_r: float
    k_r: float
    k_rr: float
    k_n: float


class CharlieParams(NamedTuple):
    """The Charlie plant: manoeuvring model, actuator limits and the optional leeway.

    Attributes
    ----------
    model : CharlieModel
        Eqs. 5-6.
    delta_max : float, rad
        Rudder angle limit.
    delta_rate_max : float, rad/s
        Rudder rate limit.
    n_min, n_max : float, normalised
        Propeller rate range while underway (``n_min`` = minimum manoeuvring).
    sway : bool
        Enable the leeway model.
    k_v : float, s
        Leeway gain: steady ``v_r = -k_v u_r r``.
    tau_v : float, s, > 0
        Leeway time constant.
    servo_tau_s : float, s, >= 0
        Rudder servo time constant (0: the rudder moves at its rate limit).
    prop_tau_s : float, s, >= 0
        Propeller-speed time constant (0: ``n`` follows its command at once).
    """

    model: CharlieModel
    delta_max: float
    delta_rate_max: float
    n_min: float
    n_max: float
    sway: bool
    k_v: float
    tau_v: float
    servo_tau_s: float = 0.0
    prop_tau_s: float = 0.0


class VehicleState(NamedTuple):
    """Rigid-body and actuator state (NED, SI; ``u``, ``v`` relative to the water)."""

    x: float
    y: float
    psi: float
    u: float
    v: float
    r: float
    delta: float
    n: float


CHARLIE_DEFAULT = CharlieParams(
    model=CharlieModel(
        m_u=7.062698,
        k_u=-0.2,
        k_uu=-0.8,
        k_nndd=-0.5,
        I_r=0.6,
        k_r=-0.5,
        k_rr=-2.0,
        k_n=0.002,
    ),
    delta_max=math.radians(30.0),
    delta_rate_max=math.radians(40.0),
    n_min=0.62,
    n_max=1.25,
    sway=False,
    k_v=1.0,
    tau_v=2.0,
)


@kernel
def surge_acceleration(p, u, n, delta):
    """Eq. 5: ``u_r' = (k_u u + k_uu u^2 + k_nndd n^2 delta^2 + n^2) / m_u`` (m/s^2).

    ``p`` is the :class:`CharlieModel` (of the vehicle, the controllers or the filter):
    the one place eq. 5 is written.
    """
    n2 = n * n
    # times the reciprocal: the division is then loop-invariant and leaves the step
    return (p.k_u * u + p.k_uu * u * u + p.k_nndd * n2 * delta * delta + n2) * (1.0 / p.m_u)


@kernel
def surge_acceleration_du(p, u):
    """``d u_r' / d u_r`` of eq. 5 (1/s)."""
    return (p.k_u + 2.0 * p.k_uu * u) / p.m_u


@kernel
def yaw_acceleration(p, r, n, delta):
    """Eq. 6: ``r' = (k_r r + k_rr r|r| + k_n n^2 + n^2 delta) / I_r`` (rad/s^2).

    ``p`` is the :class:`CharlieModel`: the one place eq. 6 is written.
    """
    n2 = n * n
    return (p.k_r * r + p.k_rr * r * abs(r) + p.k_n * n2 + n2 * delta) * (1.0 / p.I_r)


@kernel
def yaw_acceleration_dr(p, r):
    """``d r' / d r`` of eq. 6 (1/s)."""
    return (p.k_r + 2.0 * p.k_rr * abs(r)) / p.I_r


@kernel
def charlie_derivatives(p, psi, u, v, r, n, delta, current_n, current_e):
    """Right-hand side of eqs. 1, 5, 6 (and the optional leeway model).

    Returns ``(x', y', psi', u', v', r')`` in SI units.
    """
    return _derivatives(p, math.cos(psi), math.sin(psi), u, v, r, n, delta, current_n,
                        current_e)


@kernel
def _derivatives(p, cos_psi, sin_psi, u, v, r, n, delta, current_n, current_e):
    """:func:`charlie_derivatives` with the heading given by its cosine and sine."""
    du = surge_acceleration(p.model, u, n, delta)
    dr = yaw_acceleration(p.model, r, n, delta)
    dv = (-p.k_v * u * r - v) * (1.0 / p.tau_v) if p.sway else 0.0
    return (u * cos_psi - v * sin_psi + current_n, u * sin_psi + v * cos_psi + current_e, r,
            du, dv, dr)


@kernel
def charlie_rk4_step(p, st, current_n, current_e, dt):
    """Advance the rigid-body state by ``dt`` (s) with classical RK4, actuators held.

    The stage headings ``psi + a`` enter only through their cosine and sine, obtained by
    rotating those of ``psi`` (:func:`~usvgnc.geo.angles.rotate`, exact to rounding for
    the small stage increments): one transcendental pair per step instead of four.
    """
    n = st.n
    d = st.delta
    c0 = math.cos(st.psi)
    s0 = math.sin(st.psi)
    k1 = _derivatives(p, c0, s0, st.u, st.v, st.r, n, d, current_n, current_e)
    h = 0.5 * dt
    c2, s2 = rotate(c0, s0, h * k1[2])
    k2 = _derivatives(p, c2, s2, st.u + h * k1[3], st.v + h * k1[4], st.r + h * k1[5], n,
                      d, current_n, current_e)
    c3, s3 = rotate(c0, s0, h * k2[2])
    k3 = _derivatives(p, c3, s3, st.u + h * k2[3], st.v + h * k2[4], st.r + h * k2[5], n,
                      d, current_n, current_e)
    c4, s4 = rotate(c0, s0, dt * k3[2])
    k4 = _derivatives(p, c4, s4, st.u + dt * k3[3], st.v + dt * k3[4], st.r + dt * k3[5],
                      n, d, current_n, current_e)
    w = dt / 6.0
    return VehicleState(
        st.x + w * (k1[0] + 2.0 * k2[0] + 2.0 * k3[0] + k4[0]),
        st.y + w * (k1[1] + 2.0 * k2[1] + 2.0 * k3[1] + k4[1]),
        wrap_angle(st.psi + w * (k1[2] + 2.0 * k2[2] + 2.0 * k3[2] + k4[2])),
        st.u + w * (k1[3] + 2.0 * k2[3] + 2.0 * k3[3] + k4[3]),
        st.v + w * (k1[4] + 2.0 * k2[4] + 2.0 * k3[4] + k4[4]),
        st.r + w * (k1[5] + 2.0 * k2[5] + 2.0 * k3[5] + k4[5]),
        d,
        n,
    )


@kernel
def lag_gain(tau, dt):
    """Exact step of a first-order lag ``x' = (x_c - x) / tau`` over ``dt`` with ``x_c``
    held: ``x <- x + (1 - exp(-dt / tau)) (x_c - x)``; 1 for ``tau = 0`` (no lag)."""
    if tau <= 0.0:
        return 1.0
    return -math.expm1(-dt / tau)


@kernel
def actuator_step(p, st, delta_cmd, n_cmd, dt):
    """The actuator chain of the module doc: rudder servo (angle limit, first-order lag
    ``servo_tau_s`` inside the rate limit), propeller lag ``prop_tau_s``, propeller range
    ``[0, n_max]``.

    With the defaults (no delay, no lags) the rudder moves toward ``delta_cmd`` by at most
    ``delta_rate_max * dt`` and ``n`` follows ``n_cmd`` at once.
    """
    target = min(max(delta_cmd, -p.delta_max), p.delta_max)
    step = p.delta_rate_max * dt
    d = st.delta + min(max(lag_gain(p.servo_tau_s, dt) * (target - st.delta), -step), step)
    n_target = min(max(n_cmd, 0.0), p.n_max)
    n = st.n + lag_gain(p.prop_tau_s, dt) * (n_target - st.n)
    return VehicleState(st.x, st.y, st.psi, st.u, st.v, st.r, d, n)


def steady_n_for_surge(p: CharlieParams, u: float) -> float:
    """Propeller rate that holds surge ``u`` (m/s) straight ahead: ``n^2 = -(k_u u + k_uu u^2)``."""
    m = p.model
    return math.sqrt(max(0.0, -(m.k_u * u + m.k_uu * u * u)))


def charlie_initial_state(p: CharlieParams, x: float, y: float, psi: float,
                          u: float) -> VehicleState:
    """At ``(x, y, psi)`` with surge ``u`` (m/s), no yaw or sway, rudder centred and the
    propellers at the steady rate for ``u`` (within ``[n_min, n_max]``)."""
    n0 = min(max(steady_n_for_surge(p, u), p.n_min), p.n_max)
    return VehicleState(x, y, psi, u, 0.0, 0.0, 0.0, n0)


@kernel
def charlie_inputs(p, st):
    """The actuator pair of eqs. 5-6: ``(n, delta)``."""
    return st.n, st.delta


@kernel
def charlie_columns(p, st):
    """Trajectory columns ``(n, delta, n_diff)``: one common propeller rate."""
    return st.n, st.delta, 0.0


@kernel
def charlie_disturb(p, st, a_u, a_r, dt):
    """The contract's disturbance call: ``u + a_u dt``, ``r + a_r dt``."""
    return VehicleState(st.x, st.y, st.psi, st.u + a_u * dt, st.v, st.r + a_r * dt, st.delta,
                        st.n)


@kernel
def charlie_actuate(p, st, n_cmd, delta_cmd, dt):
    """The contract's actuator call: :func:`actuator_step` with the commands ``(n, delta)``."""
    return actuator_step(p, st, delta_cmd, n_cmd, dt)


class CharlieOverrides(BaseModel):
    """``[vehicle.params]`` for Charlie: overrides of the coefficients (see
    ``docs/charlie-model.md``).

    Each range spans about two orders of magnitude around :data:`CHARLIE_DEFAULT` (the
    normalised coefficients of a 2-5 m USV); numbers must be finite and strings are never
    read as numbers. :meth:`check` then refuses combinations no boat has: ``n_min >=
    n_max``, no surge or no yaw damping, a rudder resistance that leaves less than a
    quarter of the thrust at full rudder, a yaw bias the rudder cannot cancel with half
    its travel, a top speed outside 0.1-10 m/s."""

    model_config = ConfigDict(extra="forbid", frozen=True, strict=True, allow_inf_nan=False)

    m_u: float | None = Field(None, ge=0.5, le=500,
                              description="surge inertia (normalised, s), 0.5 to 500")
    k_u: float | None = Field(None, ge=-10, le=0, description="linear surge drag, -10 to 0")
    k_uu: float | None = Field(None, ge=-10, le=0,
                               description="quadratic surge drag (s/m), -10 to 0")
    k_nndd: float | None = Field(None, ge=-3, le=0,
                                 description="rudder resistance (1/rad^2), -3 to 0, with "
                                             "1 + k_nndd delta_max^2 >= 0.25")
    I_r: float | None = Field(None, ge=0.05, le=50,
                              description="yaw inertia (normalised), 0.05 to 50")
    k_r: float | None = Field(None, ge=-10, le=0, description="linear yaw drag, -10 to 0")
    k_rr: float | None = Field(None, ge=-10, le=0, description="quadratic yaw drag, -10 to 0")
    k_n: float | None = Field(None, ge=-0.5, le=0.5,
                              description="yaw asymmetry (rad of rudder), -0.5 to 0.5, at most "
                                          "half the rudder limit")
    delta_max_deg: float | None = Field(None, ge=1, le=60,
                                        description="rudder limit (deg), 1 to 60")
    delta_rate_max_deg_s: float | None = Field(None, ge=1, le=360,
                                               description="rudder rate (deg/s), 1 to 360")
    n_min: float | None = Field(None, ge=0.01, le=10,
                                description="minimum propeller rate underway, 0.01 to 10, "
                                            "< n_max")
    n_max: float | None = Field(None, ge=0.01, le=10,
                                description="maximum propeller rate, 0.01 to 10")
    k_v: float | None = Field(None, ge=0, le=10, description="leeway gain (s), 0 to 10")
    tau_v: float | None = Field(None, ge=0.5, le=100,
                                description="leeway time constant (s), 0.5 to 100")
    servo_tau_s: float | None = Field(None, ge=0, le=2,
                                      description="rudder servo time constant (s), 0 (ideal "
                                                  "servo) to 2")
    prop_tau_s: float | None = Field(None, ge=0, le=5,
                                     description="propeller-speed time constant (s), 0 "
                                                 "(instant) to 5")

    def apply(self, defaults: CharlieParams, sway: bool) -> CharlieParams:
        """``defaults`` with these overrides and the leeway model on or off."""
        over = self.model_dump(exclude_none=True)
        model = {k: over.pop(k) for k in CharlieModel._fields if k in over}
        if "delta_max_deg" in over:
            over["delta_max"] = math.radians(over.pop("delta_max_deg"))
        if "delta_rate_max_deg_s" in over:
            over["delta_rate_max"] = math.radians(over.pop("delta_rate_max_deg_s"))
        return defaults._replace(model=defaults.model._replace(**model), sway=sway, **over)

    @staticmethod
    def top_speed(p: CharlieParams) -> float:
        """Steady surge (m/s) straight ahead at ``n_max``, rudder centred: the positive
        root of eq. 5, ``k_uu u^2 + k_u u + n_max^2 = 0`` (``inf`` without drag)."""
        m = p.model
        n2 = p.n_max * p.n_max
        if m.k_uu < 0.0:
            return (-m.k_u - math.sqrt(m.k_u * m.k_u - 4.0 * m.k_uu * n2)) / (2.0 * m.k_uu)
        return n2 / -m.k_u if m.k_u < 0.0 else math.inf

    @staticmethod
    def max_yaw_rate(p: CharlieParams) -> float:
        """Steady yaw rate (rad/s) at full thrust and full rudder, the yaw bias helping:
        the positive root of eq. 6, ``|k_rr| r^2 + |k_r| r = n_max^2 (delta_max + |k_n|)``
        (``inf`` without yaw drag)."""
        m = p.model
        torque = p.n_max * p.n_max * (p.delta_max + abs(m.k_n))
        a, b = -m.k_rr, -m.k_r
        if a > 0.0:
            return (-b + math.sqrt(b * b + 4.0 * a * torque)) / (2.0 * a)
        return torque / b if b > 0.0 else math.inf

    def check(self, p: CharlieParams) -> tuple[str, str] | None:
        """The first inconsistency of ``p`` (these overrides applied) as ``(key, problem)``,
        the key one of these overrides; None when ``p`` is a boat."""
        def key(*names):
            return next((n for n in names if getattr(self, n) is not None), names[0])

        if not p.n_min < p.n_max:
            return key("n_min", "n_max"), f"n_min ({p.n_min:g}) must be < n_max ({p.n_max:g})"
        m = p.model
        if m.k_u == 0.0 and m.k_uu == 0.0:
            return key("k_uu", "k_u"), ("k_u and k_uu cannot both be 0: without surge drag "
                                        "the boat has no top speed")
        if m.k_r == 0.0 and m.k_rr == 0.0:
            return key("k_rr", "k_r"), ("k_r and k_rr cannot both be 0: without yaw drag "
                                        "the boat has no steady turn")
        thrust = 1.0 + m.k_nndd * p.delta_max * p.delta_max
        if thrust < 0.25:
            return key("k_nndd", "delta_max_deg"), (
                f"at full rudder the thrust falls to {thrust:.3g} of its value (1 + k_nndd "
                f"delta_max^2, eq. 5, k_nndd = {m.k_nndd:g}, delta_max = "
                f"{math.degrees(p.delta_max):.3g} deg): it must keep at least 0.25, or the "
                "boat is driven astern, where eq. 5 does not hold")
        if abs(m.k_n) > 0.5 * p.delta_max:
            return key("k_n", "delta_max_deg"), (
                f"the yaw bias k_n n^2 needs {math.degrees(abs(m.k_n)):.3g} deg of rudder to "
                f"cancel (eq. 6), more than half the rudder limit delta_max = "
                f"{math.degrees(p.delta_max):.3g} deg: the boat could not be steered")
        top = self.top_speed(p)
        if not 0.1 <= top <= 10.0:
            return key("n_max", "k_u", "k_uu"), (
                f"the top speed is {top:.3g} m/s (eq. 5 at n_max = {p.n_max:g}, k_u = "
                f"{m.k_u:g}, k_uu = {m.k_uu:g}), outside 0.1 to 10 m/s")
        return None


CHARLIE = register_plant(
    PlantSpec(
        name="charlie",
        params_type=CharlieParams,
        state_type=VehicleState,
        model_type=CharlieModel,
        defaults=CHARLIE_DEFAULT,
        overrides=CharlieOverrides,
        initial_state=charlie_initial_state,
        cruise_u=1.0,
        summary="CNR-ISSIA Charlie catamaran, 2.4 m: paper eqs. 5-6 (surge and yaw, sway "
                "neglected or first-order leeway), rudder + common propeller rate",
        reference="Bibuli et al. (2009) eqs. 1, 5, 6; coefficients calibrated on its Tables "
                  "I-III (docs/charlie-model.md, docs/calibration.md)",
        surge_drag_fields=("k_u", "k_uu"),
    ),
    step=charlie_rk4_step, actuate=charlie_actuate, inputs=charlie_inputs,
    columns=charlie_columns, disturb=charlie_disturb,
    model=(surge_acceleration, surge_acceleration_du, yaw_acceleration, yaw_acceleration_dr),
)
