"""Path builders: line, arc, polyline with rounded corners, spline and the paper's bell.

Every builder returns a :class:`~usvgnc.paths.core.Path` whose samples lie exactly on the
geometric curve, with the tangent angle ``psi_f`` (rad, from north, clockwise positive) and
the curvature ``c_c`` (1/m, positive turning clockwise, to starboard) evaluated analytically
at each sample, and ``g_c = dc_c/ds`` (1/m^2) likewise. Positions are NED (x north, y east,
m). With x north and y east the tangent of a curve ``(x(t), y(t))`` and its curvature are

    psi_f = atan2(y', x'),      c_c = dpsi_f/ds = (x' y'' - y' x'') / (x'^2 + y'^2)^(3/2),

so ``x' y'' - y' x'' > 0`` means turning clockwise, as the conventions of SPEC 2.1 require.

Invalid input (fewer than 2 distinct points, NaN, zero length, non-positive radius or step)
raises :class:`~usvgnc.errors.PathError` with a one-line message starting with ``path:``.
"""

from __future__ import annotations

import functools
import itertools
import math
from typing import NamedTuple

import numpy as np
from scipy.interpolate import CubicSpline
from scipy.optimize import brentq, minimize_scalar

from usvgnc.errors import PathError
from usvgnc.geo.angles import wrap_angle
from usvgnc.paths.core import Path

__all__ = [
    "BELL_VARIANTS",
    "BellParameters",
    "arc",
    "bell",
    "bell_parameters",
    "line",
    "polyline",
    "spline",
]

_MIN_SEGMENT_M = 1e-9
_COLLINEAR_RAD = 1e-9
_JOINT_M = 1e-3
"""Length (m) over which the sampled curvature steps at a line/arc joint of a polyline."""
_GL_X, _GL_W = np.polynomial.legendre.leggauss(8)


# ---------------------------------------------------------------------------- validation
def _number(name: str, value) -> float:
    try:
        v = float(value)
    except (TypeError, ValueError):
        raise PathError(f"path: {name} must be a number, got {value!r}") from None
    if not math.isfinite(v):
        raise PathError(f"path: {name} must be finite, got {v:g}")
    return v


def _positive(name: str, value) -> float:
    v = _number(name, value)
    if v <= 0.0:
        raise PathError(f"path: {name} must be > 0, got {v:g}")
    return v


def _point(name: str, value) -> np.ndarray:
    try:
        p = np.asarray(value, dtype=float)
    except (TypeError, ValueError):
        raise PathError(f"path: {name} must be an [x, y] pair, got {value!r}") from None
    if p.shape != (2,):
        raise PathError(f"path: {name} must be an [x, y] pair, got {value!r}")
    if not np.all(np.isfinite(p)):
        raise PathError(f"path: {name} contains NaN or infinite values")
    return p


def _distinct_points(points) -> tuple[np.ndarray, np.ndarray]:
    """(M, 2) points without consecutive repeats, and the input index of each one kept."""
    try:
        p = np.asarray(points, dtype=float)
    except (TypeError, ValueError):
        raise PathError("path: points must be a list of [x, y] pairs") from None
    if p.ndim != 2 or p.shape[1] != 2:
        raise PathError("path: points must be a list of [x, y] pairs")
    if not np.all(np.isfinite(p)):
        raise PathError("path: points contains NaN or infinite values")
    if p.shape[0] < 2:
        raise PathError("path: needs at least 2 distinct points")
    d = np.hypot(*np.diff(p, axis=0).T)
    keep = np.concatenate([[True], d > _MIN_SEGMENT_M])
    if keep.sum() < 2:
        raise PathError("path: needs at least 2 distinct points")
    return p[keep], np.flatnonzero(keep)


def _n_segments(length: float, step: float) -> int:
    return max(math.ceil(length / step - 1e-9), 1)


