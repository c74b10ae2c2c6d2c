"""``usvgnc sitl``: the simulated boat in real time, presented over MAVLink as an ArduPilot
Rover boat (SPEC 3.5).

:class:`SitlVehicle` owns the plant of a scenario (:class:`usvgnc.sim.autopilot.Autopilot`)
and one or more pymavlink connections. It advances the plant in (scaled) real time, one
compiled call per tick, and speaks to ground stations (MAVProxy, QGroundControl, MAVSDK)
and to ``usvgnc run`` as ArduPilot Rover does:

- identity: system 1, component 1 (``MAV_COMP_ID_AUTOPILOT1``), MAVLink 2; HEARTBEAT at
  1 Hz with ``MAV_TYPE_SURFACE_BOAT``, ``MAV_AUTOPILOT_ARDUPILOTMEGA``, the Rover mode as
  ``custom_mode`` (MANUAL 0, HOLD 4, AUTO 10, GUIDED 15) and ``SAFETY_ARMED`` when armed;
- telemetry, per link, at ``rate_hz`` (default 10 Hz): GLOBAL_POSITION_INT, ATTITUDE,
  GPS_RAW_INT, VFR_HUD, SYS_STATUS, LOCAL_POSITION_NED; MISSION_CURRENT and SYSTEM_TIME at
  1 Hz. Rates can be changed per link with REQUEST_DATA_STREAM (ArduPilot's stream groups)
  or MAV_CMD_SET_MESSAGE_INTERVAL, as on ArduPilot;
- commands: SET_MODE and MAV_CMD_DO_SET_MODE (MANUAL, HOLD, AUTO, GUIDED), arm and disarm,
  REQUEST_MESSAGE, SET/GET_MESSAGE_INTERVAL, REQUEST_AUTOPILOT_CAPABILITIES (AUTOPILOT_VERSION),
  GET_HOME_POSITION, DO_SET_MISSION_CURRENT, MISSION_START; each answered by COMMAND_ACK
  (``MAV_RESULT_UNSUPPORTED`` for the others); PARAM_REQUEST_LIST / PARAM_REQUEST_READ /
  PARAM_SET on a small set of real parameters (:data:`PARAMETERS`); TIMESYNC; MAVLink FTP
  requests refused at once (no files: MAVProxy then reads the parameters the plain way);
- the mission protocol both ways, item 0 being home (see :class:`MissionStore`);
- GUIDED: SET_POSITION_TARGET_LOCAL_NED in ``MAV_FRAME_BODY_NED`` with ``type_mask = 1479``
  sets the references (``vx`` surge speed m/s, ``yaw_rate`` rad/s) of the plant's inner
  loops; when none has arrived for :data:`~usvgnc.runtime.mavlink_common.GUIDED_TIMEOUT_S`
  (simulated time) the references drop to zero and the boat coasts to rest. Setpoints of
  any other frame or type mask are counted and ignored;
- AUTO: the stored mission's NAV_WAYPOINT items are followed with the scenario's guidance
  law and speed policy on a path from the boat through them (corners rounded at the
  scenario path's ``turn_radius``, default 10 m), as the simulator does; the boat stops
  (propellers off) at the last waypoint. MISSION_CURRENT and MISSION_ITEM_REACHED follow
  the guidance's path point. Other mission commands are stored but not executed;
- HOLD, MANUAL (no RC input is read) or disarmed: references zero (the boat coasts).

Position and heading are reported as sensed: with ``[navigation] mode = "ekf"`` the GPS
fix is fresh only at ``gps_rate_hz`` (held in between) with ``gps_sigma_m`` noise per axis,
outliers and outages as the scenario says; the compass has ``compass_sigma_deg`` noise and
``compass_bias_deg`` at ``compass_rate_hz``, the yaw rate ``gyro_sigma_deg_s``; drawn from
``simulation.seed``. With ``mode = "ideal"`` the values are exact. GPS latency is not
modelled. Ground velocity (``vx``, ``vy``) is the true one.

Clocks: the physics and every timestamp (``time_boot_ms``, ``time_usec``) and the GUIDED
timeout run on simulated time, ``speedup`` times the wall clock; telemetry rates and the
mission protocol's timeouts are per wall-clock second (what a ground station sees).
"""

from __future__ import annotations

import collections
import logging
import math
import os
import socket
import struct
import threading
import time
from collections.abc import Sequence
from dataclasses import dataclass, field, replace
from typing import NamedTuple

import numpy as np

from usvgnc import __version__
from usvgnc.errors import ConfigError, PathError
from usvgnc.geo.angles import wrap_angle
from usvgnc.geo.geodesy import geodetic_to_ned, ned_to_geodetic
from usvgnc.runtime.mavlink_common import (
    GUIDED_TIMEOUT_S,
    MODE_AUTO,
    MODE_GUIDED,
    MODE_HOLD,
    MODE_MANUAL,
    TYPE_MASK_VELOCITY_YAW_RATE,
    mode_name,
    open_link,
)
from usvgnc.sim.autopilot import Autopilot, MissionFollower, load_autopilot
from usvgnc.vehicles.plant import plant_columns

os.environ.setdefault("MAVLINK20", "1")
from pymavlink.dialects.v20 import ardupilotmega as mavlink

__all__ = [
    "PARAMETERS",
    "SUPPORTED_MODES",
    "MissionItem",
    "MissionStore",
    "SitlVehicle",
    "load_autopilot",
]

_log = logging.getLogger("usvgnc.sitl")

SYSTEM_ID = 1
COMPONENT_ID = mavlink.MAV_COMP_ID_AUTOPILOT1
SUPPORTED_MODES = (MODE_MANUAL, MODE_HOLD, MODE_AUTO, MODE_GUIDED)
"""The Rover modes this vehicle flies; a request for another is denied."""

_FIRMWARE_VERSION = (4 << 24) | (5 << 16) | (0 << 8) | 255
"""AUTOPILOT_VERSION ``flight_sw_version``: reported as ArduPilot Rover 4.5.0, official
(clients pick their ArduPilot code paths from it); ``flight_custom_version`` carries the
usvgnc version."""
_CAPABILITIES = (mavlink.MAV_PROTOCOL_CAPABILITY_MISSION_FLOAT
                 | mavlink.MAV_PROTOCOL_CAPABILITY_PARAM_FLOAT
                 | mavlink.MAV_PROTOCOL_CAPABILITY_MISSION_INT
                 | mavlink.MAV_PROTOCOL_CAPABILITY_COMMAND_INT
                 | mavlink.MAV_PROTOCOL_CAPABILITY_SET_POSITION_TARGET_LOCAL_NED
                 | mavlink.MAV_PROTOCOL_CAPABILITY_MAVLINK2)
_SENSORS = (mavlink.MAV_SYS_STATUS_SENSOR_3D_GYRO | mavlink.MAV_SYS_STATUS_SENSOR_3D_ACCEL
            | mavlink.MAV_SYS_STATUS_SENSOR_3D_MAG | mavlink.MAV_SYS_STATUS_SENSOR_GPS
            | mavlink.MAV_SYS_STATUS_SENSOR_ANGULAR_RATE_CONTROL
            | mavlink.MAV_SYS_STATUS_SENSOR_YAW_POSITION
            | mavlink.MAV_SYS_STATUS_SENSOR_MOTOR_OUTPUTS | mavlink.MAV_SYS_STATUS_AHRS
            | mavlink.MAV_SYS_STATUS_PREARM_CHECK)
