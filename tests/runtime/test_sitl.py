"""``usvgnc sitl``: the simulated boat as an ArduPilot Rover, against real MAVLink clients.

Each test hosts the SITL in-process (a background thread) or as a subprocess on loopback
ports chosen free, and talks to it with pymavlink (a ground station written here, from
the MAVLink protocol), MAVProxy and MAVSDK. Truth comes from outside the SITL: the
references sent, the mission files parsed here, pymap3d for geodesy.
"""

from __future__ import annotations

import json
import math
import os
import signal
import socket
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pymap3d
import pytest

os.environ.setdefault("MAVLINK20", "1")
from mavlink_peers import Gcs, Lines, free_port, mavproxy_exe, wpl_waypoints
from pymavlink import mavutil
from typer.testing import CliRunner

from usvgnc.cli.main import app
from usvgnc.control.contract import plant_control
from usvgnc.runtime.mavlink_common import (
    GUIDED_TIMEOUT_S,
    MODE_AUTO,
    MODE_GUIDED,
    MODE_HOLD,
)
from usvgnc.runtime.sitl import SitlVehicle
from usvgnc.sim.autopilot import DEFAULT_ORIGIN, load_autopilot
from usvgnc.vehicles.plant import plant_actuate, plant_step

mav = mavutil.mavlink
REPO = Path(__file__).resolve().parents[2]
LAT0, LON0 = DEFAULT_ORIGIN


# ---------------------------------------------------------------------------- helpers
@pytest.fixture
def udp_pair():
    """``(sitl_url, gcs)``: the SITL sends to a ground station listening on a free port."""
    port = free_port()
    gcs = Gcs(f"udpin:127.0.0.1:{port}")
    yield f"udpout:127.0.0.1:{port}", gcs
    gcs.close()


def ned(lat_deg, lon_deg):
    n, e, _ = pymap3d.geodetic2ned(lat_deg, lon_deg, 0.0, LAT0, LON0, 0.0)
    return n, e


def waypoint_item(seq, north, east, frame=mav.MAV_FRAME_GLOBAL_RELATIVE_ALT_INT):
    lat, lon, _ = pymap3d.ned2geodetic(north, east, 0.0, LAT0, LON0, 0.0)
    return (seq, frame, mav.MAV_CMD_NAV_WAYPOINT, 0, 1, 0.0, 0.0, 0.0, 0.0,
            round(lat * 1e7), round(lon * 1e7), 0.0)


def _hdg_unwrapped(cdeg):
    return np.unwrap(np.radians(np.asarray(cdeg) / 100.0))


# ---------------------------------------------------------------------------- the kernel
@pytest.mark.parametrize("model", ["charlie", "otter"])
def test_inner_loops_kernel_is_the_plant_loop_and_follows_references(model):
    """One compiled call of N steps equals N plain-Python steps of the same contract
    kernels, and the loops settle on the references."""
    ap = load_autopilot({"vehicle": {"model": model},
                         "path": {"kind": "line", "points": [[0, 0], [100, 0]]},
                         "simulation": {"dt": 0.05}})
    assert ap.initial.veh.u == 0.0  # at rest unless [initial] u says otherwise
    st = ap.inner_loops(ap.initial, 1.0, 0.05, 40)
    veh, iu, ir = ap.initial
    for _ in range(40):
        a, b, iu, ir, _r = plant_control(ap.cp, 1.0, 0.05, veh.u, veh.r, veh, iu, ir, ap.dt)
        veh = plant_actuate(ap.vp, veh, a, b, ap.dt)
        veh = plant_step(ap.vp, veh, 0.0, 0.0, ap.dt)
    assert np.allclose(tuple(st.veh), tuple(veh), rtol=1e-12, atol=1e-12)
    st = ap.inner_loops(st, 1.0, 0.05, round(120 / ap.dt))
    assert st.veh.u == pytest.approx(1.0, abs=0.02)
    assert st.veh.r == pytest.approx(0.05, abs=0.002)


