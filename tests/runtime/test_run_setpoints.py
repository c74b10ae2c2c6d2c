"""``usvgnc run`` against a pymavlink autopilot: what it sends, when, and when it stops.

The autopilot is :class:`FakeAutopilot` (heartbeats, telemetry of a kinematic boat, modes
on request); the runtime is the real one (:class:`usvgnc.runtime.loop.Runtime` on a real
UDP link). Checked: the setpoint's frame and type mask, its rate, that nothing is sent
outside GUIDED or while disarmed, that an operator taking the mode away stops it at once,
and that stale navigation makes it ask for HOLD within 1 s.
"""

from __future__ import annotations

import threading
import time

import pytest
from fake_autopilot import WAYPOINTS, FakeAutopilot
from mavlink_peers import free_port

from usvgnc.runtime.config import parse_run_config
from usvgnc.runtime.loop import Runtime
from usvgnc.runtime.mavlink_common import MODE_GUIDED, MODE_HOLD, MODE_MANUAL
from usvgnc.runtime.vehicle import MavlinkVehicle

RATE_HZ = 10.0
STARTUP_S = 180.0
"""Time for the run's first periods: with a cold numba cache it compiles its guidance
kernel first (the timed checks start after it)."""
NAV_TIMEOUT_S = 1.0


@pytest.fixture
def session(tmp_path):
    mission = tmp_path / "mission.waypoints"
    mission.write_text(WAYPOINTS)
    port = free_port()
    cfg = parse_run_config({
        "link": {"mavlink": f"udpin:127.0.0.1:{port}", "heartbeat_wait_s": 10},
        "mission": {"file": str(mission), "turn_radius_m": 10.0},
        "runtime": {"rate_hz": RATE_HZ, "nav_timeout_s": NAV_TIMEOUT_S, "duration_s": 30.0,
                    "live": False},
    }, "test.toml")
    vehicle = MavlinkVehicle(cfg.link.mavlink)
    autopilot = FakeAutopilot(port)
    runtime = Runtime(cfg, vehicle, source="test.toml")
    errors = []

    def target():
        try:
            runtime.run()
        except BaseException as exc:  # reported by the test
            errors.append(exc)

    thread = threading.Thread(target=target, daemon=True)
    thread.start()
    yield runtime, autopilot, errors
    runtime._stop_reason = runtime._stop_reason or "test over"
    thread.join(timeout=5.0)
    autopilot.close()
    vehicle.close()
    assert not errors, errors


def _wait_until(cond, timeout_s: float) -> float:
    t0 = time.monotonic()
    while not cond():
        assert time.monotonic() - t0 < timeout_s, "timed out"
        time.sleep(0.01)
    return time.monotonic()


def test_setpoints_only_in_guided_and_armed_at_the_rate_and_hold_on_stale_nav(session):
    runtime, ap, errors = session
    _wait_until(lambda: runtime.guidance is not None and runtime.summary.steps > 3,
                STARTUP_S)
    # disarmed, MANUAL: nothing
    time.sleep(0.6)
    ap.set_state(mode=MODE_HOLD, armed=True)  # armed, but not GUIDED: nothing
    time.sleep(0.6)
    ap.set_state(mode=MODE_GUIDED, armed=False)  # GUIDED, disarmed: nothing
    time.sleep(0.6)
    assert ap.setpoints == []
    t_guided = time.monotonic()
    ap.set_state(mode=MODE_GUIDED, armed=True)
    time.sleep(3.2)
    guided = ap.setpoints_between(t_guided + 0.5, t_guided + 3.0)
    assert guided, "no setpoint in GUIDED"
    assert {s.frame for s in guided} == {8}  # MAV_FRAME_BODY_NED
    assert {s.type_mask for s in guided} == {1479}
    rate = (len(guided) - 1) / (guided[-1].t - guided[0].t)
    assert abs(rate - RATE_HZ) <= 0.1 * RATE_HZ, rate
    assert all(0.0 <= s.vx <= 1.0 and abs(s.yaw_rate) < 0.2 for s in guided)
    assert ap.x > 0.5  # the boat moved along the first leg (north)
    # the operator takes the mode away: nothing from the next period on
    t_manual = time.monotonic()
    ap.set_state(mode=MODE_MANUAL)
    time.sleep(1.0)
    late = ap.setpoints_between(t_manual + 1.5 / RATE_HZ, time.monotonic())
    assert late == []
    in_flight_s = 1.5 / RATE_HZ  # sent before the runtime heard of the change
    assert all(s.mode == MODE_GUIDED and s.armed for s in ap.setpoints
               if not any(0.0 <= s.t - c <= in_flight_s for c in ap.changed_at))
    # GUIDED again: it resumes
    t_back = time.monotonic()
    ap.set_state(mode=MODE_GUIDED)
    _wait_until(lambda: ap.setpoints_between(t_back, time.monotonic()), 2.0)
    # navigation goes stale: HOLD asked for within 1 s of the timeout, then silence
    ap.send_position = False
    t_stale = time.monotonic()
    t_hold = _wait_until(lambda: any(m == MODE_HOLD and t >= t_stale
                                     for t, m in ap.mode_requests), NAV_TIMEOUT_S + 2.0)
    assert t_hold - t_stale <= NAV_TIMEOUT_S + 1.0
    time.sleep(0.5)
    assert ap.setpoints_between(t_stale + NAV_TIMEOUT_S + 2.0 / RATE_HZ,
                                time.monotonic()) == []
    assert any(kind == "failsafe" for _t, kind, _d in runtime.summary.events)
    assert not errors


