"""Field-trial metrics of the line-inversion trials (paper Sec. 5, Tables I-III).

Every expected value is derived by hand from the geometry of a synthetic trajectory (the
derivation is in each test's docstring), or comes from a brute-force implementation of the
definition written here independently of the module.
"""

import itertools
import math

import numpy as np
import pytest
from hypothesis import HealthCheck, assume, given, settings
from hypothesis import strategies as st

from usvgnc.metrics.maneuvers import (
    E_MIN_DEFAULT_M,
    K_DEFAULT,
    MANEUVER_KEYS,
    inversion_directions,
    line_frame,
    maneuver_metrics,
    overshoot,
    path_following_metrics,
    segment_maneuvers,
    settling_index,
    steady_state_area,
    uturn_area,
    uturn_extent,
)

# ---------------------------------------------------------------------------- builders

STEP_M = 0.1  # sampling of the synthetic paths, at 1 m/s: 10 Hz


def _polyline(points, step=STEP_M):
    """Samples of a polyline, every vertex a sample, about ``step`` apart."""
    pts = [np.asarray(points[0], dtype=float)[None, :]]
    for p, q in itertools.pairwise(points):
        p = np.asarray(p, dtype=float)
        q = np.asarray(q, dtype=float)
        n = max(1, math.ceil(np.hypot(*(q - p)) / step))
        f = np.arange(1, n + 1) / n
        pts.append(p + f[:, None] * (q - p))
    return np.concatenate(pts)


def _arc(radius, th1, n):
    """Turn to starboard from (0, 0) heading north: circle of centre (0, radius)."""
    th = np.linspace(0.0, th1, n)
    return np.column_stack((radius * np.sin(th), radius * (1.0 - np.cos(th))))


R = 8.0            # turning radius of the synthetic U-turn (m)
OVER = 1.5         # overshoot past the line after the crossing (m)
LEG = 60.0         # straight steady-state leg between U-turns (m)
# Return leg from the end of the 3/4 loop, local (a, b) = (-R, R), straight to the
# overshoot peak (-R - 3, -OVER); it crosses the line b = 0 at a = A_CROSS.
A_CROSS = -R - 3.0 * R / (R + OVER)


def _uturn_local():
    """One U-turn in the vehicle's local frame (a forward, b starboard), from (0, 0).

    A 3/4 turn to starboard on a circle of radius R centred at (0, R), theta in
    [0, 3 pi / 2] (a = R sin theta, b = R (1 - cos theta)); a straight return to the
    overshoot peak (-R - 3, -OVER), crossing the line between samples; back onto the line
    at (-R - 6, 0); then the line, now followed towards -a, for LEG metres.
    """
    # 3 * 160 steps: theta = pi / 2 and pi are samples, the steps are ~0.08 m.
    loop = _arc(R, 1.5 * math.pi, 481)
    rest = _polyline([(-R, R), (-R - 3.0, -OVER), (-R - 6.0, 0.0), (-R - 6.0 - LEG, 0.0)],
                     step=0.0997)  # not a divisor of the return leg: no sample on b = 0
    return np.concatenate((loop, rest[1:]))


def _to_world(local, origin, psi):
    """Local (a forward, b starboard) of a vehicle at ``origin`` heading ``psi`` -> NED."""
    f = np.array([math.cos(psi), math.sin(psi)])
    n = np.array([-math.sin(psi), math.cos(psi)])
    return origin + local[:, :1] * f + local[:, 1:] * n


