"""Virtual-target Lyapunov path-following law (paper Sec. 3.2, eqs. 7-9).

The target point P(s) moves along the path with its own dynamics (eq. 9), which removes
the singularity of the closest-point projection. With the errors of the Serret-Frenet
frame at P,

    s1 =  cos(psi_f)(x - x_P) + sin(psi_f)(y - y_P)
    y1 = -sin(psi_f)(x - x_P) + cos(psi_f)(y - y_P)
    beta = chi - psi_f,   chi = atan2(y', x')  (course over ground)

the approach angle (eq. 7) and the kinematic control (eqs. 8, 9) are

    phi(y1) = -psi_a tanh(k_phi y1)
    r*      = (1 / eta) [phi' - k1 (beta - phi) + c_c(s) s']
    s'      = U cos(beta) + k2 s1

with ``phi' = dphi/dy1 * y1'``, ``y1' = -c_c s' s1 + U sin(beta)`` (paper Sec. 2.2) and
``eta = 1`` (current neglected, as on Charlie) or, from a known current (eq. 2),

    eta = u_r^2 / U^2 + u_r / U^2 (x_c' cos psi + y_c' sin psi).

The angle error ``beta - phi`` is wrapped to (-pi, pi], so a vehicle heading away from the
path turns the short way round. ``V = (beta - phi)^2 / 2`` then obeys ``V' = -2 k1 V``
under perfect yaw-rate tracking.
"""

import math
from typing import NamedTuple

from pydantic import BaseModel, Field

from usvgnc._jit import kernel
from usvgnc._validation import STRICT
from usvgnc.geo.angles import wrap_angle
from usvgnc.guidance.frenet import U_COURSE_MIN, frenet_errors
from usvgnc.guidance.law import LawSpec, NoState, register_law

__all__ = ["LAPIERRE", "ApproachAngleKeys", "LapierreGains", "LapierreSection",
           "approach_angle_law", "lapierre_law", "lapierre_step"]

_ETA_MIN = 0.1
"""Floor of eta in eq. 8: the paper requires current < surge, so eta stays positive."""


class LapierreGains(NamedTuple):
    """Gains of eqs. 7-9 (paper values: k1 = 0.2, k2 = 1.0, k_phi = 0.3, psi_a = 30..90 deg).

    Attributes
    ----------
    k1 : float, 1/s, >= 0
        Convergence rate of ``beta`` to ``phi`` (eq. 8).
    k2 : float, 1/s, > 0
        Virtual-target gain (eq. 9).
    k_phi : float, 1/m, > 0
        Shape of the approach-angle tanh (eq. 7).
    psi_a : float, rad, in (0, pi/2]
        Asymptotic approach angle (eq. 7).
    use_current : bool
        Compute eta from the (estimated) current; False is the paper's eta = 1.
    """

    k1: float
    k2: float
    k_phi: float
    psi_a: float
    use_current: bool


@kernel
def _eta(nav, U):
    """Eq. 2: rate factor between heading rate and course rate, floored at ``_ETA_MIN``."""
    if U < U_COURSE_MIN:
        return 1.0
    eta = (nav.u * nav.u + nav.u * (nav.current_n * math.cos(nav.psi)
                                    + nav.current_e * math.sin(nav.psi))) / (U * U)
    return max(eta, _ETA_MIN)


@kernel
def lapierre_law(gains, nav, path, sigma, direction, hint):
    """Evaluate eqs. 7-9 at the virtual target ``sigma`` (traversal abscissa, m).

    Returns ``(r_ref, s_dot, s1, y1, beta, phi, c_c, psi_f, x_p, y_p, hint)``: the
    reference yaw rate (rad/s), the target speed (m/s), the errors, the target point and
    the segment index to cache. The caller
    integrates ``s_dot`` (see :mod:`usvgnc.guidance.mission`).
    """
    e = frenet_errors(nav, path, sigma, direction, hint)
    s_dot = e.u_cos_beta + gains.k2 * e.s1
    r_course, phi = approach_angle_law(gains.psi_a, gains.k_phi, gains.k1, e, s_dot)
    eta = _eta(nav, e.U) if gains.use_current else 1.0
    return (r_course / eta, s_dot, e.s1, e.y1, e.beta, phi, e.c_c, e.psi_f, e.x_p, e.y_p,
            e.hint)


@kernel
def approach_angle_law(psi_a, k_phi, k1, e, s_dot):
    """Eqs. 7-8 for a path point moving at ``s_dot`` (m/s), with ``eta = 1``.

    ``phi = -psi_a tanh(k_phi y1)`` (eq. 7) and the course rate
    ``phi' - k1 wrap(beta - phi) + c_c s'`` (eq. 8 before the division by eta), with
    ``phi' = dphi/dy1 y1'`` and ``y1' = -c_c s' s1 + U sin(beta)``; ``e`` the
    :class:`~usvgnc.guidance.frenet.FrenetErrors` at the point. Returns ``(rate, phi)``
    (rad/s, rad). The paper's law moves the point by eq. 9; the closest-point law
    (:mod:`usvgnc.guidance.samson`) by the projection rate.
    """
    th = math.tanh(k_phi * e.y1)
    phi = -psi_a * th
    y1_dot = -e.c_c * s_dot * e.s1 + e.u_sin_beta
    phi_dot = -psi_a * k_phi * (1.0 - th * th) * y1_dot
    return phi_dot - k1 * wrap_angle(e.beta - phi) + e.c_c * s_dot, phi


@kernel
def lapierre_step(params, state, nav, path, sigma, direction, hint, dt):
    """The law contract's step (:mod:`usvgnc.guidance.law`) of eqs. 7-9; no state."""
    return (state, *lapierre_law(params, nav, path, sigma, direction, hint))


@kernel
def lapierre_initial_state(params):
    """The paper's law keeps no state of its own (the virtual target is the mission's)."""
    return NoState()


class ApproachAngleKeys(BaseModel):
    """The keys of eqs. 7-8 with the paper's values, shared by every law built on the
    approach angle (this one and :mod:`usvgnc.guidance.samson`)."""

    model_config = STRICT

    k1: float = Field(0.2, ge=0, le=10,
                      description="1/s, convergence of beta to phi (eq. 8), 0 to 10")
    k_phi: float = Field(0.3, ge=1e-3, le=10,
                         description="1/m, approach-angle shape (eq. 7), 0.001 to 10")
    psi_a_deg: float = Field(60.0, ge=1, le=90,
                             description="approach angle (eq. 7) (deg), 1 to 90")


class LapierreSection(ApproachAngleKeys):
    """Scenario keys of the paper's law; they live in ``[guidance]`` itself."""

    k2: float = Field(1.0, ge=0.01, le=100,
                      description="1/s, virtual-target gain (eq. 9), 0.01 to 100 (k2 / "
                                  "rate_hz <= 1)")
    use_current: bool = Field(False, description="eta from the current in eq. 8 (else 1)")

    def to_params(self) -> LapierreGains:
        """The SI parameter record."""
        return LapierreGains(self.k1, self.k2, self.k_phi, math.radians(self.psi_a_deg),
                             self.use_current)


LAPIERRE = register_law(LawSpec(
    name="lapierre",
    params_type=LapierreGains,
    step=lapierre_step,
    initial_state=lapierre_initial_state,
    section=LapierreSection,
    summary="virtual target with its own dynamics (eq. 9): no singularity at the centre "
            "of curvature; yaw-rate output with curvature feed-forward; current neglected "
            "(eta = 1) unless known",
    reference="Lapierre, Soetanto, Pascoal (2003); Bibuli et al. (2009) eqs. 7-9",
    top_level=True,
))