def test_a_lost_link_stops_the_targets_and_asks_for_hold_within_a_second(session):
    runtime, ap, errors = session
    _wait_until(lambda: runtime.guidance is not None and runtime.summary.steps > 3,
                STARTUP_S)
    ap.set_state(mode=MODE_GUIDED, armed=True)
    _wait_until(lambda: len(ap.setpoints) > 5, 5.0)
    ap.obey_mode_requests = False  # the HOLD requests will not reach it
    ap.send_heartbeat = False  # the autopilot falls silent (telemetry still flows)
    t_silent = time.monotonic()
    timeout_s = runtime.cfg.link.link_timeout_s
    t_hold = _wait_until(lambda: any(m == MODE_HOLD and t >= t_silent
                                     for t, m in ap.mode_requests), timeout_s + 3.0)
    assert t_hold - t_silent <= timeout_s + 0.5 + 1.0  # last heartbeat up to 0.5 s earlier
    assert ap.setpoints_between(t_silent + timeout_s + 2.0 / RATE_HZ, time.monotonic()) == []
    assert any(kind == "failsafe" and "link lost" in d
               for _t, kind, d in runtime.summary.events)
    # the link comes back with the vehicle still in GUIDED: no targets, HOLD asked again,
    # until an operator has taken it out of GUIDED and selected GUIDED again
    ap.send_heartbeat = True
    t_back = time.monotonic()
    time.sleep(1.5)
    assert ap.setpoints_between(t_back, time.monotonic()) == []
    assert any(m == MODE_HOLD and t >= t_back for t, m in ap.mode_requests)
    ap.set_state(mode=MODE_MANUAL)
    time.sleep(0.3)
    t_guided = time.monotonic()
    ap.set_state(mode=MODE_GUIDED)
    _wait_until(lambda: ap.setpoints_between(t_guided, time.monotonic()), 2.0)
    assert not errors


def test_ctrl_c_asks_for_hold_and_closes_the_log(tmp_path):
    """``usvgnc run`` as a process: SIGINT while commanding -> HOLD requested, the MCAP
    log finished (footer written), exit 130 with one line."""
    import signal
    import subprocess
    import sys

    from usvgnc.runtime.log import read_log

    (tmp_path / "mission.waypoints").write_text(WAYPOINTS)
    port = free_port()
    config = tmp_path / "run.toml"
    config.write_text(f'[link]\nmavlink = "udpin:127.0.0.1:{port}"\n'
                      '[mission]\nfile = "mission.waypoints"\n'
                      '[runtime]\nlive = false\n[log]\nmcap = "run.mcap"\n')
    ap = FakeAutopilot(port)
    ap.set_state(mode=MODE_GUIDED, armed=True)
    proc = subprocess.Popen([sys.executable, "-m", "usvgnc.cli.main", "run", str(config)],
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    try:
        _wait_until(lambda: len(ap.setpoints) >= 10, 60.0)
        t_int = time.monotonic()
        proc.send_signal(signal.SIGINT)
        _out, err = proc.communicate(timeout=15)
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.communicate()
        ap.close()
    assert proc.returncode == 130
    assert err.strip().splitlines()[-1] == (
        "error: interrupted: asked the vehicle for HOLD, log closed")
    assert any(m == MODE_HOLD and t >= t_int for t, m in ap.mode_requests)
    log = read_log(tmp_path / "run.mcap")
    assert log.complete and not log.problems()
    details = [e["detail"] for e in log.messages["/event"]]
    assert "asked for HOLD on exit" in details
    assert any("interrupted" in d for d in details)