def _trial(n_turns=3):
    """Approach from a far point, then ``n_turns`` U-turns on the line y = 0 (heading 0).

    Approach (direction +1, north): from (-100, -10) straight across the line to an
    overshoot peak at (-87, +1.0), back on the line at (-84, 0), then north to the
    inversion at (0, 0). Each U-turn is :func:`_uturn_local` placed at the inversion
    point, heading the old direction; the inversion index is that of the inversion point.
    No sample lies exactly on the line where it is crossed, so that round-off in a rigid
    motion cannot move a crossing by one sample. Returns ``(t, x, y, inversion_idx,
    crossing_idx)``; t at 1 m/s.
    """
    pts = [_polyline([(-100.0, -10.0), (-87.0, 1.0), (-84.0, 0.0), (0.0, 0.0)])]
    inv = []
    cross = []
    psi = 0.0
    origin = np.zeros(2)
    count = pts[0].shape[0]
    cross.append(int(np.flatnonzero(pts[0][:, 1] > 0.0)[0]))
    for _ in range(n_turns):
        local = _uturn_local()
        world = _to_world(local, origin, psi)[1:]
        inv.append(count - 1)  # the inversion point, last sample of the previous piece
        i_cross = int(np.flatnonzero(local[1:, 1] < 0.0)[0])
        cross.append(count + i_cross)
        pts.append(world)
        count += world.shape[0]
        origin = world[-1]
        psi += math.pi
    xy = np.concatenate(pts)
    s = np.concatenate(([0.0], np.cumsum(np.hypot(*np.diff(xy, axis=0).T))))
    return s, xy[:, 0], xy[:, 1], inv, cross


TRIAL = _trial()

# 3/4 disc + the square [-R, 0] x [0, R] that the loop's last quarter leaves out + the
# triangle (-R, R), (-R, 0), (A_CROSS, 0) of the return leg.
UTURN_AREA = 0.75 * math.pi * R**2 + R**2 + 0.5 * (-R - A_CROSS) * R

# ---------------------------------------------------------------------------- frames


def test_line_frame_hand_values():
    """Line through (10, 5) heading east; (12, 8) is 3 m along and 2 m to port (north)."""
    along, cross = line_frame([12.0], [8.0], (10.0, 5.0), math.pi / 2)
    assert along[0] == pytest.approx(3.0, abs=1e-12)
    assert cross[0] == pytest.approx(-2.0, abs=1e-12)
    along, cross = line_frame([12.0], [8.0], (10.0, 5.0), math.pi / 2, -1)
    assert along[0] == pytest.approx(-3.0, abs=1e-12)
    assert cross[0] == pytest.approx(2.0, abs=1e-12)


def test_line_frame_matches_guidance_y1_convention():
    """Starboard positive: north-going line, a point to the east has y1 > 0 (eq. 2)."""
    _, cross = line_frame([0.0], [1.0], (0.0, 0.0), 0.0)
    assert cross[0] == pytest.approx(1.0)


def test_inversion_directions_flip_at_each_inversion():
    d = inversion_directions(10, [3, 7], 1)
    assert d.tolist() == [1, 1, 1, -1, -1, -1, -1, 1, 1, 1]
    assert inversion_directions(4, [], -1).tolist() == [-1, -1, -1, -1]


@pytest.mark.parametrize("idx", [[3, 3], [5, 2], [-1], [10]])
def test_bad_inversion_indices_rejected(idx):
    with pytest.raises(ValueError, match="inversion_idx must be strictly increasing"):
        inversion_directions(10, idx)


def test_shape_validation():
    with pytest.raises(ValueError, match="y must have 3 samples"):
        line_frame([0.0, 1.0, 2.0], [0.0, 1.0], (0.0, 0.0), 0.0)
    with pytest.raises(ValueError, match="x must be a 1-D array"):
        line_frame(np.zeros((2, 2)), np.zeros(4), (0.0, 0.0), 0.0)
    with pytest.raises(ValueError, match="t must be non-decreasing"):
        segment_maneuvers([0.0, 2.0, 1.0], [0.0, 0.0, 0.0], [])

# ---------------------------------------------------------------------------- areas