def test_scenario_sets_plant_start_and_origin():
    ap = load_autopilot({"vehicle": {"model": "otter"},
                         "path": {"kind": "line", "points": [[10, 5], [100, 5]]},
                         "initial": {"u": 0.5}, "geo": {"origin": [43.0, 10.0]}})
    assert ap.model == "otter"
    assert (ap.initial.veh.x, ap.initial.veh.y, ap.initial.veh.u) == (10.0, 5.0, 0.5)
    assert ap.origin == (43.0, 10.0)
    assert load_autopilot(None).origin == (44.40, 8.93)


# ---------------------------------------------------------------------------- pymavlink
def test_heartbeat_and_telemetry_rates(udp_pair):
    url, gcs = udp_pair
    with SitlVehicle(None, [url], rate_hz=10.0) as sitl:
        sitl.start()
        hb = gcs.wait("HEARTBEAT")
        got = gcs.collect(2.5)
    assert hb.get_msgbuf()[0] == 0xFD  # MAVLink 2
    assert (hb.get_srcSystem(), hb.get_srcComponent()) == (1, mav.MAV_COMP_ID_AUTOPILOT1)
    assert hb.type == mav.MAV_TYPE_SURFACE_BOAT
    assert hb.autopilot == mav.MAV_AUTOPILOT_ARDUPILOTMEGA
    assert hb.custom_mode == MODE_HOLD
    assert hb.base_mode & mav.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED
    assert not hb.base_mode & mav.MAV_MODE_FLAG_SAFETY_ARMED
    assert hb.system_status == mav.MAV_STATE_STANDBY
    by_type = {}
    for wall, m in got:
        by_type.setdefault(m.get_type(), []).append((wall, m))
    for name in ("GLOBAL_POSITION_INT", "ATTITUDE", "GPS_RAW_INT", "VFR_HUD", "SYS_STATUS"):
        walls = [w for w, _ in by_type.get(name, [])]
        assert len(walls) >= 10, name
        rate_hz = (len(walls) - 1) / (walls[-1] - walls[0])
        assert 8.0 <= rate_hz <= 12.0, (name, rate_hz)
    hb_walls = [w for w, _ in by_type["HEARTBEAT"]]
    assert 1 <= len(hb_walls) <= 4
    gpi = [m for _, m in by_type["GLOBAL_POSITION_INT"]]
    assert all(abs(m.lat / 1e7 - LAT0) < 1e-6 and abs(m.lon / 1e7 - LON0) < 1e-6 for m in gpi)
    boot = [m.time_boot_ms for m in gpi]
    assert np.all(np.diff(boot) > 0)
    gps = by_type["GPS_RAW_INT"][-1][1]
    assert gps.fix_type == mav.GPS_FIX_TYPE_3D_FIX and gps.satellites_visible > 0
    status = by_type["SYS_STATUS"][-1][1]
    for bit in (mav.MAV_SYS_STATUS_SENSOR_3D_GYRO, mav.MAV_SYS_STATUS_SENSOR_3D_MAG,
                mav.MAV_SYS_STATUS_SENSOR_GPS):
        assert status.onboard_control_sensors_present & bit
        assert status.onboard_control_sensors_enabled & bit
        assert status.onboard_control_sensors_health & bit


