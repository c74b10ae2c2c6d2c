"""The sampled path representation: interpolation, curvature, preview max, projection."""

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from usvgnc.errors import PathError
from usvgnc.paths import Path
from usvgnc.paths.core import locate


def circle_points(radius, n, sweep=2 * math.pi, clockwise=True):
    th = np.linspace(0.0, sweep, n)
    sign = 1.0 if clockwise else -1.0
    # start heading north at the origin, centre to the east (clockwise) or west
    return np.column_stack([radius * np.sin(th), sign * radius * (1.0 - np.cos(th))])


@pytest.mark.parametrize("clockwise", [True, False])
def test_points_on_a_circle_have_its_curvature(clockwise):
    R = 30.0
    p = Path.from_points(circle_points(R, 400, sweep=1.5 * math.pi, clockwise=clockwise))
    expected = (1.0 if clockwise else -1.0) / R
    for s in np.linspace(0.0, p.length, 37):
        q = p.at(s)
        assert math.isclose(q.c_c, expected, rel_tol=1e-3)
        # tangent of a circle: psi = s / R (clockwise) from north
        assert math.isclose(math.cos(q.psi_f), math.cos(expected * s), abs_tol=1e-3)
        assert math.isclose(math.sin(q.psi_f), math.sin(expected * s), abs_tol=1e-3)


def test_unevenly_sampled_circle_is_still_a_circle():
    rng = np.random.default_rng(3)
    th = np.sort(rng.uniform(0.0, 3.0, 60))
    R = 25.0
    p = Path.from_points(np.column_stack([R * np.sin(th), R * (1 - np.cos(th))]))
    assert np.allclose(p.arrays.c, 1.0 / R, rtol=1e-9)
    assert np.allclose(np.unwrap(p.arrays.psi) - th, 0.0, atol=1e-9)


def test_linear_interpolation_between_samples():
    s = np.array([0.0, 10.0, 20.0])
    p = Path(s, [0.0, 10.0, 20.0], [0.0, 0.0, 0.0], [0.0, 0.0, 0.0], [0.0, 0.02, 0.0])
    assert math.isclose(p.at(5.0).c_c, 0.01)
    assert math.isclose(p.at(15.0).c_c, 0.01)
    assert math.isclose(p.at(12.5).x, 12.5)


def test_reverse_direction_flips_tangent_and_curvature():
    p = Path.from_points(circle_points(20.0, 200, sweep=math.pi))
    q = p.at(10.0)
    r = p.at(p.length - 10.0, direction=-1)
    assert math.isclose(q.x, r.x, abs_tol=1e-9) and math.isclose(q.y, r.y, abs_tol=1e-9)
    assert math.isclose(math.cos(q.psi_f - r.psi_f), -1.0, abs_tol=1e-9)
    assert math.isclose(q.c_c, -r.c_c)
    rev = p.reversed()
    rq = rev.at(p.length - 10.0)
    assert math.isclose(rq.c_c, r.c_c) and math.isclose(rq.psi_f, r.psi_f, abs_tol=1e-9)


def test_preview_max_curvature_is_exact():
    s = np.arange(0.0, 101.0)
    c = np.zeros_like(s)
    c[40] = 0.05  # a spike at s = 40
    c[70] = -0.08
    p = Path(s, s, np.zeros_like(s), np.zeros_like(s), c)
    assert p.max_curvature(0.0, 30.0) == 0.0
    assert math.isclose(p.max_curvature(0.0, 39.5), 0.025)  # interpolated flank
    assert math.isclose(p.max_curvature(30.0, 45.0), 0.05)
    assert math.isclose(p.max_curvature(30.0, 80.0), 0.08)
    # reverse traversal: sigma in [0, 35] covers geometric s in [65, 100]
    assert math.isclose(p.max_curvature(0.0, 35.0, direction=-1), 0.08)
    assert p.max_curvature(0.0, 25.0, direction=-1) == 0.0


@settings(max_examples=60, deadline=None)
@given(st.floats(0.0, 99.0), st.floats(0.0, 50.0), st.integers(0, 10_000))
def test_preview_max_matches_brute_force(sa, h, seed):
    rng = np.random.default_rng(seed)
    s = np.cumsum(np.concatenate([[0.0], rng.uniform(0.2, 3.0, 60)]))
    s *= 100.0 / s[-1]
    c = rng.normal(0.0, 0.05, s.size)
    p = Path(s, s, np.zeros_like(s), np.zeros_like(s), c)
    sb = min(sa + h, 100.0)
    dense = np.linspace(sa, sb, 20_001)
    brute = np.max(np.abs(np.interp(dense, s, c)))
    inside = np.abs(c[(s >= sa) & (s <= sb)])
    brute = max(brute, inside.max() if inside.size else 0.0)
    assert math.isclose(p.max_curvature(sa, sa + h), brute, rel_tol=1e-9, abs_tol=1e-12)


