"""The autopilot as the runtime sees it: a MAVLink link with heartbeats, telemetry, modes,
the mission download and GUIDED targets.

:class:`MavlinkVehicle` reads the link on a thread of its own and keeps the latest of what
matters (mode, armed, position, attitude, velocity, each with its arrival time on the
monotonic clock); the guidance loop reads :meth:`MavlinkVehicle.snapshot` and sends with
:meth:`send_velocity`, :meth:`set_mode` and :meth:`request_hold`. We send a HEARTBEAT at
1 Hz as an onboard computer so the autopilot sees its companion.

Telemetry to the local NED frame: ``GLOBAL_POSITION_INT`` latitude and longitude about the
run's origin (pymap3d), ground velocity ``vx``, ``vy`` (its NED components);
``ATTITUDE`` yaw and yaw speed. Surge through the water is taken as the ground velocity
along the heading (the autopilot reports no water speed; the current is not estimated
from MAVLink telemetry).
"""

from __future__ import annotations

import math
import threading
import time
from dataclasses import dataclass, field

from usvgnc.geo.angles import wrap_angle
from usvgnc.geo.geodesy import geodetic_to_ned
from usvgnc.guidance.types import NavSolution
from usvgnc.runtime.mavlink_common import (
    MODE_GUIDED,
    MODE_HOLD,
    TYPE_MASK_VELOCITY_YAW_RATE,
    mode_name,
    open_link,
)

__all__ = ["LinkError", "MavlinkVehicle", "VehicleSnapshot"]

_HEARTBEAT_PERIOD_S = 1.0


class LinkError(RuntimeError):
    """The vehicle did not answer (no heartbeat, mission download failed)."""


@dataclass
class VehicleSnapshot:
    """The latest of the vehicle, with arrival times on ``time.monotonic()`` (None: never)."""

    system: int | None = None
    mode: int | None = None
    armed: bool = False
    heartbeat_at: float | None = None
    lat_deg: float | None = None
    lon_deg: float | None = None
    vn: float = 0.0
    ve: float = 0.0
    position_at: float | None = None
    yaw: float | None = None
    yaw_rate: float = 0.0
    attitude_at: float | None = None
    statustexts: list[str] = field(default_factory=list)

    @property
    def mode_name(self) -> str:
        """Rover mode name (``"-"`` before the first heartbeat)."""
        return "-" if self.mode is None else mode_name(self.mode)

    @property
    def guided_and_armed(self) -> bool:
        """GUIDED and armed: the only state in which the runtime commands."""
        return self.mode == MODE_GUIDED and self.armed

    def navigation(self, origin: tuple[float, float]) -> NavSolution | None:
        """The telemetry as a navigation solution about ``origin`` (None before both a
        position and an attitude)."""
        if self.position_at is None or self.attitude_at is None:
            return None
        north, east = geodetic_to_ned(self.lat_deg, self.lon_deg, origin[0], origin[1])
        psi = wrap_angle(self.yaw)
        u = self.vn * math.cos(psi) + self.ve * math.sin(psi)
        return NavSolution(float(north), float(east), float(psi), float(u),
                           float(self.yaw_rate), float(self.vn), float(self.ve), 0.0, 0.0)