def test_guided_setpoints_drive_and_turn_then_timeout_stops(udp_pair):
    url, gcs = udp_pair
    speedup = 10.0
    with SitlVehicle(None, [url], speedup=speedup, rate_hz=20.0) as sitl:
        sitl.start()
        gcs.wait("HEARTBEAT")
        assert gcs.command(mav.MAV_CMD_COMPONENT_ARM_DISARM, 1) == mav.MAV_RESULT_ACCEPTED
        gcs.mav.set_mode_send(1, mav.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED, MODE_GUIDED)
        ack = gcs.wait("COMMAND_ACK", cond=lambda m: m.command == mav.MAVLINK_MSG_ID_SET_MODE)
        assert ack.result == mav.MAV_RESULT_ACCEPTED
        hb = gcs.wait("HEARTBEAT", cond=lambda m: m.custom_mode == MODE_GUIDED)
        assert hb.base_mode & mav.MAV_MODE_FLAG_SAFETY_ARMED
        assert hb.system_status == mav.MAV_STATE_ACTIVE
        # 20 simulated seconds of vx = 1 m/s, yaw_rate = +0.05 rad/s (clockwise)
        track = []
        end = time.monotonic() + 20.0 / speedup
        while time.monotonic() < end:
            gcs.setpoint(1.0, 0.05)
            track += [m for _, m in gcs.collect(0.05, ["GLOBAL_POSITION_INT", "ATTITUDE"])]
        t_last = sitl.last_setpoint_t
        driving = sitl.state
        assert sitl.setpoints_accepted > 15 and sitl.setpoints_rejected == 0
        # stop sending: references drop to zero after GUIDED_TIMEOUT_S, the boat coasts
        after = gcs.collect((GUIDED_TIMEOUT_S + 12.0) / speedup, ["VFR_HUD"])
        stopped_t = sitl.t
        u_end = sitl.state.u
    pos = [m for m in track if m.get_type() == "GLOBAL_POSITION_INT"]
    att = [m for m in track if m.get_type() == "ATTITUDE"]
    north, east = ned(pos[-1].lat / 1e7, pos[-1].lon / 1e7)
    assert math.hypot(north, east) > 8.0  # it moved
    assert east > 1.0 and north > 5.0  # heading north, turning to starboard (east)
    assert north == pytest.approx(driving.x, abs=1.0) and east == pytest.approx(driving.y,
                                                                               abs=1.0)
    hdg = _hdg_unwrapped([m.hdg for m in pos])
    assert hdg[-1] - hdg[0] > 0.3  # heading increases: clockwise
    assert att[-1].yawspeed == pytest.approx(0.05, abs=0.01)
    assert np.all(np.diff([m.time_boot_ms for m in pos]) >= 0)
    # the stop came within the timeout (+ one telemetry period) of the last setpoint
    hud = [m for _, m in after]
    throttles = [m.throttle for m in hud]
    assert throttles[0] > 0 and throttles[-1] == 0
    assert stopped_t - t_last > GUIDED_TIMEOUT_S + 10.0
    assert u_end < 0.6 * driving.u
    speeds = [m.groundspeed for m in hud if m.throttle == 0]
    assert np.all(np.diff(speeds) <= 1e-9)


def test_guided_timeout_is_three_seconds(udp_pair):
    """The references go to zero between 3 s and 3 s + a tick after the last setpoint."""
    url, gcs = udp_pair
    with SitlVehicle(None, [url], speedup=5.0) as sitl:
        sitl.start()
        gcs.wait("HEARTBEAT")
        gcs.command(mav.MAV_CMD_COMPONENT_ARM_DISARM, 1)
        gcs.command(mav.MAV_CMD_DO_SET_MODE, mav.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED,
                    MODE_GUIDED)
        gcs.setpoint(0.5, 0.0)  # exact in float32
        deadline = time.monotonic() + 2.0
        while sitl.last_setpoint_t is None and time.monotonic() < deadline:
            time.sleep(0.01)
        t0 = sitl.last_setpoint_t
        samples = []
        while sitl.t < t0 + GUIDED_TIMEOUT_S + 0.5:
            samples.append((sitl.t, sitl.u_ref))
            time.sleep(0.002)
    on = [t for t, u in samples if u == 0.5]
    off = [t for t, u in samples if u == 0.0 and t > t0]
    assert on and off
    assert max(on) <= t0 + GUIDED_TIMEOUT_S + 1e-6
    assert min(off) <= t0 + GUIDED_TIMEOUT_S + 0.1


