"""The Otter USV (Maritime Robotics, 2 m catamaran): Fossen's model reduced to 3 DOF.

Source: T. I. Fossen, *Handbook of Marine Craft Hydrodynamics and Motion Control*, 2nd ed.,
Wiley 2021, and its companion model ``otter.py`` of the Python Vehicle Simulator / MSS
(github.com/cybergalactic/PythonVehicleSimulator, ``vehicles/otter.py``, ``lib/gnc.py``).
The numbers are Fossen's (:class:`OtterData`); the code is ours.

Equations (surge ``u``, sway ``v`` to starboard, yaw ``r`` clockwise; ``u``, ``v``
relative to the water; NED with ``x`` north, ``y`` east, ``psi`` clockwise from north)::

    x'   = u cos psi - v sin psi + V_c,n
    y'   = u sin psi + v cos psi + V_c,e
    psi' = r
    M [u', v', r']^T = tau - C_RB(nu) nu - C_A(nu) nu - D nu + tau_cf + tau_nl

    M = [[m + mA11, 0,        0           ],
         [0,        m + mA22, m x_g       ],
         [0,        m x_g,    I_z + mA33  ]]          (I_z about the CO, Fossen's)
    C_RB nu = [-m r (v + x_g r), m u r, m x_g u r]
    C_A nu  = [-mA22 v r, mA11 u r, (mA22 - mA11) u v]   (Munk moment kept)
    D nu    = [-X_u u, -Y_v v, -N_r r]
    tau_nl  = [X_uu |u| u, 0, N_rr,hull |r| r]         (X_uu = 0, N_rr,hull = 10 N_r)
    tau_cf  = strip-theory crossflow drag in sway and yaw (Fossen's crossFlowDrag)
    tau     = [T_p + T_s, 0, l_y (T_p - T_s)],  T = k_pos n|n| (n > 0), k_neg n|n| (n < 0)

with ``m`` the hull plus payload mass and ``x_g`` their common centre of gravity ahead of
the body origin CO. More port thrust turns the bow to starboard (``r > 0``). The
propellers follow their commands as first-order lags ``T_n n' = n_cmd - n`` with
``n_min <= n <= n_max`` (rad/s). The current (constant, irrotational) enters as in Fossen:
the hydrodynamic terms use the velocity relative to the water, which is our state, and
with ``C_RB`` in its linear-velocity-independent form the rigid-body terms keep their
form in relative velocities (Fossen 2021, the property of the rigid-body kinetics in a
constant irrotational current), so the current only adds to the kinematics.

The reduction from Fossen's 6 DOF (what we kept, what we dropped):

- kept: the horizontal-plane rows and columns of ``M_RB + M_A`` (with the payload's CG
  offset ``x_g`` coupling sway and yaw) and of ``C_RB + C_A``, including the destabilising
  Munk moment ``-(mA22 - mA11) u v`` (Fossen keeps it in the current ``otter.py``); the
  linear damping ``X_u``, ``Y_v``, ``N_r``; the quadratic yaw damping ``10 N_r |r| r``;
  the crossflow drag in sway and yaw; the propeller thrust and moment, limits and lag.
- dropped: heave, roll and pitch and their restoring forces (``G``), the couplings of the
  6x6 mass matrix to them (``z_g`` terms), the payload's gravity moment (zero in yaw at
  zero roll and pitch), and the trim. The 3x3 mass matrix is therefore the horizontal
  block of Fossen's, not the horizontal rows of its inverse.
- numerics: the crossflow integral is a 20-strip midpoint rule (Fossen sums 21 points
  ``dx = L/20`` apart); one density ``rho = 1025 kg/m^3`` throughout (Fossen's crossflow
  routine uses 1026, 0.1 % apart).

With the published numbers the boat is directionally unstable in open loop above about
1.2 m/s (the Munk moment; linearised sway-yaw eigenvalue +0.3 1/s at 1.5 m/s): the
yaw-rate loop stabilises it (see ``docs/otter-model.md``).

The **manoeuvring model** :class:`OtterModel` that the controllers and the EKF share
neglects sway::

    m11 u' = X_u u + X_uu |u| u + T_p + T_s
    m33 r' = N_r r + N_rr |r| r + l_y (T_p - T_s)

with ``m11 = M[0, 0]``, ``m33 = M[2, 2]`` and ``N_rr`` the hull's quadratic yaw damping
plus the crossflow drag of a pure yaw motion.
"""