def test_rectangular_excursion_area():
    """Out perpendicular to cross = 2, 10 m back along the line, back in: 2 x 10 = 20 m^2."""
    along = np.concatenate((np.zeros(5), np.linspace(0.0, -10.0, 101), np.full(5, -10.0)))
    cross = np.concatenate((np.linspace(0.0, 2.0, 5), np.full(101, 2.0),
                            np.linspace(2.0, 0.0, 5)))
    assert uturn_area(along, cross, 0, along.size - 1) == pytest.approx(20.0, rel=1e-12)
    assert uturn_area(along, -cross, 0, along.size - 1) == pytest.approx(20.0, rel=1e-12)
    assert uturn_extent(along, cross, 0, along.size - 1) == pytest.approx((10.0, 2.0))


def test_steady_state_area_of_a_rectangular_excursion():
    """20 m of line, 2 m off it for the middle 10 m: A_ss = 20 m^2 / 20 m = 1 m."""
    s = np.concatenate((np.linspace(0, 5, 11), np.linspace(5, 15, 21), np.linspace(15, 20, 11)))
    y1 = np.concatenate((np.zeros(11), np.full(21, 2.0), np.zeros(11)))
    assert steady_state_area(s, y1, 0, s.size) == pytest.approx(1.0, rel=1e-12)


@pytest.mark.parametrize("offset", [0.3, -0.3])
def test_steady_state_area_of_constant_offset(offset):
    s = np.linspace(0.0, 50.0, 501)
    assert steady_state_area(s, np.full(501, offset), 0, 501) == pytest.approx(0.3)
    # Traversed backwards, the path length still counts positively.
    assert steady_state_area(s[::-1], np.full(501, offset), 0, 501) == pytest.approx(0.3)


def test_steady_state_area_exact_across_a_zero_crossing():
    """y1 linear from -1 to 1 over 2 m: two triangles of 0.5 m^2, A_ss = 1 / 2 = 0.5 m."""
    assert steady_state_area([0.0, 2.0], [-1.0, 1.0], 0, 2) == pytest.approx(0.5)


def test_steady_state_area_empty_is_nan():
    s = np.arange(5.0)
    assert math.isnan(steady_state_area(s, np.zeros(5), None, 5))
    assert math.isnan(steady_state_area(s, np.zeros(5), 4, 5))
    assert math.isnan(steady_state_area(np.zeros(5), np.zeros(5), 0, 5))


def test_semicircular_uturn():
    """Heading north at (0, 0), line inverted (now south); semicircle to starboard about
    (0, R) to (0, 2R), then straight back west to (0, 0).

    In the inverted frame along = -x, cross = -y. Forward run-on L_par = max x = R
    (theta = pi / 2), L_perp = max |y| = 2R (theta = pi); the path and the line enclose
    the half disc, pi R^2 / 2 (the alternative int |cross| |d along| would give 2 R^2).
    """
    r = 8.5
    arc = _arc(r, math.pi, 2001)
    back = _polyline([(0.0, 2 * r), (0.0, 0.0)])[1:]
    xy = np.concatenate((arc, back))
    along, cross = line_frame(xy[:, 0], xy[:, 1], (0.0, 0.0), 0.0, -1)
    T = xy.shape[0] - 1
    l_par, l_perp = uturn_extent(along, cross, 0, T)
    assert l_par == pytest.approx(r, rel=1e-12)
    assert l_perp == pytest.approx(2 * r, rel=1e-12)
    # Inscribed polygon of 2000 steps: relative error (pi / 2000)^2 / 6 ~ 4e-7.
    assert uturn_area(along, cross, 0, T) == pytest.approx(math.pi * r**2 / 2, rel=1e-6)


def test_uturn_values_nan_without_crossing():
    a = np.arange(5.0)
    assert all(math.isnan(v) for v in uturn_extent(a, a, 0, None))
    assert math.isnan(uturn_area(a, a, 0, None))

# ---------------------------------------------------------------------------- overshoot


def _bump_signal():
    """From y1 = 3 m straight to the line at t = 3 s, then a half sine to -1.5 m at
    t = 6 s, back on the line at t = 9 s and on it to t = 30 s (100 Hz)."""
    t = np.linspace(0.0, 30.0, 3001)
    y1 = np.where(t < 3.0, 3.0 - t, 0.0)
    mid = (t >= 3.0) & (t <= 9.0)
    y1[mid] = -1.5 * np.sin(math.pi * (t[mid] - 3.0) / 6.0)
    return t, y1


