"""Field-trial metrics of the straight-line trials with direction inversion (paper Sec. 5).

The vehicle follows a straight target line; while it is in steady state the direction of
the line is inverted (instant ``E``) and the vehicle has to U-turn. Each manoeuvre is split
into the paper's three phases (Sec. 5, "the USV maneuver is divided into three phases"):

1. *U-turn* ``E -> T``: from the inversion to the crossing of the target line;
   ``L_par``, ``L_perp`` and ``A_uturn`` measure the manoeuvring space.
2. *Transient* ``T -> S``: until the settling instant ``S``; the overshoot is measured here.
3. *Steady state* ``S -> end`` (the next inversion): ``A_ss = A_ss / Delta s_ss`` and the
   max and RMS of the cross-track error ``y1``.

Everything here is a pure function of sampled trajectories (SI units, NED: ``x`` north,
``y`` east, headings clockwise from north), so it applies to simulated and logged runs
alike. Sample-index conventions used throughout:

- an inversion index is the *first* sample at which the inverted direction is targeted;
- a manoeuvre ``[E, end)`` is half-open: ``end`` is the next inversion (the first sample of
  the next manoeuvre, whose ``y1`` refers to the flipped line) or ``len(t)``; nothing in a
  manoeuvre ever reads sample ``end``;
- ``T`` and ``S`` are absolute sample indices, ``None`` when they do not exist.

Fig. 5 of the paper, which defines the nomenclature graphically, is not in our copy of the
paper; where the text is ambiguous the reading chosen is stated in the docstring concerned
(and summarised in :func:`maneuver_metrics`).
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from typing import Literal, NamedTuple

import numpy as np

from usvgnc.metrics.basic import rms

__all__ = [
    "E_MIN_DEFAULT_M",
    "K_DEFAULT",
    "MANEUVER_KEYS",
    "Maneuver",
    "inversion_directions",
    "line_frame",
    "maneuver_metrics",
    "overshoot",
    "path_following_metrics",
    "segment_maneuvers",
    "settling_index",
    "steady_state_area",
    "uturn_area",
    "uturn_extent",
]

K_DEFAULT = 3.0
"""Default ``k`` of the settling rule: the band is ``k`` standard deviations (3 sigma)."""

E_MIN_DEFAULT_M = 0.2
"""Default ``e_min`` of the settling rule (m): the band floor, about the GPS/line-keeping
noise level of the trials (the paper's steady-state ``A_ss`` are 0.1-0.3 m)."""

SettlingRule = Literal["last_violation", "first_satisfied"]

MANEUVER_KEYS = (
    "L_par_m", "L_perp_m", "A_uturn_m2", "overshoot_m", "A_ss_m",
    "t_E", "t_T", "t_S", "t_end", "max_abs_y1_m", "rms_y1_m",
)
"""Keys of each dict returned by :func:`maneuver_metrics`, in this order."""

# Relative slack of the band test, so that a window lying exactly on the band edge (a
# constant or piecewise-constant signal) is not rejected by round-off in the sums.
_BAND_RTOL = 1e-9


class Maneuver(NamedTuple):
    """One manoeuvre of a line-inversion trial (absolute sample indices).

    Attributes
    ----------
    E : int
        Start: the inversion sample (0 for the initial approach).
    T : int or None
        First sample on or past the target line after the vehicle left it (see
        :func:`segment_maneuvers`); None if it never crosses.
    S : int or None
        Settling sample (see :func:`settling_index`); None if there is no steady state.
    end : int
        One past the last sample: the next inversion, or ``len(t)``.
    side : int
        Side of the line the vehicle approached from, ``+1`` starboard / ``-1`` port of the
        targeted direction (the sign of ``y1`` just before ``T``); 0 if it never left the
        line.
    uturn : bool
        True when ``E`` is an inversion; False for the initial approach (``E = 0``).
    """

    E: int
    T: int | None
    S: int | None
    end: int
    side: int
    uturn: bool


# ----------------------------------------------------------------------------- helpers


def _as_1d(name: str, a, n: int | None = None) -> np.ndarray:
    arr = np.asarray(a, dtype=float)
    if arr.ndim != 1:
        raise ValueError(f"{name} must be a 1-D array, got shape {arr.shape}")
    if n is not None and arr.size != n:
        raise ValueError(f"{name} must have {n} samples (like t), got {arr.size}")
    return arr


def _check_time(t: np.ndarray) -> None:
    if t.size > 1 and np.any(np.diff(t) < 0.0):
        raise ValueError("t must be non-decreasing")


def _check_range(n: int, lo: int, hi: int, what: str) -> None:
    if not (0 <= lo <= n and 0 <= hi <= n):
        raise ValueError(f"{what}: indices [{lo}, {hi}) outside [0, {n}]")


def _abs_segments(y: np.ndarray, s: np.ndarray) -> np.ndarray:
    """Per-step ``int |y| |ds|`` for ``y`` piecewise linear in the samples (exact).

    On a step where ``y`` changes sign the two triangles are integrated separately,
    ``(a^2 + b^2) / (2 (|a| + |b|)) |ds|``, instead of averaging ``|a|`` and ``|b|``.
    """
    a = y[:-1]
    b = y[1:]
    aa = np.abs(a)
    ab = np.abs(b)
    same = a * b >= 0.0
    denom = np.where(same, 1.0, aa + ab)
    seg = np.where(same, 0.5 * (aa + ab), (a * a + b * b) / (2.0 * denom))
    return seg * np.abs(np.diff(s))


def _abs_trapz(y: np.ndarray, s: np.ndarray) -> float:
    """``int |y| |ds|`` over all the samples (see :func:`_abs_segments`)."""
    return float(np.sum(_abs_segments(y, s))) if y.size > 1 else 0.0


def _sample_weights(t: np.ndarray, start: int, end: int) -> np.ndarray:
    """Rectangle-rule time weights of samples ``start..end-1`` (the last reuses its dt)."""
    m = end - start
    if end < t.size:
        w = np.diff(t[start:end + 1])
    elif m > 1:
        w = np.diff(t[start:end])
        w = np.append(w, w[-1])
    else:
        w = np.ones(1)
    if not np.any(w > 0.0):
        # Degenerate time stamps: fall back to equal weights (the sample mean and std).
        w = np.ones(m)
    return w


# ----------------------------------------------------------------------------- frames


def inversion_directions(n: int, inversion_idx: Sequence[int] | np.ndarray,
                         initial_direction: int = 1) -> np.ndarray:
    """Per-sample targeted direction, ``+1`` / ``-1``, flipped at each inversion.

    Parameters
    ----------
    n : int
        Number of samples.
    inversion_idx : sequence of int
        Strictly increasing sample indices in ``[0, n)``; each is the first sample at which
        the inverted direction is targeted.
    initial_direction : {1, -1}
        Direction targeted before the first inversion.

    Returns
    -------
    numpy.ndarray of int, shape (n,)
        ``initial_direction * (-1)**(number of inversions <= k)`` at sample ``k``.
    """
    idx = _check_inversions(n, inversion_idx)
    if initial_direction not in (1, -1):
        raise ValueError(f"initial_direction must be 1 or -1, got {initial_direction!r}")
    flips = np.zeros(n, dtype=np.int64)
    np.add.at(flips, idx, 1)
    parity = np.cumsum(flips) % 2
    return np.where(parity == 0, initial_direction, -initial_direction).astype(np.int64)


def _check_inversions(n: int, inversion_idx) -> np.ndarray:
    idx = np.asarray(inversion_idx, dtype=np.int64).reshape(-1)
    if idx.size and (idx[0] < 0 or idx[-1] >= n or np.any(np.diff(idx) <= 0)):
        raise ValueError(
            f"inversion_idx must be strictly increasing indices in [0, {n}), got "
            f"{idx.tolist()}")
    return idx


def line_frame(x, y, origin: Sequence[float], heading_rad: float, direction=1):
    """Along-line coordinate and signed cross-track distance w.r.t. a targeted line.

    The line passes through ``origin = (x0, y0)`` (NED, m) with unit direction
    ``d = (cos psi, sin psi)``, ``psi = heading_rad`` (clockwise from north). When the line
    is targeted in direction ``direction`` (``+1`` along ``d``, ``-1`` against it), the
    targeted unit direction is ``d' = direction d`` and

    .. math::

        along = d' \\cdot (p - p_0), \\qquad
        cross = n' \\cdot (p - p_0), \\quad n' = (-\\sin\\psi', \\cos\\psi'),

    i.e. ``cross`` is positive to starboard of the targeted direction: the ``y1`` of the
    Serret-Frenet frame of the line (paper Sec. 2.2; same sign as
    ``usvgnc.guidance.lapierre``). Flipping the direction flips both coordinates.

    Parameters
    ----------
    x, y : array_like, m
        North and east positions.
    origin : (float, float), m
        A point of the line (NED).
    heading_rad : float, rad
        Heading of the line's reference direction ``d``.
    direction : int or array_like of int
        ``+1`` / ``-1``, a scalar or one per sample (see :func:`inversion_directions`).

    Returns
    -------
    (numpy.ndarray, numpy.ndarray)
        ``along`` (m, increasing when moving in the targeted direction) and ``cross`` (m).
    """
    x = _as_1d("x", x)
    y = _as_1d("y", y, x.size)
    d = np.asarray(direction, dtype=float)
    if d.ndim not in (0, 1) or (d.ndim == 1 and d.size != x.size):
        raise ValueError(f"direction must be a scalar or have {x.size} samples")
    if not np.all(np.abs(d) == 1.0):
        raise ValueError("direction must be +1 or -1")
    dx = x - float(origin[0])
    dy = y - float(origin[1])
    c = math.cos(heading_rad)
    s = math.sin(heading_rad)
    along = d * (c * dx + s * dy)
    cross = d * (-s * dx + c * dy)
    return along, cross


# ----------------------------------------------------------------------------- phases


def settling_index(t, y1, start: int | None, end: int, k: float = K_DEFAULT,
                   e_min: float = E_MIN_DEFAULT_M,
                   rule: SettlingRule = "last_violation") -> int | None:
    """Settling sample ``S`` of a manoeuvre: the paper's post-processing rule (Sec. 5).

    For a candidate start ``j`` the window is ``W_j = [j, end)``. With the time means over
    the window (rectangle rule on ``t``; the plain sample mean for uniform sampling)

    .. math::

        \\bar y_{1j} = \\frac{\\int_{t_j}^{E} y_1 d\\tau}{E - t_j}, \\qquad
        \\sigma_j = \\operatorname{std}(y_1 \\text{ on } W_j), \\qquad
        b_j = \\max\\{k \\sigma_j, e_{\\min}\\},

    ``j`` is *in band* when ``|y_1(\\tau) - \\bar y_{1j}| \\le b_j`` for every sample of
    ``W_j``.

    The paper writes "S_i is the maximum value of t such that |e_i| <= max{k std(y1t),
    e_min} for all tau in [t, E_i]", which read literally is degenerate: the latest ``t``
    (a one-sample window) always satisfies it. The reading implemented by default,
    ``rule="last_violation"``, is the backward scan that the post-processing naturally
    performs: scanning ``t`` back from ``E_i``, the window keeps growing until the first
    ``t`` that is *not* in band; ``S`` is the sample just after that latest violation,

    .. math::  S = \\min\\{ j \\ge start : \\text{every } j' \\in [j, end) \\text{ is in band} \\},

    i.e. the paper's "maximum t" taken over the violations. ``rule="first_satisfied"`` is the
    other natural reading, the earliest ``j`` that is in band,
    ``S = min{j >= start : j in band}``. The two agree when the steady state is long
    compared with the transient, but the second is fooled when the transient dominates the
    window: its samples inflate ``sigma_j`` so much that ``k sigma_j`` covers them (for a
    bump of the window's length fraction above ~0.3 and ``k = 3``), and it then reports
    ``S = start`` although the vehicle had not settled. Hence the default.

    Cost: O(n) (suffix sums of weights, ``w y``, ``w y^2`` and suffix max/min of ``y1``);
    no Python loop over samples.

    Parameters
    ----------
    t : array_like, s
        Sample times, non-decreasing.
    y1 : array_like, m
        Cross-track error w.r.t. the currently targeted line.
    start : int or None
        First candidate (``T``; None gives None).
    end : int
        One past the last sample of the window (the next inversion ``E_i`` or ``len(t)``).
    k : float, > 0
        Band width in standard deviations (default :data:`K_DEFAULT`).
    e_min : float, m, > 0
        Band floor (default :data:`E_MIN_DEFAULT_M`).
    rule : {"last_violation", "first_satisfied"}
        Reading of the paper's rule (see above).

    Returns
    -------
    int or None
        Absolute index of ``S`` in ``[start, end)``; None when ``start`` is None or the
        window is empty.
    """
    t = _as_1d("t", t)
    y1 = _as_1d("y1", y1, t.size)
    if not (k > 0.0 and e_min > 0.0):
        raise ValueError(f"k and e_min must be > 0, got k={k!r}, e_min={e_min!r}")
    if rule not in ("last_violation", "first_satisfied"):
        raise ValueError(f"rule must be 'last_violation' or 'first_satisfied', got {rule!r}")
    if start is None or start >= end:
        return None
    _check_range(t.size, start, end, "settling_index")
    _check_time(t)
    w = _sample_weights(t, start, end)
    z = y1[start:end]
    # Centre before the running sums: the variance is a difference of sums and must not
    # lose the centimetre-level steady-state spread to a metre-level offset.
    z = z - np.average(z, weights=w)
    rev_w = np.cumsum(w[::-1])[::-1]
    mean = np.cumsum((w * z)[::-1])[::-1] / np.where(rev_w > 0.0, rev_w, 1.0)
    ez2 = np.cumsum((w * z * z)[::-1])[::-1] / np.where(rev_w > 0.0, rev_w, 1.0)
    std = np.sqrt(np.maximum(ez2 - mean * mean, 0.0))
    zmax = np.maximum.accumulate(z[::-1])[::-1]
    zmin = np.minimum.accumulate(z[::-1])[::-1]
    dev = np.maximum(zmax - mean, mean - zmin)
    band = np.maximum(k * std, e_min)
    ok = dev <= band * (1.0 + _BAND_RTOL)
    if rule == "first_satisfied":
        first = np.flatnonzero(ok)
        return start + int(first[0]) if first.size else None
    bad = np.flatnonzero(~ok)
    return start + (int(bad[-1]) + 1 if bad.size else 0)


def _crossing_index(y1: np.ndarray, E: int, end: int, e_min: float, cross_tol: float,
                    along: np.ndarray | None) -> tuple[int | None, int]:
    """``(T, side)`` of a manoeuvre; see :func:`segment_maneuvers`."""
    z = y1[E:end]
    away = np.flatnonzero(np.abs(z) > e_min)
    if away.size == 0:
        return None, 0
    a = int(away[0])
    prev = z[a:-1]
    cur = z[a + 1:]
    event = (((prev > cross_tol) & (cur <= cross_tol))
             | ((prev < -cross_tol) & (cur >= -cross_tol)))
    if along is not None:
        event &= np.diff(along[E + a:end]) > 0.0
    hits = a + 1 + np.flatnonzero(event)
    if hits.size == 0:
        last = z[-1]
        return None, int(np.sign(last)) if last != 0.0 else int(np.sign(z[a]))
    T = E + int(hits[0])
    return T, int(np.sign(y1[T - 1]))


def segment_maneuvers(t, y1, inversion_idx, k: float = K_DEFAULT,
                      e_min: float = E_MIN_DEFAULT_M, *, along=None,
                      cross_tol: float = 0.0,
                      rule: SettlingRule = "last_violation") -> list[Maneuver]:
    """Split a line-inversion trial into manoeuvres ``E -> T -> S -> end``.

    The first manoeuvre is the initial approach, ``E = 0`` (skipped if the first inversion
    is at sample 0); then one per inversion, each ending at the next inversion or at the
    end of the data.

    ``T``, the end of the U-turn ("terminates with the crossing of the target path"), is
    the first sample at which the vehicle reaches or crosses the line from the side it is
    on: a sample ``j`` with ``y1[j-1] > c`` and ``y1[j] <= c``, or ``y1[j-1] < -c`` and
    ``y1[j] >= -c`` (``c = cross_tol``, 0 by default: an exact sign change or touching
    zero). Two guards make this robust:

    - only crossings after the vehicle has first left the line, ``|y1| > e_min``, count:
      right after ``E`` the vehicle is on the line (in steady state), and noise about
      ``y1 = 0`` there is not the end of a U-turn;
    - when ``along`` is given (the along-line coordinate in the targeted direction, see
      :func:`line_frame`), only crossings made while moving in the targeted direction
      count, ``along[j] > along[j-1]`` over the crossing step (heading within 90 deg of
      the new direction). A U-turn ends when the vehicle rejoins the line in the new
      direction; at ``psi_a = 90`` deg the boat can swing across the line still moving
      the old way before looping back (the simulated Charlie does: a small excursion to
      one side, then the big loop on the other), and that first crossing is not the end
      of the U-turn: counting it would make the loop an "overshoot" and give ``L_perp``
      of a few metres, where the paper reports 10-15 m at 90 deg. The test uses one step,
      so the positions must be smooth at the sampling scale (filtered estimates, as the
      paper's, or true simulated positions). :func:`maneuver_metrics` always passes
      ``along``.

    If the vehicle never leaves the band ``|y1| <= e_min`` (``side = 0``) the whole
    manoeuvre is on the line: ``T = None`` and ``S`` is searched from ``E``. If it leaves
    and never comes back ``T = S = None``. Otherwise ``S = settling_index(t, y1, T, end,
    k, e_min, rule)``.

    In a noise-free simulation the tanh-shaped approach (eq. 8) is asymptotic and the exact
    crossing may come minutes late, or only through round-off; there a small
    ``cross_tol`` (a few cm) emulates the crossing that sensor noise produces at sea.

    Parameters
    ----------
    t : array_like, s
        Sample times, non-decreasing.
    y1 : array_like, m
        Cross-track error w.r.t. the line as currently targeted (flipped at each inversion).
    inversion_idx : sequence of int
        First sample of each inverted direction, strictly increasing in ``[0, len(t))``.
    k, e_min : float
        Constants of the settling rule, see :func:`settling_index`; ``e_min`` (m) is also
        the distance beyond which the vehicle counts as having left the line.
    along : array_like, m, optional
        Along-line coordinate in the targeted direction.
    cross_tol : float, m, >= 0
        Distance from the line at which the approach counts as a crossing.
    rule : {"last_violation", "first_satisfied"}
        Reading of the settling rule.

    Returns
    -------
    list of Maneuver
        In time order.
    """
    t = _as_1d("t", t)
    y1 = _as_1d("y1", y1, t.size)
    n = t.size
    if along is not None:
        along = _as_1d("along", along, n)
    if cross_tol < 0.0:
        raise ValueError(f"cross_tol must be >= 0, got {cross_tol!r}")
    _check_time(t)
    idx = _check_inversions(n, inversion_idx)
    if n == 0:
        return []
    starts = [int(i) for i in idx]
    uturn = [True] * len(starts)
    if not starts or starts[0] > 0:
        starts.insert(0, 0)
        uturn.insert(0, False)
    ends = [*starts[1:], n]
    out = []
    for E, end, is_turn in zip(starts, ends, uturn, strict=True):
        T, side = _crossing_index(y1, E, end, e_min, cross_tol, along)
        if T is not None:
            S = settling_index(t, y1, T, end, k, e_min, rule)
        elif side == 0:
            S = settling_index(t, y1, E, end, k, e_min, rule)
        else:
            S = None
        out.append(Maneuver(E, T, S, end, side, is_turn))
    return out


# ----------------------------------------------------------------------------- metrics


def uturn_extent(along, cross, E: int, T: int | None) -> tuple[float, float]:
    """Manoeuvring space of a U-turn: ``(L_par, L_perp)`` in m over samples ``E..T``.

    ``along`` and ``cross`` are in the frame of the line *as targeted after the inversion*
    (:func:`line_frame` with the new direction). The vehicle was travelling towards
    decreasing ``along`` and, while it turns, it runs on past the inversion point:

    .. math::

        L_\\parallel = \\max_{E \\le \\tau \\le T} (along_E - along_\\tau), \\qquad
        L_\\perp = \\max_{E \\le \\tau \\le T} |cross_\\tau|,

    the forward overshoot along the line in the original direction of travel, measured
    from the position at ``E``, and the greatest distance from the line.

    Check against the paper (Tables I and III, 1 m/s, no adaptation): a U-turn at a yaw
    rate limited turning radius ``R`` is a run-on of ``d`` (the yaw dynamics' delay) plus
    a turn through 180 deg and more, so ``L_perp ~ 2R`` (the paper's "approximate
    diameter of the U-turn") and ``L_par ~ R + d``. The means 16.8 / 20.6 m of ``L_perp``
    at ``psi_a`` = 60 / 30 deg give ``R ~ 8.4 / 10.3`` m and, with ``d ~ 3`` m, ``L_par ~
    11.4 / 13.3`` m against 11.3 / 13.6 m in the paper; halving the speed roughly halves
    both (Table III with adaptation). The total along-line extent of ``E..T`` instead
    adds the return leg, ``2R / tan(psi_a)`` and more behind ``E``: about 26 and 50 m at
    60 and 30 deg, far from the paper. At 90 deg the boat swings across the line before
    looping back (see :func:`segment_maneuvers`), which makes ``L_par`` (26-30 m) exceed
    ``L_perp`` (10-15 m), as in Table I.

    Returns ``(nan, nan)`` when ``T`` is None or ``T < E``.
    """
    along = _as_1d("along", along)
    cross = _as_1d("cross", cross, along.size)
    if T is None or T < E:
        return math.nan, math.nan
    _check_range(along.size, E, T + 1, "uturn_extent")
    a = along[E:T + 1]
    return float(np.max(a[0] - a)), float(np.max(np.abs(cross[E:T + 1])))


def uturn_area(along, cross, E: int, T: int | None) -> float:
    """Area between the path and the line during the U-turn (m^2), samples ``E..T``.

    The region enclosed by the path from ``E`` to ``T`` and the stretch of line from the
    crossing back to the projection of ``E`` (the shoelace formula of that closed polygon).
    The closing stretch lies on the line (``cross = 0``), so the area reduces to

    .. math::  A_{U\\text{-turn}} = \\left| \\int_E^T cross \\; d(along) \\right|

    (trapezoid rule). Unlike ``int |cross| |d along|`` this does not count twice the strip
    that the vehicle covers going out past ``E`` and coming back: for a semicircular turn
    of radius ``R`` closed by a straight return to the line it gives the half disc
    ``pi R^2 / 2``, where ``int |cross| |d along|`` gives ``2 R^2``. If the path loops over
    itself, each region counts with its winding number, as in any polygon area; the
    small sliver of the last step past the line, opposite in sign, is
    subtracted; it is of second order in the step.

    Returns nan when ``T`` is None or ``T < E``.
    """
    along = _as_1d("along", along)
    cross = _as_1d("cross", cross, along.size)
    if T is None or T < E:
        return math.nan
    _check_range(along.size, E, T + 1, "uturn_area")
    a = along[E:T + 1]
    c = cross[E:T + 1]
    if a.size < 2:
        return 0.0
    return float(abs(np.sum(0.5 * (c[1:] + c[:-1]) * np.diff(a))))


def overshoot(y1, T: int | None, S_or_end: int | None, side: int | None = None) -> float:
    """Overshoot (m): the largest excursion past the line during the transient ``[T, S)``.

    .. math::  overshoot = \\max\\{0, \\max_{T \\le \\tau < S} (-side \\cdot y_1(\\tau))\\}

    where ``side`` is the side the vehicle approached from (``sign(y1[T - 1])`` unless
    given). The window is half-open: the steady state, within the settling band, is not
    overshoot, so a vehicle that settles at the crossing (``S == T``) has exactly 0,
    consistent with the paper's 0.00 entries at ``psi_a = 30`` deg (Table I). Pass
    ``S_or_end = end`` when the vehicle never settles.

    Returns nan when ``T`` is None, 0.0 for an empty window.
    """
    y1 = _as_1d("y1", y1)
    if T is None:
        return math.nan
    stop = y1.size if S_or_end is None else S_or_end
    _check_range(y1.size, T, stop, "overshoot")
    if side is None:
        side = int(np.sign(y1[T - 1])) if T > 0 else 0
    if side == 0 or stop <= T:
        return 0.0
    return float(max(0.0, np.max(-side * y1[T:stop])))


def steady_state_area(s_or_along, y1, S: int | None, end: int) -> float:
    """Normalised steady-state area ``A_ss = A_ss / Delta s_ss`` (m), samples ``S..end-1``.

    .. math::

        \\bar A_{ss} = \\frac{\\int_S^{end} |y_1| \\, |ds|}{\\int_S^{end} |ds|}

    with ``s`` the abscissa along the reference path (the along-line coordinate for a line,
    the virtual-target abscissa for a generic path): the area between the actual path and
    the reference in the Serret-Frenet frame, divided by the steady-state path length (paper
    Sec. 5, "A_ss = A_ss / Delta s_ss"). ``|y1|`` is integrated exactly for ``y1``
    piecewise linear in ``s``, zero crossings included. It is a mean distance from the
    path, so a constant offset ``c`` gives ``|c|``.

    Returns nan when there is no steady state (``S`` None, fewer than two samples, or no
    progress along the path).
    """
    s = _as_1d("s_or_along", s_or_along)
    y1 = _as_1d("y1", y1, s.size)
    if S is None or end - S < 2:
        return math.nan
    _check_range(s.size, S, end, "steady_state_area")
    seg_s = s[S:end]
    length = float(np.sum(np.abs(np.diff(seg_s))))
    if not length > 0.0:
        return math.nan
    return _abs_trapz(y1[S:end], seg_s) / length


def _max_abs(a: np.ndarray) -> float:
    return float(np.max(np.abs(a))) if a.size else math.nan


def _time(t: np.ndarray, i: int | None) -> float:
    return float(t[i]) if i is not None and 0 <= i < t.size else math.nan


def maneuver_metrics(t, x, y, line_origin: Sequence[float], line_heading_rad: float,
                     inversion_idx, initial_direction: int = 1, k: float = K_DEFAULT,
                     e_min: float = E_MIN_DEFAULT_M, *, cross_tol: float = 0.0,
                     rule: SettlingRule = "last_violation") -> list[dict]:
    """Per-manoeuvre metrics of a straight-line trial with direction inversions (Tables I-II).

    The cross-track error is recomputed from the positions with :func:`line_frame`, the
    direction flipped at each inversion; the manoeuvres are those of
    :func:`segment_maneuvers` (with ``along``). For each one a dict with the keys
    :data:`MANEUVER_KEYS`:

    - ``L_par_m``, ``L_perp_m``: :func:`uturn_extent` over ``E..T``;
    - ``A_uturn_m2``: :func:`uturn_area` over ``E..T``;
    - ``overshoot_m``: :func:`overshoot` over ``[T, S)`` (``[T, end)`` if never settled);
    - ``A_ss_m``: :func:`steady_state_area` over ``[S, end)``, ``s`` = along-line coordinate;
    - ``t_E``, ``t_T``, ``t_S``: times of ``E``, ``T``, ``S``; ``t_end``: time of the next
      inversion, or of the last sample for the last manoeuvre;
    - ``max_abs_y1_m``, ``rms_y1_m``: max |y1| and sample RMS of y1 in steady state
      ``[S, end)``.

    The initial approach (``E = 0``) is included with the U-turn values NaN, as the
    paper's test 1 ("not computed because the vehicle approached the target line from a
    far point"), its overshoot and ``A_ss`` computed. Anything that does not exist (no
    crossing, no steady state) is NaN; NaN never raises.

    Parameters
    ----------
    t : array_like, s
    x, y : array_like, m
        True (or estimated) NED position of the vehicle.
    line_origin : (float, float), m
        A point of the target line.
    line_heading_rad : float, rad
        Heading of the line when ``direction = +1``.
    inversion_idx : sequence of int
        First sample of each inverted direction.
    initial_direction : {1, -1}
        Direction targeted from sample 0.
    k, e_min, cross_tol, rule
        See :func:`segment_maneuvers` and :func:`settling_index`.

    Returns
    -------
    list of dict
    """
    t = _as_1d("t", t)
    x = _as_1d("x", x, t.size)
    y = _as_1d("y", y, t.size)
    direction = inversion_directions(t.size, inversion_idx, initial_direction)
    along, cross = line_frame(x, y, line_origin, line_heading_rad, direction)
    mans = segment_maneuvers(t, cross, inversion_idx, k, e_min, along=along,
                             cross_tol=cross_tol, rule=rule)
    rows = []
    for m in mans:
        if m.uturn:
            l_par, l_perp = uturn_extent(along, cross, m.E, m.T)
            area = uturn_area(along, cross, m.E, m.T)
        else:
            l_par = l_perp = area = math.nan
        stop = m.S if m.S is not None else m.end
        ss = cross[m.S:m.end] if m.S is not None else np.empty(0)
        rows.append({
            "L_par_m": l_par,
            "L_perp_m": l_perp,
            "A_uturn_m2": area,
            "overshoot_m": overshoot(cross, m.T, stop, m.side or None),
            "A_ss_m": steady_state_area(along, cross, m.S, m.end),
            "t_E": _time(t, m.E),
            "t_T": _time(t, m.T),
            "t_S": _time(t, m.S),
            "t_end": _time(t, m.end) if m.end < t.size else _time(t, t.size - 1),
            "max_abs_y1_m": _max_abs(ss),
            "rms_y1_m": rms(ss),
        })
    return rows


def path_following_metrics(t, s, y1, t_start_steady: float,
                           t_end_steady: float | None = None, *, leg=None) -> dict:
    """Steady-state metrics on a generic path (Table IV): ``A_ss``, max |y1|, RMS y1.

    The steady state is the samples with ``t_start_steady <= t <= t_end_steady`` (to the
    end of the data by default). In the path's Serret-Frenet frame

    .. math::  \\bar A_{ss} = \\frac{\\int |y_1| \\, |ds|}{\\int |ds|}

    with ``ds`` the increments of the virtual-target abscissa ``s`` (so a path traversed
    backwards counts its length positively); see :func:`steady_state_area`. ``s`` must be
    continuous: the simulator restarts it at each leg, so pass its ``leg`` column and the
    increments between samples of different legs are dropped (each leg is integrated on
    its own, the sums pooled).

    Returns
    -------
    dict
        ``A_ss_m``, ``max_abs_y1_m``, ``rms_y1_m`` (sample RMS), ``path_length_m``
        (``int |ds|``) and ``n_samples``; NaN where the window is empty.
    """
    t = _as_1d("t", t)
    s = _as_1d("s", s, t.size)
    y1 = _as_1d("y1", y1, t.size)
    hi = math.inf if t_end_steady is None else t_end_steady
    sel = np.flatnonzero((t >= t_start_steady) & (t <= hi))
    ys = y1[sel]
    area = 0.0
    length = 0.0
    if sel.size > 1:
        # Only steps between consecutive samples of one leg: a gap in the selection or a
        # restart of s is not travel along the path.
        keep = np.diff(sel) == 1
        if leg is not None:
            keep &= np.diff(_as_1d("leg", leg, t.size)[sel]) == 0
        ss = s[sel]
        area = float(np.sum(_abs_segments(ys, ss)[keep]))
        length = float(np.sum(np.abs(np.diff(ss))[keep]))
    return {
        "A_ss_m": area / length if length > 0.0 else math.nan,
        "max_abs_y1_m": _max_abs(ys),
        "rms_y1_m": rms(ys),
        "path_length_m": length,
        "n_samples": int(sel.size),
    }