from __future__ import annotations

import math
from typing import NamedTuple

import numpy as np
from pydantic import BaseModel, ConfigDict, Field

from usvgnc._jit import kernel
from usvgnc.geo.angles import rotate, wrap_angle
from usvgnc.vehicles.plant import PlantSpec, register_plant

__all__ = [
    "OTTER",
    "OTTER_DATA",
    "OTTER_DEFAULT",
    "OtterData",
    "OtterModel",
    "OtterOverrides",
    "OtterParams",
    "OtterState",
    "otter_actuate",
    "otter_columns",
    "otter_derivatives",
    "otter_initial_state",
    "otter_inputs",
    "otter_params",
    "otter_rk4_step",
    "propeller_rate",
    "propeller_thrust",
    "steady_rate_for_surge",
    "surge_acceleration",
    "surge_acceleration_du",
    "yaw_acceleration",
    "yaw_acceleration_dr",
]

G = 9.81
"""Acceleration of gravity (m/s^2), Fossen's value."""

RHO = 1025.0
"""Density of sea water (kg/m^3)."""

KNOT = 0.5144
"""m/s per knot, as Fossen writes ``Umax = 6 * 0.5144``."""

N_STRIPS = 20
"""Strips of the crossflow-drag integral over the length (midpoint rule)."""

_HOERNER_B_2T = (0.0109, 0.1766, 0.3530, 0.4519, 0.4728, 0.4929, 0.4933, 0.5585, 0.6464,
                 0.8336, 0.9880, 1.3081, 1.6392, 1.8600, 2.3129, 2.6000, 3.0088, 3.4508,
                 3.7379, 4.0031)
_HOERNER_CD = (1.9661, 1.9657, 1.8976, 1.7872, 1.5837, 1.2786, 1.2108, 1.0836, 0.9986,
               0.8796, 0.8284, 0.7599, 0.6914, 0.6571, 0.6307, 0.5962, 0.5868, 0.5859,
               0.5599, 0.5593)
"""Hoerner's 2D crossflow drag coefficient against ``B / 2T`` (Hoerner, *Fluid-Dynamic
Drag*, 1965), as digitised in Fossen's ``gnc.Hoerner``; interpolated linearly."""


