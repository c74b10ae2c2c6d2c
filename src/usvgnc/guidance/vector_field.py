"""Vector-field guidance (Nelson, Barber, McLain & Beard 2007), on the local path tangent.

Nelson et al. (IEEE TRO 23(3), 2007, the straight-line vector field) command the course

    chi_d = chi_q - chi_inf (2 / pi) atan(k e_y),      0 < chi_inf <= pi/2

with ``chi_q`` the line's course and ``e_y`` the cross-track error. In our convention
(:mod:`usvgnc.guidance.frenet`: ``y1 > 0`` to starboard) ``e_y = y1`` and the field is
applied on the tangent at the tracked closest point P of a generic path:

    phi   = -chi_inf (2 / pi) atan(k y1)
    chi_d = psi_f + phi
    r*    = c_c s' + k_psi wrap(chi_d - chi)        (:mod:`usvgnc.guidance.heading`)

with the curvature feed-forward ``c_c s'`` (P's rate ``s' = U cos(beta) + k_s s1``,
:func:`~usvgnc.guidance.frenet.tracking_rate`) so that a vehicle on a circle needs no
angle error. Far from the path the vehicle approaches at ``chi_inf`` to it; ``chi_inf``
must be below 90 deg here so that the vehicle keeps advancing along the path. Nelson's
course law adds the field's own rate ``dphi/dt`` and a sliding-mode term (their
eq. for ``chi_c'``); this form instead uses the one heading-to-yaw-rate law shared by the
course-based laws, which keeps the comparison between laws to their reference course.

Defaults, scaled from Nelson et al.'s MAV values (``chi_inf = 90 deg``, ``k = 0.02 1/m``,
course gain ``alpha = 1.65 1/s`` at ``V = 13 m/s``, as used in the reproduction of their
straight-line simulation by Zhou, Satyavada & Baldi, ACC 2017) to a 1 m/s USV. Linearised
on a line,
``y1'' + k_psi y1' + k_psi U a y1 = 0`` with ``a = (2/pi) chi_inf k``, so the response is
set by the damping ratio ``zeta = sqrt(k_psi / (U a)) / 2``: 1.26 for Nelson's values.
With the course gain of the other laws (``k_psi = 0.2 1/s``, the paper's ``k1``) and the
paper's approach angle (``chi_inf = 60 deg = psi_a``), keeping Nelson's damping ratio
gives ``k = pi k_psi / (8 zeta^2 chi_inf U) = 0.047 1/m``, taken as ``k_path = 0.05 1/m``
(also the value of Beard & McLain's textbook implementation). Scaling lengths by the speed
ratio alone (``k = 0.26 1/m``, ``k_psi = 1.65 1/s``) would keep Nelson's time scales but
ask for turn rates above 1 rad/s for a 40 deg course error, beyond a 1 m/s USV.
"""

import math
from typing import NamedTuple

from pydantic import BaseModel, Field

from usvgnc._jit import kernel
from usvgnc._validation import STRICT
from usvgnc.guidance.frenet import course_over_ground, frenet_errors, tracking_rate
from usvgnc.guidance.heading import yaw_rate_for_angle
from usvgnc.guidance.law import LawSpec, NoState, register_law

__all__ = ["VECTOR_FIELD", "VectorFieldParams", "VectorFieldSection", "field_angle",
           "vector_field_initial_state", "vector_field_step"]


class VectorFieldParams(NamedTuple):
    """Parameters of the vector field (module docstring).

    Attributes
    ----------
    chi_inf : float, rad, in (0, pi/2)
        Approach angle far from the path.
    k_path : float, 1/m, > 0
        Steepness of the field's transition (``k`` of Nelson et al.).
    k_psi : float, 1/s, > 0
        Bandwidth of the course loop (:mod:`usvgnc.guidance.heading`).
    k_s : float, 1/s, >= 0
        Rate at which P closes its along-track error (tracks the projection).
    """

    chi_inf: float
    k_path: float
    k_psi: float
    k_s: float


@kernel
def field_angle(chi_inf, k_path, y1):
    """Desired course relative to the tangent, ``-chi_inf (2/pi) atan(k y1)`` (rad)."""
    return -chi_inf * (2.0 / math.pi) * math.atan(k_path * y1)


@kernel
def vector_field_step(params, state, nav, path, sigma, direction, hint, dt):
    """The law contract's step (:mod:`usvgnc.guidance.law`) of the vector field."""
    e = frenet_errors(nav, path, sigma, direction, hint)
    phi = field_angle(params.chi_inf, params.k_path, e.y1)
    s_dot = tracking_rate(e, params.k_s)
    r_ref = yaw_rate_for_angle(params.k_psi, e.psi_f + phi, course_over_ground(nav),
                               e.c_c * s_dot)
    return (state, r_ref, s_dot, e.s1, e.y1, e.beta, phi, e.c_c, e.psi_f, e.x_p, e.y_p,
            e.hint)


@kernel
def vector_field_initial_state(params):
    """The vector field keeps no state."""
    return NoState()


class VectorFieldSection(BaseModel):
    """Scenario keys of ``[guidance.vector_field]`` (defaults: module docstring)."""

    model_config = STRICT

    chi_inf_deg: float = Field(60.0, ge=1, le=89, description="approach angle far from "
                                                              "the path (deg), 1 to 89")
    k_path: float = Field(0.05, ge=1e-4, le=10,
                          description="1/m, steepness of the field's transition, 1e-4 to 10")
    k_psi: float = Field(0.2, ge=0.01, le=10, description="1/s, course-loop gain, 0.01 to 10")
    k_s: float = Field(1.0, ge=0, le=100, description="1/s, rate at which the path point "
                                                      "tracks the projection, 0 to 100 "
                                                      "(k_s / guidance.rate_hz <= 1)")

    def to_params(self) -> VectorFieldParams:
        """The SI parameter record."""
        return VectorFieldParams(math.radians(self.chi_inf_deg), self.k_path, self.k_psi,
                                 self.k_s)


VECTOR_FIELD = register_law(LawSpec(
    name="vector_field",
    params_type=VectorFieldParams,
    step=vector_field_step,
    initial_state=vector_field_initial_state,
    section=VectorFieldSection,
    summary="course field psi_f - chi_inf (2/pi) atan(k y1) on the local tangent of the "
            "closest point, curvature feed-forward; current neglected",
    reference="Nelson, Barber, McLain & Beard (IEEE TRO 2007), straight-line field",
    angle_based=True,
))