def test_overshoot_of_a_known_bump():
    t, y1 = _bump_signal()
    T = 300  # t = 3 s, y1 = 0: reached from the positive side
    assert y1[T] == 0.0 and y1[T - 1] > 0.0
    assert overshoot(y1, T, t.size) == pytest.approx(1.5, abs=1e-9)
    assert overshoot(y1, T, t.size, side=1) == pytest.approx(1.5, abs=1e-9)
    (m,) = segment_maneuvers(t, y1, [])
    assert m.E == 0 and m.T == T and m.side == 1 and not m.uturn
    assert m.T < m.S < m.end == t.size


def test_overshoot_zero_cases():
    t, y1 = _bump_signal()
    approach = np.abs(y1)  # reaches the line and comes back on the same side
    assert overshoot(approach, 300, t.size) == 0.0
    assert overshoot(y1, 300, 300) == 0.0  # settled at the crossing: empty transient
    assert math.isnan(overshoot(y1, None, t.size))

# ---------------------------------------------------------------------------- settling


def _settle_reference(y, k, e_min, rule):
    """The definition, directly: for each start j, the window y[j:], its mean and std."""
    ok = []
    margin = []
    for j in range(y.size):
        w = y[j:]
        dev = np.max(np.abs(w - w.mean()))
        band = max(k * w.std(), e_min)
        ok.append(dev <= band * (1 + 1e-9))
        margin.append(abs(dev - band) / band)
    ok = np.array(ok)
    if rule == "first_satisfied":
        s = int(np.flatnonzero(ok)[0])
    else:
        bad = np.flatnonzero(~ok)
        s = int(bad[-1]) + 1 if bad.size else 0
    return s, np.array(margin)


def test_settling_of_a_noisy_damped_oscillation():
    """y1 = 5 exp(-t / 10) cos t + N(0, 0.05), 150 s at 10 Hz, k = 3, e_min = 0.3 m.

    Late windows have std ~ sigma = 0.05, k std ~ 0.15 < e_min, so the band is e_min and
    S is just after the last sample with |y1 - mean| > 0.3; |mean| < 0.02. The envelope
    A(t) = 5 exp(-t / 10) reaches e_min at t = 10 ln(5 / 0.3) = 28.1 s. Bounding the noise
    by 4.5 sigma = 0.225 (exceeded with probability ~1e-2 over the 1500 samples): a peak
    with A > 0.3 + 0.225 + 0.02 is certainly a violation (t < 10 ln(5 / 0.545) = 22.2 s;
    there the band is still e_min: std^2 ~ sigma^2 + 2.5 A^2 / W ~ 0.008, 3 std ~ 0.27),
    and nothing with A < 0.3 - 0.225 - 0.02 can be one (t > 10 ln(5 / 0.055) = 45.1 s).
    (e_min = 0.3 rather than 0.2 keeps pure noise, 6 sigma, from ever breaking the band.)
    """
    rng = np.random.default_rng(20090601)
    t = np.arange(0.0, 150.0, 0.1)
    y1 = 5.0 * np.exp(-t / 10.0) * np.cos(t) + rng.normal(0.0, 0.05, t.size)
    S = settling_index(t, y1, 0, t.size, k=3.0, e_min=0.3)
    assert 22.2 <= t[S] <= 45.1
    assert np.max(np.abs(y1[S:] - y1[S:].mean())) <= 0.3 + 1e-12
    ref, _ = _settle_reference(y1, 3.0, 0.3, "last_violation")
    assert S == ref


def test_settling_noise_free_damped_oscillation():
    """Without noise S is just after the last |y1 - mean| > e_min = 0.2 m: the last peak
    of 5 exp(-t / 10) |cos t| above ~0.2, i.e. t in (10 ln 25 - pi, 10 ln 25] s."""
    t = np.arange(0.0, 150.0, 0.1)
    y1 = 5.0 * np.exp(-t / 10.0) * np.cos(t)
    S = settling_index(t, y1, 0, t.size)
    assert 10 * math.log(25.0) - math.pi < t[S] <= 10 * math.log(25.0) + 0.1


