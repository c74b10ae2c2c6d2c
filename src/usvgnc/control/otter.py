"""Dynamic controllers of the Otter (paper Sec. 3.1, Fig. 2, on Fossen's Otter plant).

Both loops are PI controllers with model feed-forward, designed by pole placement on the
Otter's manoeuvring model (:class:`~usvgnc.vehicles.otter.OtterModel`), as
:mod:`usvgnc.control.dynamic` does for Charlie on eqs. 5-6. The inputs are the total
thrust ``tau_X`` (N) and the yaw moment ``tau_N`` (N m), which enter the model linearly:

    m11 u' = f(u) + tau_X,   f(u) = X_u u + X_uu |u| u
    m33 r' = g(r) + tau_N,   g(r) = N_r r + N_rr |r| r

    tau_X = -f(u*) + Kp_u e_u + Ki_u int(e_u),   e_u = u* - u
    Kp_u = 2 zeta_u omega_u m11 + f'(u*),  Ki_u = omega_u^2 m11
    tau_N = -g(r*) + Kp_r e_r + Ki_r int(e_r),   e_r = r* - r
    Kp_r = 2 zeta_r omega_r m33 + g'(r*),  Ki_r = omega_r^2 m33

(the linearised error obeys ``m e'' + 2 zeta omega m e' + omega^2 m e = 0``; a gain that
would come out negative is held at zero). The differential thrust needs no gain
scheduling on speed, unlike Charlie's rudder (whose moment goes as ``n^2 delta``).

Control allocation to the two propellers (``l_y`` the lever arm of each)::

    T_p + T_s = tau_X,   l_y (T_p - T_s) = tau_N       (more port thrust: r' > 0)
    T_p = tau_X / 2 + d,   T_s = tau_X / 2 - d,   d = tau_N / (2 l_y)

Saturation keeps the yaw authority: the yaw loop has the first call on the thrust range
``[T_min, T_max]`` of one propeller (``|d| <= (T_max - T_min) / 2``), and the surge loop
gets what is left, ``tau_X / 2`` in ``[T_min + |d|, T_max - |d|]``; each PI's
anti-windup (:func:`~usvgnc.control.pi.pi_step`) sees its own limit. The thrusts become
rates by inverting ``T = k_pos n|n|`` (``k_neg`` astern).
"""

from __future__ import annotations

import math
from typing import NamedTuple

from usvgnc._jit import kernel
from usvgnc.control.contract import ControlDesign, ControllerSpec, register_controller
from usvgnc.control.limits import yaw_rate_limit
from usvgnc.control.pi import pi_step
from usvgnc.vehicles.otter import OtterModel, OtterParams, propeller_rate

__all__ = ["OTTER_CONTROL", "OTTER_DESIGN", "OtterControl", "otter_control",
           "otter_controller"]


class OtterControl(NamedTuple):
    """Design model, closed-loop poles and limits of the Otter's dynamic controllers.

    Attributes
    ----------
    model : OtterModel
        Design model, normally the plant's own.
    omega_u, zeta_u : float, rad/s and 1
        Surge loop natural frequency and damping ratio.
    omega_r, zeta_r : float, rad/s and 1
        Yaw-rate loop natural frequency and damping ratio.
    r_ref_max : float, rad/s
        Yaw-rate reference limit.
    a_lat_max : float, m/s^2, >= 0
        Lateral-acceleration limit on top of it, ``|r*| <= a_lat_max / max(u, 0.2 m/s)``
        (0: off; :func:`~usvgnc.control.limits.yaw_rate_limit`).
    thrust_max : float, N, > 0
        Thrust of one propeller at ``n_max``.
    thrust_min : float, N, <= 0
        Thrust of one propeller at ``n_min`` (astern).
    n_min, n_max : float, rad/s
        Propeller rate limits.
    """

    model: OtterModel
    omega_u: float
    zeta_u: float
    omega_r: float
    zeta_r: float
    r_ref_max: float
    thrust_max: float
    thrust_min: float
    n_min: float
    n_max: float
    a_lat_max: float = 0.0


OTTER_DESIGN = ControlDesign(omega_u=1.0, zeta_u=1.0, omega_r=2.5, zeta_r=0.9,
                             r_ref_max=math.radians(10.0))