def test_setpoints_of_another_form_or_outside_guided_are_ignored(udp_pair):
    url, gcs = udp_pair
    with SitlVehicle(None, [url], speedup=5.0) as sitl:
        sitl.start()
        gcs.wait("HEARTBEAT")
        gcs.command(mav.MAV_CMD_COMPONENT_ARM_DISARM, 1)
        for _ in range(5):  # the right form, but in HOLD
            gcs.setpoint(1.0, 0.05)
        gcs.command(mav.MAV_CMD_DO_SET_MODE, mav.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED,
                    MODE_GUIDED)
        for _ in range(20):
            gcs.setpoint(1.0, 0.05, type_mask=0b0000_1111_1111_1000)  # position target
            gcs.setpoint(1.0, 0.05, frame=mav.MAV_FRAME_LOCAL_NED)
            time.sleep(0.02)
        gcs.collect(0.5)
        counts = (sitl.setpoints_accepted, sitl.setpoints_rejected, sitl.setpoints_ignored)
        state = sitl.state
    assert counts == (0, 40, 5)
    assert math.hypot(state.x, state.y) < 0.01 and state.u < 0.01


def test_modes_commands_params_and_autopilot_version(udp_pair):
    url, gcs = udp_pair
    with SitlVehicle(None, [url]) as sitl:
        sitl.start()
        gcs.wait("HEARTBEAT")
        assert gcs.command(mav.MAV_CMD_DO_SET_MODE, 1, 3) == mav.MAV_RESULT_DENIED  # STEERING
        assert gcs.command(mav.MAV_CMD_DO_SET_MODE, 1, MODE_AUTO) == mav.MAV_RESULT_FAILED
        assert gcs.command(mav.MAV_CMD_DO_SET_MODE, 1, 0) == mav.MAV_RESULT_ACCEPTED
        assert gcs.wait("HEARTBEAT", cond=lambda m: m.custom_mode == 0).custom_mode == 0
        assert gcs.command(mav.MAV_CMD_REQUEST_MESSAGE,
                           mav.MAVLINK_MSG_ID_AUTOPILOT_VERSION) == mav.MAV_RESULT_ACCEPTED
        ver = gcs.wait("AUTOPILOT_VERSION")
        assert ver.capabilities & mav.MAV_PROTOCOL_CAPABILITY_MISSION_INT
        assert ver.capabilities & mav.MAV_PROTOCOL_CAPABILITY_MAVLINK2
        assert gcs.command(mav.MAV_CMD_GET_HOME_POSITION) == mav.MAV_RESULT_ACCEPTED
        home = gcs.wait("HOME_POSITION")
        assert abs(home.latitude / 1e7 - LAT0) < 1e-6
        assert gcs.command(31000) == mav.MAV_RESULT_UNSUPPORTED
        # a stream switched off, then set to 2 Hz, per link
        interval = mav.MAV_CMD_SET_MESSAGE_INTERVAL
        assert gcs.command(interval, mav.MAVLINK_MSG_ID_VFR_HUD, -1) == mav.MAV_RESULT_ACCEPTED
        gcs.drain()
        assert not [m for _, m in gcs.collect(0.6, ["VFR_HUD"])]
        gcs.command(interval, mav.MAVLINK_MSG_ID_VFR_HUD, 500_000)
        hud = gcs.collect(1.6, ["VFR_HUD"])
        assert 2 <= len(hud) <= 5  # 2 Hz, not the default 10 Hz
        gcs.mav.param_request_list_send(1, 1)
        params = {}
        end = time.monotonic() + 3
        while time.monotonic() < end:
            m = gcs.conn.recv_match(type="PARAM_VALUE", blocking=True, timeout=0.2)
            if m is not None:
                params[m.param_id] = m
            if params and len(params) == next(iter(params.values())).param_count:
                break
        assert params["FRAME_CLASS"].param_value == 2  # boat
        assert params["SYSID_THISMAV"].param_value == 1
        assert sorted(p.param_index for p in params.values()) == list(range(len(params)))
        gcs.mav.param_set_send(1, 1, b"SIM_TELEM_HZ", 5.0, mav.MAV_PARAM_TYPE_REAL32)
        assert gcs.wait("PARAM_VALUE", cond=lambda m: m.param_id == "SIM_TELEM_HZ"
                        ).param_value == 5.0
        gcs.drain()
        gpi = gcs.collect(1.2, ["GLOBAL_POSITION_INT"])
        assert 4 <= len(gpi) <= 8  # 5 Hz
        gcs.mav.timesync_send(0, 123456789)
        assert gcs.wait("TIMESYNC", cond=lambda m: m.ts1 == 123456789).tc1 > 0
        assert sitl.mode_name == "MANUAL"