def test_settling_rules_differ_when_the_transient_dominates():
    """40 % of the window at 3 m then on the line: the window from 0 has mean 1.2, std
    3 sqrt(0.24) = 1.47, so 3 std = 4.4 covers the 1.8 m deviations and the
    "first_satisfied" reading settles at once; "last_violation" settles where the line
    is reached (a window holding 1 in 10 or fewer outliers breaks 3 std)."""
    t = np.arange(100.0)
    y1 = np.where(t < 40, 3.0, 0.0)
    assert settling_index(t, y1, 0, 100, rule="first_satisfied") == 0
    assert settling_index(t, y1, 0, 100, rule="last_violation") == 40


def test_settling_degenerate_windows():
    t = np.arange(10.0)
    y1 = np.zeros(10)
    assert settling_index(t, y1, None, 10) is None
    assert settling_index(t, y1, 10, 10) is None
    assert settling_index(t, y1, 9, 10) == 9
    with pytest.raises(ValueError, match="k and e_min must be > 0"):
        settling_index(t, y1, 0, 10, k=0.0)
    with pytest.raises(ValueError, match="rule must be"):
        settling_index(t, y1, 0, 10, rule="latest")


def test_settling_time_weights():
    """Non-uniform sampling: the window mean is the time mean (rectangle rule).

    Samples at t = 0, 1, 10 with y1 = 0, 0, 1 and the manoeuvre ending at the sample at
    t = 11: weights 1, 9, 1. Window from 0: mean 1/11, std sqrt(10)/11 = 0.287, dev
    10/11 = 0.909 > 2.9 std = 0.834: broken. From 1: weights 9, 1, mean 0.1, std 0.3, dev
    0.9 > 2.9 std = 0.87: broken. So S = 2. Uniform sampling: from 0 mean 1/3, std
    0.471, 2.9 std = 1.37 > dev 0.667; from 1 std 0.5, 1.45 > 0.5: never broken, S = 0.
    """
    y1 = np.array([0.0, 0.0, 1.0, 1.0])
    assert settling_index([0.0, 1.0, 10.0, 11.0], y1, 0, 3, k=2.9, e_min=0.1) == 2
    assert settling_index([0.0, 1.0, 2.0, 3.0], y1, 0, 3, k=2.9, e_min=0.1) == 0


