"""Path following on EKF estimates (paper Sec. 3.1, 5: the real boat ran on estimates)."""

import numpy as np

from conftest import run

LINE = {"kind": "line", "points": [[0.0, 0.0], [2000.0, 0.0]]}


def test_follows_a_line_in_a_cross_current_on_estimates():
    r = run(path=LINE, initial={"x": 0.0, "y": -30.0, "psi_deg": 90.0},
            current={"east": 0.3}, navigation={"mode": "ekf"},
            simulation={"duration": 600.0, "seed": 3})
    steady = r.t >= 200.0
    rms_true_y1 = np.sqrt(np.mean(r["y1"][steady] ** 2))
    # the paper's field A_ss on lines is 0.1-0.3 m; we measured about 0.19 m here
    assert rms_true_y1 <= 0.3
    pos_err = np.hypot(r["x_hat"] - r["x"], r["y_hat"] - r["y"])[steady]
    assert np.sqrt(np.mean(pos_err**2)) < 1.0  # measured about 0.36 m with 1 m GPS noise
    # the filter found the current
    assert abs(r["current_e_hat"][-1] - 0.3) < 0.05
    assert abs(r["current_n_hat"][-1]) < 0.05
    # and guidance really ran on estimates: its y1 differs from the true one
    assert np.max(np.abs(r["y1_hat"][steady] - r["y1"][steady])) > 0.05


def test_gps_timeout_slows_down_holds_heading_and_resumes():
    r = run(path=LINE, initial={"x": 0.0, "y": 0.0, "psi_deg": 0.0},
            navigation={"mode": "ekf", "gps_outage": [{"start": 100.0, "end": 160.0}],
                        "gps_timeout_s": 10.0, "degraded_speed": 0.6},
            simulation={"duration": 300.0})
    degraded = r["nav_degraded"] == 1.0
    t_deg = r.t[degraded]
    assert 109.0 < t_deg[0] < 112.0  # 10 s without fix (last fix at t = 99 s)
    assert t_deg[-1] < 161.0  # fixes are back at 160 s
    assert np.all(r["u_ref"][degraded] <= 0.6)
    psi = r["psi"][degraded]
    assert np.max(np.abs(psi - psi[0])) < np.radians(3.0)  # heading held on the compass
    # bounded dead-reckoning error, re-convergence afterwards, path following resumed
    err = np.hypot(r["x_hat"] - r["x"], r["y_hat"] - r["y"])
    assert err.max() < 8.0  # the bound derived in tests/navigation (outage of 30 s: 8.0 m)
    assert np.all(err[r.t > 200.0] < 3.0)
    assert np.max(np.abs(r["y1"][r.t > 250.0])) < 1.0


def test_degraded_stop_action_switches_the_propellers_off():
    r = run(path=LINE, initial={"x": 0.0, "y": 0.0, "psi_deg": 0.0},
            navigation={"mode": "ekf", "gps_outage": [{"start": 50.0, "end": 500.0}],
                        "degraded_action": "stop"},
            simulation={"duration": 120.0})
    degraded = r["nav_degraded"] == 1.0
    assert degraded.any() and np.all(r["n"][degraded] == 0.0)


def test_same_seed_same_result_bit_for_bit():
    kw = {"path": LINE, "initial": {"x": 0.0, "y": -20.0, "psi_deg": 60.0},
          "navigation": {"mode": "ekf", "gps_outlier_prob": 0.05}}
    a = run(**kw, simulation={"duration": 120.0, "seed": 7})
    b = run(**kw, simulation={"duration": 120.0, "seed": 7})
    c = run(**kw, simulation={"duration": 120.0, "seed": 8})
    for name in ("x", "y", "x_hat", "psi_hat", "y1", "delta"):
        assert np.array_equal(a[name], b[name])
    assert not np.array_equal(a["x_hat"], c["x_hat"])


def test_filter_tuning_keys_reach_the_filter():
    kw = {"path": LINE, "navigation": {"mode": "ekf"}, "simulation": {"duration": 60.0}}
    base = run(**kw)
    tuned = run(**{**kw, "navigation": {"mode": "ekf", "filter": {"q_pos": 1e-1}}})
    same = run(**{**kw, "navigation": {"mode": "ekf", "filter": {"q_pos": 1e-3}}})
    assert np.array_equal(base["x_hat"], same["x_hat"])  # the documented default
    assert np.max(np.abs(tuned["x_hat"] - base["x_hat"])) > 0.1