def test_mission_upload_download_round_trip_with_a_lost_request(udp_pair):
    url, gcs = udp_pair
    home = waypoint_item(0, 0.0, 0.0, frame=mav.MAV_FRAME_GLOBAL_INT)
    items = [home, waypoint_item(1, 50.0, 0.0),
             (2, mav.MAV_FRAME_MISSION, mav.MAV_CMD_DO_CHANGE_SPEED, 0, 1, 1.0, 0.8, -1.0,
              0.0, 0, 0, 0.0),
             waypoint_item(3, 50.0, 40.0), waypoint_item(4, -20.0, 40.0)]
    with SitlVehicle(None, [url]) as sitl:
        sitl.start()
        gcs.wait("HEARTBEAT")
        t0 = time.monotonic()
        assert gcs.upload(items, skip_first_request_of=2) == mav.MAV_MISSION_ACCEPTED
        assert time.monotonic() - t0 >= 0.4  # item 2 was asked for again
        down = gcs.download()
        down_float = gcs.download(use_int=False)
        stored = sitl.mission
        # a float upload (MISSION_ITEM) stores the same positions to 1e-7 deg
        assert gcs.upload(items[:2], use_int=False) == mav.MAV_MISSION_ACCEPTED
        float_stored = sitl.mission
        gcs.mav.mission_clear_all_send(1, 1, 0)
        assert gcs.wait("MISSION_ACK").type == mav.MAV_MISSION_ACCEPTED
        cleared = gcs.download()
    assert len(down) == len(items)
    assert abs(down[0].x / 1e7 - LAT0) < 1e-6 and abs(down[0].y / 1e7 - LON0) < 1e-6  # home
    for sent, got in zip(items[1:], down[1:], strict=True):
        assert (got.seq, got.frame, got.command, got.x, got.y) == \
            (sent[0], sent[1], sent[2], sent[9], sent[10])
        assert (got.param1, got.param2, got.param3) == pytest.approx(sent[5:8], rel=1e-6)
    float32_deg = 2e-6  # MISSION_ITEM carries float32 degrees: 3.8e-6 deg apart at 44 N
    for got_i, got_f in zip(down, down_float, strict=True):
        assert abs(got_f.x - got_i.x / 1e7) < float32_deg
        assert abs(got_f.y - got_i.y / 1e7) < float32_deg
    assert down[1].current == 1
    assert stored == [(it[9] / 1e7, it[10] / 1e7) for it in items
                      if it[0] > 0 and it[2] == mav.MAV_CMD_NAV_WAYPOINT]
    np.testing.assert_allclose(float_stored, [(items[1][9] / 1e7, items[1][10] / 1e7)],
                               rtol=0, atol=float32_deg)
    assert len(cleared) == 1  # home only


