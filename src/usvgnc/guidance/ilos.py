"""Integral line-of-sight (ILOS) heading guidance (scenario ``ilos``).

Source: E. Borhaug, A. Pavlov and K. Y. Pettersen, "Integral LOS control for path
following of underactuated marine surface vessels in the presence of constant ocean
currents", 47th IEEE CDC, Cancun, 2008, pp. 4984-4991 (the ILOS law of that paper; its
equation numbers were not available to us and are not quoted); the same law in Fossen,
*Handbook of Marine Craft Hydrodynamics and Motion Control*, 2nd ed., 2021, ch. 12.

In the paper's path frame (x along the path, y the cross-track error, positive to
starboard in NED, headings clockwise) the law reads ``psi_d = -atan((y + sigma y_int) /
Delta)``; on a path with tangent ``psi_f`` and our errors (:mod:`usvgnc.guidance.frenet`)

    phi    = -atan((y1 + sigma y_int) / Delta)            (desired heading - psi_f)
    psi_d  = psi_f + phi
    y_int' = Delta y1 / ((y1 + sigma y_int)^2 + Delta^2)
    r*     = c_c s' + k_psi wrap(psi_d - psi)              (heading measured: psi)
    s'     = U cos(beta) + k_s s1                          (P tracks the closest point)

``y_int`` has units of time (s) and ``sigma`` of speed (m/s): ``sigma y_int`` is a
cross-track offset (m). The integrator rate is the paper's bounded form, which fades as
``|y1 + sigma y_int|`` grows, so large errors wind it up little; it is integrated forward
(Euler, the guidance period ``dt``) and, as anti-windup, (a) held while the ground speed is
below :data:`~usvgnc.guidance.frenet.U_COURSE_MIN` (steering cannot act on ``y1`` then),
(b) clamped to ``|sigma y_int| <= Delta tan(crab_max)``, the largest crab angle the
integral may command. ``c_c s'`` is the tangent's turn rate (zero on the paper's straight
lines, where the law is the published one).

Steady state: on a straight line in a constant current of normal component ``c_perp`` the
equilibrium has ``y1 = 0`` and ``atan(sigma y_int / Delta) = asin(c_perp / U_r)``: the
integral supplies the crab angle and the offset of plain heading-form LOS vanishes.
Linearised with perfect heading tracking, ``y1' = -(U / Delta)(y1 + sigma y_int) + c``,
``y_int' = y1 / Delta``, the characteristic polynomial is
``s^2 + (U / Delta) s + U sigma / Delta^2``: the same as ALOS with ``gamma = sigma / Delta^2``.
"""

import math
from typing import NamedTuple

from pydantic import BaseModel, Field

from usvgnc._jit import kernel
from usvgnc._validation import STRICT
from usvgnc.guidance.frenet import U_COURSE_MIN, frenet_errors, tracking_rate
from usvgnc.guidance.heading import yaw_rate_for_angle
from usvgnc.guidance.law import LawSpec, register_law
from usvgnc.guidance.los import LookaheadM, TrackingGain

__all__ = ["ILOS", "IlosParams", "IlosSection", "IlosState", "ilos_initial_state",
           "ilos_step"]


class IlosParams(NamedTuple):
    """Parameters of the ILOS law (SI).

    Attributes
    ----------
    lookahead : float, m, > 0
        Lookahead distance ``Delta``.
    sigma : float, m/s, > 0
        Integral gain ``sigma``.
    k_psi : float, 1/s, > 0
        Gain of the heading-to-yaw-rate law (:mod:`usvgnc.guidance.heading`).
    k_s : float, 1/s, > 0
        Closest-point tracking gain (:func:`~usvgnc.guidance.frenet.tracking_rate`).
    y_int_max : float, s, > 0
        Clamp of ``|y_int|``: ``Delta tan(crab_max) / sigma``.
    """

    lookahead: float
    sigma: float
    k_psi: float
    k_s: float
    y_int_max: float


