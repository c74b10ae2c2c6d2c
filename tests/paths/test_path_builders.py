"""Path builders against hand geometry: arcs, rounded polylines, splines, the paper's bell."""

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from usvgnc.errors import PathError
from usvgnc.paths.builders import BellParameters, arc, bell, bell_parameters, line, polyline, spline
from usvgnc.paths.core import Path


def _heading_rate(path: Path) -> np.ndarray:
    """dpsi/ds by finite differences of the sampled tangent (an independent curvature)."""
    a = path.arrays
    return np.diff(a.psi) / np.diff(a.s)


def _min_distance(path: Path, point) -> float:
    a = path.arrays
    return float(np.min(np.hypot(a.x - point[0], a.y - point[1])))


# ---------------------------------------------------------------------------- line
def test_line_is_two_samples_with_zero_curvature():
    p = line((0.0, 0.0), (30.0, 40.0))
    a = p.arrays
    assert p.n_samples == 2
    assert p.length == pytest.approx(50.0)
    assert a.psi[0] == pytest.approx(math.atan2(40.0, 30.0))
    assert np.all(a.c == 0.0)


def test_line_with_step_samples_evenly():
    p = line((0.0, 0.0), (0.0, -10.0), step_m=3.0)
    a = p.arrays
    assert p.n_samples == 5  # ceil(10 / 3) = 4 segments
    assert np.allclose(np.diff(a.s), 2.5)
    assert a.psi[0] == pytest.approx(-math.pi / 2)  # due west
    assert a.y[-1] == pytest.approx(-10.0)


def test_line_rejects_the_same_point_twice():
    with pytest.raises(PathError, match=r"^path: needs at least 2 distinct points$"):
        line((1.0, 2.0), (1.0, 2.0))


# ---------------------------------------------------------------------------- arc
@pytest.mark.parametrize("sweep, sign", [(math.pi / 2, 1.0), (-math.pi / 2, -1.0)])
def test_arc_curvature_is_signed_inverse_radius(sweep, sign):
    R = 12.0
    p = arc((5.0, -3.0), R, math.pi / 6, sweep)
    a = p.arrays
    np.testing.assert_allclose(a.c, sign / R, rtol=1e-3)
    # The sampled tangent turns at the same rate: an independent check of sign and value.
    np.testing.assert_allclose(_heading_rate(p), sign / R, rtol=1e-3)


def test_arc_endpoints_from_trigonometry():
    cx, cy, R = 5.0, -3.0, 12.0
    p = arc((cx, cy), R, math.pi / 6, math.pi / 2)
    a = p.arrays
    # Start at bearing 30 deg from the centre; clockwise a quarter turn ends at bearing 120.
    assert (a.x[0], a.y[0]) == pytest.approx((cx + R * math.sqrt(3) / 2, cy + R / 2))
    assert (a.x[-1], a.y[-1]) == pytest.approx((cx - R / 2, cy + R * math.sqrt(3) / 2))
    # Clockwise from bearing 30 deg the boat heads 120 deg, and 210 deg at the end.
    assert a.psi[0] == pytest.approx(math.radians(120.0))
    assert a.psi[-1] == pytest.approx(math.radians(210.0))
    assert p.length == pytest.approx(R * math.pi / 2)


def test_arc_north_of_centre_clockwise_heads_east_and_turns_starboard():
    p = arc((0.0, 0.0), 10.0, 0.0, 0.1)
    a = p.arrays
    assert (a.x[0], a.y[0]) == pytest.approx((10.0, 0.0))
    assert a.psi[0] == pytest.approx(math.pi / 2)
    assert a.y[-1] > 0.0 and a.x[-1] < 10.0  # moved east and bent south: clockwise
    assert a.c[0] > 0.0


@settings(max_examples=40, deadline=None)
@given(radius=st.floats(0.5, 500.0), start=st.floats(-math.pi, math.pi),
       sweep=st.floats(0.05, 2.0 * math.pi) | st.floats(-2.0 * math.pi, -0.05))
def test_arc_turns_by_its_sweep(radius, start, sweep):
    p = arc((1.0, 2.0), radius, start, sweep, step_m=max(0.5, radius / 20.0))
    a = p.arrays
    assert a.psi[-1] - a.psi[0] == pytest.approx(sweep, rel=1e-9, abs=1e-9)
    assert p.length == pytest.approx(radius * abs(sweep), rel=1e-9)
    np.testing.assert_allclose(np.hypot(a.x - 1.0, a.y - 2.0), radius, rtol=1e-12)


