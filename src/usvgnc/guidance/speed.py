"""Heuristic speed adaptation (paper Sec. 3.3, eqs. 10-11).

    u1 = U_min + (U_max - U_min) / 2 * (1 + cos(pi * sat(r* / r_sat)))        (eq. 10)
    u2 = U_min + (U_max - U_min) * (1 - tanh^2(k_u c_max))                     (eq. 11)
    u* = min(u_bar, u1, u2),   c_max = max |c_c| over [s, s + h]

Erratum (eq. 10): the paper prints ``(U_max - U_min)/2 + (U_max - U_min)/2 cos(pi r*/r_sat)``,
which commands ``U_max - U_min`` (0.4 m/s with the paper's values, below U_min) at zero yaw
rate and lets the cosine swing back up for ``|r*| > r_sat``. Its evident intent, which we
implement, is U_max at ``r* = 0`` falling monotonically to U_min at ``|r*| >= r_sat``.

Algebraic loop: eq. 10 feeds the yaw-rate reference of eq. 8 into the surge reference,
while eq. 8 depends on the ground speed. We resolve it causally inside each guidance
step: eq. 8 is evaluated on the *measured* speed U, then eq. 10 on that r*. The loop closes
only through the vehicle dynamics (one guidance period later), never algebraically.
"""

import math
from typing import NamedTuple

from usvgnc._jit import kernel

__all__ = ["SpeedParams", "adapted_speed", "u1_yaw_rate_bound", "u2_curvature_bound"]


class SpeedParams(NamedTuple):
    """Parameters of the speed policy (paper values: u_bar 1.0, U_min 0.6, h 15 m).

    Attributes
    ----------
    u_bar : float, m/s
        Desired surge set by the operator, ``u_bar*``.
    u_min, u_max : float, m/s, 0 < u_min < u_max
        Range of the adaptation, ``U_min``, ``U_max``.
    r_sat : float, rad/s, > 0
        Yaw-rate reference at which eq. 10 reaches U_min.
    k_u : float, m, >= 0
        Curvature sensitivity of eq. 11.
    horizon : float, m, >= 0
        Preview horizon ``h`` of ``c_max``.
    adaptation : bool
        False: ``u* = u_bar`` (the paper's "no speed adaptation" trials).
    """

    u_bar: float
    u_min: float
    u_max: float
    r_sat: float
    k_u: float
    horizon: float
    adaptation: bool


@kernel
def u1_yaw_rate_bound(p, r_ref):
    """Eq. 10 (with the erratum): surge bound from the reference yaw rate (m/s)."""
    ratio = min(abs(r_ref) / p.r_sat, 1.0)
    return p.u_min + 0.5 * (p.u_max - p.u_min) * (1.0 + math.cos(math.pi * ratio))


@kernel
def u2_curvature_bound(p, c_max):
    """Eq. 11: surge bound from the preview maximum curvature ``c_max`` (1/m) (m/s)."""
    th = math.tanh(p.k_u * c_max)
    return p.u_min + (p.u_max - p.u_min) * (1.0 - th * th)


@kernel
def adapted_speed(p, r_ref, c_max):
    """Surge reference ``u* = min(u_bar, u1, u2)`` (m/s); ``u_bar`` without adaptation."""
    if not p.adaptation:
        return p.u_bar
    return min(p.u_bar, u1_yaw_rate_bound(p, r_ref), u2_curvature_bound(p, c_max))