@settings(max_examples=200, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(st.lists(st.floats(-10.0, 10.0), min_size=1, max_size=40),
       st.floats(0.5, 5.0), st.floats(0.01, 2.0),
       st.sampled_from(["last_violation", "first_satisfied"]))
def test_settling_matches_brute_force(values, k, e_min, rule):
    """The O(n) suffix scan equals the definition evaluated window by window (near-ties,
    decided by round-off in either implementation, are discarded)."""
    y = np.array(values)
    ref, margin = _settle_reference(y, k, e_min, rule)
    assume(np.all(margin > 1e-6))
    assert settling_index(np.arange(float(y.size)), y, 0, y.size, k, e_min, rule) == ref

# ---------------------------------------------------------------------------- segmentation


def test_segmentation_of_synthetic_y1():
    """Three manoeuvres in y1 alone: the approach reaches the line at sample 50; after
    each inversion a 3 m half sine of 6 s to port, which is back on the line (exactly 0)
    at E + 60 samples, then a 0.5 m half sine to starboard."""
    t = np.arange(0.0, 300.0, 0.1)
    y1 = np.zeros(t.size)
    inv = [1000, 2000]
    y1[:50] = np.linspace(-5.0, -0.1, 50)  # the approach reaches the line at sample 50
    crossings = [50]
    for E in inv:
        tau = t[E:E + 60] - t[E]  # half sine of 6 s
        y1[E:E + 60] = -3.0 * np.sin(math.pi * tau / 6.0)
        y1[E + 60:E + 90] = 0.5 * np.sin(math.pi * (t[E + 60:E + 90] - t[E + 60]) / 3.0)
        crossings.append(E + 60)
    mans = segment_maneuvers(t, y1, inv)
    assert [m.E for m in mans] == [0, *inv]
    assert [m.end for m in mans] == [*inv, t.size]
    assert [m.uturn for m in mans] == [False, True, True]
    for m, c in zip(mans, crossings, strict=True):
        assert m.side == -1
        assert m.T == c
        assert m.T <= m.S < m.end
        assert y1[m.T - 1] < 0.0 <= y1[m.T]


def test_segmentation_of_a_multi_inversion_trajectory():
    t, x, y, inv, crossings = TRIAL
    d = inversion_directions(t.size, inv)
    along, cross = line_frame(x, y, (0.0, 0.0), 0.0, d)
    mans = segment_maneuvers(t, cross, inv, along=along)
    assert len(mans) == 1 + len(inv)
    assert [m.E for m in mans] == [0, *inv]
    assert [m.end for m in mans] == [*inv, t.size]
    assert [m.T for m in mans] == crossings
    for m in mans:
        assert m.E < m.T <= m.S < m.end
        assert m.side == -1  # approach from port; U-turns to starboard of the old way


def test_crossing_made_the_old_way_does_not_end_the_uturn():
    """The psi_a = 90 deg pattern: after the inversion (heading north at (0, 0), line now
    south) the boat drifts to port, swings across the line still heading north, loops to
    starboard and comes back. In the inverted frame (along = -x, cross = -y) the first
    crossing (x from 6 to 12, along decreasing) is not the end of the U-turn; the second
    (x from -2 to -6) is. Over E..T: L_par = max x = 12, L_perp = max |y| = 12."""
    xy = _polyline([(0.0, 0.0), (6.0, -3.0), (12.0, 6.0), (6.0, 12.0), (-2.0, 6.0),
                    (-6.0, -1.0), (-40.0, -1.0)], step=0.0993)
    t = np.arange(xy.shape[0]) * 0.1
    along, cross = line_frame(xy[:, 0], xy[:, 1], (0.0, 0.0), 0.0, -1)
    first = int(np.flatnonzero(xy[:, 1] > 0.0)[0])
    second = int(np.flatnonzero((xy[:, 1] < 0.0) & (xy[:, 0] < 0.0))[0])
    (naive,) = segment_maneuvers(t, cross, [])
    (m,) = segment_maneuvers(t, cross, [], along=along)
    assert naive.T == first and naive.side == 1
    assert m.T == second and m.side == -1
    assert uturn_extent(along, cross, 0, m.T) == pytest.approx((12.0, 12.0))


def test_degenerate_trajectories_give_nan():
    for n in (1, 2):
        rows = maneuver_metrics(np.arange(float(n)), np.zeros(n), np.full(n, -5.0),
                                (0.0, 0.0), 0.0, [])
        assert len(rows) == 1
        assert all(math.isnan(v) for k, v in rows[0].items() if k not in ("t_E", "t_end"))
    assert maneuver_metrics([], [], [], (0.0, 0.0), 0.0, []) == []


def test_inversion_at_the_last_sample_is_not_an_error():
    t, x, y, inv, _ = TRIAL
    rows = maneuver_metrics(t, x, y, (0.0, 0.0), 0.0, [*inv, t.size - 1])
    assert len(rows) == len(inv) + 2
    assert all(math.isnan(rows[-1][key]) for key in ("L_par_m", "A_uturn_m2", "A_ss_m"))

# ---------------------------------------------------------------------------- pipeline


def test_maneuver_metrics_of_the_synthetic_trial():
    """Hand values of :func:`_trial`: each U-turn has L_par = R (forward run-on of the
    loop), L_perp = 2 R, A_uturn = UTURN_AREA, overshoot 1.5 m; the approach has its
    U-turn values NaN and an overshoot of 1.0 m; the steady state lies on the line."""
    t, x, y, inv, crossings = TRIAL
    rows = maneuver_metrics(t, x, y, (0.0, 0.0), 0.0, inv)
    assert len(rows) == 4
    assert all(tuple(r) == MANEUVER_KEYS for r in rows)
    first = rows[0]
    assert all(math.isnan(first[key]) for key in ("L_par_m", "L_perp_m", "A_uturn_m2"))
    assert first["overshoot_m"] == pytest.approx(1.0, abs=1e-12)
    assert first["t_E"] == 0.0 and first["t_T"] == pytest.approx(t[crossings[0]])
    assert first["t_end"] == pytest.approx(t[inv[0]])
    for r, E, c in zip(rows[1:], inv, crossings[1:], strict=True):
        assert r["L_par_m"] == pytest.approx(R, rel=1e-9)
        assert r["L_perp_m"] == pytest.approx(2 * R, rel=1e-9)
        # Arc of 480 steps (relative error (3 pi / 960)^2 / 6 ~ 1.6e-5 of the disc part)
        # plus the sliver of the crossing step past the line, below 0.01 m^2.
        assert r["A_uturn_m2"] == pytest.approx(UTURN_AREA, rel=1e-4)
        assert r["overshoot_m"] == pytest.approx(OVER, rel=1e-9)
        assert r["t_E"] == pytest.approx(t[E]) and r["t_T"] == pytest.approx(t[c])
        assert r["t_E"] < r["t_T"] <= r["t_S"] < r["t_end"]
    assert rows[-1]["t_end"] == pytest.approx(t[-1])
    for r in rows:
        # The steady state starts on the last bit of the bump's way back (|y1| < e_min,
        # a triangle) and then lies on the line: A_ss = y_S^2 / (2 y_S / slope + ...).
        assert 0.0 <= r["A_ss_m"] < 1e-3
        assert r["max_abs_y1_m"] <= E_MIN_DEFAULT_M + 0.01  # band about the window mean
        assert 0.0 <= r["rms_y1_m"] <= r["max_abs_y1_m"]


def test_steady_state_area_of_the_bump_tail():
    """Steady state from S on the bump's way back (y1 falls by 1.5 m over 3 m of line, so
    y1 = y_S is 2 y_S m before the line: a triangle of area y_S^2) then LEG m on the
    line: A_ss = y_S^2 / (2 y_S + LEG - last step), exact for the piecewise-linear path."""
    t, x, y, inv, _ = TRIAL
    d = inversion_directions(t.size, inv)
    along, cross = line_frame(x, y, (0.0, 0.0), 0.0, d)
    m = segment_maneuvers(t, cross, inv, along=along)[1]
    y_s = abs(cross[m.S])
    assert 0.0 < y_s <= E_MIN_DEFAULT_M + 0.01
    # The manoeuvre stops one sample short of the next inversion point.
    last_step = math.hypot(x[m.end] - x[m.end - 1], y[m.end] - y[m.end - 1])
    length = 2 * y_s + LEG - last_step
    assert along[m.end - 1] - along[m.S] == pytest.approx(length, rel=1e-9)
    expected = y_s**2 / length
    assert steady_state_area(along, cross, m.S, m.end) == pytest.approx(expected, rel=1e-9)


def _rigid(x, y, theta, dx, dy):
    c, s = math.cos(theta), math.sin(theta)
    return c * x - s * y + dx, s * x + c * y + dy


def _assert_rows_close(a, b):
    for ra, rb in zip(a, b, strict=True):
        for key in MANEUVER_KEYS:
            if math.isnan(ra[key]):
                assert math.isnan(rb[key]), key
            else:
                assert rb[key] == pytest.approx(ra[key], rel=1e-6, abs=1e-6), key


BASE_ROWS = maneuver_metrics(*TRIAL[:3], (0.0, 0.0), 0.0, TRIAL[3])


@settings(max_examples=25, deadline=None)
@given(st.floats(-math.pi, math.pi), st.floats(-1e3, 1e3), st.floats(-1e3, 1e3))
def test_metrics_invariant_under_rigid_motion(theta, dx, dy):
    """Rotating and translating the trajectory together with the line changes nothing
    (the NED heading of the line rotates by theta, clockwise positive like the rotation
    of (x, y) by theta towards east)."""
    t, x, y, inv, _ = TRIAL
    xr, yr = _rigid(x, y, theta, dx, dy)
    rows = maneuver_metrics(t, xr, yr, (dx, dy), theta, inv)
    _assert_rows_close(BASE_ROWS, rows)


def test_metrics_invariant_under_mirror_and_direction_relabel():
    """Mirroring across the line (turns to port instead) gives the same metrics; so does
    describing the same line by the opposite heading with initial_direction = -1."""
    t, x, y, inv, _ = TRIAL
    _assert_rows_close(BASE_ROWS, maneuver_metrics(t, x, -y, (0.0, 0.0), 0.0, inv))
    _assert_rows_close(BASE_ROWS, maneuver_metrics(t, x, y, (5.0, 0.0), math.pi, inv,
                                                   initial_direction=-1))


@settings(max_examples=100, deadline=None)
@given(st.lists(st.tuples(st.floats(-50, 50), st.floats(-50, 50)), min_size=2,
                max_size=50))
def test_areas_and_overshoot_non_negative(points):
    p = np.array(points)
    along, cross = p[:, 0], p[:, 1]
    n = along.size
    assert uturn_area(along, cross, 0, n - 1) >= 0.0
    a_ss = steady_state_area(along, cross, 0, n)
    assert math.isnan(a_ss) or a_ss >= 0.0
    assert overshoot(cross, 1, n) >= 0.0
    l_par, l_perp = uturn_extent(along, cross, 0, n - 1)
    assert l_par >= 0.0 and l_perp >= 0.0


def test_defaults_documented_values():
    assert K_DEFAULT == 3.0
    assert E_MIN_DEFAULT_M == 0.2

# ---------------------------------------------------------------------------- generic path


def test_path_following_metrics_constant_offset_and_legs():
    """Two 100 m legs, s restarting at 0 on the second: 0.3 m off on the first, 0.1 m on
    the second. A_ss = (0.3 * 100 + 0.1 * 100) / 200 = 0.2 m; the restart is no travel."""
    s = np.concatenate((np.linspace(0, 100, 1001), np.linspace(0, 100, 1001)))
    y1 = np.concatenate((np.full(1001, 0.3), np.full(1001, -0.1)))
    leg = np.concatenate((np.ones(1001), np.full(1001, 2.0)))
    t = np.arange(s.size) * 0.1
    out = path_following_metrics(t, s, y1, 0.0, leg=leg)
    assert out["A_ss_m"] == pytest.approx(0.2)
    assert out["path_length_m"] == pytest.approx(200.0)
    assert out["max_abs_y1_m"] == pytest.approx(0.3)
    assert out["rms_y1_m"] == pytest.approx(math.sqrt((0.09 + 0.01) / 2))
    # From t = 150 s only the second leg's last 50 m count.
    late = path_following_metrics(t, s, y1, 150.0, leg=leg)
    assert late["A_ss_m"] == pytest.approx(0.1)
    assert late["path_length_m"] == pytest.approx(t[-1] - 150.0, abs=1e-9)


def test_path_following_metrics_backwards_and_empty():
    s = np.linspace(100.0, 0.0, 101)  # traversed towards decreasing s
    t = np.arange(101.0)
    out = path_following_metrics(t, s, np.full(101, 0.25), 10.0, 60.0)
    assert out["A_ss_m"] == pytest.approx(0.25)
    assert out["n_samples"] == 51
    empty = path_following_metrics(t, s, np.zeros(101), 500.0)
    assert math.isnan(empty["A_ss_m"]) and math.isnan(empty["rms_y1_m"])
    assert empty["n_samples"] == 0