def test_locate_uses_hint_and_falls_back_to_search():
    s = np.arange(0.0, 1_000_001.0)
    assert locate(s, 10.5, 10) == 10
    assert locate(s, 12.5, 10) == 12
    assert locate(s, 900_000.25, 3) == 900_000
    assert locate(s, -5.0, 7) == 0
    assert locate(s, 2e6, 7) == s.size - 2


def test_projection_on_a_line():
    p = Path.from_points([[0.0, 0.0], [100.0, 0.0]])
    assert math.isclose(p.project(40.0, -30.0), 40.0)
    assert p.project(-10.0, 5.0) == 0.0


@pytest.mark.parametrize(
    ("points", "message"),
    [
        ([[0.0, 0.0]], "at least 2 distinct points"),
        ([[1.0, 1.0], [1.0, 1.0], [1.0, 1.0]], "at least 2 distinct points"),
        ([[0.0, 0.0], [float("nan"), 1.0]], "NaN"),
        ([[0.0, 0.0, 0.0], [1.0, 1.0, 1.0]], "list of [x, y] pairs"),
    ],
)
def test_bad_paths_are_refused(points, message):
    with pytest.raises(PathError, match=message.replace("[", r"\[").replace("]", r"\]")):
        Path.from_points(points)


def test_zero_length_samples_refused():
    with pytest.raises(PathError, match="strictly increasing"):
        Path([0.0, 0.0], [0.0, 0.0], [0.0, 0.0], [0.0, 0.0], [0.0, 0.0])


def test_track_doubling_back_is_refused():
    with pytest.raises(PathError, match="doubles back on itself at point 2"):
        Path.from_points([[0.0, 0.0], [1.0, 0.0], [2.0, 0.0], [1.0, 0.0]])


def test_dc_must_match_the_samples():
    with pytest.raises(PathError, match="dc must be"):
        Path([0.0, 1.0, 2.0], [0.0, 1.0, 2.0], [0.0] * 3, [0.0] * 3, [0.0] * 3, dc=[0.0])


def test_tree_holds_the_max_of_each_subtree():
    rng = np.random.default_rng(0)
    s = np.arange(37.0)
    c = rng.normal(size=s.size)
    a = Path(s, s, 0 * s, 0 * s, c).arrays
    assert a.tree[1] == np.max(np.abs(c))
    assert np.all(a.tree[a.leaf0 : a.leaf0 + s.size] == np.abs(c))


@settings(max_examples=40, deadline=None)
@given(sa=st.floats(0.0, 99.9), h=st.floats(0.0, 30.0), seed=st.integers(0, 10_000),
       direction=st.sampled_from([1, -1]))
def test_tabulated_preview_bounds_the_exact_one_within_a_segment(sa, h, seed, direction):
    from usvgnc.paths.core import locate, tabulated_max_abs_curvature

    rng = np.random.default_rng(seed)
    s = np.cumsum(np.concatenate([[0.0], rng.uniform(0.2, 3.0, 60)]))
    s *= 100.0 / s[-1]
    c = rng.normal(0.0, 0.05, s.size)
    p = Path(s, s, np.zeros_like(s), np.zeros_like(s), c)
    arrays = p.with_preview(h)
    sg = sa if direction > 0 else p.length - sa
    seg = locate(arrays.s, sg, 0)
    bound = tabulated_max_abs_curvature(arrays, seg, direction)
    exact = p.max_curvature(sa, sa + h, direction)
    seg_len = arrays.s[seg + 1] - arrays.s[seg]
    assert bound >= exact - 1e-15  # conservative
    # and never more than what one segment of extra preview, on either side, could add
    wider = p.max_curvature(max(sa - seg_len, 0.0), sa + h + seg_len, direction)
    assert bound <= wider + 1e-15


def test_preview_tables_at_the_samples_are_exact():
    s = np.arange(0.0, 101.0)
    c = np.zeros_like(s)
    c[40] = 0.05
    arrays = Path(s, s, 0 * s, 0 * s, c).with_preview(15.0)
    assert arrays.preview_fwd[25] == 0.05 and arrays.preview_fwd[24] == 0.0
    assert arrays.preview_bwd[55] == 0.05 and arrays.preview_bwd[56] == 0.0
    with pytest.raises(PathError, match="preview horizon must be >= 0"):
        Path(s, s, 0 * s, 0 * s, c).with_preview(-1.0)