"""SYS_STATUS sensors: present, enabled and healthy (the pre-arm checks pass: MAVSDK's
``is_armable``)."""
_HEALTH = _SENSORS | mavlink.MAV_SYS_STATUS_GEOFENCE
"""SYS_STATUS health: the sensors, and the geofence not breached (as ArduPilot reports it
without a fence; MAVProxy announces a breach otherwise)."""

_GLOBAL_FRAMES = frozenset((
    mavlink.MAV_FRAME_GLOBAL, mavlink.MAV_FRAME_GLOBAL_RELATIVE_ALT,
    mavlink.MAV_FRAME_GLOBAL_INT, mavlink.MAV_FRAME_GLOBAL_RELATIVE_ALT_INT,
    mavlink.MAV_FRAME_GLOBAL_TERRAIN_ALT, mavlink.MAV_FRAME_GLOBAL_TERRAIN_ALT_INT))
_FLOAT_FRAMES = {mavlink.MAV_FRAME_GLOBAL_INT: mavlink.MAV_FRAME_GLOBAL,
                 mavlink.MAV_FRAME_GLOBAL_RELATIVE_ALT_INT: mavlink.MAV_FRAME_GLOBAL_RELATIVE_ALT,
                 mavlink.MAV_FRAME_GLOBAL_TERRAIN_ALT_INT: mavlink.MAV_FRAME_GLOBAL_TERRAIN_ALT}
"""The frame of a MISSION_ITEM (float) for an item stored in an ``_INT`` frame."""
_MISSION_FRAMES = _GLOBAL_FRAMES | {mavlink.MAV_FRAME_MISSION}
"""Frames accepted in an uploaded mission (ArduPilot stores no local-frame items)."""

_UPLOAD_RESEND_S = 0.5
"""The vehicle asks again for a mission item not received after this long (wall s)."""
_UPLOAD_TIMEOUT_S = 8.0
"""A mission upload with no item for this long is cancelled (ArduPilot's 8 s)."""
_MAX_ITEMS = 10_000
"""Largest mission accepted (items, home included); more: MAV_MISSION_NO_SPACE."""
_POLL_S = 0.01
"""Longest sleep of the loop between two polls of the links (wall s)."""
_FTP_TERMINATE_SESSION, _FTP_RESET_SESSIONS, _FTP_ACK, _FTP_NAK = 1, 2, 128, 129
_FTP_FILE_OPS = frozenset((3, 4, 6, 11, 16))
"""FTP list, open (read, create, write) and list-with-time: answered "file not found"."""
_FTP_ERR_UNKNOWN_COMMAND, _FTP_ERR_FILE_NOT_FOUND = 7, 10
_MIN_SLEEP_S = 0.001
"""Shortest sleep of the loop: physics steps due meanwhile are batched into one call."""
_EVENTS_KEPT = 1000

# Streams: message name -> its MAVLink id; the messages sent at the telemetry rate by
# default, at 1 Hz, or only on request (REQUEST_MESSAGE / SET_MESSAGE_INTERVAL).
_STREAM_IDS = {
    "SYS_STATUS": mavlink.MAVLINK_MSG_ID_SYS_STATUS,
    "SYSTEM_TIME": mavlink.MAVLINK_MSG_ID_SYSTEM_TIME,
    "GPS_RAW_INT": mavlink.MAVLINK_MSG_ID_GPS_RAW_INT,
    "ATTITUDE": mavlink.MAVLINK_MSG_ID_ATTITUDE,
    "LOCAL_POSITION_NED": mavlink.MAVLINK_MSG_ID_LOCAL_POSITION_NED,
    "GLOBAL_POSITION_INT": mavlink.MAVLINK_MSG_ID_GLOBAL_POSITION_INT,
    "MISSION_CURRENT": mavlink.MAVLINK_MSG_ID_MISSION_CURRENT,
    "VFR_HUD": mavlink.MAVLINK_MSG_ID_VFR_HUD,
    "HOME_POSITION": mavlink.MAVLINK_MSG_ID_HOME_POSITION,
}
_STREAM_NAMES = {v: k for k, v in _STREAM_IDS.items()}
_AT_TELEMETRY_RATE = ("GLOBAL_POSITION_INT", "ATTITUDE", "GPS_RAW_INT", "VFR_HUD",
                      "SYS_STATUS", "LOCAL_POSITION_NED")
_AT_1_HZ = ("MISSION_CURRENT", "SYSTEM_TIME")
_DATA_STREAMS = {
    mavlink.MAV_DATA_STREAM_EXTENDED_STATUS: ("SYS_STATUS", "GPS_RAW_INT", "MISSION_CURRENT"),
    mavlink.MAV_DATA_STREAM_POSITION: ("GLOBAL_POSITION_INT", "LOCAL_POSITION_NED"),
    mavlink.MAV_DATA_STREAM_EXTRA1: ("ATTITUDE",),
    mavlink.MAV_DATA_STREAM_EXTRA2: ("VFR_HUD",),
    mavlink.MAV_DATA_STREAM_EXTRA3: ("SYSTEM_TIME",),
}
"""ArduPilot's REQUEST_DATA_STREAM groups, restricted to the messages this vehicle has."""
_DATA_STREAMS[mavlink.MAV_DATA_STREAM_ALL] = tuple(
    name for names in _DATA_STREAMS.values() for name in names)


@dataclass
class _Parameter:
    value: float
    param_type: int
    writable: bool
    meaning: str


def _parameters(ap: Autopilot, speedup: float, rate_hz: float) -> dict[str, _Parameter]:
    real, int8, int16 = (mavlink.MAV_PARAM_TYPE_REAL32, mavlink.MAV_PARAM_TYPE_INT8,
                         mavlink.MAV_PARAM_TYPE_INT16)
    return {
        "SYSID_THISMAV": _Parameter(SYSTEM_ID, int16, False, "MAVLink system id"),
        "FRAME_CLASS": _Parameter(2, int8, False, "Rover frame class: 2 = boat"),
        "GUID_TIMEOUT": _Parameter(GUIDED_TIMEOUT_S, real, False,
                                   "GUIDED stops after this long without a target (s)"),
        "CRUISE_SPEED": _Parameter(ap.scenario.speed.u_bar, real, True,
                                   "AUTO surge speed u_bar (m/s), from the next AUTO start"),
        "SIM_SPEEDUP": _Parameter(speedup, real, False, "simulated over wall-clock time"),
        "SIM_TELEM_HZ": _Parameter(rate_hz, real, True,
                                   "default telemetry rate of every link (Hz)"),
    }


PARAMETERS = ("SYSID_THISMAV", "FRAME_CLASS", "GUID_TIMEOUT", "CRUISE_SPEED", "SIM_SPEEDUP",
              "SIM_TELEM_HZ")
"""The parameters the vehicle lists (PARAM_REQUEST_LIST): its system id, frame class
(boat), GUIDED timeout (s), AUTO cruise speed (m/s, writable), speed-up and default
telemetry rate (Hz, writable)."""


class MissionItem(NamedTuple):
    """One stored mission item, as MISSION_ITEM_INT carries it: ``x``, ``y`` are
    ``lat, lon * 1e7`` in global frames (``param5``, ``param6`` otherwise)."""

    seq: int
    frame: int
    command: int
    current: int
    autocontinue: int
    param1: float
    param2: float
    param3: float
    param4: float
    x: int
    y: int
    z: float


def _int_xy(frame: int, value: float) -> int:
    return round(value * 1e7) if frame in _GLOBAL_FRAMES else round(value)