class OtterData(NamedTuple):
    """The published data of the Otter (Fossen 2021; ``otter.py``), SI, from which every
    coefficient of :class:`OtterParams` is derived by :func:`otter_params`.

    Attributes
    ----------
    hull_mass : float, kg
        Hull mass ``m`` (55 kg).
    payload : float, kg
        Payload mass ``mp`` (25 kg).
    x_hull : float, m
        Hull CG ahead of the body origin CO (0.2 m).
    x_payload : float, m
        Payload position ahead of the CO (0.05 m).
    length, beam : float, m
        ``L`` = 2.0 m, ``B`` = 1.08 m.
    pontoon_beam : float, m
        Beam of one pontoon (0.25 m).
    pontoon_y : float, m
        Centreline to pontoon (and propeller) distance, the propellers' lever arm
        (0.395 m).
    block_coef : float
        Pontoon block coefficient (0.4): sets the draft.
    r66 : float, m
        Yaw radius of gyration of the hull (0.25 L).
    added_surge, added_sway : float
        ``-X_u'/m``, ``-Y_v'/m`` added-mass fractions of the hull mass (0.1, 1.5).
    added_yaw : float
        ``-N_r'/I_z`` (1.7).
    u_max : float, m/s
        Maximum speed (6 kn), which sets ``X_u = -2 T_max / u_max``.
    thrust_fwd, thrust_rev : float, N
        Bollard pull of both propellers forward and astern (24.4 kgf, 13.6 kgf): with
        ``k_pos``, ``k_neg`` they set ``n_max``, ``n_min``.
    k_pos, k_neg : float, N s^2 (N per (rad/s)^2)
        Thrust coefficient of one propeller, forward and astern (0.02216/2, 0.01289/2).
    T_sway, T_yaw : float, s
        Time constants that set ``Y_v = -M22 / T_sway``, ``N_r = -M33 / T_yaw`` (1 s).
    yaw_quadratic : float
        Quadratic yaw damping ``N_rr,hull = yaw_quadratic * N_r`` (10, s).
    T_n : float, s
        Propeller time constant (0.1 s).
    n_max, n_min : float, rad/s
        Propeller rate limits, ``sqrt(thrust / 2 k)`` of the bollard pulls (+103.9,
        -101.7 rad/s).
    cruise_u : float, m/s
        Cruise speed; its steady propeller rate normalises the trajectory columns.
    """

    hull_mass: float = 55.0
    payload: float = 25.0
    x_hull: float = 0.2
    x_payload: float = 0.05
    length: float = 2.0
    beam: float = 1.08
    pontoon_beam: float = 0.25
    pontoon_y: float = 0.395
    block_coef: float = 0.4
    r66: float = 0.25 * 2.0
    added_surge: float = 0.1
    added_sway: float = 1.5
    added_yaw: float = 1.7
    u_max: float = 6.0 * KNOT
    thrust_fwd: float = 24.4 * G
    thrust_rev: float = 13.6 * G
    k_pos: float = 0.02216 / 2.0
    k_neg: float = 0.01289 / 2.0
    T_sway: float = 1.0
    T_yaw: float = 1.0
    yaw_quadratic: float = 10.0
    T_n: float = 0.1
    n_max: float = math.sqrt(0.5 * 24.4 * G / (0.02216 / 2.0))
    n_min: float = -math.sqrt(0.5 * 13.6 * G / (0.01289 / 2.0))
    cruise_u: float = 1.5


OTTER_DATA = OtterData()
"""Fossen's published Otter."""


class OtterModel(NamedTuple):
    """The manoeuvring model (module doc): surge and yaw, sway neglected, shared by the
    plant, the controller design and the EKF.

    Attributes
    ----------
    m11 : float, kg, > 0
        Surge mass with added mass ``m + mA11``.
    X_u : float, N s/m, <= 0
        Linear surge damping.
    X_uu : float, N s^2/m^2, <= 0
        Quadratic surge damping (0 in Fossen's model).
    m33 : float, kg m^2, > 0
        Yaw inertia about the CO with added inertia.
    N_r : float, N m s, <= 0
        Linear yaw damping.
    N_rr : float, N m s^2, <= 0
        Quadratic yaw damping: the hull's ``10 N_r`` plus the crossflow drag of pure yaw.
    l_y : float, m, > 0
        Lateral lever arm of each propeller.
    k_pos, k_neg : float, N s^2
        Thrust coefficients of one propeller forward and astern.
    """

    m11: float
    X_u: float
    X_uu: float
    m33: float
    N_r: float
    N_rr: float
    l_y: float
    k_pos: float
    k_neg: float