class IlosState(NamedTuple):
    """The ILOS integrator ``y_int`` (s); ``sigma y_int`` is the integral offset (m)."""

    y_int: float


@kernel
def _integrate(params, y_int, y1, U, dt):
    """Euler step of ``y_int' = Delta y1 / ((y1 + sigma y_int)^2 + Delta^2)``, held at low
    ground speed and clamped to ``+-y_int_max`` (module docstring)."""
    if U < U_COURSE_MIN or not dt > 0.0:
        return y_int
    d = params.lookahead
    z = y1 + params.sigma * y_int
    y_new = y_int + dt * d * y1 / (z * z + d * d)
    return min(max(y_new, -params.y_int_max), params.y_int_max)


@kernel
def ilos_step(params, state, nav, path, sigma, direction, hint, dt):
    """One ILOS step (law contract of :mod:`usvgnc.guidance.law`).

    The reference uses the integrator at the start of the step; the returned state is the
    integrator advanced by ``dt`` (s).
    """
    e = frenet_errors(nav, path, sigma, direction, hint)
    s_dot = tracking_rate(e, params.k_s)
    phi = -math.atan((e.y1 + params.sigma * state.y_int) / params.lookahead)
    r_ref = yaw_rate_for_angle(params.k_psi, e.psi_f + phi, nav.psi, e.c_c * s_dot)
    new = IlosState(_integrate(params, state.y_int, e.y1, e.U, dt))
    return (new, r_ref, s_dot, e.s1, e.y1, e.beta, phi, e.c_c, e.psi_f, e.x_p, e.y_p, e.hint)


@kernel
def ilos_initial_state(params):
    """The integrator starts empty."""
    return IlosState(0.0)


class IlosSection(BaseModel):
    """``[guidance.ilos]``: integral LOS (Borhaug, Pavlov & Pettersen 2008).

    Defaults: ``lookahead_m = 10`` and ``k_psi = 0.4``, ``k_s = 1`` as for ``los`` (Fossen's
    Otter USV example, MSS ``SIMotter.m``: ``Delta_h = 10`` m). ``sigma_m_s = 0.1`` gives
    the linearised ILOS loop the characteristic polynomial of the ALOS default
    (``gamma = sigma / Delta^2 = 0.001``, Fossen's Otter value): poles at about -0.011 and
    -0.089 1/s at 1 m/s, overdamped. (The same MSS example's ILOS gain ``kappa = 0.001``
    m/s would put the slow pole near -1e-4 1/s: no integral action within a run.)
    ``crab_max_deg = 45`` covers currents up to 0.7 of the speed through the water.
    """

    model_config = STRICT

    lookahead_m: LookaheadM = 10.0
    sigma_m_s: float = Field(0.1, ge=1e-4, le=10,
                             description="m/s, integral gain sigma, 1e-4 to 10")
    k_psi: float = Field(0.4, ge=0.01, le=10,
                         description="1/s, heading-to-yaw-rate gain, 0.01 to 10")
    k_s: TrackingGain = 1.0
    crab_max_deg: float = Field(45.0, ge=1, le=80,
                                description="anti-windup: largest crab angle the integral "
                                            "commands (deg), 1 to 80")

    def to_params(self) -> IlosParams:
        """The SI parameter record."""
        y_int_max = self.lookahead_m * math.tan(math.radians(self.crab_max_deg)) / self.sigma_m_s
        return IlosParams(self.lookahead_m, self.sigma_m_s, self.k_psi, self.k_s, y_int_max)


ILOS = register_law(LawSpec(
    name="ilos",
    params_type=IlosParams,
    step=ilos_step,
    initial_state=ilos_initial_state,
    section=IlosSection,
    summary="heading LOS with an integral of the cross-track error: removes the steady "
            "offset of a constant current on straight lines; the integral lags on curves",
    reference="Borhaug, Pavlov & Pettersen, IEEE CDC 2008; Fossen, Handbook (2021) ch. 12",
    angle_based=True,
))
