"""Replay of MCAP logs (runtime/replay.py, ``usvgnc replay``, ``simulate --mcap``)."""

import json
import math

import numpy as np
import pandas as pd
import pytest
from typer.testing import CliRunner

import usvgnc
from conftest import LINE_APPROACH_TOML
from usvgnc.cli.main import app
from usvgnc.errors import ConfigError
from usvgnc.metrics.basic import METRIC_KEYS, run_metrics
from usvgnc.paths.core import Path
from usvgnc.runtime import topics
from usvgnc.runtime.log import LogWriter, path_message, read_log
from usvgnc.runtime.replay import replay_log, replay_to_dir

LINE = {"path": {"kind": "line", "points": [[0.0, 0.0], [400.0, 0.0]]},
        "initial": {"x": 0.0, "y": -30.0, "psi_deg": 90.0},
        "simulation": {"duration": 60.0}}
"""conftest's LINE_APPROACH_TOML as a dict."""
SHARED = ("t", "x", "y", "psi", "u", "v", "r", "U", "chi", "s", "s1", "y1", "beta", "phi",
          "u_ref", "r_ref", "n", "delta", "x_hat", "y_hat", "psi_hat", "u_hat", "r_hat",
          "current_n_hat", "current_e_hat", "s_dot", "c_c", "psi_f", "mode", "leg",
          "direction", "s1_hat", "y1_hat", "gps_age_s", "nav_degraded")


def invoke(*args):
    return CliRunner().invoke(app, [str(a) for a in args])


def test_simulate_mcap_then_replay_gives_the_metrics_of_simulate(tmp_path):
    """Guidance at the simulation rate (10 Hz, dt 0.1 s), ideal navigation: every row is
    a guidance step and what the vehicle knew is the truth, so the metrics are equal."""
    scenario = tmp_path / "line.toml"
    scenario.write_text(LINE_APPROACH_TOML)
    log = tmp_path / "logs" / "line.mcap"
    res = invoke("simulate", scenario, "--out", tmp_path / "sim", "--mcap", log)
    assert res.exit_code == 0, res.output
    res = invoke("replay", log, "--out", tmp_path / "rep")
    assert res.exit_code == 0, res.output
    sim = json.loads((tmp_path / "sim" / "metrics.json").read_text())
    rep = json.loads((tmp_path / "rep" / "metrics.json").read_text())
    assert set(rep) == set(sim) | {"runtime"}
    for key in METRIC_KEYS:
        if sim[key] is None:
            assert rep[key] is None, key
        else:
            assert rep[key] == pytest.approx(sim[key], rel=1e-12, abs=1e-12), key
    runtime = rep["runtime"]
    assert runtime["source"] == "simulate" and runtime["log"]["complete"]
    assert runtime["log"]["messages"]["/guidance"] == 601
    assert runtime["timing"]["deadline_misses"] == 0
    assert runtime["events"][-1]["kind"] == "end"
    a = pd.read_csv(tmp_path / "sim" / "trajectory.csv")
    b = pd.read_csv(tmp_path / "rep" / "trajectory.csv")
    assert list(b.columns) == list(SHARED)
    for name in SHARED:
        np.testing.assert_allclose(b[name], a[name], rtol=1e-8, atol=1e-12, err_msg=name)
    units = json.loads((tmp_path / "rep" / "columns.json").read_text())
    assert units["y1"]["unit"] == "m" and list(units) == list(SHARED)
    assert (tmp_path / "rep" / "plot.png").read_bytes()[:4] == b"\x89PNG"
    data = read_log(log)
    assert "# scenario" in data["/meta"][0]["config"]
    assert 'kind = "line"' in data["/meta"][0]["config"]


def test_guidance_slower_than_the_simulation_replays_the_guidance_steps(tmp_path):
    """At 5 Hz with dt 0.1 s the log has every other row: the replayed trajectory is
    those rows and its metrics are the metrics of those rows (simulate's use every row:
    they differ by the sampling, e.g. distance_along_path by one row at the end)."""
    run = usvgnc.simulate(LINE, guidance={"rate_hz": 5.0},
                          geo={"origin": [44.4, 8.93]})
    file = run.save_mcap(tmp_path / "a.mcap", start_unix_s=1.7e9)
    rep = replay_log(file)
    rows = run.trajectory.iloc[::2].reset_index(drop=True)
    assert len(rep.trajectory) == len(rows) == 301
    for name in (*SHARED, "lat_deg", "lon_deg"):
        np.testing.assert_allclose(rep.trajectory[name], rows[name], rtol=1e-12,
                                   atol=1e-12, err_msg=name)
    expected = run_metrics({name: rows[name].to_numpy() for name in rows.columns})
    assert {k: v for k, v in rep.metrics.items() if k != "runtime"} == expected
    # the last guidance step counts for two rows (0.2 s) in the replay, one in simulate
    extra = rep.metrics["distance_along_path_m"] - run.metrics["distance_along_path_m"]
    assert extra == pytest.approx(abs(rows["s_dot"].iloc[-1]) * 0.1, rel=1e-9)
    assert abs(rep.metrics["t_converged_s"] - run.metrics["t_converged_s"]) <= 0.2
    nav = read_log(file)["/navigation"]
    assert nav[10]["lat_deg"] == pytest.approx(rows["lat_deg"][10], abs=1e-12)
    assert read_log(file).log_time_ns["/navigation"][10] == round((1.7e9 + 2.0) * 1e9)