def test_auto_follows_the_uploaded_mission(udp_pair):
    url, gcs = udp_pair
    wps = [(30.0, 0.0), (30.0, 30.0)]
    items = [waypoint_item(0, 0, 0)] + [waypoint_item(i + 1, n, e)
                                        for i, (n, e) in enumerate(wps)]
    radius_m = 3.0  # a 90 deg corner rounded at R passes R (sqrt 2 - 1) from the waypoint
    ap = load_autopilot({"path": {"kind": "polyline", "points": [[0, 0], [10, 0]],
                                  "turn_radius": radius_m},
                         "simulation": {"dt": 0.02}})
    with SitlVehicle(ap, [url], speedup=40.0) as sitl:
        sitl.start()
        gcs.wait("HEARTBEAT")
        assert gcs.upload(items) == mav.MAV_MISSION_ACCEPTED
        gcs.command(mav.MAV_CMD_COMPONENT_ARM_DISARM, 1)
        assert gcs.command(mav.MAV_CMD_DO_SET_MODE, 1, MODE_AUTO) == mav.MAV_RESULT_ACCEPTED
        track, reached = [], []
        end = time.monotonic() + 8.0
        while time.monotonic() < end and "done" not in reached:
            m = gcs.conn.recv_match(type=["MISSION_ITEM_REACHED", "STATUSTEXT"],
                                    blocking=True, timeout=0.01)
            if m is not None:
                reached.append(m.seq if m.get_type() == "MISSION_ITEM_REACHED" else
                               "done" if "Mission Complete" in m.text else m.text)
            track.append((sitl.state.x, sitl.state.y))
    assert reached == [1, 2, "done"]
    xy = np.array(track)
    for n, e in wps:
        lat, lon, _ = pymap3d.ned2geodetic(n, e, 0.0, LAT0, LON0, 0.0)
        wn, we = ned(lat, lon)
        assert np.min(np.hypot(xy[:, 0] - wn, xy[:, 1] - we)) < radius_m * (2**0.5 - 1) + 1.0


def test_tcpin_link_serves_a_client_then_the_next(tmp_path):
    port = free_port(socket.SOCK_STREAM)
    with SitlVehicle(None, [f"tcpin:127.0.0.1:{port}"]) as sitl:
        sitl.start()
        for _ in range(2):
            client = Gcs(f"tcp:127.0.0.1:{port}")
            try:
                hb = client.wait("HEARTBEAT", timeout=4)
                assert hb.type == mav.MAV_TYPE_SURFACE_BOAT
                assert client.command(mav.MAV_CMD_COMPONENT_ARM_DISARM, 1) == 0
            finally:
                client.close()
            time.sleep(0.1)
        assert sitl.armed


def test_udpin_link_answers_the_ground_station_that_calls():
    port = free_port()
    with SitlVehicle(None, [f"udpin:127.0.0.1:{port}"]) as sitl:
        sitl.start()
        gcs = Gcs(f"udpout:127.0.0.1:{port}")
        try:
            gcs.mav.heartbeat_send(mav.MAV_TYPE_GCS, mav.MAV_AUTOPILOT_INVALID, 0, 0, 0)
            assert gcs.wait("HEARTBEAT", timeout=3).type == mav.MAV_TYPE_SURFACE_BOAT
            assert gcs.command(mav.MAV_CMD_COMPONENT_ARM_DISARM, 1) == mav.MAV_RESULT_ACCEPTED
        finally:
            gcs.close()
        assert sitl.armed


def test_navigation_noise_of_the_scenario(udp_pair):
    """With ``mode = "ekf"``: fresh GPS fixes at gps_rate_hz with gps_sigma_m noise, held
    in between; the compass bias shows in the heading."""
    url, gcs = udp_pair
    sc = {"path": {"kind": "line", "points": [[0, 0], [100, 0]]},
          "navigation": {"mode": "ekf", "gps_rate_hz": 1.0, "gps_sigma_m": 2.0,
                         "compass_sigma_deg": 0.0, "compass_bias_deg": 5.0},
          "simulation": {"dt": 0.02, "seed": 3}}
    with SitlVehicle(load_autopilot(sc), [url], speedup=5.0, rate_hz=40.0) as sitl:
        sitl.start()
        gcs.wait("HEARTBEAT")
        got = [m for _, m in gcs.collect(3.5, ["GLOBAL_POSITION_INT"])]
    fixes = []
    for m in got:
        if not fixes or (m.lat, m.lon) != fixes[-1][1:]:
            fixes.append((m.time_boot_ms, m.lat, m.lon))
    fixes = fixes[1:]  # the fix current when listening began: its start is unknown
    gaps_s = np.diff([f[0] for f in fixes]) / 1000.0
    assert 12 <= len(fixes) <= 20
    sample_s = 5.0 / 40.0  # one telemetry period in simulated time
    assert np.all(np.abs(gaps_s - 1.0) <= sample_s + 0.02)
    err = np.array([ned(la / 1e7, lo / 1e7) for _, la, lo in fixes]).ravel()
    assert 1.2 < np.std(err) < 3.0 and abs(np.mean(err)) < 1.0
    assert {m.hdg for m in got} == {500}


