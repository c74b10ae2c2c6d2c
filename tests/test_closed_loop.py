"""Whole closed loop (guidance + controllers + Charlie dynamics) against analytical truth."""

import math

import numpy as np
import pytest

from conftest import run
from usvgnc.errors import ConfigError

LINE = {"kind": "line", "points": [[0.0, 0.0], [2000.0, 0.0]]}
OFF_LINE = {"x": 0.0, "y": -30.0, "psi_deg": 90.0, "u": 1.0}


def test_straight_line_held_with_zero_error():
    r = run(path=LINE, initial={"x": 0.0, "y": 0.0, "psi_deg": 0.0, "u": 1.0},
            simulation={"duration": 300.0})
    assert np.max(np.abs(r["y1"])) < 1e-6
    assert r.t[-1] == 300.0


@pytest.mark.parametrize(
    ("psi_a_deg", "adaptation"),
    [(30.0, False), (30.0, True), (60.0, False), (60.0, True), (90.0, False)],
)
def test_converges_from_30_m_off_a_line(psi_a_deg, adaptation):
    r = run(path=LINE, initial=OFF_LINE, guidance={"psi_a_deg": psi_a_deg},
            speed={"adaptation": adaptation}, simulation={"duration": 300.0})
    late = r.t >= 150.0
    assert np.max(np.abs(r["y1"][late])) < 0.3
    # and the virtual target keeps the vehicle abreast of it: s1 -> 0
    assert np.max(np.abs(r["s1"][late])) < 0.3


def test_ninety_degrees_with_adaptation_is_recorded_not_hidden():
    # The real boat fell into a limit cycle here (paper Table II). Our model, with no sway
    # and a perfect yaw-rate loop, converges: this test pins that recorded behaviour.
    r = run(path=LINE, initial=OFF_LINE, guidance={"psi_a_deg": 90.0},
            speed={"adaptation": True}, simulation={"duration": 300.0})
    assert np.max(np.abs(r["y1"][r.t >= 150.0])) < 0.3


@pytest.mark.parametrize("sway", [False, True])
def test_steady_on_an_arc_of_radius_30(sway):
    arc = {"kind": "arc", "center": [0.0, 30.0], "radius": 30.0, "start_deg": 270.0,
           "sweep_deg": 1000.0}
    r = run(path=arc, initial={"x": 0.0, "y": 0.0, "psi_deg": 0.0}, vehicle={"sway": sway},
            simulation={"duration": 300.0})
    steady = r.t >= 60.0
    assert np.max(np.abs(r["y1"][steady])) < 0.3
    # yaw rate settles on U / R
    assert math.isclose(np.median(r["r"][steady]), np.median(r["U"][steady]) / 30.0,
                        rel_tol=0.02)


def test_converges_to_a_circle_from_its_centre():
    circle = {"kind": "arc", "center": [0.0, 30.0], "radius": 30.0, "start_deg": 270.0,
              "sweep_deg": 1440.0}
    r = run(path=circle, initial={"x": 0.0, "y": 30.0, "psi_deg": 0.0},
            simulation={"duration": 300.0})
    late = r.t >= 150.0
    radius = np.hypot(r["x"][late], r["y"][late] - 30.0)
    assert np.max(np.abs(radius - 30.0)) < 0.3


def test_speed_reference_within_u_min_and_u_bar_while_following():
    bell = {"kind": "bell", "variant": "sharp"}
    r = run(path=bell, initial={"x": -10.0, "y": -20.0, "psi_deg": 45.0},
            speed={"adaptation": True, "u_bar": 0.9}, mission={"end": "stop"},
            simulation={"duration": 200.0})
    following = r["mode"] == 0
    assert np.all(r["u_ref"][following] >= 0.6 - 1e-12)
    assert np.all(r["u_ref"][following] <= 0.9 + 1e-12)
    assert r["u_ref"][following].min() < 0.85  # adaptation is active on this path


def test_guidance_at_a_lower_rate_than_the_dynamics():
    r = run(path=LINE, initial=OFF_LINE, guidance={"rate_hz": 2.0},
            simulation={"duration": 200.0, "dt": 0.1})
    held = r["r_ref"][1:5]
    assert np.all(held == held[0])  # references held between guidance periods
    assert np.max(np.abs(r["y1"][r.t >= 150.0])) < 0.3


SHORT = {"kind": "line", "points": [[0.0, 0.0], [100.0, 0.0]]}
END_XY = np.array([100.0, 0.0])


def _dist_from_end(r):
    return np.hypot(r["x"] - END_XY[0], r["y"] - END_XY[1])


def test_end_action_stop_coasts_to_rest_near_the_end():
    r = run(path=SHORT, initial={"x": 0.0, "y": 0.0}, mission={"end": "stop"},
            simulation={"duration": 300.0})
    ended = r["mode"] == 2
    assert ended.any()
    assert np.all(r["n"][ended] == 0.0)
    assert r["u"][-1] < 0.05
    # coasting distance of eq. 5 with n = 0 from 1 m/s is below m_u/|k_u| * ln(...) < 25 m
    assert _dist_from_end(r)[ended].max() < 25.0