def test_replay_metrics_are_those_of_the_navigation_solution(tmp_path):
    """With the EKF the log's navigation is the estimate: the trajectory keeps the true
    state (from /vehicle) and the estimate, the metrics use the estimate."""
    run = usvgnc.simulate(LINE, navigation={"mode": "ekf"}, simulation={"duration": 30.0})
    rep = replay_log(run.save_mcap(tmp_path / "ekf.mcap"))
    tr = run.trajectory
    for name in ("x", "y", "psi", "u", "y1", "s1", "x_hat", "y_hat", "u_hat", "y1_hat"):
        np.testing.assert_allclose(rep.trajectory[name], tr[name], rtol=1e-9, atol=1e-9,
                                   err_msg=name)
    assert not np.allclose(tr["x"], tr["x_hat"])
    following = tr["mode"] == 0
    assert rep.metrics["max_abs_y1_m"] == pytest.approx(tr["y1_hat"][following].abs().max())
    steps = np.hypot(np.diff(tr["x_hat"]), np.diff(tr["y_hat"])).sum()
    assert rep.metrics["distance_over_ground_m"] == pytest.approx(steps)


def _boat_log(file, *, jitter=True):
    """A log as ``usvgnc run`` would write it: no /vehicle, a path replaced at t = 20 s,
    commands not always sent, events, loop timing with latencies; 10 Hz for 40 s.
    Returns the latencies logged."""
    rng = np.random.default_rng(3)
    first = Path.from_points([[0.0, 0.0], [100.0, 0.0]])
    second = Path.from_points([[20.0, 0.0], [20.0, 100.0]])
    latencies = []
    with LogWriter(file, flush_s=0.5) as log:
        log.write("/meta", {"t": 0.0, "version": usvgnc.__version__, "source": "run",
                            "law": "lapierre", "plant": "charlie", "rate_hz": 10.0,
                            "origin_lat_deg": 44.4, "origin_lon_deg": 8.93,
                            "start_unix_s": 1.7e9,
                            "config": "[runtime]\nnav_timeout_s = 1.5\n"})
        log.write("/path", path_message(first, 0.0))
        log.write("/event", {"t": 0.0, "kind": "mode", "detail": "GUIDED"})
        for k in range(400):
            t = 0.1 * k + (rng.uniform(0.0, 0.004) if jitter and k else 0.0)
            if k == 200:
                log.write("/path", path_message(second, t))
                log.write("/event", {"t": t, "kind": "path", "detail": "replaced"})
            x, y = 0.1 * k, -5.0 + 0.01 * k
            fix_age = 2.0 if 300 <= k < 310 else 0.1
            log.write("/navigation", {"t": t, "x": x, "y": y, "psi": 0.1, "u": 1.0, "r": 0.0,
                                      "vx": 1.0, "vy": 0.1, "current_n": 0.0,
                                      "current_e": 0.0, "lat_deg": None, "lon_deg": None,
                                      "fix_age_s": fix_age, "source": "mavlink"})
            log.write("/guidance", {"t": t, "s": x, "s_dot": 1.0, "s1": 0.0, "y1": y,
                                    "beta": 0.1, "phi": 0.2, "c_c": 0.0, "psi_f": 0.0,
                                    "x_p": x, "y_p": 0.0, "u_ref": 1.0, "r_ref": 0.0,
                                    "mode": 0, "leg": 1, "direction": 1})
            sent = not 300 <= k < 310
            log.write("/command", {"t": t, "vx": 1.0, "yaw_rate": 0.0, "sent": sent,
                                   "reason": "guided" if sent else "stale navigation"})
            latency = float(rng.uniform(0.001, 0.003)) if k != 123 else 0.15
            latencies.append(latency)
            log.write("/timing", {"t": t, "latency_s": latency, "period_s": 0.1,
                                  "missed": int(k >= 123), "p50_s": 0.002, "p99_s": 0.003})
            if k % 10 == 9:
                log.flush()   # a chunk per second, as the flush thread does in real time
    return latencies