class OtterParams(NamedTuple):
    """The Otter plant: the manoeuvring model and the rest of the 3-DOF rigid body.

    Attributes
    ----------
    model : OtterModel
        Surge and yaw (shared coefficients: ``m11``, ``X_u``, ``X_uu``, ``m33``, ``N_r``,
        ``l_y``, ``k_pos``, ``k_neg``).
    data : OtterData
        The published data the record was derived from (:func:`otter_params`).
    mass : float, kg
        Hull plus payload.
    x_g : float, m
        Their CG ahead of the CO.
    m_a11, m_a22 : float, kg
        Added masses in surge and sway (Coriolis ``C_A``).
    m22, m23 : float, kg, kg m
        Sway mass ``m + mA22`` and sway-yaw coupling ``m x_g``.
    inv22, inv23, inv33 : float
        Inverse of the sway-yaw block ``[[m22, m23], [m23, m33]]``.
    Y_v : float, N s/m, <= 0
        Linear sway damping.
    N_rr_hull : float, N m s^2, <= 0
        The hull's quadratic yaw damping (crossflow excluded).
    crossflow : float, kg/m^3 (N s^2/m^4)
        ``rho T C_D / 2`` of a strip: the sway force per metre is ``-crossflow |w| w``,
        ``w = v + x r``.
    length : float, m
        Hull length of the strip integral.
    n_min, n_max : float, rad/s
        Propeller limits (``n_min < 0``: astern).
    T_n : float, s, > 0
        Propeller time constant.
    n_ref : float, rad/s, > 0
        Propeller rate of steady cruise: the trajectory's ``n`` is ``n / n_ref``.
    """

    model: OtterModel
    data: OtterData
    mass: float
    x_g: float
    m_a11: float
    m_a22: float
    m22: float
    m23: float
    inv22: float
    inv23: float
    inv33: float
    Y_v: float
    N_rr_hull: float
    crossflow: float
    length: float
    n_min: float
    n_max: float
    T_n: float
    n_ref: float


class OtterState(NamedTuple):
    """Rigid-body and propeller state (NED, SI; ``u``, ``v`` relative to the water).

    ``n_port``, ``n_stbd``: propeller rates (rad/s, positive ahead).
    """

    x: float
    y: float
    psi: float
    u: float
    v: float
    r: float
    n_port: float
    n_stbd: float


def _hoerner(b_over_2t: float) -> float:
    return float(np.interp(b_over_2t, _HOERNER_B_2T, _HOERNER_CD))


def _strip_sum(length: float, power: int) -> float:
    """``sum |x|^power dx`` over the midpoint strips: the pure-yaw crossflow integral."""
    dx = length / N_STRIPS
    return sum(abs(-0.5 * length + (i + 0.5) * dx) ** power * dx for i in range(N_STRIPS))


def otter_params(data: OtterData = OTTER_DATA) -> OtterParams:
    """The plant record of ``data`` (Fossen's formulas, module doc).

    Mass and CG: ``m = hull + payload``, ``x_g`` their mean. Yaw inertia about the CO as in
    Fossen's ``otter.py``: ``I_z = m_hull r66^2 + m_hull x_g^2 + m_p x_p^2``, then
    ``M33 = I_z + m x_g^2 + mA33`` with ``mA33 = added_yaw I_z``. Draft
    ``T = (m / rho) / (2 C_b B_pont L)``; damping ``X_u = -thrust_fwd / u_max``,
    ``Y_v = -M22 / T_sway``, ``N_r = -M33 / T_yaw``; crossflow coefficient
    ``rho T C_D(B_pont / 2T) / 2`` (Hoerner).
    """
    d = data
    mass = d.hull_mass + d.payload
    x_g = (d.hull_mass * d.x_hull + d.payload * d.x_payload) / mass
    i_z = d.hull_mass * d.r66 ** 2 + d.hull_mass * x_g ** 2 + d.payload * d.x_payload ** 2
    m_a11 = d.added_surge * d.hull_mass
    m_a22 = d.added_sway * d.hull_mass
    m11 = mass + m_a11
    m22 = mass + m_a22
    m23 = mass * x_g
    m33 = i_z + mass * x_g ** 2 + d.added_yaw * i_z
    det = m22 * m33 - m23 * m23
    draft = (mass / RHO) / (2.0 * d.block_coef * d.pontoon_beam * d.length)
    crossflow = 0.5 * RHO * draft * _hoerner(d.pontoon_beam / (2.0 * draft))
    n_r = -m33 / d.T_yaw
    n_rr_hull = d.yaw_quadratic * n_r
    model = OtterModel(
        m11=m11, X_u=-d.thrust_fwd / d.u_max, X_uu=0.0, m33=m33, N_r=n_r,
        N_rr=n_rr_hull - crossflow * _strip_sum(d.length, 3), l_y=d.pontoon_y,
        k_pos=d.k_pos, k_neg=d.k_neg)
    n_ref = steady_rate_for_surge(model, d.cruise_u)
    return OtterParams(
        model=model, data=d, mass=mass, x_g=x_g, m_a11=m_a11, m_a22=m_a22, m22=m22,
        m23=m23, inv22=m33 / det, inv23=-m23 / det, inv33=m22 / det, Y_v=-m22 / d.T_sway,
        N_rr_hull=n_rr_hull, crossflow=crossflow, length=d.length, n_min=d.n_min,
        n_max=d.n_max, T_n=d.T_n, n_ref=n_ref if n_ref > 0.0 else d.n_max)


