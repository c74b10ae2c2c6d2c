"""Dynamic (inner-loop) controllers of the dual-loop architecture (paper Sec. 3.1, Fig. 2).

Both are model-based PI controllers with feedforward from the design model of eqs. 5-6,
designed by pole placement on the linearisation about the reference and gain-scheduled so
that the closed-loop characteristic equation stays put across speed.

Surge (eq. 5): the input is the effective thrust ``T = n^2 (1 + k_nndd delta^2)``, which
enters eq. 5 linearly. With ``f(u) = k_u u + k_uu u^2``::

    T = -f(u*) + Kp e + Ki int(e),   e = u* - u_r
    m_u e'' + (Kp - f'(u*)) e' + Ki e = 0   ->  Kp = 2 zeta_u omega_u m_u + f'(u*),
                                                Ki = omega_u^2 m_u
    n = sqrt(T / (1 + k_nndd delta^2)),  n in [n_min, n_max]

Yaw rate (eq. 6): the input is the steering torque ``tau = n^2 delta``; with
``g(r) = k_r r + k_rr r|r| + k_n n^2``::

    tau = -g(r*) + Kp e + Ki int(e),   e = r* - r
    Kp = 2 zeta_r omega_r I_r + g'(r*),  Ki = omega_r^2 I_r,  delta = tau / n^2

Dividing by ``n^2`` is the gain scheduling on ``n``: the rudder gains grow as the
propeller slows, as the paper notes for Figs. 11-12 ("at lower n, higher rudder angles are
required for obtaining the same yaw rate"). Saturations are applied in the ``T`` and
``tau`` spaces, with conditional-integration anti-windup (:func:`~usvgnc.control.pi.pi_step`).
"""

import math
from typing import NamedTuple

from usvgnc._jit import kernel
from usvgnc.control.contract import ControlDesign, ControllerSpec, register_controller
from usvgnc.control.limits import yaw_rate_limit
from usvgnc.control.pi import pi_step

__all__ = ["CHARLIE_DESIGN", "ControllerParams", "charlie_control", "charlie_controller",
           "surge_control", "yaw_rate_control"]

_N2_STEER_MIN = 1e-4
"""Below this n^2 the rudder has no authority (eq. 6): hold it centred."""


class ControllerParams(NamedTuple):
    """Design model, closed-loop poles and limits of the dynamic controllers.

    Attributes
    ----------
    model : CharlieModel
        Design model (eqs. 5-6), normally the identified vehicle model.
    omega_u : float, rad/s, > 0
        Natural frequency of the surge loop.
    zeta_u : float, > 0
        Damping ratio of the surge loop.
    omega_r : float, rad/s, > 0
        Natural frequency of the yaw-rate loop.
    zeta_r : float, > 0
        Damping ratio of the yaw-rate loop.
    delta_max : float, rad
        Rudder limit used for the torque saturation.
    n_min, n_max : float
        Propeller range while underway.
    r_ref_max : float, rad/s
        Yaw-rate reference limit (the vehicle's practical maximum turn rate).
    a_lat_max : float, m/s^2, >= 0
        Lateral-acceleration limit: ``|r*| <= a_lat_max / max(u, 0.2 m/s)`` on top of
        ``r_ref_max`` (0: off; :func:`~usvgnc.control.limits.yaw_rate_limit`).
    """

    model: object
    omega_u: float
    zeta_u: float
    omega_r: float
    zeta_r: float
    delta_max: float
    n_min: float
    n_max: float
    r_ref_max: float
    a_lat_max: float = 0.0