"""Suggested design for the Otter (``docs/otter-model.md``). Surge about as fast as the
boat itself (time constant m11 / |X_u| = 1.1 s). Yaw faster than the boat (T_yaw = 1 s):
stiff enough to hold the open-loop sway-yaw instability of the published model up to
2.8 m/s, and ``Kp_r > 0`` up to ``|r*| = (2 zeta omega m33 + N_r) / (2 |N_rr|)`` = 9 deg/s
(a slower design would want a negative gain against the strong quadratic yaw damping)."""


@kernel
def otter_control(cp, u_ref, r_ref, u, r, veh, integral_u, integral_r, dt):
    """The controller contract (:mod:`usvgnc.control.contract`) for the Otter.

    ``u_ref`` (m/s), ``r_ref`` (rad/s, limited to ``+-r_lim(u)`` first:
    :func:`~usvgnc.control.limits.yaw_rate_limit`), ``u``, ``r`` the
    measured surge and yaw rate, ``veh`` the plant state (unused: the rates are set from
    thrust, not from the current propeller state). ``u_ref <= 0`` stops both propellers
    and resets both integrators.

    Returns ``(n_port, n_stbd, integral_u, integral_r, r_cmd)`` (rad/s, rad/s, m, rad,
    rad/s).
    """
    r_lim = yaw_rate_limit(cp.r_ref_max, cp.a_lat_max, u)
    r_cmd = min(max(r_ref, -r_lim), r_lim)
    if u_ref <= 0.0:
        return 0.0, 0.0, 0.0, 0.0, r_cmd
    md = cp.model
    # yaw first: it keeps the whole differential range
    g_ref = (md.N_r + md.N_rr * abs(r_cmd)) * r_cmd
    g_slope = md.N_r + 2.0 * md.N_rr * abs(r_cmd)
    kp_r = max(2.0 * cp.zeta_r * cp.omega_r * md.m33 + g_slope, 0.0)
    ki_r = cp.omega_r * cp.omega_r * md.m33
    half_span = 0.5 * (cp.thrust_max - cp.thrust_min)
    tau_n_max = 2.0 * md.l_y * half_span
    tau_n, integral_r = pi_step(kp_r, ki_r, -g_ref, r_cmd - r, integral_r, dt, -tau_n_max,
                                tau_n_max)
    d = min(abs(tau_n) / (2.0 * md.l_y), half_span)
    d = d if tau_n >= 0.0 else -d
    # surge with the thrust left
    f_ref = (md.X_u + md.X_uu * abs(u_ref)) * u_ref
    f_slope = md.X_u + 2.0 * md.X_uu * abs(u_ref)
    kp_u = max(2.0 * cp.zeta_u * cp.omega_u * md.m11 + f_slope, 0.0)
    ki_u = cp.omega_u * cp.omega_u * md.m11
    lo = 2.0 * (cp.thrust_min + abs(d))
    hi = 2.0 * (cp.thrust_max - abs(d))
    tau_x, integral_u = pi_step(kp_u, ki_u, -f_ref, u_ref - u, integral_u, dt, lo, hi)
    c = 0.5 * tau_x
    n_port = min(max(propeller_rate(md, c + d), cp.n_min), cp.n_max)
    n_stbd = min(max(propeller_rate(md, c - d), cp.n_min), cp.n_max)
    return n_port, n_stbd, integral_u, integral_r, r_cmd


def otter_controller(vp: OtterParams, design: ControlDesign) -> OtterControl:
    """The Otter's controllers designed on its own manoeuvring model (``OTTER_DESIGN`` is
    the plant's default design)."""
    md = vp.model
    return OtterControl(
        model=md, omega_u=design.omega_u, zeta_u=design.zeta_u, omega_r=design.omega_r,
        zeta_r=design.zeta_r, r_ref_max=design.r_ref_max,
        thrust_max=md.k_pos * vp.n_max * vp.n_max,
        thrust_min=-md.k_neg * vp.n_min * vp.n_min,
        n_min=vp.n_min, n_max=vp.n_max, a_lat_max=design.a_lat_max)


OTTER_CONTROL = register_controller(
    ControllerSpec("otter", OtterControl, otter_controller, OTTER_DESIGN), otter_control)