def _float_xy(frame: int, value: int) -> float:
    return value / 1e7 if frame in _GLOBAL_FRAMES else float(value)


class MissionStore:
    """The mission held by the vehicle: item 0 is home (read from the vehicle, never
    replaced by an upload: as ArduPilot, a download always returns the current home as
    item 0), items 1.. as uploaded.

    Attributes
    ----------
    items : tuple of MissionItem
        The uploaded items 1..N (item 0 of an upload is not kept).
    current : int
        The current mission item (1 when there is a mission, 0 otherwise).
    """

    def __init__(self) -> None:
        self.items: tuple[MissionItem, ...] = ()
        self.current = 0

    @property
    def count(self) -> int:
        """Items a download gets, home included."""
        return len(self.items) + 1

    def waypoints(self, first_seq: int = 1) -> list[tuple[int, float, float]]:
        """``(seq, lat_deg, lon_deg)`` of the NAV_WAYPOINT items from ``first_seq`` on."""
        return [(it.seq, it.x / 1e7, it.y / 1e7) for it in self.items
                if it.seq >= first_seq and it.command == mavlink.MAV_CMD_NAV_WAYPOINT
                and it.frame in _GLOBAL_FRAMES]

    def replace(self, items: Sequence[MissionItem]) -> None:
        """Store an uploaded mission (``items[0]``, home, is dropped)."""
        self.items = tuple(it._replace(current=0) for it in items[1:])
        self.current = 1 if self.items else 0


@dataclass
class _Upload:
    """A mission upload in progress (one at a time, as on ArduPilot)."""

    link: _Link
    sysid: int
    compid: int
    count: int
    mission_type: int
    items: list = field(default_factory=list)
    last_item_wall: float = 0.0
    last_request_wall: float = 0.0


class _Link:
    """One connection and its per-link telemetry schedule."""

    def __init__(self, url: str, conn, default_interval_s: float):
        self.url = url
        self.conn = conn
        self.overrides: dict[str, float | None] = {}
        self.default_interval_s = default_interval_s
        self.next_due: dict[str, float] = {}
        self.is_tcpin = type(conn).__name__ == "mavtcpin"

    def interval_s(self, name: str) -> float | None:
        """Seconds between two messages ``name`` on this link (None: not streamed)."""
        if name == "HEARTBEAT":
            return 1.0
        if name in self.overrides:
            return self.overrides[name]
        if name in _AT_TELEMETRY_RATE:
            return self.default_interval_s
        if name in _AT_1_HZ:
            return 1.0
        return None

    def due(self, now: float) -> list[str]:
        """The messages due at wall time ``now``; advances their schedule."""
        out = []
        for name in ("HEARTBEAT", *_STREAM_IDS):
            interval = self.interval_s(name)
            if interval is None or interval <= 0:
                continue
            t_due = self.next_due.get(name, now)
            if now >= t_due:
                out.append(name)
                t_due += interval
                self.next_due[name] = t_due if t_due > now else now + interval
        return out

    def close_dead_tcp_client(self) -> None:
        """A ``tcpin:`` link whose client hung up listens again (pymavlink keeps reading
        the dead socket otherwise, and no new client could connect)."""
        conn = self.conn
        if not self.is_tcpin or conn.port is None:
            return
        try:
            data = conn.port.recv(1, socket.MSG_PEEK | socket.MSG_DONTWAIT)
        except (BlockingIOError, InterruptedError):
            return
        except OSError:
            data = b""
        if data == b"":
            conn.port.close()
            conn.port = None
            conn.fd = conn.listen.fileno()


class _Sensors:
    """Position, heading and yaw rate as the vehicle senses them (module docstring)."""

    def __init__(self, ap: Autopilot):
        nv = ap.scenario.navigation
        self.exact = nv.mode == "ideal"
        self.rng = np.random.default_rng(np.random.SeedSequence(ap.scenario.simulation.seed))
        self.gps_period_s = 1.0 / nv.gps_rate_hz
        self.compass_period_s = 1.0 / nv.compass_rate_hz
        self.gyro_period_s = 1.0 / nv.gyro_rate_hz if nv.gyro_rate_hz > 0 else math.inf
        self.gps_sigma_m = nv.gps_sigma_m
        self.outlier_prob = nv.gps_outlier_prob
        self.outlier_m = nv.gps_outlier_m
        self.compass_sigma = math.radians(nv.compass_sigma_deg)
        self.compass_bias = math.radians(nv.compass_bias_deg)
        self.gyro_sigma = math.radians(nv.gyro_sigma_deg_s)
        self.outages = tuple((o.start, o.end) for o in nv.gps_outage)
        veh = ap.initial.veh
        self.fix_x, self.fix_y, self.fix_t = veh.x, veh.y, 0.0
        self.psi, self.r = veh.psi, veh.r
        self.has_fix = True
        self._next_fix_t = self._next_compass_t = self._next_gyro_t = 0.0
        self.update(0.0, veh)

    def update(self, t: float, veh) -> None:
        """Sample the sensors due at simulated time ``t`` (s) from the true state."""
        if self.exact:
            self.fix_x, self.fix_y, self.fix_t = veh.x, veh.y, t
            self.psi, self.r = veh.psi, veh.r
            return
        if t >= self._next_fix_t:
            self._next_fix_t = _next_sample(self._next_fix_t, t, self.gps_period_s)
            self.has_fix = not any(a <= t < b for a, b in self.outages)
            if self.has_fix:
                ex, ey = self.rng.normal(0.0, 1.0, 2) * self.gps_sigma_m
                if self.outlier_prob > 0 and self.rng.random() < self.outlier_prob:
                    bearing = self.rng.uniform(-math.pi, math.pi)
                    ex += self.outlier_m * math.cos(bearing)
                    ey += self.outlier_m * math.sin(bearing)
                self.fix_x, self.fix_y, self.fix_t = veh.x + ex, veh.y + ey, t
        if t >= self._next_compass_t:
            self._next_compass_t = _next_sample(self._next_compass_t, t, self.compass_period_s)
            self.psi = wrap_angle(veh.psi + self.compass_bias
                                  + self.compass_sigma * self.rng.normal())
        if t >= self._next_gyro_t:
            self._next_gyro_t = _next_sample(self._next_gyro_t, t, self.gyro_period_s)
            self.r = veh.r + self.gyro_sigma * self.rng.normal()


def _next_sample(scheduled: float, t: float, period: float) -> float:
    nxt = scheduled + period
    return nxt if nxt > t else t + period


class _Snapshot(NamedTuple):
    """What one round of telemetry reports (MAVLink units)."""

    time_boot_ms: int
    time_usec: int
    lat_e7: int
    lon_e7: int
    vx_cm: int
    vy_cm: int
    hdg_cdeg: int
    yaw: float
    yawspeed: float
    groundspeed: float
    airspeed: float
    cog_cdeg: int
    throttle_pct: int
    fix_type: int
    eph: int
    x: float
    y: float
    vx: float
    vy: float