@kernel
def propeller_thrust(model, n):
    """Thrust of one propeller (N): ``k_pos n|n|`` ahead, ``k_neg n|n|`` astern."""
    if n > 0.0:
        return model.k_pos * n * n
    return -model.k_neg * n * n


@kernel
def propeller_rate(model, thrust):
    """Propeller rate (rad/s) that gives ``thrust`` (N): the inverse of
    :func:`propeller_thrust`."""
    if thrust > 0.0:
        return math.sqrt(thrust / model.k_pos)
    return -math.sqrt(-thrust / model.k_neg)


@kernel
def _surge_drag(model, u):
    """``X_u u + X_uu |u| u`` (N)."""
    return (model.X_u + model.X_uu * abs(u)) * u


@kernel
def _yaw_drag(model, r):
    """``N_r r + N_rr |r| r`` (N m) of the manoeuvring model."""
    return (model.N_r + model.N_rr * abs(r)) * r


@kernel
def surge_acceleration(model, u, n_port, n_stbd):
    """``u' = (X_u u + X_uu |u| u + T_p + T_s) / m11`` (m/s^2), sway neglected.

    ``model`` is an :class:`OtterModel`, ``u`` (m/s) surge relative to the water,
    ``n_port``, ``n_stbd`` (rad/s) the propeller rates.
    """
    thrust = propeller_thrust(model, n_port) + propeller_thrust(model, n_stbd)
    return (_surge_drag(model, u) + thrust) * (1.0 / model.m11)


@kernel
def surge_acceleration_du(model, u):
    """``d u' / d u = (X_u + 2 X_uu |u|) / m11`` (1/s)."""
    return (model.X_u + 2.0 * model.X_uu * abs(u)) / model.m11


@kernel
def yaw_acceleration(model, r, n_port, n_stbd):
    """``r' = (N_r r + N_rr |r| r + l_y (T_p - T_s)) / m33`` (rad/s^2), sway neglected.

    ``r`` (rad/s) clockwise; more port thrust gives ``r' > 0`` (a turn to starboard).
    """
    moment = model.l_y * (propeller_thrust(model, n_port) - propeller_thrust(model, n_stbd))
    return (_yaw_drag(model, r) + moment) * (1.0 / model.m33)


@kernel
def yaw_acceleration_dr(model, r):
    """``d r' / d r = (N_r + 2 N_rr |r|) / m33`` (1/s)."""
    return (model.N_r + 2.0 * model.N_rr * abs(r)) / model.m33


@kernel
def _crossflow(vp, v, r):
    """Crossflow drag ``(Y_cf, N_cf)`` (N, N m): ``-crossflow * int |w| w (1, x) dx``,
    ``w = v + x r`` over the hull length, by the midpoint rule on :data:`N_STRIPS` strips."""
    dx = vp.length / N_STRIPS
    y_sum = 0.0
    n_sum = 0.0
    for i in range(N_STRIPS):
        x = (i + 0.5) * dx - 0.5 * vp.length
        w = v + x * r
        q = abs(w) * w
        y_sum += q
        n_sum += x * q
    k = -vp.crossflow * dx
    return k * y_sum, k * n_sum