@pytest.mark.parametrize("kwargs, message", [
    ({"radius_m": -3.0}, "path: radius must be > 0, got -3"),
    ({"radius_m": 0.0}, "path: radius must be > 0, got 0"),
    ({"sweep_rad": 0.0}, "path: arc has zero length (sweep 0 rad)"),
    ({"step_m": 0.0}, "path: step must be > 0, got 0"),
    ({"center": (math.nan, 0.0)}, "path: center contains NaN or infinite values"),
    ({"start_rad": math.inf}, "path: start must be finite, got inf"),
])
def test_arc_rejects_bad_input(kwargs, message):
    args = {"center": (0.0, 0.0), "radius_m": 10.0, "start_rad": 0.0, "sweep_rad": 1.0}
    args.update(kwargs)
    with pytest.raises(PathError) as exc:
        arc(**args)
    assert str(exc.value) == message


# ---------------------------------------------------------------------------- polyline
def test_polyline_right_angle_corner_by_hand():
    R = 20.0
    p = polyline([[0.0, 0.0], [100.0, 0.0], [100.0, 100.0]], R, step_m=0.5)
    a = p.arrays
    # Two 100 m legs, each shortened by R, joined by a quarter circle.
    assert p.length == pytest.approx(200.0 - 2.0 * R + math.pi * R / 2.0, rel=1e-9)
    # Heading north then east: a clockwise (starboard) turn of +1/R.
    assert set(np.round(a.c, 12)) == {0.0, round(1.0 / R, 12)}
    on_arc = a.c != 0.0
    # The arc is centred at (100 - R, R) and touches the legs at (100 - R, 0) and (100, R).
    np.testing.assert_allclose(np.hypot(a.x[on_arc] - (100.0 - R), a.y[on_arc] - R), R,
                               rtol=1e-12)
    assert _min_distance(p, (100.0 - R, 0.0)) < 1e-9
    assert _min_distance(p, (100.0, R)) < 1e-9
    # Tangent to both legs: the tangent is continuous, from 0 to pi/2.
    assert a.psi[0] == 0.0 and a.psi[-1] == pytest.approx(math.pi / 2)
    assert np.max(np.abs(np.diff(a.psi))) < 0.5 / R + 1e-12
    assert np.all(a.dc == 0.0)


def test_polyline_left_turn_has_negative_curvature():
    p = polyline([[0.0, 0.0], [50.0, 0.0], [50.0, -50.0]], 10.0)
    c = p.arrays.c
    assert c.min() == pytest.approx(-0.1) and c.max() == 0.0


def test_polyline_collinear_corner_needs_no_arc():
    p = polyline([[0.0, 0.0], [30.0, 0.0], [70.0, 0.0]], 10.0)
    assert p.length == pytest.approx(70.0)
    assert np.all(p.arrays.c == 0.0)


def test_polyline_s_turn_with_legs_just_long_enough():
    # Two opposite 90 deg corners 2R apart: the arcs meet with no straight between them.
    R = 25.0
    p = polyline([[0.0, 0.0], [50.0, 0.0], [50.0, 2 * R], [100.0, 2 * R]], R)
    assert p.length == pytest.approx(50.0 - R + math.pi * R + 50.0 - R, rel=1e-9)
    assert set(np.round(p.arrays.c, 12)) == {0.0, 0.04, -0.04}


def test_polyline_closed_square_turns_a_full_circle():
    sq = [[0.0, 0.0], [100.0, 0.0], [100.0, 100.0], [0.0, 100.0], [0.0, 0.0]]
    p = polyline(sq, 10.0)
    assert p.closed
    assert p.arrays.psi[-1] - p.arrays.psi[0] == pytest.approx(3 * math.pi / 2)


def test_polyline_radius_too_large_names_the_corner():
    with pytest.raises(PathError) as exc:
        polyline([[0.0, 0.0], [0.0, 0.0], [30.0, 0.0], [30.0, 30.0]], 40.0)
    # Corner index 2 of the given list (the repeated first point is dropped, not renumbered).
    assert str(exc.value) == ("path: turn_radius 40 m is too large at corner 2: the arcs need "
                              "40.000 m of the 30.000 m leg from point 0 to point 2")


def test_polyline_rejects_a_reversal():
    with pytest.raises(PathError, match=r"^path: the polyline reverses direction at corner 1;"):
        polyline([[0.0, 0.0], [10.0, 0.0], [0.0, 0.0]], 1.0)


