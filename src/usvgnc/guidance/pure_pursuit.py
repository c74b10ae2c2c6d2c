"""Pure pursuit: steer towards the path point a fixed distance ahead (the carrot).

The path point P tracks the vehicle's projection (:func:`usvgnc.guidance.frenet.tracking_rate`,
``s' = U cos(beta) + k_s s1``). The carrot C is the path point a distance ``L`` ahead of P
*along the path*, ``C = p(sigma + L)`` (clamped at the end of an open path, round to the
start of a closed one: :func:`~usvgnc.guidance.frenet.ahead`), and the desired course
points at it (Coulter 1992, "Implementation of the pure pursuit path tracking algorithm",
CMU-RI-TR-92-01):

    chi_d = atan2(y_C - y, x_C - x)
    r*    = k_psi wrap(chi_d - chi)            (:mod:`usvgnc.guidance.heading`, r_ff = 0)

Pure pursuit has no curvature feed-forward: the carrot itself leads the turn. Coulter's
geometric law commands the curvature ``2 sin(alpha) / l`` for a bearing error ``alpha`` to
a goal point at distance ``l`` (``l ~ L`` near the path); the heading loop commands
``r* / U = k_psi alpha / U``. The two agree for small ``alpha`` when ``k_psi L = 2 U``, and
then a vehicle on a circle of any radius ``R`` holds it exactly
(the chord to a point an arc ``L`` ahead makes the angle ``L / (2R)`` with the tangent,
so ``r* = k_psi L / (2R) = U / R``), and the linearised cross-track dynamics on a line,
``y1'' + k_psi y1' + (k_psi U / L) y1 = 0``, have the damping ratio ``sqrt(k_psi L / U) / 2
= 1/sqrt(2)``. The defaults ``L = 10 m``, ``k_psi = 0.2 1/s`` satisfy this at the paper's
cruise speed of 1 m/s, with ``k_psi`` equal to the paper's ``k1`` (eq. 8).

The reported ``phi = wrap(chi_d - psi_f)`` is the desired course relative to the tangent
at P. The law's state caches the carrot's path segment, so that finding the carrot costs
O(1) per step like finding P.
"""

import math
from typing import NamedTuple

from pydantic import BaseModel, Field

from usvgnc._jit import kernel
from usvgnc._validation import STRICT
from usvgnc.geo.angles import wrap_angle
from usvgnc.guidance.frenet import ahead, course_over_ground, frenet_errors, tracking_rate
from usvgnc.guidance.heading import yaw_rate_for_angle
from usvgnc.guidance.law import LawSpec, register_law
from usvgnc.paths.core import path_point

__all__ = ["PURE_PURSUIT", "PurePursuitParams", "PurePursuitSection", "PurePursuitState",
           "bearing_to", "pure_pursuit_initial_state", "pure_pursuit_step"]

_COINCIDENT_M = 1e-9
"""Below this distance (m) to the aim point its bearing is undefined: use its tangent."""


class PurePursuitParams(NamedTuple):
    """Parameters of pure pursuit (module docstring).

    Attributes
    ----------
    lookahead : float, m, > 0
        Along-path distance ``L`` from P to the carrot.
    k_psi : float, 1/s, > 0
        Bandwidth of the course loop (:mod:`usvgnc.guidance.heading`).
    k_s : float, 1/s, >= 0
        Rate at which P closes its along-track error (tracks the projection).
    """

    lookahead: float
    k_psi: float
    k_s: float


class PurePursuitState(NamedTuple):
    """Cached path segment of the carrot (a lookup hint only: any value is correct)."""

    carrot_hint: int


@kernel
def bearing_to(x, y, x_t, y_t, psi_t):
    """Bearing (rad, from north) from ``(x, y)`` to ``(x_t, y_t)``; ``psi_t`` when the two
    coincide (within ``_COINCIDENT_M``)."""
    dx = x_t - x
    dy = y_t - y
    if math.hypot(dx, dy) < _COINCIDENT_M:
        return psi_t
    return math.atan2(dy, dx)


@kernel
def pure_pursuit_step(params, state, nav, path, sigma, direction, hint, dt):
    """The law contract's step (:mod:`usvgnc.guidance.law`) of pure pursuit."""
    e = frenet_errors(nav, path, sigma, direction, hint)
    xc, yc, psi_c, _c, _g, carrot_hint = path_point(
        path, ahead(path, sigma, params.lookahead), direction, state.carrot_hint)
    chi_d = bearing_to(nav.x, nav.y, xc, yc, psi_c)
    r_ref = yaw_rate_for_angle(params.k_psi, chi_d, course_over_ground(nav), 0.0)
    s_dot = tracking_rate(e, params.k_s)
    phi = wrap_angle(chi_d - e.psi_f)
    return (PurePursuitState(carrot_hint), r_ref, s_dot, e.s1, e.y1, e.beta, phi, e.c_c,
            e.psi_f, e.x_p, e.y_p, e.hint)


@kernel
def pure_pursuit_initial_state(params):
    """No cached carrot segment: the first lookup searches."""
    return PurePursuitState(0)


class PurePursuitSection(BaseModel):
    """Scenario keys of ``[guidance.pure_pursuit]`` (defaults: module docstring)."""

    model_config = STRICT

    lookahead_m: float = Field(10.0, gt=0, le=1000,
                               description="m, along-path distance from the tracked "
                                           "closest point to the carrot, up to 1000")
    k_psi: float = Field(0.2, ge=0.01, le=10,
                         description="1/s, course-loop gain, 0.01 to 10 (k_psi L = 2 U "
                                     "gives Coulter's pure-pursuit curvature)")
    k_s: float = Field(1.0, ge=0, le=100, description="1/s, rate at which the path point "
                                                      "tracks the projection, 0 to 100 "
                                                      "(k_s / guidance.rate_hz <= 1)")

    def to_params(self) -> PurePursuitParams:
        """The SI parameter record."""
        return PurePursuitParams(self.lookahead_m, self.k_psi, self.k_s)


PURE_PURSUIT = register_law(LawSpec(
    name="pure_pursuit",
    params_type=PurePursuitParams,
    step=pure_pursuit_step,
    initial_state=pure_pursuit_initial_state,
    section=PurePursuitSection,
    summary="course towards the path point a fixed distance ahead of the closest point; "
            "no curvature feed-forward; exact on circles when k_psi L = 2 U; current "
            "neglected",
    reference="Coulter (1992) CMU-RI-TR-92-01; course loop of usvgnc.guidance.heading",
    angle_based=True,
))