def test_a_boat_log_replays_with_its_runtime_summary(tmp_path):
    file = tmp_path / "boat.mcap"
    latencies = _boat_log(file)
    rep = replay_to_dir(file, tmp_path / "out")
    tr = rep.trajectory
    assert len(tr) == 400
    np.testing.assert_array_equal(tr["x"], tr["x_hat"])
    assert tr["v"].isna().all() and tr["delta"].isna().all()
    np.testing.assert_allclose(tr["U"], math.hypot(1.0, 0.1))
    assert "lat_deg" in tr.columns
    m = rep.metrics
    assert m["max_abs_y1_m"] == pytest.approx(5.0)
    assert m["legs_started"] == 1
    # distance along path: sum |s'| over the steps at the nominal period, not the jittered
    # first step
    assert m["distance_along_path_m"] == pytest.approx(400 * 0.1)
    assert m["nav_degraded_s"] == pytest.approx(1.0)   # fix age 2 s > 1.5 s for 10 steps
    assert m["nav_degraded_first_s"] == pytest.approx(30.0, abs=0.005)
    r = m["runtime"]
    assert r["source"] == "run" and r["origin"] == [44.4, 8.93]
    assert r["timing"]["latency_p50_s"] == pytest.approx(np.percentile(latencies, 50))
    assert r["timing"]["latency_p99_s"] == pytest.approx(np.percentile(latencies, 99))
    assert r["timing"]["latency_max_s"] == 0.15 and r["timing"]["deadline_misses"] == 1
    assert r["commands"] == {"sent": 390, "not_sent": 10,
                             "reasons": {"guided": 390, "stale navigation": 10}}
    assert [e["kind"] for e in r["events"]] == ["mode", "path"]
    assert [p["steps"] for p in r["paths"]] == [200, 200]
    assert r["paths"][1]["t_s"] == pytest.approx(20.0, abs=0.005)
    assert r["paths"][1]["metrics"]["max_abs_y1_m"] == pytest.approx(3.0, abs=0.01)
    assert rep.path.length == pytest.approx(100.0)
    assert rep.path.arrays.x[0] == 20.0   # the last path draws the figure
    written = json.loads((tmp_path / "out" / "metrics.json").read_text())
    assert written["runtime"]["timing"] == r["timing"]
    assert (tmp_path / "out" / "plot.png").is_file()


def test_a_log_cut_short_by_a_crash_replays_what_it_has(tmp_path):
    file = tmp_path / "boat.mcap"
    _boat_log(file, jitter=False)
    data = file.read_bytes()
    cut = tmp_path / "cut.mcap"
    cut.write_bytes(data[:len(data) * 2 // 3])
    rep = replay_log(cut)
    log = rep.metrics["runtime"]["log"]
    assert not log["complete"] and log["problems"]
    n = len(rep.trajectory)
    assert 100 < n < 400
    np.testing.assert_allclose(rep.trajectory["t"], 0.1 * np.arange(n), atol=1e-12)


def test_replay_cli_refuses_what_is_no_run_log(tmp_path):
    text = tmp_path / "notes.mcap"
    text.write_text("not a log\n")
    for args, match in [
        ((text, "--out", tmp_path / "o"), "not an MCAP file"),
        ((tmp_path / "missing.mcap", "--out", tmp_path / "o"), "no such file"),
        ((text,), "--out: missing required option"),
    ]:
        res = invoke("replay", *args)
        assert res.exit_code == 2, res.output
        lines = res.output.strip().splitlines()
        assert len(lines) == 1 and lines[0].startswith("error: ") and match in lines[0]
    events_only = tmp_path / "events.mcap"
    with LogWriter(events_only) as log:
        log.write("/event", {"t": 0.0, "kind": "link", "detail": "up"})
    res = invoke("replay", events_only, "--out", tmp_path / "o")
    assert res.exit_code == 2 and "no /path message" in res.output
    assert not (tmp_path / "o").exists()
    with pytest.raises(ConfigError, match="no /path message"):
        replay_log(events_only)


def test_simulate_mcap_refuses_a_directory_before_simulating(tmp_path):
    scenario = tmp_path / "line.toml"
    scenario.write_text(LINE_APPROACH_TOML)
    res = invoke("simulate", scenario, "--out", tmp_path / "sim", "--mcap", tmp_path)
    assert res.exit_code == 2
    assert res.output.strip().splitlines() == [f"error: {tmp_path}: --mcap is a directory, "
                                               "not a file"]
    assert not (tmp_path / "sim").exists()


def test_every_topic_of_a_simulated_log_matches_the_contract(tmp_path):
    run = usvgnc.simulate(LINE, simulation={"duration": 5.0})
    file = run.save_mcap(tmp_path / "a.mcap")
    data = read_log(file)
    assert data.complete and not data.problems()
    for topic in topics.TOPICS:
        assert data[topic], topic
    assert data["/path"][0]["x"] == run.path.arrays.x.tolist()
    cmd = data["/command"][3]
    assert cmd["sent"] and cmd["vx"] == run.trajectory["u_ref"][3]
    assert data["/vehicle"][3]["delta"] == run.trajectory["delta"][3]