# ---------------------------------------------------------------------------- MAVProxy
def test_mavproxy_uploads_and_lists_a_waypoint_file(tmp_path):
    exe = mavproxy_exe()
    wpl = REPO / "examples" / "basin_perimeter.waypoints"
    expected = wpl_waypoints(wpl)
    port = free_port()
    with SitlVehicle(None, [f"udpout:127.0.0.1:{port}"]) as sitl:
        sitl.start()
        proc = subprocess.Popen(
            [sys.executable, exe, f"--master=udpin:127.0.0.1:{port}", "--no-state"],
            stdin=subprocess.PIPE, stdout=subprocess.PIPE, stderr=subprocess.STDOUT,
            text=True, cwd=tmp_path)
        out = Lines(proc.stdout)
        try:
            out.wait_for(r"Detected vehicle 1:1", 20)
            out.wait_for(r"Received 6 parameters", 10)  # FTP refused, then PARAM_VALUEs
            proc.stdin.write(f"wp load {wpl}\n")
            proc.stdin.flush()
            out.wait_for(r"Got MISSION_ACK: TYPE_MISSION: ACCEPTED", 10)
            stored = sitl.mission
            proc.stdin.write("wp list\n")
            proc.stdin.flush()
            out.wait_for(r"Requesting \d+ waypoints", 10)
            for _ in expected:
                out.wait_for(r"^16 3 ", 10)
            proc.stdin.write("arm throttle\nmode GUIDED\n")
            proc.stdin.flush()
            out.wait_for(r"GUIDED>", 10)
            proc.stdin.close()  # end of input: MAVProxy quits (exit 1)
            proc.wait(timeout=20)
        finally:
            if proc.poll() is None:
                proc.kill()
                proc.wait()
            out.join()
            if not proc.stdin.closed:
                proc.stdin.close()
            proc.stdout.close()
        mode, armed = sitl.mode, sitl.armed
    np.testing.assert_allclose(stored, expected, rtol=0, atol=1.1e-7)
    listed = [line.split() for line in out.lines if line.startswith("16 3 ")]
    np.testing.assert_allclose([(float(f[2]), float(f[3])) for f in listed], expected,
                               rtol=0, atol=1.1e-7)
    assert mode == MODE_GUIDED and armed
    assert not [line for line in out.lines if "breach" in line or "Unknown" in line]


# ---------------------------------------------------------------------------- MAVSDK
def _plan_waypoints(file: Path):
    items = json.loads(file.read_text())["mission"]["items"]
    return [(it["params"][4], it["params"][5]) for it in items
            if it.get("type") == "SimpleItem" and it["command"] == mav.MAV_CMD_NAV_WAYPOINT]


