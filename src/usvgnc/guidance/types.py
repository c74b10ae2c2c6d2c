"""Plain records exchanged by navigation, guidance and the dynamic controllers."""

from typing import NamedTuple

__all__ = ["GuidanceErrors", "NavSolution"]


class NavSolution(NamedTuple):
    """What guidance sees of the vehicle: true state or a navigation estimate (NED, SI).

    Attributes
    ----------
    x, y : float, m
        Position north and east.
    psi : float, rad
        Heading from north, clockwise positive.
    u : float, m/s
        Surge relative to the water, ``u_r``.
    r : float, rad/s
        Yaw rate, clockwise positive.
    vx, vy : float, m/s
        Ground velocity north and east (``x'``, ``y'`` of eq. 1).
    current_n, current_e : float, m/s
        Sea current north and east (known or estimated; zero when neglected).
    """

    x: float
    y: float
    psi: float
    u: float
    r: float
    vx: float
    vy: float
    current_n: float
    current_e: float


class GuidanceErrors(NamedTuple):
    """Path-following errors in the virtual target's Serret-Frenet frame (paper Sec. 2.2).

    ``s`` traversal abscissa of the target (m), ``s_dot`` its speed (m/s, eq. 9), ``s1``,
    ``y1`` along- and cross-track errors (m, y1 > 0 with the vehicle to starboard of the
    path), ``beta = chi - psi_f`` (rad), ``phi`` the desired approach angle (rad, eq. 7),
    ``c_c`` the curvature at the target (1/m), ``psi_f`` the path tangent (rad).
    """

    s: float
    s_dot: float
    s1: float
    y1: float
    beta: float
    phi: float
    c_c: float
    psi_f: float
    x_p: float
    y_p: float
