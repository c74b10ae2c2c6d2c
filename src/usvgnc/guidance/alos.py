"""Adaptive line-of-sight (ALOS) heading guidance (scenario ``alos``).

Sources: T. I. Fossen, K. Y. Pettersen and R. Galeazzi, "Line-of-sight path following
for Dubins paths with adaptive sideslip compensation of drift forces", IEEE Trans.
Control Systems Technology 23(2), 2015; T. I. Fossen, "An adaptive line-of-sight (ALOS)
guidance law for path following of aircraft and marine craft", IEEE TCST 31(6), 2023,
pp. 2887-2894 (the equation numbers of the printed papers were not available to us and
are not quoted); the bounded estimate as in Fossen & Aguiar, Automatica 163, 2024
(parameter projection).

The crab (sideslip) angle ``beta_c = chi - psi`` that a current or a drift force imposes
is estimated and subtracted from the LOS course to give a heading reference
(``y1 > 0`` to starboard, angles clockwise, :mod:`usvgnc.guidance.frenet`):

    phi       = -beta_hat - atan(y1 / Delta)            (desired heading - psi_f)
    psi_d     = psi_f + phi
    beta_hat' = gamma Delta y1 / sqrt(Delta^2 + y1^2)
    r*        = c_c s' + k_psi wrap(psi_d - psi)        (heading measured: psi)
    s'        = U cos(beta) + k_s s1                    (P tracks the closest point)

The update rate is bounded by ``gamma Delta``; the estimate is integrated forward (Euler,
the guidance period ``dt``), projected onto ``|beta_hat| <= crab_max`` (discrete
parameter projection) and held while the ground speed is below
:data:`~usvgnc.guidance.frenet.U_COURSE_MIN` (steering cannot act on ``y1`` then).
``c_c s'`` is the tangent's turn rate (zero on straight lines, where the law is Fossen's).

Steady state: on a straight line in a constant current of normal component ``c_perp``,
``y1 = 0`` and ``beta_hat = asin(c_perp / U_r)`` (the crab angle), so the offset
``Delta tan(asin(c_perp / U_r))`` of plain heading-form LOS vanishes. Linearised with
perfect heading tracking, ``y1' = -U (beta_hat - beta_c) - (U / Delta) y1``,
``beta_hat' = gamma y1``, the characteristic polynomial is ``s^2 + (U / Delta) s + U gamma``.
"""

import math
from typing import NamedTuple

from pydantic import BaseModel, Field

from usvgnc._jit import kernel
from usvgnc._validation import STRICT
from usvgnc.geo.angles import wrap_angle
from usvgnc.guidance.frenet import U_COURSE_MIN, frenet_errors, tracking_rate
from usvgnc.guidance.heading import yaw_rate_for_angle
from usvgnc.guidance.law import LawSpec, register_law
from usvgnc.guidance.los import LookaheadM, TrackingGain

__all__ = ["ALOS", "AlosParams", "AlosSection", "AlosState", "alos_initial_state",
           "alos_step"]


class AlosParams(NamedTuple):
    """Parameters of the ALOS law (SI).

    Attributes
    ----------
    lookahead : float, m, > 0
        Lookahead distance ``Delta``.
    gamma : float, 1/(m s), > 0
        Adaptation gain ``gamma``.
    k_psi : float, 1/s, > 0
        Gain of the heading-to-yaw-rate law (:mod:`usvgnc.guidance.heading`).
    k_s : float, 1/s, > 0
        Closest-point tracking gain (:func:`~usvgnc.guidance.frenet.tracking_rate`).
    crab_max : float, rad, in (0, pi/2)
        Projection bound of ``|beta_hat|``.
    """

    lookahead: float
    gamma: float
    k_psi: float
    k_s: float
    crab_max: float


class AlosState(NamedTuple):
    """The crab-angle estimate ``beta_hat`` (rad)."""

    beta_hat: float


@kernel
def _adapt(params, beta_hat, y1, U, dt):
    """Euler step of ``beta_hat' = gamma Delta y1 / sqrt(Delta^2 + y1^2)``, held at low
    ground speed and projected onto ``+-crab_max`` (module docstring)."""
    if U < U_COURSE_MIN or not dt > 0.0:
        return beta_hat
    d = params.lookahead
    b_new = beta_hat + dt * params.gamma * d * y1 / math.sqrt(d * d + y1 * y1)
    return min(max(b_new, -params.crab_max), params.crab_max)


@kernel
def alos_step(params, state, nav, path, sigma, direction, hint, dt):
    """One ALOS step (law contract of :mod:`usvgnc.guidance.law`).

    The reference uses the estimate at the start of the step; the returned state is the
    estimate advanced by ``dt`` (s).
    """
    e = frenet_errors(nav, path, sigma, direction, hint)
    s_dot = tracking_rate(e, params.k_s)
    phi = wrap_angle(-state.beta_hat - math.atan(e.y1 / params.lookahead))
    r_ref = yaw_rate_for_angle(params.k_psi, e.psi_f + phi, nav.psi, e.c_c * s_dot)
    new = AlosState(_adapt(params, state.beta_hat, e.y1, e.U, dt))
    return (new, r_ref, s_dot, e.s1, e.y1, e.beta, phi, e.c_c, e.psi_f, e.x_p, e.y_p, e.hint)


@kernel
def alos_initial_state(params):
    """No crab angle assumed at the start of a leg."""
    return AlosState(0.0)


class AlosSection(BaseModel):
    """``[guidance.alos]``: adaptive LOS (Fossen, Pettersen & Galeazzi 2015; Fossen 2023).

    Defaults: ``lookahead_m = 10`` and ``gamma = 0.001`` are the values of Fossen's Otter
    USV (2.0 m) path-following example in a 0.3 m/s current (MSS toolbox,
    ``SIMotter.m``: ``Delta_h = 10`` m, ``gamma_h = 0.001``; its ALOS documentation gives
    5-20 m and 0.001 as typical). At 1 m/s the linearised poles are about -0.011 and
    -0.089 1/s (overdamped). ``k_psi = 0.4``, ``k_s = 1`` as for ``los``;
    ``crab_max_deg = 45`` covers currents up to 0.7 of the speed through the water.
    """

    model_config = STRICT

    lookahead_m: LookaheadM = 10.0
    gamma: float = Field(0.001, ge=1e-6, le=1,
                         description="1/(m s), adaptation gain, 1e-6 to 1")
    k_psi: float = Field(0.4, ge=0.01, le=10,
                         description="1/s, heading-to-yaw-rate gain, 0.01 to 10")
    k_s: TrackingGain = 1.0
    crab_max_deg: float = Field(45.0, ge=1, le=80,
                                description="projection bound of the crab-angle estimate "
                                            "(deg), 1 to 80")

    def to_params(self) -> AlosParams:
        """The SI parameter record."""
        return AlosParams(self.lookahead_m, self.gamma, self.k_psi, self.k_s,
                          math.radians(self.crab_max_deg))


ALOS = register_law(LawSpec(
    name="alos",
    params_type=AlosParams,
    step=alos_step,
    initial_state=alos_initial_state,
    section=AlosSection,
    summary="heading LOS with an adaptive crab-angle estimate: removes the steady offset "
            "of a constant current or drift force on straight lines; bounded estimate",
    reference="Fossen, Pettersen & Galeazzi, IEEE TCST 2015; Fossen, IEEE TCST 2023",
    angle_based=True,
))