class SitlVehicle:
    """The simulated boat as an ArduPilot Rover over MAVLink (module docstring).

    Parameters
    ----------
    autopilot : Autopilot or None
        The simulated vehicle (:func:`usvgnc.sim.autopilot.load_autopilot`); None: the
        built-in default (Charlie at rest at 44.40 N, 8.93 E).
    urls : sequence of str
        pymavlink connection strings (``udpout:127.0.0.1:14550``, ``udpin:0.0.0.0:14550``,
        ``tcpin:127.0.0.1:5760``, a serial device); opened now.
    speedup : float, > 0
        Simulated seconds per wall-clock second.
    rate_hz : float, > 0
        Default telemetry rate of every link (Hz).

    Raises
    ------
    ConfigError
        No URL, a URL that cannot be opened, or a bad speedup or rate (one line).

    Attributes (read them from any thread)
    --------------------------------------
    t : float, s
        Simulated time since start.
    mode : int
        Rover ``custom_mode`` (:func:`~usvgnc.runtime.mavlink_common.mode_name`).
    armed : bool
    u_ref, r_ref : float
        References of the inner loops now (m/s, rad/s).
    setpoints_accepted, setpoints_rejected, setpoints_ignored : int
        GUIDED setpoints taken; of another frame or type mask; of the right form but
        outside GUIDED.
    last_setpoint_t : float or None, s
        Simulated time of the last accepted setpoint.
    missions : MissionStore
        The stored mission; :attr:`mission` and :attr:`home` its positions.
    events : deque of (t, kind, detail)
        Mode, arming, mission and link events (kinds of ``runtime.topics.EVENT_KINDS``).
    received, unsupported : collections.Counter
        Messages received by type; commands answered ``MAV_RESULT_UNSUPPORTED`` (and
        message ids REQUEST_MESSAGE or SET_MESSAGE_INTERVAL could not serve) by
        ``"COMMAND_LONG <command>[ <message id>]"``.
    """

    def __init__(self, autopilot: Autopilot | None, urls: Sequence[str], *,
                 speedup: float = 1.0, rate_hz: float = 10.0):
        if not urls:
            raise ConfigError("--mavlink: give at least one connection URL")
        if not (math.isfinite(speedup) and speedup > 0):
            raise ConfigError(f"--speedup: must be > 0 (got {speedup:g})")
        if not (math.isfinite(rate_hz) and 0 < rate_hz <= 200):
            raise ConfigError(f"--rate-hz: must be in (0, 200] (got {rate_hz:g})")
        self.autopilot = autopilot if autopilot is not None else load_autopilot(None)
        ap = self.autopilot
        ap.warm_up()
        self.speedup = float(speedup)
        self.params = _parameters(ap, self.speedup, rate_hz)
        self.origin = ap.origin
        self.t = 0.0
        self._state = ap.initial
        self.mode = MODE_HOLD
        self.armed = False
        self.u_ref = 0.0
        self.r_ref = 0.0
        self._guided_u = 0.0
        self._guided_r = 0.0
        self.setpoints_accepted = 0
        self.setpoints_rejected = 0
        self.setpoints_ignored = 0
        self.last_setpoint_t: float | None = None
        self.missions = MissionStore()
        self._follower: MissionFollower | None = None
        self._auto_failed = False
        self._follower_seqs: list[int] = []
        self._reached = 0
        self._mission_done = False
        self.events: collections.deque = collections.deque(maxlen=_EVENTS_KEPT)
        self.received: collections.Counter = collections.Counter()
        self.unsupported: collections.Counter = collections.Counter()
        self.bad_data = 0
        self.handler_errors = 0
        self._sensors = _Sensors(ap)
        self._upload: _Upload | None = None
        self._lock = threading.RLock()
        self._stop = threading.Event()
        self._thread: threading.Thread | None = None
        self._boot_unix_s = time.time()
        self._geo_cache: tuple[float, float, int, int] | None = None
        lat, lon = self._geodetic(self._sensors.fix_x, self._sensors.fix_y)
        self.home = (lat / 1e7, lon / 1e7)
        self.links: list[_Link] = []
        try:
            for url in urls:
                self.links.append(_Link(url, _open(url), 1.0 / rate_hz))
        except ConfigError:
            self.close()
            raise

    # ------------------------------------------------------------------ state for tests
    @property
    def state(self):
        """The true plant state now (``x``, ``y`` north/east m, ``psi`` rad, ``u``, ``v``
        m/s, ``r`` rad/s, then the plant's actuators)."""
        return self._state.veh

    @property
    def mission(self) -> list[tuple[float, float]]:
        """``(lat_deg, lon_deg)`` of the stored NAV_WAYPOINT items, in order."""
        return [(lat, lon) for _seq, lat, lon in self.missions.waypoints()]

    @property
    def mode_name(self) -> str:
        """Name of the Rover mode."""
        return mode_name(self.mode)

    def vehicle_message(self) -> dict[str, float]:
        """The true state as a ``/vehicle`` topic message (:mod:`usvgnc.runtime.topics`)."""
        veh = self._state.veh
        n_col, delta_col, _ = plant_columns(self.autopilot.vp, veh)
        return {"t": self.t, "x": veh.x, "y": veh.y, "psi": veh.psi, "u": veh.u, "v": veh.v,
                "r": veh.r, "n": float(n_col), "delta": float(delta_col)}

    # ------------------------------------------------------------------ running
    def run(self, duration_s: float | None = None) -> None:
        """Run in real time (scaled by ``speedup``) until :meth:`request_stop`, or until
        the simulated clock has advanced ``duration_s`` seconds."""
        dt = self.autopilot.dt
        wall0 = time.monotonic()
        t0 = self.t
        end_t = None if duration_s is None else t0 + duration_s
        self._stop.clear()
        while not self._stop.is_set():
            now = time.monotonic()
            target_t = t0 + (now - wall0) * self.speedup
            if end_t is not None:
                target_t = min(target_t, end_t)
            for link in self.links:
                self._poll(link, now)
            n_steps = int((target_t - self.t) / dt + 1e-9)
            if n_steps > 0:
                self._advance(n_steps)
            self._upload_timers(now)
            self._send_due(now)
            if end_t is not None and self.t >= end_t - 1e-9:
                break
            next_step_wall = wall0 + (self.t + dt - t0) / self.speedup
            time.sleep(min(max(next_step_wall - time.monotonic(), _MIN_SLEEP_S), _POLL_S))

    def request_stop(self) -> None:
        """Make :meth:`run` return after its current tick (from any thread or a signal
        handler)."""
        self._stop.set()

    def start(self, duration_s: float | None = None) -> SitlVehicle:
        """Run in a background thread (for tests); :meth:`stop` ends it."""
        if self._thread is not None:
            raise RuntimeError("the SITL is already running")
        self._stop.clear()
        self._thread = threading.Thread(target=self.run, args=(duration_s,),
                                        name="usvgnc-sitl", daemon=True)
        self._thread.start()
        return self

    def stop(self) -> None:
        """Stop the background thread (if any) and close the links."""
        self.request_stop()
        if self._thread is not None:
            self._thread.join(timeout=5.0)
            self._thread = None
        self.close()

    def close(self) -> None:
        """Close every link (idempotent)."""
        for link in self.links:
            link.conn.close()
        self.links = []

    def __enter__(self) -> SitlVehicle:
        return self

    def __exit__(self, *exc) -> None:
        self.stop()

    # ------------------------------------------------------------------ physics
    def _advance(self, n_steps: int) -> None:
        """Advance the plant ``n_steps`` steps: one compiled call."""
        ap = self.autopilot
        with self._lock:
            t_end = self.t + n_steps * ap.dt
            follower = self._auto_follower()
            if follower is not None:
                self._state = follower.advance(n_steps)
                self.u_ref, self.r_ref = follower.references()
            else:
                self.u_ref, self.r_ref = self._references(t_end)
                self._state = ap.inner_loops(self._state, self.u_ref, self.r_ref, n_steps)
            self.t = t_end
            self._sensors.update(self.t, self._state.veh)

    def _references(self, t: float) -> tuple[float, float]:
        if not self.armed or self.mode != MODE_GUIDED:
            return 0.0, 0.0
        if self.last_setpoint_t is None or t - self.last_setpoint_t > GUIDED_TIMEOUT_S:
            return 0.0, 0.0
        return self._guided_u, self._guided_r

    def _auto_follower(self) -> MissionFollower | None:
        """The AUTO closed loop when it should run (AUTO, armed, a mission): built on
        first use from the current mission item."""
        if self.mode != MODE_AUTO or not self.armed:
            self._follower = None
            return None
        if self._follower is None and not self._auto_failed:
            self._follower = self._start_mission()
            self._auto_failed = self._follower is None  # until the mission or mode changes
        return self._follower

    def _restart_auto(self) -> None:
        """AUTO builds its path again (from the current item) on its next tick."""
        self._follower = None
        self._auto_failed = False

    def _start_mission(self) -> MissionFollower | None:
        if self._mission_done:
            self.missions.current = 1 if self.missions.items else 0
            self._mission_done = False
        wps = self.missions.waypoints(max(self.missions.current, 1))
        if not wps:
            return None
        lat = np.array([w[1] for w in wps])
        lon = np.array([w[2] for w in wps])
        north, east = geodetic_to_ned(lat, lon, *self.origin)
        try:
            follower = self.autopilot.mission_follower(np.column_stack([north, east]),
                                                       self._state)
        except PathError as exc:
            self._event("mission", f"cannot follow the mission: {exc}")
            return None
        self._follower_seqs = [w[0] for w in wps[follower.first_index:]]
        self._reached = 0
        for seq, *_ in wps[:follower.first_index]:
            self._item_reached(seq)
        if self._follower_seqs:
            self.missions.current = self._follower_seqs[0]
        self._event("mission", f"AUTO: following {len(self._follower_seqs)} waypoints")
        return follower

    def _mission_progress(self) -> None:
        f = self._follower
        if f is None:
            return
        reached = f.reached()
        while self._reached < reached:
            self._item_reached(self._follower_seqs[self._reached])
            self._reached += 1
            if self._reached < len(self._follower_seqs):
                self.missions.current = self._follower_seqs[self._reached]
        if f.done and not self._mission_done:
            self._mission_done = True
            self._event("end", "mission complete")
            self._status_text(mavlink.MAV_SEVERITY_INFO, "Mission Complete")

    def _item_reached(self, seq: int) -> None:
        for link in self.links:
            link.conn.mav.mission_item_reached_send(seq)
        self._event("mission", f"reached item {seq}")

    # ------------------------------------------------------------------ telemetry
    def _geodetic(self, x: float, y: float) -> tuple[int, int]:
        c = self._geo_cache
        if c is not None and c[0] == x and c[1] == y:
            return c[2], c[3]
        lat, lon = ned_to_geodetic(x, y, *self.origin)
        lat_e7, lon_e7 = round(float(lat) * 1e7), round(float(lon) * 1e7)
        self._geo_cache = (x, y, lat_e7, lon_e7)
        return lat_e7, lon_e7

    def _snapshot(self) -> _Snapshot:
        ap = self.autopilot
        veh = self._state.veh
        sen = self._sensors
        lat_e7, lon_e7 = self._geodetic(sen.fix_x, sen.fix_y)
        vx, vy = ap.ground_velocity(veh)
        ground = math.hypot(vx, vy)
        hdg = math.degrees(sen.psi) % 360.0
        cog = math.degrees(math.atan2(vy, vx)) % 360.0
        throttle = round(100.0 * min(max(ap.throttle(veh), -1.0), 1.0))
        eph = round(100 * max(sen.gps_sigma_m, 0.01)) if not sen.exact else 70
        return _Snapshot(
            int(self.t * 1000), int(self.t * 1e6), lat_e7, lon_e7, round(vx * 100),
            round(vy * 100), round(hdg * 100) % 36000, wrap_angle(sen.psi), sen.r, ground,
            abs(veh.u), round(cog * 100) % 36000 if ground > 0.05 else 0, throttle,
            3 if sen.has_fix else 1, min(eph, 65534), sen.fix_x, sen.fix_y, vx, vy)

    def _base_mode(self) -> int:
        flags = mavlink.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED | \
            mavlink.MAV_MODE_FLAG_MANUAL_INPUT_ENABLED
        if self.mode != MODE_MANUAL:
            flags |= mavlink.MAV_MODE_FLAG_STABILIZE_ENABLED
        if self.mode in (MODE_AUTO, MODE_GUIDED):
            flags |= mavlink.MAV_MODE_FLAG_GUIDED_ENABLED
        if self.mode == MODE_AUTO:
            flags |= mavlink.MAV_MODE_FLAG_AUTO_ENABLED
        if self.armed:
            flags |= mavlink.MAV_MODE_FLAG_SAFETY_ARMED
        return flags

    def _send_due(self, now: float) -> None:
        with self._lock:
            self._mission_progress()
            snap = None
            for link in self.links:
                names = link.due(now)
                if not names:
                    continue
                if snap is None:
                    snap = self._snapshot()
                for name in names:
                    self._send(link, name, snap)

    def _send(self, link: _Link, name: str, s: _Snapshot | None = None) -> bool:
        """Send message ``name`` on ``link``; False when this vehicle has no such message."""
        m = link.conn.mav
        if s is None and name not in ("HEARTBEAT", "AUTOPILOT_VERSION", "HOME_POSITION"):
            s = self._snapshot()
        if name == "HEARTBEAT":
            m.heartbeat_send(mavlink.MAV_TYPE_SURFACE_BOAT, mavlink.MAV_AUTOPILOT_ARDUPILOTMEGA,
                             self._base_mode(), self.mode,
                             mavlink.MAV_STATE_ACTIVE if self.armed else mavlink.MAV_STATE_STANDBY)
        elif name == "GLOBAL_POSITION_INT":
            m.global_position_int_send(s.time_boot_ms, s.lat_e7, s.lon_e7, 0, 0, s.vx_cm,
                                       s.vy_cm, 0, s.hdg_cdeg)
        elif name == "ATTITUDE":
            m.attitude_send(s.time_boot_ms, 0.0, 0.0, s.yaw, 0.0, 0.0, s.yawspeed)
        elif name == "GPS_RAW_INT":
            m.gps_raw_int_send(s.time_usec, s.fix_type, s.lat_e7, s.lon_e7, 0, s.eph, 65535,
                               round(s.groundspeed * 100), s.cog_cdeg,
                               10 if s.fix_type >= 3 else 0)
        elif name == "VFR_HUD":
            m.vfr_hud_send(s.airspeed, s.groundspeed, (s.hdg_cdeg // 100) % 360,
                           s.throttle_pct, 0.0, 0.0)
        elif name == "SYS_STATUS":
            m.sys_status_send(_SENSORS, _SENSORS, _HEALTH, 100, 12600, -1, -1, 0, 0, 0, 0,
                              0, 0)
        elif name == "LOCAL_POSITION_NED":
            m.local_position_ned_send(s.time_boot_ms, s.x, s.y, 0.0, s.vx, s.vy, 0.0)
        elif name == "SYSTEM_TIME":
            m.system_time_send(int((self._boot_unix_s + self.t) * 1e6), s.time_boot_ms)
        elif name == "MISSION_CURRENT":
            ms = self.missions
            state = (mavlink.MISSION_STATE_NO_MISSION if not ms.items
                     else mavlink.MISSION_STATE_COMPLETE if self._mission_done
                     else mavlink.MISSION_STATE_ACTIVE if self._follower is not None
                     else mavlink.MISSION_STATE_NOT_STARTED)
            m.mission_current_send(ms.current, len(ms.items), state,
                                   1 if self.mode == MODE_AUTO else 2)
        elif name == "HOME_POSITION":
            lat, lon = self.home
            north, east = geodetic_to_ned(lat, lon, *self.origin)
            m.home_position_send(round(lat * 1e7), round(lon * 1e7), 0, float(north),
                                 float(east), 0.0, [1.0, 0.0, 0.0, 0.0], 0.0, 0.0, 0.0,
                                 int(self.t * 1e6))
        elif name == "AUTOPILOT_VERSION":
            custom = list(__version__.encode("ascii")[:8].ljust(8, b"\0"))
            m.autopilot_version_send(_CAPABILITIES, _FIRMWARE_VERSION, 0, 0, 0, custom,
                                     [0] * 8, [0] * 8, 0, 0, 0x7573766700000001)
        else:
            return False
        return True

    def _status_text(self, severity: int, text: str) -> None:
        for link in self.links:
            link.conn.mav.statustext_send(severity, text.encode("ascii", "replace")[:50])

    def _event(self, kind: str, detail: str) -> None:
        self.events.append((self.t, kind, detail))

    # ------------------------------------------------------------------ receiving
    def _poll(self, link: _Link, now: float) -> None:
        conn = link.conn
        for _ in range(200):  # bounded: a flood cannot starve the physics
            try:
                msg = conn.recv_msg()
            except OSError as exc:
                self._event("link", f"{link.url}: receive failed ({exc})")
                break
            if msg is None:
                break
            mtype = msg.get_type()
            if mtype == "BAD_DATA":
                self.bad_data += 1
                continue
            if msg.get_srcSystem() == SYSTEM_ID and msg.get_srcComponent() == COMPONENT_ID:
                continue  # our own messages looped back
            self.received[mtype] += 1
            handler = _HANDLERS.get(mtype)
            if handler is None:
                continue
            try:
                with self._lock:
                    handler(self, link, msg, now)
            except Exception:  # a malformed message must not end the vehicle
                self.handler_errors += 1
                _log.exception("sitl: handling %s from %s failed", mtype, link.url)
        link.close_dead_tcp_client()

    def _for_me(self, msg) -> bool:
        ts = getattr(msg, "target_system", 0)
        tc = getattr(msg, "target_component", 0)
        return ts in (0, SYSTEM_ID) and tc in (0, COMPONENT_ID, mavlink.MAV_COMP_ID_ALL)

    def _ack(self, link: _Link, msg, command: int, result: int) -> None:
        link.conn.mav.command_ack_send(command, result, 0, 0, msg.get_srcSystem(),
                                       msg.get_srcComponent())

    # setpoints --------------------------------------------------------------
    def _on_position_target(self, link, msg, now) -> None:
        if not self._for_me(msg):
            return
        if msg.coordinate_frame != mavlink.MAV_FRAME_BODY_NED or \
                msg.type_mask != TYPE_MASK_VELOCITY_YAW_RATE:
            self.setpoints_rejected += 1
            return
        if self.mode != MODE_GUIDED:
            self.setpoints_ignored += 1
            return
        if not (math.isfinite(msg.vx) and math.isfinite(msg.yaw_rate)):
            self.setpoints_rejected += 1
            return
        self._guided_u = float(msg.vx)
        self._guided_r = float(msg.yaw_rate)
        self.last_setpoint_t = self.t
        self.setpoints_accepted += 1

    # modes and arming -----------------------------------------------------------
    def _set_mode(self, custom_mode: int) -> int:
        """Switch to a Rover mode; the MAV_RESULT."""
        custom_mode = int(custom_mode)
        if custom_mode not in SUPPORTED_MODES:
            return mavlink.MAV_RESULT_DENIED
        if custom_mode == MODE_AUTO and not self.missions.waypoints():
            self._status_text(mavlink.MAV_SEVERITY_WARNING, "AUTO: no mission waypoints")
            return mavlink.MAV_RESULT_FAILED
        if custom_mode != self.mode:
            self._event("mode", f"{mode_name(self.mode)} -> {mode_name(custom_mode)}")
            self.mode = custom_mode
            self._restart_auto()
            if custom_mode == MODE_GUIDED:
                self.last_setpoint_t = None  # no stale target from an earlier GUIDED
        return mavlink.MAV_RESULT_ACCEPTED

    def _set_armed(self, armed: bool) -> int:
        if armed != self.armed:
            self.armed = armed
            self._restart_auto()
            if armed:  # ArduPilot sets home where the vehicle is armed
                sen = self._sensors
                lat_e7, lon_e7 = self._geodetic(sen.fix_x, sen.fix_y)
                self.home = (lat_e7 / 1e7, lon_e7 / 1e7)
            self._event("armed", "armed" if armed else "disarmed")
        return mavlink.MAV_RESULT_ACCEPTED

    def _on_set_mode(self, link, msg, now) -> None:
        if msg.target_system not in (0, SYSTEM_ID):
            return
        result = self._set_mode(msg.custom_mode)
        self._ack(link, msg, mavlink.MAVLINK_MSG_ID_SET_MODE, result)

    # commands ---------------------------------------------------------------
    def _on_command(self, link, msg, now) -> None:
        if not self._for_me(msg):
            return
        cmd = msg.command
        p = (msg.param1, msg.param2, msg.param3, msg.param4)
        result = mavlink.MAV_RESULT_ACCEPTED
        after = None
        if cmd == mavlink.MAV_CMD_DO_SET_MODE:
            result = self._set_mode(p[1])
        elif cmd == mavlink.MAV_CMD_COMPONENT_ARM_DISARM:
            if p[0] not in (0.0, 1.0):
                result = mavlink.MAV_RESULT_DENIED
            else:
                result = self._set_armed(p[0] == 1.0)
        elif cmd == mavlink.MAV_CMD_REQUEST_MESSAGE:
            name = _STREAM_NAMES.get(int(p[0]), {
                mavlink.MAVLINK_MSG_ID_HEARTBEAT: "HEARTBEAT",
                mavlink.MAVLINK_MSG_ID_AUTOPILOT_VERSION: "AUTOPILOT_VERSION"}.get(int(p[0])))
            if name is None:
                result = mavlink.MAV_RESULT_UNSUPPORTED
            else:
                after = name
        elif cmd == mavlink.MAV_CMD_REQUEST_AUTOPILOT_CAPABILITIES:
            after = "AUTOPILOT_VERSION"
        elif cmd == mavlink.MAV_CMD_GET_HOME_POSITION:
            after = "HOME_POSITION"
        elif cmd == mavlink.MAV_CMD_SET_MESSAGE_INTERVAL:
            name = _STREAM_NAMES.get(int(p[0]))
            if name is None:
                result = mavlink.MAV_RESULT_UNSUPPORTED
            else:
                interval_us = p[1]
                if interval_us == 0:
                    link.overrides.pop(name, None)
                else:
                    link.overrides[name] = None if interval_us < 0 else interval_us / 1e6
                link.next_due.pop(name, None)
        elif cmd == mavlink.MAV_CMD_GET_MESSAGE_INTERVAL:
            name = _STREAM_NAMES.get(int(p[0]))
            interval = None if name is None else link.interval_s(name)
            self._ack(link, msg, cmd, result)
            link.conn.mav.message_interval_send(
                int(p[0]), -1 if interval is None else round(interval * 1e6))
            return
        elif cmd == mavlink.MAV_CMD_DO_SET_MISSION_CURRENT:
            result = self._set_current(int(p[0]))
        elif cmd == mavlink.MAV_CMD_MISSION_START:
            if int(p[0]) > 0:
                self._set_current(int(p[0]))
            result = self._set_mode(MODE_AUTO)
        else:
            result = mavlink.MAV_RESULT_UNSUPPORTED
        if result == mavlink.MAV_RESULT_UNSUPPORTED:
            what = f" {int(p[0])}" if cmd in (mavlink.MAV_CMD_REQUEST_MESSAGE,
                                              mavlink.MAV_CMD_SET_MESSAGE_INTERVAL) else ""
            self.unsupported[f"{msg.get_type()} {cmd}{what}"] += 1
        self._ack(link, msg, cmd, result)
        if after is not None:
            self._send(link, after)

    def _on_request_data_stream(self, link, msg, now) -> None:
        if not self._for_me(msg):
            return
        names = _DATA_STREAMS.get(msg.req_stream_id, ())
        for name in names:
            if msg.start_stop == 0 or msg.req_message_rate == 0:
                link.overrides[name] = None
            else:
                link.overrides[name] = 1.0 / msg.req_message_rate
            link.next_due.pop(name, None)

    def _on_ftp(self, link, msg, now) -> None:
        """MAVLink FTP: this vehicle has no files. Every request is refused at once (NAK),
        so clients that try FTP first (MAVProxy's parameter download) fall back to the
        plain protocol instead of waiting for their timeout; session resets are ACKed."""
        if msg.target_system not in (0, SYSTEM_ID) or \
                msg.target_component not in (0, COMPONENT_ID):
            return
        seq, session, opcode = struct.unpack_from("<HBB", bytes(msg.payload))
        if opcode in (_FTP_TERMINATE_SESSION, _FTP_RESET_SESSIONS):
            reply, size, data = _FTP_ACK, 0, b""
        else:
            error = _FTP_ERR_FILE_NOT_FOUND if opcode in _FTP_FILE_OPS else \
                _FTP_ERR_UNKNOWN_COMMAND
            reply, size, data = _FTP_NAK, 1, bytes([error])
        payload = struct.pack("<HBBBBBBI", (seq + 1) % 65536, session, reply, size, opcode,
                              0, 0, 0) + data
        link.conn.mav.file_transfer_protocol_send(
            0, msg.get_srcSystem(), msg.get_srcComponent(), list(payload.ljust(251, b"\0")))

    def _on_timesync(self, link, msg, now) -> None:
        if msg.tc1 == 0:
            link.conn.mav.timesync_send(time.monotonic_ns(), msg.ts1)

    # parameters ---------------------------------------------------------------
    def _send_param(self, link: _Link, name: str) -> None:
        p = self.params[name]
        link.conn.mav.param_value_send(name.encode("ascii"), float(p.value), p.param_type,
                                       len(PARAMETERS), PARAMETERS.index(name))

    def _on_param_request_list(self, link, msg, now) -> None:
        if self._for_me(msg):
            for name in PARAMETERS:
                self._send_param(link, name)

    def _on_param_request_read(self, link, msg, now) -> None:
        if not self._for_me(msg):
            return
        if msg.param_index >= 0:
            if msg.param_index < len(PARAMETERS):
                self._send_param(link, PARAMETERS[msg.param_index])
            return
        name = _param_name(msg.param_id)
        if name in self.params:
            self._send_param(link, name)

    def _on_param_set(self, link, msg, now) -> None:
        if not self._for_me(msg):
            return
        name = _param_name(msg.param_id)
        p = self.params.get(name)
        if p is None:
            self._status_text(mavlink.MAV_SEVERITY_WARNING, f"unknown parameter {name}")
            return
        value = float(msg.param_value)
        if not p.writable:
            self._status_text(mavlink.MAV_SEVERITY_WARNING, f"Param write denied ({name})")
        elif name == "SIM_TELEM_HZ" and 0 < value <= 200:
            p.value = value
            for other in self.links:
                other.default_interval_s = 1.0 / value
        elif name == "CRUISE_SPEED" and 0 < value <= 3:
            p.value = value
            self.autopilot = _with_cruise_speed(self.autopilot, value)
        else:
            self._status_text(mavlink.MAV_SEVERITY_WARNING, f"{name}: {value:g} out of range")
        self._send_param(link, name)

    # mission protocol ---------------------------------------------------------------
    def _mission_ack(self, link, msg, result: int, mission_type: int = 0) -> None:
        link.conn.mav.mission_ack_send(msg.get_srcSystem(), msg.get_srcComponent(), result,
                                       mission_type)

    def _on_mission_request_list(self, link, msg, now) -> None:
        if not self._for_me(msg):
            return
        mission_type = getattr(msg, "mission_type", 0)
        count = self.missions.count if mission_type == mavlink.MAV_MISSION_TYPE_MISSION else 0
        link.conn.mav.mission_count_send(msg.get_srcSystem(), msg.get_srcComponent(), count,
                                         mission_type)

    def _item(self, seq: int) -> MissionItem:
        if seq == 0:
            lat, lon = self.home
            return MissionItem(0, mavlink.MAV_FRAME_GLOBAL_INT, mavlink.MAV_CMD_NAV_WAYPOINT,
                               0, 1, 0.0, 0.0, 0.0, 0.0, round(lat * 1e7), round(lon * 1e7),
                               0.0)
        it = self.missions.items[seq - 1]
        return it._replace(current=int(seq == self.missions.current))

    def _on_mission_request(self, link, msg, now) -> None:
        if not self._for_me(msg):
            return
        mission_type = getattr(msg, "mission_type", 0)
        if mission_type != mavlink.MAV_MISSION_TYPE_MISSION or \
                not 0 <= msg.seq < self.missions.count:
            self._mission_ack(link, msg, mavlink.MAV_MISSION_INVALID_SEQUENCE, mission_type)
            return
        it = self._item(msg.seq)
        src, comp = msg.get_srcSystem(), msg.get_srcComponent()
        if msg.get_type() == "MISSION_REQUEST_INT":
            link.conn.mav.mission_item_int_send(
                src, comp, it.seq, it.frame, it.command, it.current, it.autocontinue,
                it.param1, it.param2, it.param3, it.param4, it.x, it.y, it.z, mission_type)
        else:
            link.conn.mav.mission_item_send(
                src, comp, it.seq, _FLOAT_FRAMES.get(it.frame, it.frame), it.command,
                it.current, it.autocontinue,
                it.param1, it.param2, it.param3, it.param4, _float_xy(it.frame, it.x),
                _float_xy(it.frame, it.y), it.z, mission_type)

    def _on_mission_count(self, link, msg, now) -> None:
        if not self._for_me(msg):
            return
        mission_type = getattr(msg, "mission_type", 0)
        if mission_type != mavlink.MAV_MISSION_TYPE_MISSION:
            self._mission_ack(link, msg, mavlink.MAV_MISSION_UNSUPPORTED, mission_type)
            return
        up = self._upload
        if up is not None and (up.link is not link or up.sysid != msg.get_srcSystem()):
            self._mission_ack(link, msg, mavlink.MAV_MISSION_DENIED, mission_type)
            return
        if msg.count > _MAX_ITEMS:
            self._mission_ack(link, msg, mavlink.MAV_MISSION_NO_SPACE, mission_type)
            return
        if msg.count == 0:
            self._upload = None
            self._store_mission([])
            self._mission_ack(link, msg, mavlink.MAV_MISSION_ACCEPTED, mission_type)
            return
        self._upload = _Upload(link, msg.get_srcSystem(), msg.get_srcComponent(), msg.count,
                               mission_type, last_item_wall=now)
        self._request_item(self._upload, now)

    def _request_item(self, up: _Upload, now: float) -> None:
        up.link.conn.mav.mission_request_int_send(up.sysid, up.compid, len(up.items),
                                                  up.mission_type)
        up.last_request_wall = now

    def _on_mission_item(self, link, msg, now) -> None:
        if not self._for_me(msg):
            return
        up = self._upload
        if up is None or up.link is not link or msg.get_srcSystem() != up.sysid:
            return  # not ours: ArduPilot ignores items outside an upload
        if getattr(msg, "mission_type", 0) != up.mission_type:
            return
        if msg.seq != len(up.items):
            if msg.seq > len(up.items):
                self._request_item(up, now)  # ask again for the one missing
            return
        frame = msg.frame
        if frame not in _MISSION_FRAMES:
            self._abort_upload(msg, mavlink.MAV_MISSION_UNSUPPORTED_FRAME)
            return
        if msg.get_type() == "MISSION_ITEM_INT":
            x, y = int(msg.x), int(msg.y)
        else:
            if not (math.isfinite(msg.x) and math.isfinite(msg.y)):
                self._abort_upload(msg, mavlink.MAV_MISSION_INVALID_PARAM5_X)
                return
            x, y = _int_xy(frame, msg.x), _int_xy(frame, msg.y)
        if frame in _GLOBAL_FRAMES and msg.seq > 0 and (
                msg.command == mavlink.MAV_CMD_NAV_WAYPOINT):
            if abs(x) > 900_000_000:
                self._abort_upload(msg, mavlink.MAV_MISSION_INVALID_PARAM5_X)
                return
            if abs(y) > 1_800_000_000:
                self._abort_upload(msg, mavlink.MAV_MISSION_INVALID_PARAM6_Y)
                return
        up.items.append(MissionItem(msg.seq, frame, msg.command, msg.current, msg.autocontinue,
                                    msg.param1, msg.param2, msg.param3, msg.param4, x, y,
                                    msg.z))
        up.last_item_wall = now
        if len(up.items) < up.count:
            self._request_item(up, now)
            return
        self._upload = None
        self._store_mission(up.items)
        self._mission_ack(link, msg, mavlink.MAV_MISSION_ACCEPTED, up.mission_type)

    def _abort_upload(self, msg, result: int) -> None:
        up = self._upload
        self._upload = None
        self._mission_ack(up.link, msg, result, up.mission_type)
        self._event("mission", f"upload refused (MAV_MISSION_RESULT {result})")

    def _upload_timers(self, now: float) -> None:
        up = self._upload
        if up is None:
            return
        with self._lock:
            if now - up.last_item_wall > _UPLOAD_TIMEOUT_S:
                self._upload = None
                up.link.conn.mav.mission_ack_send(up.sysid, up.compid,
                                                  mavlink.MAV_MISSION_OPERATION_CANCELLED,
                                                  up.mission_type)
                self._event("mission", "upload timed out")
            elif now - up.last_request_wall > _UPLOAD_RESEND_S:
                self._request_item(up, now)

    def _store_mission(self, items: Sequence[MissionItem]) -> None:
        self.missions.replace(items)
        self._mission_done = False
        self._restart_auto()  # AUTO restarts on the new mission
        n = len(self.missions.waypoints())
        self._event("mission", f"mission stored: {len(self.missions.items)} items, "
                               f"{n} waypoints")
        if self.mode == MODE_AUTO and n == 0:
            self._set_mode(MODE_HOLD)

    def _on_mission_clear_all(self, link, msg, now) -> None:
        if not self._for_me(msg):
            return
        mission_type = getattr(msg, "mission_type", 0)
        if mission_type in (mavlink.MAV_MISSION_TYPE_MISSION, mavlink.MAV_MISSION_TYPE_ALL):
            self._store_mission([])
        self._mission_ack(link, msg, mavlink.MAV_MISSION_ACCEPTED, mission_type)

    def _set_current(self, seq: int) -> int:
        if not 1 <= seq < self.missions.count:
            return mavlink.MAV_RESULT_DENIED
        self.missions.current = seq
        self._mission_done = False
        self._restart_auto()  # AUTO goes on from there
        return mavlink.MAV_RESULT_ACCEPTED

    def _on_mission_set_current(self, link, msg, now) -> None:
        if not self._for_me(msg):
            return
        self._set_current(msg.seq)
        ms = self.missions
        link.conn.mav.mission_current_send(ms.current, len(ms.items))

    def _on_mission_ack(self, link, msg, now) -> None:
        if msg.type != mavlink.MAV_MISSION_ACCEPTED:
            self._event("mission", f"ground station answered MAV_MISSION_RESULT {msg.type}")


_HANDLERS = {
    "SET_POSITION_TARGET_LOCAL_NED": SitlVehicle._on_position_target,
    "SET_MODE": SitlVehicle._on_set_mode,
    "COMMAND_LONG": SitlVehicle._on_command,
    "COMMAND_INT": SitlVehicle._on_command,
    "REQUEST_DATA_STREAM": SitlVehicle._on_request_data_stream,
    "TIMESYNC": SitlVehicle._on_timesync,
    "FILE_TRANSFER_PROTOCOL": SitlVehicle._on_ftp,
    "PARAM_REQUEST_LIST": SitlVehicle._on_param_request_list,
    "PARAM_REQUEST_READ": SitlVehicle._on_param_request_read,
    "PARAM_SET": SitlVehicle._on_param_set,
    "MISSION_REQUEST_LIST": SitlVehicle._on_mission_request_list,
    "MISSION_REQUEST": SitlVehicle._on_mission_request,
    "MISSION_REQUEST_INT": SitlVehicle._on_mission_request,
    "MISSION_COUNT": SitlVehicle._on_mission_count,
    "MISSION_ITEM": SitlVehicle._on_mission_item,
    "MISSION_ITEM_INT": SitlVehicle._on_mission_item,
    "MISSION_CLEAR_ALL": SitlVehicle._on_mission_clear_all,
    "MISSION_SET_CURRENT": SitlVehicle._on_mission_set_current,
    "MISSION_ACK": SitlVehicle._on_mission_ack,
}
"""What the vehicle answers (every other message is counted in ``received`` only)."""


def _param_name(param_id) -> str:
    if isinstance(param_id, bytes):
        param_id = param_id.decode("ascii", "replace")
    return str(param_id).rstrip("\0")


def _with_cruise_speed(ap: Autopilot, u_bar: float) -> Autopilot:
    """``ap`` whose AUTO mode cruises at ``u_bar`` (m/s), within the speed policy's
    bounds."""
    sp = ap.scenario.speed
    speed = sp.model_copy(update={"u_bar": u_bar, "u_min": min(sp.u_min, u_bar * 0.999),
                                  "u_max": max(sp.u_max, u_bar)})
    return replace(ap, scenario=ap.scenario.model_copy(update={"speed": speed}))


def _open(url: str):
    """Open one pymavlink connection as system 1, component 1; ConfigError if it fails."""
    return open_link(url, "--mavlink", source_system=SYSTEM_ID, source_component=COMPONENT_ID)
