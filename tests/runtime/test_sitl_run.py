"""``usvgnc sitl`` + ``usvgnc run`` as separate processes on loopback, with an operator's
ground station (pymavlink, MAVProxy) beside them: the whole chain a boat would run.

- A 4-waypoint mission from a .waypoints file is followed to its end (the run stops and
  asks for HOLD), and the metrics of its MCAP log say the cross-track error after
  convergence stayed under 2 m.
- MAVProxy uploads a WPL mission with ``wp load``; ``usvgnc run`` with ``source =
  "vehicle"`` downloads and follows it; ``kill -9`` of the run mid-mission leaves a log
  that opens and lacks at most the last second.

The boat runs 8x faster than the wall clock (``--speedup 8``, the runtime's ``time_scale``
8, guidance and telemetry at 80 Hz of wall clock: 10 Hz of boat time) so that two minutes
of mission take about 15 s.
"""

from __future__ import annotations

import math
import os
import signal
import subprocess
import sys
import time

import pytest
from mavlink_peers import Gcs, Lines, free_port, mav, mavproxy_exe

from usvgnc.runtime.log import read_log
from usvgnc.runtime.mavlink_common import MODE_HOLD
from usvgnc.runtime.replay import replay_log

SPEEDUP = 8
ORIGIN = (44.40, 8.93)
_M_PER_DEG_LAT = 111_132.0  # near 44 deg N: enough to place waypoints 40 m apart
_M_PER_DEG_LON = 111_132.0 * math.cos(math.radians(ORIGIN[0]))


def _latlon(north_m: float, east_m: float) -> tuple[float, float]:
    return ORIGIN[0] + north_m / _M_PER_DEG_LAT, ORIGIN[1] + east_m / _M_PER_DEG_LON


def _wpl(points_ne) -> str:
    rows = ["QGC WPL 110"]
    home = _latlon(0.0, 0.0)
    rows.append(f"0\t1\t0\t16\t0\t0\t0\t0\t{home[0]:.8f}\t{home[1]:.8f}\t0\t1")
    for i, (n, e) in enumerate(points_ne, start=1):
        lat, lon = _latlon(n, e)
        rows.append(f"{i}\t0\t3\t16\t0\t0\t0\t0\t{lat:.8f}\t{lon:.8f}\t0\t1")
    return "\n".join(rows) + "\n"


MISSION = [(5.0, 0.0), (45.0, 0.0), (45.0, 40.0), (5.0, 40.0)]
"""Four waypoints (north, east in m): a leg north, one east, one south."""

SCENARIO = f"""
[vehicle]
model = "charlie"
[initial]
x = 0.0
y = -3.0
psi_deg = 0.0
u = 0.0
[path]
kind = "line"
points = [[0.0, 0.0], [50.0, 0.0]]
[geo]
origin = [{ORIGIN[0]}, {ORIGIN[1]}]
[simulation]
dt = 0.02
"""


def _run_config(mavlink_url: str, mission: str) -> str:
    return f"""
[link]
mavlink = "{mavlink_url}"
heartbeat_wait_s = 30.0
[mission]
{mission}
turn_radius_m = 10.0
end = "stop"
[geo]
origin = [{ORIGIN[0]}, {ORIGIN[1]}]
[runtime]
rate_hz = {10.0 * SPEEDUP}
time_scale = {SPEEDUP}
take_control = true
live = false
[log]
mcap = "run.mcap"
"""


def _start_sitl(tmp_path, *urls):
    scenario = tmp_path / "boat.toml"
    scenario.write_text(SCENARIO)
    args = [sys.executable, "-m", "usvgnc.cli.main", "sitl", str(scenario),
            "--speedup", str(SPEEDUP), "--rate-hz", str(10 * SPEEDUP)]
    for url in urls:
        args += ["--mavlink", url]
    return subprocess.Popen(args, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE,
                            text=True)


def _start_run(config):
    return subprocess.Popen([sys.executable, "-m", "usvgnc.cli.main", "run", str(config)],
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)


def _stop(proc, sig=signal.SIGTERM):
    if proc.poll() is None:
        proc.send_signal(sig)
        try:
            proc.communicate(timeout=15)
        except subprocess.TimeoutExpired:
            proc.kill()
            proc.communicate()
    else:
        proc.communicate()


def _arm(gcs: Gcs) -> None:
    gcs.wait("HEARTBEAT", timeout=60)
    assert gcs.command(mav.MAV_CMD_COMPONENT_ARM_DISARM, 1) == mav.MAV_RESULT_ACCEPTED


