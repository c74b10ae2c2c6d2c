"""Lookahead-based line-of-sight (LOS) guidance, course or heading form (scenario ``los``).

Sources: E. Breivik and T. I. Fossen, "Path following of straight lines and circles for
marine surface vessels", IFAC CAMS 2004, and "Principles of guidance-based path following
in 2D and 3D", IEEE CDC-ECC 2005 (lookahead-based steering); T. I. Fossen, *Handbook of
Marine Craft Hydrodynamics and Motion Control*, 2nd ed., Wiley 2021, ch. 12 (the
proportional LOS law ``chi_d = pi_p - atan(K_p y_e)``, ``K_p = 1 / Delta``). The equation
numbers of the printed texts were not available to us and are not quoted.

With the errors of :mod:`usvgnc.guidance.frenet` at the tracked closest point P (tangent
``psi_f``, curvature ``c_c``, cross-track ``y1 > 0`` to starboard):

    phi   = -atan(y1 / Delta)                 (LOS angle relative to the tangent)
    chi_d = psi_f + phi                       (course form: desired course)
    psi_d = psi_f + phi                       (heading form: desired heading)
    r*    = c_c s' + k_psi wrap(chi_d - chi)  (or wrap(psi_d - psi), heading form)
    s'    = U cos(beta) + k_s s1              (P tracks the closest point)

so a vehicle to starboard (``y1 > 0``) steers to port. The feed-forward ``c_c s'`` is the
turn rate of the tangent at P (zero on straight lines, where the published law holds
unchanged); the angle-to-rate step is :func:`~usvgnc.guidance.heading.yaw_rate_for_angle`.

Steady state. Course form: the measured course is steered, so with perfect course tracking
``y1' = U sin(chi - psi_f) = -U y1 / sqrt(Delta^2 + y1^2)`` and ``y1 -> 0`` whatever the
current: from any initial error, and exponentially once ``|y1| << Delta``. Heading form: with
perfect heading tracking and a constant current of component ``c_perp`` along the path's
starboard normal, ``y1' = U_r sin(psi - psi_f) + c_perp = 0`` at rest, i.e.

    y1_ss = Delta tan(asin(c_perp / U_r)),     |c_perp| < U_r,

(``U_r`` the speed through the water): the vehicle sits downstream of the path, which is
what ILOS and ALOS remove. Linearised about the path with a first-order angle loop
(``chi' = k_psi (chi_d - chi)``) the cross-track error obeys
``y1'' + k_psi y1' + k_psi U / Delta y1 = 0``: critically damped at ``k_psi = 4 U / Delta``.
"""

import math
from typing import Annotated, Literal, NamedTuple

from pydantic import BaseModel, Field

from usvgnc._jit import kernel
from usvgnc._validation import STRICT
from usvgnc.guidance.frenet import frenet_errors, tracking_rate
from usvgnc.guidance.heading import yaw_rate_for_angle
from usvgnc.guidance.law import LawSpec, NoState, register_law

__all__ = ["LOS", "LookaheadM", "LosParams", "LosSection", "TrackingGain", "los_initial_state",
           "los_step"]


class LosParams(NamedTuple):
    """Parameters of the LOS law (SI).

    Attributes
    ----------
    lookahead : float, m, > 0
        Lookahead distance ``Delta`` along the tangent.
    k_psi : float, 1/s, > 0
        Gain of the angle-to-yaw-rate law (:mod:`usvgnc.guidance.heading`).
    k_s : float, 1/s, > 0
        Gain with which P tracks the closest point (:func:`~usvgnc.guidance.frenet.tracking_rate`).
    heading_form : bool
        Steer the heading (``psi_d``) instead of the course over ground (``chi_d``).
    """

    lookahead: float
    k_psi: float
    k_s: float
    heading_form: bool


@kernel
def los_step(params, state, nav, path, sigma, direction, hint, dt):
    """One LOS step (law contract of :mod:`usvgnc.guidance.law`); no state of its own.

    ``phi = -atan(y1 / Delta)``; ``r* = c_c s' + k_psi wrap(phi - beta)`` in course form,
    ``r* = c_c s' + k_psi wrap(psi_f + phi - psi)`` in heading form (module docstring).
    """
    e = frenet_errors(nav, path, sigma, direction, hint)
    s_dot = tracking_rate(e, params.k_s)
    phi = -math.atan(e.y1 / params.lookahead)
    r_ff = e.c_c * s_dot
    if params.heading_form:
        r_ref = yaw_rate_for_angle(params.k_psi, e.psi_f + phi, nav.psi, r_ff)
    else:
        # chi_d - chi = (psi_f + phi) - (psi_f + beta): the tangent cancels
        r_ref = yaw_rate_for_angle(params.k_psi, phi, e.beta, r_ff)
    return (state, r_ref, s_dot, e.s1, e.y1, e.beta, phi, e.c_c, e.psi_f, e.x_p, e.y_p,
            e.hint)


@kernel
def los_initial_state(params):
    """LOS keeps no state."""
    return NoState()


LookaheadM = Annotated[float, Field(gt=0, le=1000,
                                    description="m, lookahead distance Delta, up to 1000")]
"""The lookahead key of the LOS family (this law, ILOS, ALOS)."""

TrackingGain = Annotated[float, Field(ge=0.01, le=100, description=(
    "1/s, closest-point tracking gain, 0.01 to 100 (k_s / guidance.rate_hz <= 1)"))]
"""The closest-point tracking gain ``k_s`` of the LOS family
(:func:`~usvgnc.guidance.frenet.tracking_rate`)."""


class LosSection(BaseModel):
    """``[guidance.los]``: lookahead-based line-of-sight (Breivik & Fossen; Fossen 2021).

    Defaults: ``lookahead_m = 10`` is the lookahead of Fossen's Otter USV (2.0 m long)
    path-following example (MSS toolbox, ``SIMotter.m``: ``Delta_h = 10`` m), about 4
    lengths of Charlie (2.4 m); ``k_psi = 0.4`` 1/s is ``4 U / Delta`` at the paper's 1 m/s
    cruise, the critically damped linearised loop (module docstring); ``k_s = 1`` 1/s is
    the paper's virtual-target gain k2 (eq. 9).
    """

    model_config = STRICT

    form: Literal["course", "heading"] = Field(
        "course", description="steer the course over ground or the heading")
    lookahead_m: LookaheadM = 10.0
    k_psi: float = Field(0.4, ge=0.01, le=10,
                         description="1/s, angle-to-yaw-rate gain, 0.01 to 10")
    k_s: TrackingGain = 1.0

    def to_params(self) -> LosParams:
        """The SI parameter record."""
        return LosParams(self.lookahead_m, self.k_psi, self.k_s, self.form == "heading")


LOS = register_law(LawSpec(
    name="los",
    params_type=LosParams,
    step=los_step,
    initial_state=los_initial_state,
    section=LosSection,
    summary="closest point plus a lookahead along the tangent; course form rejects a "
            "current through the measured course, heading form keeps a steady "
            "downstream offset Delta tan(asin(c/U))",
    reference="Breivik & Fossen (2004, 2005); Fossen, Handbook of Marine Craft (2021) ch. 12",
    angle_based=True,
))