def test_mavsdk_reads_telemetry_and_uploads_a_qgc_plan():
    try:
        from mavsdk import ComponentType, Configuration, Mavsdk
        from mavsdk.plugins.action import Action
        from mavsdk.plugins.mission_raw import MissionRaw
        from mavsdk.plugins.param import Param
        from mavsdk.plugins.telemetry import Telemetry
    except ImportError as exc:
        raise AssertionError(f"MAVSDK (pip install 'mavsdk>=4', the native binding with "
                             f"its library inside the wheel) cannot load: {exc}") from None
    plan = REPO / "examples" / "survey_lawnmower.plan"
    port = free_port()
    with SitlVehicle(None, [f"udpout:127.0.0.1:{port}"]) as sitl:
        sitl.start()
        sdk = Mavsdk(Configuration.create_with_component_type(ComponentType.GROUND_STATION))
        plugins = []
        try:
            assert int(sdk.add_any_connection(f"udpin://127.0.0.1:{port}")) == 0
            system = sdk.first_autopilot(10.0)
            assert system is not None, "MAVSDK found no autopilot"
            tel, mission = Telemetry(system), MissionRaw(system)
            param, action = Param(system), Action(system)
            plugins += [tel, mission, param, action]
            deadline = time.monotonic() + 5
            while not (math.isfinite(tel.position().latitude_deg) and tel.health().is_armable
                       ) and time.monotonic() < deadline:
                time.sleep(0.1)
            position, heading, health = tel.position(), tel.heading(), tel.health()
            cruise = param.get_param_float("CRUISE_SPEED")
            action.arm()
            armed = sitl.armed
            data = mission.import_qgroundcontrol_mission(str(plan))
            mission.upload_mission(data.mission_items)
            stored = sitl.mission
            downloaded = mission.download_mission()
        finally:
            for p in plugins:
                p.destroy()
            sdk.destroy()
    assert position.latitude_deg == pytest.approx(LAT0, abs=1e-6)
    assert position.longitude_deg == pytest.approx(LON0, abs=1e-6)
    assert heading.heading_deg == pytest.approx(0.0, abs=0.01)
    assert health.is_global_position_ok and health.is_home_position_ok and health.is_armable
    assert cruise == 1.0 and armed
    expected = _plan_waypoints(plan)
    np.testing.assert_allclose(stored, expected, rtol=0, atol=1.1e-7)
    np.testing.assert_allclose([(i.x / 1e7, i.y / 1e7) for i in downloaded[1:]
                                if i.command == mav.MAV_CMD_NAV_WAYPOINT], expected,
                               rtol=0, atol=1.1e-7)


# ---------------------------------------------------------------------------- CLI
def test_cli_bad_input_is_one_line_exit_2(tmp_path):
    runner = CliRunner()
    bad = tmp_path / "bad.toml"
    bad.write_text('[path]\nkind = "line"\npoints = [[0, 0], [10, 0]]\n[vehicle]\nmodle = 1\n')
    for args, needle in ((["sitl", "--mavlink", "udpin:nohost:x"], "--mavlink udpin:nohost:x"),
                         (["sitl", str(bad)], "vehicle.modle"),
                         (["sitl", str(tmp_path / "none.toml")], "not found"),
                         (["sitl", "--speedup", "-1"], "--speedup")):
        res = runner.invoke(app, args)
        assert res.exit_code == 2, (args, res.output)
        lines = res.output.strip().splitlines()
        assert len(lines) == 1 and lines[0].startswith("error: ") and needle in lines[0]


def test_cli_sitl_serves_then_stops_on_sigterm():
    port = free_port()
    gcs = Gcs(f"udpin:127.0.0.1:{port}")
    proc = subprocess.Popen([sys.executable, "-m", "usvgnc.cli.main", "sitl", "--mavlink",
                             f"udpout:127.0.0.1:{port}", "--speedup", "2"],
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    try:
        hb = gcs.wait("HEARTBEAT", timeout=180)  # a fresh process: may compile cold first
        gpi = gcs.wait("GLOBAL_POSITION_INT")
        proc.send_signal(signal.SIGTERM)
        out, err = proc.communicate(timeout=10)
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.communicate()
        gcs.close()
    assert hb.type == mav.MAV_TYPE_SURFACE_BOAT
    assert abs(gpi.lat / 1e7 - LAT0) < 1e-6
    assert proc.returncode == 0, err
    first = out.strip().splitlines()[0]
    assert f"udpout:127.0.0.1:{port}" in first and "44.400000, 8.930000" in first
    assert "SITL stopped" in err