@pytest.mark.slow
def test_a_waypoint_mission_is_followed_to_its_end_with_metrics_from_the_log(tmp_path):
    (tmp_path / "mission.waypoints").write_text(_wpl(MISSION))
    p_run, p_gcs = free_port(), free_port()
    config = tmp_path / "run.toml"
    config.write_text(_run_config(f"udpin:127.0.0.1:{p_run}", 'file = "mission.waypoints"'))
    sitl = _start_sitl(tmp_path, f"udpout:127.0.0.1:{p_run}", f"udpout:127.0.0.1:{p_gcs}")
    gcs = Gcs(f"udpin:127.0.0.1:{p_gcs}")
    run = None
    try:
        _arm(gcs)
        run = _start_run(config)
        out, err = run.communicate(timeout=120)
        assert run.returncode == 0, err
        assert "Run ended: mission complete" in out
        hb = gcs.wait("HEARTBEAT", timeout=5, cond=lambda m: m.custom_mode == MODE_HOLD)
        assert hb.custom_mode == MODE_HOLD  # the run asked for HOLD at the path end
    finally:
        if run is not None and run.poll() is None:
            run.kill()
            run.communicate()
        _stop(sitl)
        gcs.close()
    replay = replay_log(tmp_path / "run.mcap")
    m = replay.metrics
    assert replay.log.complete
    assert m["t_converged_s"] is not None
    assert m["max_abs_y1_after_convergence_m"] < 2.0
    assert m["distance_along_path_m"] > 0.95 * replay.path.length
    events = [e["detail"] for e in replay.log.messages["/event"]]
    assert any("path end" in d for d in events)
    assert any("commanding" in d for d in events)


@pytest.mark.slow
def test_mavproxy_uploads_the_mission_run_follows_it_and_survives_kill_9(tmp_path):
    wpl = tmp_path / "mission.waypoints"
    wpl.write_text(_wpl(MISSION))
    p_run, p_mp = free_port(), free_port()
    config = tmp_path / "run.toml"
    config.write_text(_run_config(f"udpin:127.0.0.1:{p_run}", 'source = "vehicle"'))
    sitl = _start_sitl(tmp_path, f"udpout:127.0.0.1:{p_run}", f"udpout:127.0.0.1:{p_mp}")
    mavproxy = subprocess.Popen(
        [sys.executable, mavproxy_exe(), f"--master=udpin:127.0.0.1:{p_mp}", "--no-state"],
        stdin=subprocess.PIPE, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True,
        cwd=tmp_path)
    lines = Lines(mavproxy.stdout)
    run = None
    try:
        lines.wait_for(r"Detected vehicle 1:1", 60)
        mavproxy.stdin.write(f"wp load {wpl}\n")
        mavproxy.stdin.flush()
        lines.wait_for(r"Got MISSION_ACK: TYPE_MISSION: ACCEPTED", 20)
        mavproxy.stdin.write("wp list\n")
        mavproxy.stdin.flush()
        for _ in MISSION:
            lines.wait_for(r"^16 3 ", 10)
        mavproxy.stdin.write("arm throttle\n")
        mavproxy.stdin.flush()
        lines.wait_for(r"ARMED", 10)
        run = _start_run(config)
        lines.wait_for(r"GUIDED>", 60)  # the run took control (take_control = true)
        deadline = time.monotonic() + 60
        log_file = tmp_path / "run.mcap"
        while True:  # let it follow the first leg and a half (~ 60 m of boat time)
            assert time.monotonic() < deadline and run.poll() is None, run.poll()
            if log_file.exists():
                gui = read_log(log_file).messages.get("/guidance", [])
                if gui and gui[-1]["s"] > 60.0:
                    break
            time.sleep(0.5)
        t_kill = time.time()
        os.kill(run.pid, signal.SIGKILL)
        run.communicate(timeout=10)
    finally:
        if run is not None and run.poll() is None:
            run.kill()
            run.communicate()
        mavproxy.stdin.close()
        try:
            mavproxy.wait(timeout=15)
        except subprocess.TimeoutExpired:
            mavproxy.kill()
            mavproxy.wait()
        lines.join()
        mavproxy.stdout.close()
        _stop(sitl)
    assert run.returncode == -signal.SIGKILL
    log = read_log(log_file)
    assert not log.complete  # no footer: it was killed
    assert log.damaged_records == 0
    newest_s = max(max(ns) for ns in log.log_time_ns.values() if ns) * 1e-9
    assert t_kill - newest_s <= 1.0, f"the log lost {t_kill - newest_s:.2f} s"
    events = [e["detail"] for e in log.messages["/event"]]
    assert any(f"downloaded {len(MISSION)} waypoints" in d for d in events), events
    gui = log.messages["/guidance"]
    late = [g for g in gui if g["s"] > 30.0]  # past the first corner's approach
    assert late and max(abs(g["y1"]) for g in late) < 2.0
    commands = log.messages["/command"]
    assert {c["reason"] for c in commands if c["sent"]} == {"guided"}
    assert max(c["t"] for c in commands) > 40.0