@kernel
def surge_control(cp, u_ref, u, delta, integral, dt):
    """PI surge controller -> propeller rate ``n``. ``u_ref <= 0`` stops the propellers.

    Returns ``(n, integral)``.
    """
    if u_ref <= 0.0:
        return 0.0, 0.0
    m = cp.model
    f_ref = m.k_u * u_ref + m.k_uu * u_ref * u_ref
    f_slope = m.k_u + 2.0 * m.k_uu * u_ref
    kp = max(2.0 * cp.zeta_u * cp.omega_u * m.m_u + f_slope, 0.0)
    ki = cp.omega_u * cp.omega_u * m.m_u
    eff = max(1.0 + m.k_nndd * delta * delta, 0.1)
    thrust, integral = pi_step(kp, ki, -f_ref, u_ref - u, integral, dt,
                               cp.n_min * cp.n_min * eff, cp.n_max * cp.n_max * eff)
    return math.sqrt(thrust / eff), integral


@kernel
def yaw_rate_control(cp, r_ref, r, n, integral, dt, r_lim):
    """PI yaw-rate controller -> rudder angle ``delta``, gain-scheduled on ``n``.

    ``r_ref`` is limited to ``+-r_lim`` first (rad/s: the turn limit at this surge,
    :func:`~usvgnc.control.limits.yaw_rate_limit`). Returns ``(delta, integral, r_cmd)``.
    """
    r_cmd = min(max(r_ref, -r_lim), r_lim)
    n2 = n * n
    if n2 < _N2_STEER_MIN:
        return 0.0, integral, r_cmd
    m = cp.model
    g_ref = m.k_r * r_cmd + m.k_rr * r_cmd * abs(r_cmd) + m.k_n * n2
    g_slope = m.k_r + 2.0 * m.k_rr * abs(r_cmd)
    kp = max(2.0 * cp.zeta_r * cp.omega_r * m.I_r + g_slope, 0.0)
    ki = cp.omega_r * cp.omega_r * m.I_r
    tau_max = n2 * cp.delta_max
    tau, integral = pi_step(kp, ki, -g_ref, r_cmd - r, integral, dt, -tau_max, tau_max)
    return tau / n2, integral, r_cmd


@kernel
def charlie_control(cp, u_ref, r_ref, u, r, veh, integral_u, integral_r, dt):
    """The controller contract (:mod:`usvgnc.control.contract`) for Charlie: surge PI ->
    ``n``, then the yaw-rate PI scheduled on that ``n`` -> ``delta``, its reference limited
    to ``+-r_lim(u)`` (:func:`~usvgnc.control.limits.yaw_rate_limit`: ``r_ref_max``, and
    ``a_lat_max / max(u, 0.2)`` when the lateral-acceleration limit is on).

    Returns ``(n, delta, integral_u, integral_r, r_cmd)``.
    """
    n_cmd, integral_u = surge_control(cp, u_ref, u, veh.delta, integral_u, dt)
    n_cmd = min(n_cmd, cp.n_max)
    r_lim = yaw_rate_limit(cp.r_ref_max, cp.a_lat_max, u)
    delta_cmd, integral_r, r_cmd = yaw_rate_control(cp, r_ref, r, n_cmd, integral_r, dt,
                                                    r_lim)
    return n_cmd, delta_cmd, integral_u, integral_r, r_cmd


CHARLIE_DESIGN = ControlDesign(omega_u=0.5, zeta_u=1.0, omega_r=0.2, zeta_r=0.9,
                               r_ref_max=math.radians(6.20713))
"""Charlie's default design: ``omega_r`` and the yaw-rate limit are calibrated on the
paper's straight-line trials (``docs/calibration.md``, ``data/charlie_calibrated.toml``)."""


def charlie_controller(vp, design: ControlDesign) -> ControllerParams:
    """Dynamic controllers designed on the vehicle's own model (the identified model)."""
    return ControllerParams(
        model=vp.model, omega_u=design.omega_u, zeta_u=design.zeta_u,
        omega_r=design.omega_r, zeta_r=design.zeta_r, delta_max=vp.delta_max,
        n_min=vp.n_min, n_max=vp.n_max, r_ref_max=design.r_ref_max,
        a_lat_max=design.a_lat_max)


CHARLIE_CONTROL = register_controller(
    ControllerSpec("charlie", ControllerParams, charlie_controller, CHARLIE_DESIGN),
    charlie_control)