class MavlinkVehicle:
    """A MAVLink link to one vehicle (see the module docstring).

    Parameters
    ----------
    url : str
        pymavlink connection string.
    system_id, component_id : int
        Ours (default: an onboard computer).
    target_system : int
        The vehicle's system id; 0 takes the first autopilot heard.
    clock : callable
        Monotonic clock (s); tests may pass their own.
    what : str
        Names the URL's origin in the one-line error of a URL that cannot be opened.
    """

    def __init__(self, url: str, *, system_id: int = 254, component_id: int = 191,
                 target_system: int = 0, clock=time.monotonic,
                 what: str = "link.mavlink") -> None:
        self.url = url
        self._clock = clock
        self._conn = open_link(url, what, source_system=system_id,
                               source_component=component_id)
        self._mav = self._conn.mav
        self._send_lock = threading.Lock()
        self._state_lock = threading.Lock()
        self._snap = VehicleSnapshot(system=target_system or None)
        self._target_component = 1
        self._mission_lock = threading.Lock()
        self._mission_msgs: list = []
        self._mission_event = threading.Event()
        self._stop = threading.Event()
        self._reader = threading.Thread(target=self._read_loop, name="mavlink-reader",
                                        daemon=True)
        self._beater = threading.Thread(target=self._heartbeat_loop, name="mavlink-heartbeat",
                                        daemon=True)
        self._reader.start()
        self._beater.start()

    # ------------------------------------------------------------------ reading
    def _read_loop(self) -> None:
        while not self._stop.is_set():
            try:
                msg = self._conn.recv_match(blocking=True, timeout=0.1)
            except (OSError, ValueError):
                if self._stop.is_set():
                    return
                time.sleep(0.05)  # a serial or TCP hiccup: pymavlink reconnects
                continue
            if msg is not None:
                self._handle(msg)

    def _from_vehicle(self, msg) -> bool:
        system = msg.get_srcSystem()
        with self._state_lock:
            if self._snap.system is None:
                return True
            return system == self._snap.system

    def _handle(self, msg) -> None:
        kind = msg.get_type()
        if kind == "BAD_DATA" or not self._from_vehicle(msg):
            return
        now = self._clock()
        if kind == "HEARTBEAT":
            self._on_heartbeat(msg, now)
        elif kind == "GLOBAL_POSITION_INT":
            with self._state_lock:
                s = self._snap
                s.lat_deg = msg.lat * 1e-7
                s.lon_deg = msg.lon * 1e-7
                s.vn = msg.vx * 0.01
                s.ve = msg.vy * 0.01
                s.position_at = now
        elif kind == "ATTITUDE":
            with self._state_lock:
                self._snap.yaw = float(msg.yaw)
                self._snap.yaw_rate = float(msg.yawspeed)
                self._snap.attitude_at = now
        elif kind == "STATUSTEXT":
            with self._state_lock:
                self._snap.statustexts = [*self._snap.statustexts[-19:], str(msg.text)]
        elif kind.startswith("MISSION_"):
            with self._mission_lock:
                self._mission_msgs.append(msg)
            self._mission_event.set()

    def _on_heartbeat(self, msg, now: float) -> None:
        from pymavlink import mavutil

        m = mavutil.mavlink
        if msg.type in (m.MAV_TYPE_GCS, m.MAV_TYPE_ONBOARD_CONTROLLER) or \
                msg.autopilot == m.MAV_AUTOPILOT_INVALID:
            return  # a ground station or another companion, not the autopilot
        with self._state_lock:
            s = self._snap
            if s.system is None:
                s.system = msg.get_srcSystem()
            self._target_component = msg.get_srcComponent()
            s.mode = int(msg.custom_mode)
            s.armed = bool(msg.base_mode & m.MAV_MODE_FLAG_SAFETY_ARMED)
            s.heartbeat_at = now

    def snapshot(self) -> VehicleSnapshot:
        """A copy of the latest state."""
        with self._state_lock:
            s = self._snap
            return VehicleSnapshot(s.system, s.mode, s.armed, s.heartbeat_at, s.lat_deg,
                                   s.lon_deg, s.vn, s.ve, s.position_at, s.yaw, s.yaw_rate,
                                   s.attitude_at, list(s.statustexts))

    def wait_heartbeat(self, timeout_s: float) -> VehicleSnapshot:
        """Block until the autopilot's first heartbeat; :class:`LinkError` after ``timeout_s``."""
        deadline = self._clock() + timeout_s
        while self._clock() < deadline:
            snap = self.snapshot()
            if snap.heartbeat_at is not None:
                return snap
            time.sleep(0.02)
        raise LinkError(f"{self.url}: no heartbeat from an autopilot in {timeout_s:g} s")

    # ------------------------------------------------------------------ sending
    def _heartbeat_loop(self) -> None:
        from pymavlink import mavutil

        m = mavutil.mavlink
        while not self._stop.wait(_HEARTBEAT_PERIOD_S):
            self._send(lambda: self._mav.heartbeat_send(
                m.MAV_TYPE_ONBOARD_CONTROLLER, m.MAV_AUTOPILOT_INVALID, 0, 0,
                m.MAV_STATE_ACTIVE))

    def _send(self, fn) -> bool:
        with self._send_lock:
            try:
                fn()
                return True
            except OSError:
                return False  # the link is down; the loop's link watchdog reports it

    def _target(self) -> tuple[int, int]:
        with self._state_lock:
            return self._snap.system or 1, self._target_component

    def send_velocity(self, vx_m_s: float, yaw_rate_rad_s: float, time_boot_ms: int) -> bool:
        """One GUIDED target: SET_POSITION_TARGET_LOCAL_NED, MAV_FRAME_BODY_NED, type mask
        1479 (surge speed ``vx``, ``yaw_rate``)."""
        from pymavlink import mavutil

        system, component = self._target()
        frame = mavutil.mavlink.MAV_FRAME_BODY_NED
        return self._send(lambda: self._mav.set_position_target_local_ned_send(
            int(time_boot_ms) & 0xFFFFFFFF, system, component, frame,
            TYPE_MASK_VELOCITY_YAW_RATE, 0.0, 0.0, 0.0, float(vx_m_s), 0.0, 0.0,
            0.0, 0.0, 0.0, 0.0, float(yaw_rate_rad_s)))

    def set_mode(self, custom_mode: int) -> bool:
        """Ask for a Rover mode (COMMAND_LONG DO_SET_MODE and the legacy SET_MODE)."""
        from pymavlink import mavutil

        m = mavutil.mavlink
        system, component = self._target()
        flag = m.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED
        ok = self._send(lambda: self._mav.command_long_send(
            system, component, m.MAV_CMD_DO_SET_MODE, 0, flag, custom_mode, 0, 0, 0, 0, 0))
        return self._send(lambda: self._mav.set_mode_send(system, flag, custom_mode)) and ok

    def request_hold(self) -> bool:
        """Ask for HOLD (the safe state: stop and keep station)."""
        return self.set_mode(MODE_HOLD)

    # ------------------------------------------------------------------ mission
    def download_mission(self, timeout_s: float = 10.0) -> list[tuple[float, float]]:
        """The autopilot's mission as ``(lat_deg, lon_deg)`` of its NAV_WAYPOINT items
        (item 0, the home position by ArduPilot's convention, is left out); the mission
        protocol with MISSION_REQUEST_INT and retries. :class:`LinkError` on failure."""
        from pymavlink import mavutil

        m = mavutil.mavlink
        system, component = self._target()
        deadline = self._clock() + timeout_s
        with self._mission_lock:
            self._mission_msgs.clear()
        count = None
        while count is None:
            self._send(lambda: self._mav.mission_request_list_send(system, component, 0))
            msg = self._await_mission(("MISSION_COUNT",), deadline, 1.0)
            if msg is not None:
                count = int(msg.count)
        items: dict[int, object] = {}
        seq = 0
        while seq < count:
            self._send(lambda s=seq: self._mav.mission_request_int_send(system, component,
                                                                          s, 0))
            msg = self._await_mission(("MISSION_ITEM_INT", "MISSION_ITEM"), deadline, 1.0,
                                      seq)
            if msg is not None:
                items[seq] = msg
                seq += 1
        self._send(lambda: self._mav.mission_ack_send(system, component,
                                                      m.MAV_MISSION_ACCEPTED, 0))
        points = []
        for s in range(1, count):
            it = items[s]
            if it.command != m.MAV_CMD_NAV_WAYPOINT:
                continue
            scale = 1e-7 if it.get_type() == "MISSION_ITEM_INT" else 1.0
            points.append((it.x * scale, it.y * scale))
        return points

    def _await_mission(self, kinds, deadline: float, retry_s: float, seq: int | None = None):
        """The next mission message of ``kinds`` (and ``seq``), or None after ``retry_s``."""
        until = min(deadline, self._clock() + retry_s)
        while True:
            with self._mission_lock:
                for i, msg in enumerate(self._mission_msgs):
                    if msg.get_type() in kinds and (seq is None or msg.seq == seq):
                        del self._mission_msgs[: i + 1]
                        return msg
            now = self._clock()
            if now >= deadline:
                raise LinkError(f"{self.url}: mission download timed out")
            if now >= until:
                return None
            self._mission_event.wait(0.05)
            self._mission_event.clear()

    # ------------------------------------------------------------------ closing
    def close(self) -> None:
        """Stop the threads and close the connection."""
        self._stop.set()
        self._reader.join(timeout=2.0)
        self._beater.join(timeout=2.0)
        with self._send_lock:
            self._conn.close()

    def __enter__(self) -> MavlinkVehicle:
        return self

    def __exit__(self, *exc) -> None:
        self.close()