@pytest.mark.parametrize("points, radius, message", [
    ([[0.0, 0.0], [1.0, 1.0]], -3, "path: turn_radius must be > 0, got -3"),
    ([[0.0, 0.0]], 1.0, "path: needs at least 2 distinct points"),
    ([[0.0, 0.0], [0.0, 0.0]], 1.0, "path: needs at least 2 distinct points"),
    ([[0.0, 0.0], [math.nan, 1.0]], 1.0, "path: points contains NaN or infinite values"),
    ([0.0, 1.0, 2.0], 1.0, "path: points must be a list of [x, y] pairs"),
])
def test_polyline_rejects_bad_input(points, radius, message):
    with pytest.raises(PathError) as exc:
        polyline(points, radius)
    assert str(exc.value) == message


# ---------------------------------------------------------------------------- spline
def test_spline_passes_through_its_points():
    pts = np.array([[0.0, 0.0], [20.0, 5.0], [35.0, -10.0], [60.0, 0.0], [80.0, 30.0]])
    p = spline(pts, step_m=0.5)
    for q in pts:
        assert _min_distance(p, q) < 1e-9
    assert np.max(np.diff(p.arrays.s)) < 0.5 * 1.25 + 1e-9


def test_spline_tangent_and_curvature_match_the_samples():
    pts = np.array([[0.0, 0.0], [20.0, 5.0], [35.0, -10.0], [60.0, 0.0], [80.0, 30.0]])
    p = spline(pts, step_m=0.25)
    a = p.arrays
    # Chord direction between samples = tangent at the mid-abscissa, to O(ds^2).
    chord = np.arctan2(np.diff(a.y), np.diff(a.x))
    mid_psi = 0.5 * (a.psi[1:] + a.psi[:-1])
    assert np.max(np.abs(np.angle(np.exp(1j * (chord - mid_psi))))) < 1e-3
    mid_c = 0.5 * (a.c[1:] + a.c[:-1])
    np.testing.assert_allclose(_heading_rate(p), mid_c, atol=1e-4)
    # Chords match the arc length between samples (the curve is resampled by arc length).
    np.testing.assert_allclose(np.hypot(np.diff(a.x), np.diff(a.y)), np.diff(a.s), rtol=1e-4)


@pytest.mark.parametrize("direction", [1.0, -1.0])
def test_spline_through_a_circle_has_curvature_near_inverse_radius(direction):
    R = 50.0
    bearing = direction * np.linspace(0.0, 1.5 * math.pi, 37)
    p = spline(np.column_stack([R * np.cos(bearing), R * np.sin(bearing)]), step_m=0.5)
    a = p.arrays
    middle = (a.s > 0.25 * p.length) & (a.s < 0.75 * p.length)
    # Increasing bearing is clockwise in NED: curvature +1/R; decreasing: -1/R. A cubic
    # through points 6.5 m apart is not a circle: it wobbles by about 0.15 %.
    np.testing.assert_allclose(a.c[middle], direction / R, rtol=3e-3)
    assert p.length == pytest.approx(1.5 * math.pi * R, rel=1e-4)


def test_closed_spline_is_periodic():
    R = 30.0
    bearing = np.linspace(0.0, 2.0 * math.pi, 25)
    pts = np.column_stack([R * np.cos(bearing), R * np.sin(bearing)])
    pts[-1] = pts[0]
    p = spline(pts)
    a = p.arrays
    assert p.closed
    assert a.psi[-1] - a.psi[0] == pytest.approx(2.0 * math.pi)
    assert a.c[-1] == pytest.approx(a.c[0], rel=1e-9)
    # 24 points 7.9 m apart: the cubic wobbles about the circle by some 0.6 %.
    np.testing.assert_allclose(a.c, 1.0 / R, rtol=1e-2)


def test_spline_of_two_points_is_straight():
    p = spline([[0.0, 0.0], [0.0, 10.0]])
    assert p.length == pytest.approx(10.0)
    assert np.all(np.abs(p.arrays.c) < 1e-12)