@kernel
def _derivatives(vp, cos_psi, sin_psi, u, v, r, thrust_sum, thrust_diff, current_n,
                 current_e):
    """Right-hand side of the 3-DOF model (module doc), thrusts given: ``thrust_sum =
    T_p + T_s`` (N), ``thrust_diff = T_p - T_s`` (N). Returns ``(x', y', psi', u', v', r')``.
    """
    md = vp.model
    y_cf, n_cf = _crossflow(vp, v, r)
    force_x = (thrust_sum + _surge_drag(md, u) + vp.mass * r * (v + vp.x_g * r)
               + vp.m_a22 * v * r)
    force_y = -(vp.mass + vp.m_a11) * u * r + vp.Y_v * v + y_cf
    moment = (md.l_y * thrust_diff - vp.mass * vp.x_g * u * r
              - (vp.m_a22 - vp.m_a11) * u * v
              + (md.N_r + vp.N_rr_hull * abs(r)) * r + n_cf)
    return (u * cos_psi - v * sin_psi + current_n,
            u * sin_psi + v * cos_psi + current_e,
            r,
            force_x * (1.0 / md.m11),
            vp.inv22 * force_y + vp.inv23 * moment,
            vp.inv23 * force_y + vp.inv33 * moment)


@kernel
def otter_derivatives(vp, st, current_n, current_e):
    """``(x', y', psi', u', v', r')`` of state ``st`` with its propeller rates, in a current
    ``(current_n, current_e)`` (m/s north, east)."""
    md = vp.model
    t_p = propeller_thrust(md, st.n_port)
    t_s = propeller_thrust(md, st.n_stbd)
    return _derivatives(vp, math.cos(st.psi), math.sin(st.psi), st.u, st.v, st.r,
                        t_p + t_s, t_p - t_s, current_n, current_e)


@kernel
def otter_rk4_step(vp, veh, current_n, current_e, dt):
    """Advance the rigid body by ``dt`` (s) with classical RK4, propeller rates held.

    ``current_n``, ``current_e`` (m/s): constant current. The stage headings enter through
    cosine and sine rotated from those of ``psi`` (:func:`~usvgnc.geo.angles.rotate`).
    """
    md = vp.model
    t_p = propeller_thrust(md, veh.n_port)
    t_s = propeller_thrust(md, veh.n_stbd)
    ts = t_p + t_s
    td = t_p - t_s
    c0 = math.cos(veh.psi)
    s0 = math.sin(veh.psi)
    k1 = _derivatives(vp, c0, s0, veh.u, veh.v, veh.r, ts, td, current_n, current_e)
    h = 0.5 * dt
    c2, s2 = rotate(c0, s0, h * k1[2])
    k2 = _derivatives(vp, c2, s2, veh.u + h * k1[3], veh.v + h * k1[4], veh.r + h * k1[5],
                      ts, td, current_n, current_e)
    c3, s3 = rotate(c0, s0, h * k2[2])
    k3 = _derivatives(vp, c3, s3, veh.u + h * k2[3], veh.v + h * k2[4], veh.r + h * k2[5],
                      ts, td, current_n, current_e)
    c4, s4 = rotate(c0, s0, dt * k3[2])
    k4 = _derivatives(vp, c4, s4, veh.u + dt * k3[3], veh.v + dt * k3[4],
                      veh.r + dt * k3[5], ts, td, current_n, current_e)
    w = dt / 6.0
    return OtterState(
        veh.x + w * (k1[0] + 2.0 * k2[0] + 2.0 * k3[0] + k4[0]),
        veh.y + w * (k1[1] + 2.0 * k2[1] + 2.0 * k3[1] + k4[1]),
        wrap_angle(veh.psi + w * (k1[2] + 2.0 * k2[2] + 2.0 * k3[2] + k4[2])),
        veh.u + w * (k1[3] + 2.0 * k2[3] + 2.0 * k3[3] + k4[3]),
        veh.v + w * (k1[4] + 2.0 * k2[4] + 2.0 * k3[4] + k4[4]),
        veh.r + w * (k1[5] + 2.0 * k2[5] + 2.0 * k3[5] + k4[5]),
        veh.n_port,
        veh.n_stbd,
    )


@kernel
def _lag(n, cmd, n_min, n_max, gain):
    target = min(max(cmd, n_min), n_max)
    return n + (target - n) * gain


