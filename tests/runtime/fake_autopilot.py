"""A pymavlink autopilot for the runtime's tests: heartbeats, telemetry from a kinematic
boat, modes on request, and a record of every setpoint and mode request it receives."""

from __future__ import annotations

import math
import os
import threading
import time
from dataclasses import dataclass

os.environ.setdefault("MAVLINK20", "1")
from pymavlink import mavutil

from usvgnc.geo.geodesy import ned_to_geodetic

M = mavutil.mavlink

WAYPOINTS = """QGC WPL 110
0\t1\t0\t16\t0\t0\t0\t0\t44.400000\t8.930000\t0\t1
1\t0\t3\t16\t0\t0\t0\t0\t44.400000\t8.930000\t0\t1
2\t0\t3\t16\t0\t0\t0\t0\t44.401000\t8.930000\t0\t1
3\t0\t3\t16\t0\t0\t0\t0\t44.401000\t8.931500\t0\t1
"""
"""A QGC WPL 110 mission: home, then three waypoints (a leg north, a leg east)."""


@dataclass
class Setpoint:
    t: float
    frame: int
    type_mask: int
    vx: float
    yaw_rate: float
    mode: int
    armed: bool


class FakeAutopilot:
    """An ArduPilot-Rover-like peer on ``udpout:127.0.0.1:port`` (the runtime listens).

    The boat is kinematic: heading rate = the last yaw-rate target, speed = the last vx
    target, held for 3 s as Rover does in GUIDED, zero otherwise.
    """

    def __init__(self, port: int, origin=(44.40, 8.93), telemetry_hz: float = 10.0,
                 psi0: float = 0.0) -> None:
        self.conn = mavutil.mavlink_connection(f"udpout:127.0.0.1:{port}", source_system=1,
                                               source_component=1)
        self.origin = origin
        self.telemetry_hz = telemetry_hz
        self.mode = 0
        self.armed = False
        self.send_position = True
        self.obey_mode_requests = True
        self.send_heartbeat = True
        self.x = self.y = 0.0
        self.psi = psi0
        self.setpoints: list[Setpoint] = []
        self.mode_requests: list[tuple[float, int]] = []
        self.changed_at: list[float] = []
        self._heartbeat_now = False
        self._vx = self._r = self._speed = 0.0
        self._last_target = -math.inf
        self._lock = threading.Lock()
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._loop, daemon=True)
        self._thread.start()

    def set_state(self, mode: int | None = None, armed: bool | None = None) -> None:
        with self._lock:
            if mode is not None:
                self.mode = mode
            if armed is not None:
                self.armed = armed
            self.changed_at.append(time.monotonic())
            self._heartbeat_now = True

    def _loop(self) -> None:
        dt = 0.02
        next_tel = next_hb = time.monotonic()
        last = time.monotonic()
        while not self._stop.is_set():
            while True:
                msg = self.conn.recv_match(blocking=False)
                if msg is None:
                    break
                self._handle(msg)
            now = time.monotonic()
            self._move(now - last, now)
            last = now
            if self.send_heartbeat and (now >= next_hb or self._heartbeat_now):
                next_hb = now + 0.5
                self._heartbeat_now = False
                base = M.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED | \
                    (M.MAV_MODE_FLAG_SAFETY_ARMED if self.armed else 0)
                self.conn.mav.heartbeat_send(M.MAV_TYPE_SURFACE_BOAT,
                                             M.MAV_AUTOPILOT_ARDUPILOTMEGA, base, self.mode,
                                             M.MAV_STATE_ACTIVE)
            if self.send_position and now >= next_tel:
                next_tel = now + 1.0 / self.telemetry_hz
                self._telemetry(now)
            time.sleep(dt)

    def _handle(self, msg) -> None:
        kind = msg.get_type()
        now = time.monotonic()
        with self._lock:
            if kind == "SET_POSITION_TARGET_LOCAL_NED":
                self.setpoints.append(Setpoint(now, msg.coordinate_frame, msg.type_mask,
                                               msg.vx, msg.yaw_rate, self.mode, self.armed))
                if self.mode == 15 and self.armed:
                    self._vx, self._r, self._last_target = msg.vx, msg.yaw_rate, now
            elif kind == "SET_MODE":
                self.mode_requests.append((now, int(msg.custom_mode)))
                if self.obey_mode_requests:
                    self.mode = int(msg.custom_mode)
            elif kind == "COMMAND_LONG" and msg.command == M.MAV_CMD_DO_SET_MODE:
                self.mode_requests.append((now, int(msg.param2)))
                if self.obey_mode_requests:
                    self.mode = int(msg.param2)

    def _move(self, dt: float, now: float) -> None:
        with self._lock:
            active = self.mode == 15 and self.armed and now - self._last_target < 3.0
            vx, r = (self._vx, self._r) if active else (0.0, 0.0)
            self.psi = math.remainder(self.psi + r * dt, 2 * math.pi)
            self.x += vx * math.cos(self.psi) * dt
            self.y += vx * math.sin(self.psi) * dt
            self._speed = vx

    def _telemetry(self, now: float) -> None:
        with self._lock:
            lat, lon = ned_to_geodetic(self.x, self.y, *self.origin)
            vn = self._speed * math.cos(self.psi)
            ve = self._speed * math.sin(self.psi)
            boot_ms = int(now * 1000) & 0xFFFFFFFF
            self.conn.mav.global_position_int_send(
                boot_ms, round(float(lat) * 1e7), round(float(lon) * 1e7), 0, 0,
                round(vn * 100), round(ve * 100), 0,
                round(math.degrees(self.psi) % 360 * 100))
            self.conn.mav.attitude_send(boot_ms, 0.0, 0.0, self.psi, 0.0, 0.0, self._r)

    def setpoints_between(self, t0: float, t1: float) -> list[Setpoint]:
        with self._lock:
            return [s for s in self.setpoints if t0 <= s.t < t1]

    def close(self) -> None:
        self._stop.set()
        self._thread.join(timeout=2.0)
        self.conn.close()