@pytest.mark.parametrize("points, step, message", [
    ([[0.0, 0.0], [1.0, 0.0]], -1.0, "path: step must be > 0, got -1"),
    ([[0.0, 0.0], [0.0, 0.0]], 0.5, "path: needs at least 2 distinct points"),
    ([[0.0, 0.0], [1.0, 0.0], [0.0, 0.0]], 0.5,
     "path: a closed spline needs at least 3 distinct points"),
    ([[0.0, 0.0], [1.0, math.inf]], 0.5, "path: points contains NaN or infinite values"),
])
def test_spline_rejects_bad_input(points, step, message):
    with pytest.raises(PathError) as exc:
        spline(points, step_m=step)
    assert str(exc.value) == message


# ---------------------------------------------------------------------------- bell
def test_bell_paper_curvature_peaks():
    # Bibuli et al. 2009, Sec. 5: 0.045 1/m in the mid turn, 0.047 1/m in the side turns.
    p = bell("paper")
    a = p.arrays
    mid = np.abs(a.c[np.argmin(np.abs(a.x - a.x[np.argmax(a.y)]))])
    assert mid == pytest.approx(0.045, rel=1e-3)
    assert -a.c.min() == pytest.approx(0.045, rel=1e-3)  # the mid turn is to port
    assert a.c.max() == pytest.approx(0.047, rel=1e-3)  # the side turns to starboard
    assert p.max_curvature(0.0, p.length) == pytest.approx(0.047, rel=1e-3)


def test_bell_sharp_maximum_curvature_and_same_shape():
    paper, sharp = bell_parameters("paper"), bell_parameters("sharp")
    p = bell("sharp")
    assert np.max(np.abs(p.arrays.c)) == pytest.approx(0.063, rel=1e-3)
    assert sharp.amplitude_m / sharp.sigma_m == pytest.approx(paper.amplitude_m / paper.sigma_m)
    assert sharp.sigma_m / paper.sigma_m == pytest.approx(0.047 / 0.063)


def test_bell_analytic_curvature_matches_the_geometry():
    # Menger curvature of the sampled positions is independent of the analytic formula.
    p = bell("paper", step_m=0.25)
    menger = Path.from_points(np.column_stack([p.arrays.x, p.arrays.y]))
    assert menger.arrays.c.max() == pytest.approx(0.047, rel=1e-3)
    assert -menger.arrays.c.min() == pytest.approx(0.045, rel=1e-3)
    np.testing.assert_allclose(_heading_rate(p),
                               0.5 * (p.arrays.c[1:] + p.arrays.c[:-1]), atol=2e-5)


def test_bell_geometry_lead_in_bump_to_starboard_lead_out():
    prm = bell_parameters("paper")
    assert isinstance(prm, BellParameters)
    p = bell("paper", origin=(10.0, 20.0), heading_rad=math.pi / 2, lead_m=40.0)
    a = p.arrays
    # Base line heading east from (10, 20): starboard is south, so the bump goes to -x.
    assert (a.x[0], a.y[0]) == (10.0, 20.0)
    assert a.x.min() == pytest.approx(10.0 - prm.amplitude_m, rel=1e-9)
    assert a.x[-1] == pytest.approx(10.0, abs=1e-9)
    assert a.y[-1] == pytest.approx(20.0 + 80.0 + 6.0 * prm.sigma_m)
    assert a.psi[0] == pytest.approx(math.pi / 2) and a.psi[-1] == pytest.approx(math.pi / 2)
    lead = a.s < 40.0
    assert np.all(a.c[lead] == 0.0) and np.allclose(a.x[lead], 10.0, rtol=0.0, atol=1e-9)
    # The bump joins the straights with curvature below 1e-9 1/m (g(3) = 1.8e-11).
    assert np.max(np.abs(a.c[a.s <= 40.0])) < 1e-9


def test_bell_rejects_unknown_variant():
    with pytest.raises(PathError) as exc:
        bell("round")
    assert str(exc.value) == "path: bell variant must be one of 'paper', 'sharp', got 'round'"


@pytest.mark.parametrize("kwargs, message", [
    ({"step_m": 0.0}, "path: step must be > 0, got 0"),
    ({"lead_m": -1.0}, "path: lead must be >= 0, got -1"),
    ({"origin": (0.0,)}, "path: origin must be an [x, y] pair, got (0.0,)"),
])
def test_bell_rejects_bad_input(kwargs, message):
    with pytest.raises(PathError) as exc:
        bell(**kwargs)
    assert str(exc.value) == message


def test_bell_without_lead_is_the_bump_alone():
    prm = bell_parameters("paper")
    p = bell(lead_m=0.0)
    assert p.arrays.x[-1] == pytest.approx(6.0 * prm.sigma_m)