@kernel
def otter_disturb(vp, veh, a_u, a_r, dt):
    """The contract's disturbance call: ``u + a_u dt``, ``r + a_r dt``."""
    return OtterState(veh.x, veh.y, veh.psi, veh.u + a_u * dt, veh.v, veh.r + a_r * dt,
                      veh.n_port, veh.n_stbd)


@kernel
def otter_actuate(vp, veh, cmd_port, cmd_stbd, dt):
    """Propeller dynamics over ``dt`` (s): ``T_n n' = n_cmd - n``, command held, solved
    exactly, ``n(t + dt) = n + (c - n) (1 - exp(-dt / T_n))`` with the command ``c``
    (rad/s) saturated to ``[n_min, n_max]``; ``dt <= 0`` leaves the rates unchanged."""
    gain = -math.expm1(-max(dt, 0.0) / vp.T_n)
    return OtterState(veh.x, veh.y, veh.psi, veh.u, veh.v, veh.r,
                      _lag(veh.n_port, cmd_port, vp.n_min, vp.n_max, gain),
                      _lag(veh.n_stbd, cmd_stbd, vp.n_min, vp.n_max, gain))


@kernel
def otter_inputs(vp, veh):
    """The manoeuvring model's inputs: ``(n_port, n_stbd)`` (rad/s)."""
    return veh.n_port, veh.n_stbd


@kernel
def otter_columns(vp, veh):
    """Trajectory columns ``(n, delta, n_diff)``: the mean propeller rate over the cruise
    rate ``n_ref`` (1 at steady cruise), no rudder, and ``(n_stbd - n_port) / 2`` over
    ``n_ref`` (negative in a starboard turn)."""
    k = 1.0 / vp.n_ref
    return (0.5 * (veh.n_port + veh.n_stbd) * k, 0.0, 0.5 * (veh.n_stbd - veh.n_port) * k)


def _python(fn):
    """The plain-Python function of a kernel (no compilation at import)."""
    return getattr(fn, "py_func", fn)


def steady_rate_for_surge(model: OtterModel, u: float) -> float:
    """Common propeller rate (rad/s) that holds surge ``u`` (m/s) straight ahead:
    ``2 T(n) = -(X_u u + X_uu |u| u)``."""
    return _python(propeller_rate)(model, -0.5 * _python(_surge_drag)(model, u))


def otter_initial_state(vp: OtterParams, x: float, y: float, psi: float,
                        u: float) -> OtterState:
    """At ``(x, y, psi)`` (m, m, rad) with surge ``u`` (m/s), no sway or yaw, both
    propellers at the steady rate for ``u`` (within ``[n_min, n_max]``)."""
    n0 = min(max(steady_rate_for_surge(vp.model, u), vp.n_min), vp.n_max)
    return OtterState(x, y, wrap_angle(psi), u, 0.0, 0.0, n0, n0)


