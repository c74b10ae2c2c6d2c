"""Closest-point path following without a virtual target (Samson; Micaelli & Samson).

The path point P is the vehicle's orthogonal projection on the path, so its rate is the
projection rate of the Serret-Frenet kinematics, not a free design variable as in the
paper's eq. 9. With the errors of :mod:`usvgnc.guidance.frenet` at P (``y1 > 0`` to
starboard, ``c_c > 0`` turning clockwise, so the centre of curvature is to starboard at
``y1 = 1/c_c``) the kinematics are (Bibuli et al. 2009, Sec. 2.2, from their eq. 4)

    s1' = U cos(beta) - s' (1 - c_c y1)
    y1' = U sin(beta) - c_c s' s1

and the closest point (``s1 = 0``) moves at

    s' = U cos(beta) / (1 - c_c y1)                      (Micaelli & Samson 1993)

which is singular at the centre of curvature ``y1 = 1/c_c``: the singularity the
virtual target of the paper (eq. 9) removes (Lapierre et al. 2003, Sec. III; Lapierre &
Jouvencel 2008, Sec. II). The law uses the approach angle and control of the paper
(Bibuli et al. 2009, eqs. 7-8, with eta = 1), so that a comparison with ``lapierre``
isolates the virtual target:

    phi(y1) = -psi_a tanh(k_phi y1)                      (eq. 7)
    r*      = phi' - k1 (beta - phi) + c_c s'            (eq. 8)
    phi'    = dphi/dy1 * y1'

Two implementation choices, both documented as departures from the ideal law:

- **s1 correction.** A discrete-time projection drifts; the rate used is
  ``s' = (U cos(beta) + k_s s1) / D``, which gives ``s1' = -k_s s1`` exactly (the
  projection is restored at rate ``k_s``). With ``k_s = k2 = 1 1/s`` (the paper's value),
  the target rate is that of ``lapierre`` divided by ``D = 1 - c_c y1``: the one
  difference between the two laws.
- **Saturation of the singularity.** ``D`` is floored in magnitude, ``|D| >= eps`` with
  its sign kept (``D = 0`` counts as positive), so the command stays finite: near the
  centre of curvature ``|s'|`` reaches ``|U cos(beta) + k_s s1| / eps`` (20 U for the
  default ``eps = 0.05``) instead of infinity. Beyond the centre (``D < 0``) P is the
  farthest point of the path, the other stationary point of the distance, and ``s'``
  changes sign.
"""

import math
from typing import NamedTuple

from pydantic import Field

from usvgnc._jit import kernel
from usvgnc.guidance.frenet import frenet_errors
from usvgnc.guidance.lapierre import ApproachAngleKeys, approach_angle_law
from usvgnc.guidance.law import LawSpec, NoState, register_law

__all__ = ["SAMSON", "SamsonParams", "SamsonSection", "projection_rate", "samson_initial_state",
           "samson_step"]


class SamsonParams(NamedTuple):
    """Gains of the closest-point law (module docstring).

    Attributes
    ----------
    k1 : float, 1/s, >= 0
        Convergence rate of ``beta`` to ``phi`` (eq. 8; paper value 0.2).
    k_phi : float, 1/m, > 0
        Shape of the approach-angle tanh (eq. 7; paper value 0.3).
    psi_a : float, rad, in (0, pi/2]
        Asymptotic approach angle (eq. 7; paper value 60 deg).
    k_s : float, 1/s, >= 0
        Rate at which the projection error ``s1`` is closed (paper's k2 = 1.0).
    eps : float, dimensionless, in (0, 1]
        Floor of ``|1 - c_c y1|`` (the saturation of the singularity).
    """

    k1: float
    k_phi: float
    psi_a: float
    k_s: float
    eps: float


@kernel
def projection_rate(u_cos_beta, s1, y1, c_c, k_s, eps):
    """Rate (m/s) of the closest point: ``(U cos(beta) + k_s s1) / D``, ``D = 1 - c_c y1``
    floored to ``|D| >= eps`` with its sign kept (module docstring)."""
    d = 1.0 - c_c * y1
    if abs(d) < eps:
        d = -eps if d < 0.0 else eps
    return (u_cos_beta + k_s * s1) / d


@kernel
def samson_step(params, state, nav, path, sigma, direction, hint, dt):
    """The law contract's step (:mod:`usvgnc.guidance.law`) of the closest-point law."""
    e = frenet_errors(nav, path, sigma, direction, hint)
    s_dot = projection_rate(e.u_cos_beta, e.s1, e.y1, e.c_c, params.k_s, params.eps)
    r_ref, phi = approach_angle_law(params.psi_a, params.k_phi, params.k1, e, s_dot)
    return (state, r_ref, s_dot, e.s1, e.y1, e.beta, phi, e.c_c, e.psi_f, e.x_p, e.y_p,
            e.hint)


@kernel
def samson_initial_state(params):
    """The closest-point law keeps no state (its path point is the mission's)."""
    return NoState()


class SamsonSection(ApproachAngleKeys):
    """Scenario keys of ``[guidance.samson]``; eqs. 7-8 keys and defaults are the paper's."""

    k_s: float = Field(1.0, ge=0, le=100, description="1/s, closes the projection error s1 "
                                                      "(the paper's k2), 0 to 100 (k_s / "
                                                      "guidance.rate_hz <= 1)")
    denominator_floor: float = Field(
        0.05, ge=0.01, le=1,
        description="floor of |1 - c_c y1| (dimensionless, 0.01 to 1): saturates the "
                    "singularity at the centre of curvature, |s'| <= |U cos(beta) + k_s s1| "
                    "/ floor")

    def to_params(self) -> SamsonParams:
        """The SI parameter record."""
        return SamsonParams(self.k1, self.k_phi, math.radians(self.psi_a_deg), self.k_s,
                            self.denominator_floor)


SAMSON = register_law(LawSpec(
    name="samson",
    params_type=SamsonParams,
    step=samson_step,
    initial_state=samson_initial_state,
    section=SamsonSection,
    summary="closest point, no virtual target: s' = U cos(beta) / (1 - c_c y1) is singular "
            "at the centre of curvature (saturated); eqs. 7-8 otherwise, current neglected",
    reference="Micaelli & Samson (1993); Samson (1992); Lapierre, Soetanto & Pascoal (2003); "
              "Lapierre & Jouvencel (2008); gains of Bibuli et al. (2009)",
))