# ---------------------------------------------------------------------------- line, arc
def line(p0, p1, step_m: float | None = None) -> Path:
    """Straight segment from ``p0`` to ``p1``.

    ``psi_f = atan2(y1 - y0, x1 - x0)`` and ``c_c = g_c = 0`` everywhere.

    Parameters
    ----------
    p0, p1 : (2,) array_like, m
        Start and end points, NED (x north, y east).
    step_m : float, m, optional
        Sample spacing (at most); by default only the two end points are sampled, which is
        exact for a line under linear interpolation.

    Returns
    -------
    Path
    """
    a = _point("p0", p0)
    b = _point("p1", p1)
    length = float(np.hypot(*(b - a)))
    if length <= _MIN_SEGMENT_M:
        raise PathError("path: needs at least 2 distinct points")
    n = 1 if step_m is None else _n_segments(length, _positive("step", step_m))
    w = np.linspace(0.0, 1.0, n + 1)
    psi = np.full(n + 1, math.atan2(b[1] - a[1], b[0] - a[0]))
    zero = np.zeros(n + 1)
    return Path(w * length, a[0] + w * (b[0] - a[0]), a[1] + w * (b[1] - a[1]), psi, zero, zero)


def _arc_samples(center: np.ndarray, radius: float, start: float, sweep: float,
                 s_local: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """Positions, tangent and curvature on a circle at the arc lengths ``s_local``.

    The point at bearing ``beta`` (from north, clockwise) from the centre is
    ``center + R (cos beta, sin beta)``; travelling clockwise (``sweep > 0``) the bearing
    grows, ``beta = start + s / R``, the tangent is ``beta + pi/2`` and ``c_c = +1/R``;
    counter-clockwise ``beta = start - s / R``, tangent ``beta - pi/2``, ``c_c = -1/R``.
    """
    sign = 1.0 if sweep > 0.0 else -1.0
    beta = start + sign * s_local / radius
    x = center[0] + radius * np.cos(beta)
    y = center[1] + radius * np.sin(beta)
    return x, y, beta + sign * math.pi / 2.0, np.full(s_local.shape, sign / radius)


def arc(center, radius_m: float, start_rad: float, sweep_rad: float,
        step_m: float = 0.5) -> Path:
    """Circular arc about ``center``, sampled analytically.

    The arc starts at bearing ``start_rad`` from the centre (from north, clockwise) and
    sweeps ``sweep_rad``: ``> 0`` travels clockwise with ``c_c = +1/R``, ``< 0``
    counter-clockwise with ``c_c = -1/R``. With ``beta(s) = start + sign(sweep) s / R``,

        x = x_c + R cos beta,   y = y_c + R sin beta,   psi_f = beta + sign(sweep) pi / 2,

    for ``s`` in ``[0, R |sweep|]``; ``g_c = 0``.

    Parameters
    ----------
    center : (2,) array_like, m
        Centre, NED.
    radius_m : float, m
        Radius R > 0.
    start_rad : float, rad
        Bearing of the start point seen from the centre, from north, clockwise.
    sweep_rad : float, rad
        Signed angle swept (non-zero; beyond 2 pi the arc overlaps itself).
    step_m : float, m
        Sample spacing along the arc (at most).

    Returns
    -------
    Path
    """
    c = _point("center", center)
    radius = _positive("radius", radius_m)
    start = _number("start", start_rad)
    sweep = _number("sweep", sweep_rad)
    step = _positive("step", step_m)
    length = radius * abs(sweep)
    if length <= _MIN_SEGMENT_M:
        raise PathError(f"path: arc has zero length (sweep {sweep:g} rad)")
    s = np.linspace(0.0, length, _n_segments(length, step) + 1)
    x, y, psi, cc = _arc_samples(c, radius, start, sweep, s)
    return Path(s, x, y, psi, cc, np.zeros_like(s))


# ---------------------------------------------------------------------------- polyline
class _Piece(NamedTuple):
    """A straight (``turn == 0``) or an arc of a polyline, starting at ``start``."""

    start: np.ndarray
    heading: float  # continuous (unwrapped) heading at the start, rad
    length: float
    turn: float  # signed turn angle of an arc, rad; 0 for a straight


def _piece_samples(piece: _Piece, radius: float, s_local: np.ndarray):
    if piece.turn == 0.0:
        ch, sh = math.cos(piece.heading), math.sin(piece.heading)
        n = s_local.size
        return (piece.start[0] + s_local * ch, piece.start[1] + s_local * sh,
                np.full(n, piece.heading), np.zeros(n))
    sign = 1.0 if piece.turn > 0.0 else -1.0
    h = piece.heading
    # The centre lies on the side of the turn, R away along the normal; its bearing to the
    # start point is the heading rotated back by a quarter turn.
    center = piece.start + sign * radius * np.array([-math.sin(h), math.cos(h)])
    return _arc_samples(center, radius, h - sign * math.pi / 2.0, piece.turn, s_local)


def polyline(points, turn_radius_m: float, step_m: float = 0.5) -> Path:
    """Straight legs through the points, each interior corner cut by a tangent circular arc.

    At the corner ``P_i`` between legs of headings ``h_{i-1}`` and ``h_i`` the turn is
    ``D_i = wrap(h_i - h_{i-1})`` (``> 0`` clockwise). The arc of radius R is tangent to both
    legs; it starts and ends ``T_i = R tan(|D_i| / 2)`` before and after the corner along
    the legs and has length ``R |D_i|``, with ``c_c = sign(D_i) / R`` on it and ``c_c = 0`` on
    the straights, ``g_c = 0`` (the steps of ``c_c`` are not differentiable). Collinear
    corners get no arc. The end points are not corners, even when the polyline is closed.

    The sampled curvature steps over ``1 mm`` at each joint (an extra sample), so the
    linear interpolation of ``c_c`` is piecewise constant everywhere else.

    Parameters
    ----------
    points : (N, 2) array_like, m
        Waypoints, NED; consecutive repeats are dropped.
    turn_radius_m : float, m
        Radius R > 0 of the corner arcs.
    step_m : float, m
        Sample spacing along legs and arcs (at most).

    Returns
    -------
    Path

    Raises
    ------
    PathError
        Bad points or parameters, a corner that reverses direction (180 deg), or a radius
        too large: the tangent lengths at the two ends of a leg exceed the leg. Corners are
        named by their index in ``points``.
    """
    radius = _positive("turn_radius", turn_radius_m)
    step = _positive("step", step_m)
    p, index = _distinct_points(points)
    seg = np.diff(p, axis=0)
    legs = np.hypot(seg[:, 0], seg[:, 1])
    headings = np.arctan2(seg[:, 1], seg[:, 0])
    n_legs = legs.size
    turn = np.zeros(n_legs + 1)  # turn[i] at point i; the end points never turn
    for i in range(1, n_legs):
        d = wrap_angle(headings[i] - headings[i - 1])
        if abs(d) >= math.pi - _COLLINEAR_RAD:
            raise PathError(f"path: the polyline reverses direction at corner {index[i]}; "
                            "no arc can join its legs")
        turn[i] = d if abs(d) > _COLLINEAR_RAD else 0.0
    tangent = radius * np.tan(np.abs(turn) / 2.0)
    for k in range(n_legs):
        need = tangent[k] + tangent[k + 1]
        if need > legs[k] * (1.0 + 1e-12) + _MIN_SEGMENT_M:
            corner = index[k + 1] if tangent[k + 1] > 0.0 else index[k]
            raise PathError(
                f"path: turn_radius {radius:g} m is too large at corner {corner}: the arcs need "
                f"{need:.3f} m of the {legs[k]:.3f} m leg from point {index[k]} to point "
                f"{index[k + 1]}")

    pieces: list[_Piece] = []
    heading = float(headings[0])  # continuous heading, so psi never jumps by 2 pi
    for k in range(n_legs):
        u = seg[k] / legs[k]
        straight = legs[k] - tangent[k] - tangent[k + 1]
        if straight > _MIN_SEGMENT_M:
            pieces.append(_Piece(p[k] + tangent[k] * u, heading, float(straight), 0.0))
        if k + 1 < n_legs and turn[k + 1] != 0.0:
            start = p[k + 1] - tangent[k + 1] * u
            pieces.append(_Piece(start, heading, radius * abs(turn[k + 1]), float(turn[k + 1])))
            heading += float(turn[k + 1])
    return _join_pieces(pieces, radius, step)


def _join_pieces(pieces: list[_Piece], radius: float, step: float) -> Path:
    """Concatenate pieces; each joint sample belongs to the piece that starts there."""
    chunks = []
    s0 = 0.0
    for j, piece in enumerate(pieces):
        s_local = np.linspace(0.0, piece.length, _n_segments(piece.length, step) + 1)
        last = j == len(pieces) - 1
        if not last:
            s_local = s_local[:-1]
            if pieces[j + 1].turn != piece.turn:
                # Keep this piece's own curvature up to 1 mm before the joint.
                end = piece.length - _JOINT_M
                if end - s_local[-1] > _JOINT_M:
                    s_local = np.append(s_local, end)
        x, y, psi, c = _piece_samples(piece, radius, s_local)
        chunks.append((s0 + s_local, x, y, psi, c))
        s0 += piece.length
    s, x, y, psi, c = (np.concatenate(a) for a in zip(*chunks, strict=True))
    return Path(s, x, y, psi, c, np.zeros_like(s))


# ---------------------------------------------------------------------------- arc length
class _ArcLength:
    """Arc length ``s(t) = int_t0^t speed`` of a smooth parametric curve.

    A table at cell boundaries (8-point Gauss-Legendre per cell) plus one more quadrature
    from the cell start for each query, so ``s(t)`` is exact to round-off for polynomial
    pieces of moderate degree and far below a millimetre for the smooth curves here.
    """

    def __init__(self, speed, t_cells: np.ndarray):
        self.speed = speed
        self.t = t_cells
        a, b = t_cells[:-1], t_cells[1:]
        per_cell = self._quad(a, b)
        self.s = np.concatenate([[0.0], np.cumsum(per_cell)])

    def _quad(self, a: np.ndarray, b: np.ndarray) -> np.ndarray:
        mid = 0.5 * (a + b)
        half = 0.5 * (b - a)
        v = self.speed(mid[:, None] + half[:, None] * _GL_X[None, :])
        return half * (v @ _GL_W)

    @property
    def length(self) -> float:
        return float(self.s[-1])

    def s_at(self, t: np.ndarray) -> np.ndarray:
        j = np.clip(np.searchsorted(self.t, t, side="right") - 1, 0, self.t.size - 2)
        return self.s[j] + self._quad(self.t[j], t)

    def t_at(self, s: np.ndarray) -> np.ndarray:
        """Parameter at arc length ``s``: linear in the table, enough to place samples."""
        return np.interp(s, self.s, self.t)


def _cells(t_knots: np.ndarray, max_cell: float, min_per_interval: int = 8) -> np.ndarray:
    parts = [t_knots[:1]]
    for a, b in itertools.pairwise(t_knots):
        n = max(min_per_interval, math.ceil((b - a) / max_cell))
        parts.append(np.linspace(a, b, n + 1)[1:])
    return np.concatenate(parts)


def _sample_parameters(al: _ArcLength, step: float, t_keep: np.ndarray) -> np.ndarray:
    """Parameters about every ``step`` of arc length, always including ``t_keep``."""
    n = _n_segments(al.length, step)
    s_target = np.linspace(0.0, al.length, n + 1)
    s_keep = al.s_at(t_keep)
    # Drop targets closer than step/4 to a kept parameter, so that no segment is tiny.
    near = np.min(np.abs(s_target[:, None] - s_keep[None, :]), axis=1) < 0.25 * step
    t = np.concatenate([al.t_at(s_target[~near]), t_keep])
    return np.unique(np.clip(t, al.t[0], al.t[-1]))


# ---------------------------------------------------------------------------- spline
def spline(points, step_m: float = 0.5) -> Path:
    """Curvature-continuous cubic spline through the points.

    ``x(t)`` and ``y(t)`` are cubic splines (:class:`scipy.interpolate.CubicSpline`,
    natural end conditions ``x'' = y'' = 0``; periodic when the first and last points
    coincide) of the cumulative chord length ``t``. The curve is sampled about every
    ``step_m`` of arc length ``s = int |r'(t)| dt`` (Gauss-Legendre quadrature), always
    including the given points, with the analytic

        psi_f = atan2(y', x'),   c_c = (x' y'' - y' x'') / v^3,   v = |r'|,
        g_c = dc_c/ds = ((x' y''' - y' x''') v^2 - 3 (x' y'' - y' x'')(x' x'' + y' y'')) / v^6.

    ``g_c`` jumps at the points, where the spline's third derivative does.

    Parameters
    ----------
    points : (N, 2) array_like, m
        Points to pass through, NED; consecutive repeats are dropped. A closed curve
        (first point equal to the last) needs 3 distinct points or more.
    step_m : float, m
        Sample spacing along the curve (about).

    Returns
    -------
    Path
    """
    step = _positive("step", step_m)
    p, _ = _distinct_points(points)
    extent = float(np.max(np.ptp(p, axis=0)))
    closed = p.shape[0] > 2 and bool(np.hypot(*(p[-1] - p[0])) <= 1e-9 * max(1.0, extent))
    if closed:
        if p.shape[0] < 4:
            raise PathError("path: a closed spline needs at least 3 distinct points")
        p = p.copy()
        p[-1] = p[0]
    t_knots = np.concatenate([[0.0], np.cumsum(np.hypot(*np.diff(p, axis=0).T))])
    cs = CubicSpline(t_knots, p, bc_type="periodic" if closed else "natural", axis=0)

    def speed(t):
        return np.hypot(*np.moveaxis(cs(t, 1), -1, 0))

    al = _ArcLength(speed, _cells(t_knots, 0.25 * step))
    if np.min(speed(al.t)) <= 1e-9:
        raise PathError("path: the spline through these points has a cusp (zero speed)")
    t = _sample_parameters(al, step, t_knots)
    (x, y), (x1, y1), (x2, y2), (x3, y3) = (cs(t, k).T for k in range(4))
    v2 = x1 * x1 + y1 * y1
    v = np.sqrt(v2)
    cross = x1 * y2 - y1 * x2
    c = cross / (v2 * v)
    dc = ((x1 * y3 - y1 * x3) * v2 - 3.0 * cross * (x1 * x2 + y1 * y2)) / (v2 * v2 * v2)
    s = al.s_at(t)
    return Path(s, x, y, np.arctan2(y1, x1), c, dc)


# ---------------------------------------------------------------------------- bell
BELL_VARIANTS = ("paper", "sharp")
_BELL_MID_CURVATURE = 0.045  # 1/m, Bibuli et al. 2009, Sec. 5
_BELL_SIDE_CURVATURE = 0.047  # 1/m, ibid.
_BELL_SHARP_MAX_CURVATURE = 0.063  # 1/m, ibid.
_BELL_QUARTIC = 0.25
"""Flattening ``k`` of the bell profile ``g(u) = exp(-(u^2/2 + k u^4))``."""
_BELL_HALF_WIDTH = 3.0
"""Half width of the bump in units of sigma; there ``g = 1.8e-11``, a negligible step."""


class BellParameters(NamedTuple):
    """Solved shape of a bell variant (see :func:`bell`)."""

    amplitude_m: float
    """Height A of the bump above the base line (m), to starboard."""
    sigma_m: float
    """Width scale sigma (m)."""
    mid_curvature: float
    """|c_c| at the top of the bump (1/m); the mid turn is counter-clockwise."""
    side_curvature: float
    """Max |c_c| of the two side turns (1/m); they turn clockwise."""
    u_side: float
    """Where the side-turn peaks are, ``x_local / sigma`` (dimensionless, both signs)."""


def _bell_profile(u):
    """``g, g', g'', g'''`` of ``g(u) = exp(p(u))``, ``p = -(u^2/2 + k u^4)``."""
    k = _BELL_QUARTIC
    g = np.exp(-(0.5 * u * u + k * u**4))
    p1 = -u - 4.0 * k * u**3
    p2 = -1.0 - 12.0 * k * u * u
    p3 = -24.0 * k * u
    return g, p1 * g, (p2 + p1 * p1) * g, (p3 + 3.0 * p1 * p2 + p1**3) * g


def _unit_curvature(u, a):
    """Curvature times ``sigma / a`` of ``y = A g(x/sigma)``, ``a = A/sigma``."""
    _, g1, g2, _ = _bell_profile(u)
    return g2 / (1.0 + (a * g1) ** 2) ** 1.5


def _side_peak(a: float) -> tuple[float, float]:
    """Location and value of the maximum of the unit curvature on the flank ``u > 0``."""
    grid = np.linspace(0.0, _BELL_HALF_WIDTH, 3001)
    i = int(np.argmax(_unit_curvature(grid, a)))
    res = minimize_scalar(lambda u: -_unit_curvature(u, a), bounds=(grid[i - 1], grid[i + 1]),
                          method="bounded", options={"xatol": 1e-12})
    return float(res.x), float(-res.fun)


def bell_parameters(variant: str = "paper") -> BellParameters:
    """Amplitude and width of the bell variant, solved with :mod:`scipy.optimize`.

    For ``y = A g(x/sigma)`` the curvature is ``c = (a / sigma) K(u; a)`` with ``u = x/sigma``,
    ``a = A/sigma`` and ``K = g''(u) / (1 + a^2 g'(u)^2)^(3/2)``; ``K(0; a) = g''(0) = -1``.
    So the ratio side/mid peak depends on ``a`` alone: ``max_u K(u; a) = 0.047 / 0.045`` is
    solved for ``a`` (Brent), then ``a / sigma = 0.045`` gives sigma and ``A = a sigma``.
    ``"sharp"`` multiplies A and sigma by ``0.047 / 0.063``: the same shape, whose curvature
    peaks grow by ``0.063 / 0.047``.

    Parameters
    ----------
    variant : {"paper", "sharp"}

    Returns
    -------
    BellParameters
    """
    if not isinstance(variant, str) or variant not in BELL_VARIANTS:
        raise PathError(f"path: bell variant must be one of 'paper', 'sharp', got {variant!r}")
    return _solve_bell(variant)


@functools.cache
def _solve_bell(variant: str) -> BellParameters:
    ratio = _BELL_SIDE_CURVATURE / _BELL_MID_CURVATURE
    a = brentq(lambda a: _side_peak(a)[1] - ratio, 1e-3, 10.0, xtol=1e-14, rtol=1e-14)
    u_side, _ = _side_peak(a)
    sigma = a / _BELL_MID_CURVATURE
    scale = 1.0
    if variant == "sharp":
        scale = max(_BELL_MID_CURVATURE, _BELL_SIDE_CURVATURE) / _BELL_SHARP_MAX_CURVATURE
    sigma *= scale
    mid = _BELL_MID_CURVATURE / scale
    side = _BELL_SIDE_CURVATURE / scale
    return BellParameters(a * sigma, sigma, mid, side, u_side)


def bell(variant: str = "paper", origin=(0.0, 0.0), heading_rad: float = 0.0,
         step_m: float = 0.5, lead_m: float = 40.0) -> Path:
    """The bell-shaped path of the paper's generic path-following trials (Sec. 5).

    The paper gives this path only through its curvature peaks: 0.045 1/m in the mid turn
    and 0.047 1/m in the side turns (Sec. 5, Fig. 9), and a sharper twin "of similar shape"
    whose maximum curvature is 0.063 1/m (Fig. 10). The exact shape is not published, so
    this is our reconstruction. In a local frame (``x_l`` along the base line, ``y_l``
    lateral to starboard) it is a straight lead-in of ``lead_m``, the bump

        y_l = A g(u),   g(u) = exp(-(u^2/2 + u^4/4)),   u = (x_l - x_mid) / sigma,

    for ``|u| <= 3`` (there ``g = 1.8e-11``: at the joins the slope and the curvature are
    below 1e-9 rad and 1e-9 1/m), and a
    straight lead-out of ``lead_m``. A pure Gaussian ``exp(-u^2/2)`` cannot be used: its
    side-turn curvature is at most ``2 exp(-3/2) = 0.45`` times its mid-turn curvature,
    whatever A and sigma, whereas the paper's side turns are the sharper (0.047 > 0.045);
    the quartic term flattens the top and sharpens the flanks. A and sigma are solved so
    that the two peaks are exact (:func:`bell_parameters`): for ``"paper"``
    A = 35.0 m, sigma = 27.9 m; ``"sharp"`` is the same shape scaled by 0.047/0.063. The
    mid turn is counter-clockwise (``c_c < 0``) and the side turns clockwise.

    The bump is sampled about every ``step_m`` of arc length (and at the three curvature
    peaks) with the analytic tangent and curvature of the graph,

        psi_l = atan(y_l'),   c_c = y_l'' / (1 + y_l'^2)^(3/2),
        g_c = dc_c/ds = (y_l''' q^(-3/2) - 3 y_l' y_l''^2 q^(-5/2)) q^(-1/2),   q = 1 + y_l'^2,

    then rotated by ``heading_rad`` and translated to ``origin``:
    ``x = x0 + x_l cos h - y_l sin h``, ``y = y0 + x_l sin h + y_l cos h``, ``psi_f = h + psi_l``.

    Parameters
    ----------
    variant : {"paper", "sharp"}
        Which of the paper's two bell paths.
    origin : (2,) array_like, m
        Start point of the lead-in, NED.
    heading_rad : float, rad
        Direction of the base line, from north, clockwise.
    step_m : float, m
        Sample spacing (about).
    lead_m : float, m
        Length of the straight lead-in and lead-out (>= 0).

    Returns
    -------
    Path
    """
    prm = bell_parameters(variant)
    o = _point("origin", origin)
    h = _number("heading", heading_rad)
    step = _positive("step", step_m)
    lead = _number("lead", lead_m)
    if lead < 0.0:
        raise PathError(f"path: lead must be >= 0, got {lead:g}")
    A, sigma = prm.amplitude_m, prm.sigma_m
    half = _BELL_HALF_WIDTH * sigma

    def derivatives(xb):
        g, g1, g2, g3 = _bell_profile(xb / sigma)
        return A * g, A / sigma * g1, A / sigma**2 * g2, A / sigma**3 * g3

    def speed(xb):
        return np.sqrt(1.0 + derivatives(xb)[1] ** 2)

    al = _ArcLength(speed, _cells(np.array([-half, half]), 0.25 * step))
    peaks = np.array([-half, -prm.u_side * sigma, 0.0, prm.u_side * sigma, half])
    xb = _sample_parameters(al, step, peaks)
    yb, y1, y2, y3 = derivatives(xb)
    q = 1.0 + y1 * y1
    bump_c = y2 / q**1.5
    bump_dc = (y3 / q**1.5 - 3.0 * y1 * y2 * y2 / q**2.5) / np.sqrt(q)
    bump_s = lead + al.s_at(xb)

    # (s, x_l, y_l, psi_l, c, dc) of lead-in, bump and lead-out; joints belong to the bump.
    chunks = [(bump_s, lead + half + xb, yb, np.arctan(y1), bump_c, bump_dc)]
    if lead > 0.0:
        s_lead = np.linspace(0.0, lead, _n_segments(lead, step) + 1)
        zeros = np.zeros(s_lead.size - 1)
        chunks.insert(0, (s_lead[:-1], s_lead[:-1], zeros, zeros, zeros, zeros))
        chunks.append((bump_s[-1] + s_lead[1:], lead + 2.0 * half + s_lead[1:], zeros,
                       zeros, zeros, zeros))
    s, xl, yl, psi_l, c, dc = (np.concatenate(a) for a in zip(*chunks, strict=True))
    ch, sh = math.cos(h), math.sin(h)
    x = o[0] + xl * ch - yl * sh
    y = o[1] + xl * sh + yl * ch
    return Path(s, x, y, h + psi_l, c, dc)
