"""Path-following errors at a point of the path, shared by every guidance law (Sec. 2.2).

With ``P = p(sigma)`` on the path, tangent ``psi_f`` and curvature ``c_c`` there, the errors
in P's Serret-Frenet frame are

    s1 =  cos(psi_f)(x - x_P) + sin(psi_f)(y - y_P)       (along-track, m)
    y1 = -sin(psi_f)(x - x_P) + cos(psi_f)(y - y_P)       (cross-track, m; > 0 to starboard)
    beta = chi - psi_f                                    (course error, rad)

and the ground velocity rotated into that frame is ``(U cos beta, U sin beta)``. Below
``U_COURSE_MIN`` the course is ill-defined and the heading stands in for it.
"""

import math
from typing import NamedTuple

from usvgnc._jit import kernel
from usvgnc.geo.angles import wrap_angle
from usvgnc.geo.planar import planar_norm
from usvgnc.paths.core import path_point

__all__ = ["U_COURSE_MIN", "FrenetErrors", "ahead", "course_over_ground", "frenet_errors",
           "tracking_rate"]

U_COURSE_MIN = 0.05
"""Below this ground speed (m/s) the course is ill-defined: laws use the heading instead."""


class FrenetErrors(NamedTuple):
    """Errors of a vehicle with respect to the path point P (see the module docstring).

    ``u_cos_beta``, ``u_sin_beta``: ground velocity along and across the tangent (m/s);
    ``U`` ground speed (m/s); ``hint`` the path segment index to cache.
    """

    x_p: float
    y_p: float
    psi_f: float
    c_c: float
    s1: float
    y1: float
    beta: float
    u_cos_beta: float
    u_sin_beta: float
    U: float
    hint: int


@kernel
def frenet_errors(nav, path, sigma, direction, hint):
    """:class:`FrenetErrors` of the navigation solution ``nav`` at traversal abscissa
    ``sigma`` (m) of ``path`` traversed in ``direction`` (+1 or -1)."""
    xp, yp, psi_f, c_c, _g_c, hint = path_point(path, sigma, direction, hint)
    cf = math.cos(psi_f)
    sf = math.sin(psi_f)
    dx = nav.x - xp
    dy = nav.y - yp
    s1 = cf * dx + sf * dy
    y1 = -sf * dx + cf * dy
    # beta = chi - psi_f comes wrapped from one atan2 of the rotated ground velocity
    U = planar_norm(nav.vx, nav.vy)
    if U < U_COURSE_MIN:
        u_cos_beta = U * math.cos(nav.psi - psi_f)
        u_sin_beta = U * math.sin(nav.psi - psi_f)
        beta = wrap_angle(nav.psi - psi_f)
    else:
        u_cos_beta = cf * nav.vx + sf * nav.vy
        u_sin_beta = -sf * nav.vx + cf * nav.vy
        beta = wrap_angle(math.atan2(u_sin_beta, u_cos_beta))  # atan2 gives -pi at -0.0
    return FrenetErrors(xp, yp, psi_f, c_c, s1, y1, beta, u_cos_beta, u_sin_beta, U, hint)


@kernel
def course_over_ground(nav):
    """Course ``chi = atan2(y', x')`` (rad); the heading below ``U_COURSE_MIN``."""
    if planar_norm(nav.vx, nav.vy) < U_COURSE_MIN:
        return nav.psi
    return math.atan2(nav.vy, nav.vx)


@kernel
def tracking_rate(e, k_s):
    """Rate of a path point that tracks the vehicle's projection: ``s' = U cos beta + k_s s1``.

    The point moves with the along-track ground speed and closes its along-track error
    ``s1`` at rate ``k_s`` (1/s), so it stays at the closest point (``s1 -> 0``) without the
    ``1 / (1 - c_c y1)`` of the exact projection rate, which is singular at the centre of
    curvature. Laws defined on the closest point (LOS, pure pursuit, L1, vector field)
    use it; it is eq. 9 of the paper with ``k2 = k_s``.
    """
    return e.u_cos_beta + k_s * e.s1


@kernel
def ahead(path, sigma, distance):
    """Traversal abscissa ``distance`` (m) further along the path than ``sigma``: past the
    end of a closed path it comes round to the start (its end point is its start point);
    on an open path it stays at the end (:func:`~usvgnc.paths.core.path_point` clamps)."""
    target = sigma + distance
    if path.closed and target > path.length:
        return target - path.length * math.floor(target / path.length)
    return target