class OtterOverrides(BaseModel):
    """``[vehicle.params]`` for the Otter: overrides of its published data (SI); the
    record is rebuilt from them (:func:`otter_params`).

    Numbers must be finite and within the ranges below (around Fossen's values); strings
    are never read as numbers. :meth:`check` refuses a cruise speed at or above ``u_max``
    and a top speed outside 0.1-10 m/s."""

    model_config = ConfigDict(extra="forbid", frozen=True, strict=True, allow_inf_nan=False)

    payload: float | None = Field(None, ge=0, le=200, description="payload mass (kg), 0 to "
                                                                  "200")
    n_max: float | None = Field(None, ge=20, le=180,
                                description="max propeller rate ahead (rad/s), 20 to 180")
    n_min: float | None = Field(None, ge=-180, le=0,
                                description="max propeller rate astern (rad/s), -180 to 0")
    T_n: float | None = Field(None, ge=0.01, le=10,
                              description="propeller time constant (s), 0.01 to 10")
    T_sway: float | None = Field(None, ge=0.5, le=100,
                                 description="sway damping time constant (s), 0.5 to 100")
    T_yaw: float | None = Field(None, ge=0.5, le=100,
                                description="yaw damping time constant (s), 0.5 to 100")
    u_max: float | None = Field(None, ge=0.5, le=10,
                                description="speed of full bollard thrust (m/s), 0.5 to 10")
    cruise_u: float | None = Field(None, ge=0.1, le=10,
                                   description="cruise speed for n (m/s), 0.1 to 10, < u_max")

    def apply(self, defaults: OtterParams, sway: bool) -> OtterParams:
        """``defaults`` rebuilt from its data with these overrides. ``sway`` is ignored:
        the Otter always models sway (its 3-DOF rigid body)."""
        over = self.model_dump(exclude_none=True)
        if not over:
            return defaults
        return otter_params(defaults.data._replace(**over))

    @staticmethod
    def top_speed(vp: OtterParams) -> float:
        """Steady surge (m/s) straight ahead with both propellers at ``n_max``:
        ``X_u u + X_uu |u| u + 2 k_pos n_max^2 = 0``."""
        m = vp.model
        thrust = 2.0 * m.k_pos * vp.n_max * vp.n_max
        if m.X_uu < 0.0:
            return (-m.X_u - math.sqrt(m.X_u * m.X_u - 4.0 * m.X_uu * thrust)) / (2.0 * m.X_uu)
        return thrust / -m.X_u if m.X_u < 0.0 else math.inf

    @staticmethod
    def max_yaw_rate(vp: OtterParams) -> float:
        """Steady yaw rate (rad/s) of the manoeuvring model with one propeller full ahead
        and the other full astern: ``|N_rr| r^2 + |N_r| r = l_y (k_pos n_max^2 + k_neg
        n_min^2)``."""
        m = vp.model
        moment = m.l_y * (m.k_pos * vp.n_max * vp.n_max + m.k_neg * vp.n_min * vp.n_min)
        a, b = -m.N_rr, -m.N_r
        if a > 0.0:
            return (-b + math.sqrt(b * b + 4.0 * a * moment)) / (2.0 * a)
        return moment / b if b > 0.0 else math.inf

    def check(self, vp: OtterParams) -> tuple[str, str] | None:
        """The first inconsistency of ``vp`` (these overrides applied) as ``(key,
        problem)``; None when ``vp`` is a boat."""
        d = vp.data
        if not d.cruise_u < d.u_max:
            return ("cruise_u" if self.cruise_u is not None else "u_max",
                    f"cruise_u ({d.cruise_u:g} m/s) must be < u_max ({d.u_max:g} m/s)")
        top = self.top_speed(vp)
        if not 0.1 <= top <= 10.0:
            return ("n_max" if self.n_max is not None else "u_max",
                    f"the top speed is {top:.3g} m/s (full thrust at n_max = {vp.n_max:g} "
                    "rad/s), outside 0.1 to 10 m/s")
        return None


OTTER_DEFAULT = otter_params(OTTER_DATA)
"""The Otter of Fossen's published model."""

OTTER = register_plant(
    PlantSpec(
        name="otter",
        params_type=OtterParams,
        state_type=OtterState,
        model_type=OtterModel,
        defaults=OTTER_DEFAULT,
        overrides=OtterOverrides,
        initial_state=otter_initial_state,
        # Fossen's otter.py limits its heading reference model to 10 deg/s; at cruise the
        # propellers hold it with margin (docs/otter-model.md).
        cruise_u=OTTER_DATA.cruise_u,
        summary="Maritime Robotics Otter, 2 m catamaran: Fossen's 3-DOF surge-sway-yaw "
                "model, two propellers (differential thrust, no rudder)",
        reference="Fossen (2021), Handbook of Marine Craft Hydrodynamics and Motion "
                  "Control, 2nd ed.; MSS / Python Vehicle Simulator otter.py "
                  "(docs/otter-model.md)",
        surge_drag_fields=("X_u", "X_uu"),
    ),
    step=otter_rk4_step, actuate=otter_actuate, inputs=otter_inputs, columns=otter_columns,
    disturb=otter_disturb,
    model=(surge_acceleration, surge_acceleration_du, yaw_acceleration, yaw_acceleration_dr),
)