def test_end_action_circle_stays_within_its_turning_circle():
    r = run(path=SHORT, initial={"x": 0.0, "y": 0.0},
            mission={"end": "circle", "circle_yaw_rate_deg_s": 6.0, "circle_speed": 0.6},
            simulation={"duration": 400.0})
    ended = r["mode"] == 1
    assert ended.sum() > 2000
    # radius 0.6 / 0.105 = 5.7 m; allow the entry transient from 1 m/s
    assert _dist_from_end(r)[ended].max() < 25.0
    assert math.isclose(np.median(r["r"][ended]), math.radians(6.0), rel_tol=0.02)


def test_end_action_reverse_drives_back_and_never_runs_off():
    r = run(path=SHORT, initial={"x": 0.0, "y": 0.0},
            mission={"end": "reverse", "legs": 3, "final": "stop"},
            simulation={"duration": 600.0})
    assert r["leg"].max() == 3
    assert set(np.unique(r["direction"])) == {-1.0, 1.0}
    # never further than a U-turn beyond either end, nor far from the line
    assert r["x"].max() < 100.0 + 25.0 and r["x"].min() > -25.0
    assert np.abs(r["y"]).max() < 25.0
    assert (r["mode"] == 2).any()  # final action after the third leg


def test_end_action_loop_on_a_closed_path_goes_round_without_stopping():
    circle = {"kind": "arc", "center": [0.0, 30.0], "radius": 30.0, "start_deg": 270.0,
              "sweep_deg": 360.0}
    r = run(path=circle, initial={"x": 0.0, "y": 0.0, "psi_deg": 0.0},
            mission={"end": "loop", "legs": 0}, simulation={"duration": 600.0})
    assert np.all(r["mode"] == 0)
    assert r["leg"].max() >= 3  # 600 m at ~0.8-1 m/s over a 188 m loop
    assert np.max(np.abs(r["y1"][r.t > 60])) < 0.3


def test_end_action_loop_on_an_open_path_is_refused():
    # the restart would jump the target back to the start; eq. 9 races it straight back
    with pytest.raises(ConfigError, match=r"mission\.end: end = 'loop' on an open path"):
        run(path=SHORT, initial={"x": 0.0, "y": 0.0}, mission={"end": "loop", "legs": 2},
            simulation={"duration": 500.0})
    # one traversal then the final action never restarts: allowed
    r = run(path=SHORT, initial={"x": 0.0, "y": 0.0}, mission={"end": "loop", "legs": 1},
            simulation={"duration": 200.0})
    assert r["leg"].max() == 1


def test_line_inversion_mission_inverts_after_each_steady_period():
    long_line = {"kind": "line", "points": [[-1500.0, 0.0], [1500.0, 0.0]]}
    r = run(path=long_line, initial={"x": 0.0, "y": -30.0, "psi_deg": 90.0},
            mission={"kind": "line_inversion", "maneuvers": 4, "steady_s": 40.0,
                     "final": "stop"},
            simulation={"duration": 900.0})
    inv = r["inversions"]
    events = np.flatnonzero(np.diff(inv)) + 1
    assert inv.max() == 4 and events.size == 4
    # each inversion is preceded by at least steady_s of steady state, |y1| <= 0.5 m
    for e in events:
        before = slice(e - 399, e + 1)  # row e holds the last pre-inversion errors
        assert np.all(np.abs(r["y1"][before]) <= 0.5)
    # direction flips at each inversion and the vehicle U-turns back onto the line
    assert np.all(r["direction"][events] == -r["direction"][events - 1])
    stopped = np.flatnonzero(r["mode"] == 2)
    assert stopped.size and r.t[stopped[0]] - r.t[events[-1]] >= 40.0


def test_line_inversion_needs_a_line():
    with pytest.raises(ValueError, match=r"line_inversion' needs path\.kind = 'line'"):
        run(path={"kind": "bell"}, mission={"kind": "line_inversion"})


def test_eta_from_the_current_removes_the_tube_of_eta_one():
    # Paper Sec. 3.2: with eta = 1 the system only reaches a tube around the path whose
    # width grows with (eta - 1)(phi' + c_c s'); with the known current (eq. 2) it vanishes.
    arc = {"kind": "arc", "center": [0.0, 30.0], "radius": 30.0, "start_deg": 270.0,
           "sweep_deg": 1800.0}
    rms = {}
    for use_current in (False, True):
        r = run(path=arc, initial={"x": 0.0, "y": 0.0, "psi_deg": 0.0},
                current={"east": 0.3}, guidance={"use_current": use_current},
                speed={"adaptation": False}, simulation={"duration": 400.0})
        steady = r.t > 60.0
        rms[use_current] = np.sqrt(np.mean(r["y1"][steady] ** 2))
    assert rms[True] < 0.01
    assert rms[False] > 5 * rms[True]  # measured 0.10 m against 0.0004 m
