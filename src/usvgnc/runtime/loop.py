"""The real-time guidance loop of ``usvgnc run``: navigation in, GUIDED targets out, at a
fixed rate on the monotonic clock, with the failsafes a companion computer owes its boat.

Each period (``1 / rate_hz``):

1. the operator's commands from a supervising page, if any (stop; a new path);
2. the vehicle's state (mode, armed, last heartbeat) and the navigation solution (the
   autopilot's telemetry, or NMEA fixes through the project's EKF);
3. the decision to command: only while the link is up, the navigation fresh, and the
   autopilot in GUIDED and armed. Otherwise nothing is sent, and guidance does not run
   (the path point waits where it was);
4. guidance (:class:`~usvgnc.runtime.core.GuidanceRunner`, the simulator's compiled step)
   and one SET_POSITION_TARGET_LOCAL_NED (surge speed, yaw rate);
5. the log (MCAP) and the live view: navigation, guidance, command, events, timing.

Failsafes:

- stale navigation (no position for ``nav_timeout_s``) or a lost link (no heartbeat for
  ``link_timeout_s``): stop commanding and ask for HOLD at once, again every second while
  it lasts. Commanding resumes only when an operator selects GUIDED again (the vehicle is
  in HOLD by then);
- the operator takes the mode away from GUIDED (or disarms): nothing more is sent, from
  that period on, until GUIDED and armed again;
- the path end: the mission's end action (``stop``: ask for HOLD and finish; ``circle``:
  keep the safety manoeuvre; ``reverse``/``loop``: as in simulation);
- Ctrl-C, the supervisor's stop, ``duration_s`` or an error: ask for HOLD if we were
  commanding, then close the log.
"""

from __future__ import annotations

import collections
import math
import time
from dataclasses import dataclass, field
from typing import NamedTuple, Protocol

import numpy as np

from usvgnc import __version__
from usvgnc.errors import ConfigError
from usvgnc.geo.geodesy import ned_to_geodetic
from usvgnc.guidance.mission import MODE_STOP
from usvgnc.guidance.types import NavSolution
from usvgnc.runtime.core import GuidanceRunner, mission_path
from usvgnc.runtime.log import path_message
from usvgnc.runtime.mavlink_common import MODE_GUIDED, mode_name

__all__ = [
    "LatencyStats",
    "NavReading",
    "NavigationSource",
    "RunSummary",
    "Runtime",
    "TelemetryNavigation",
]

_HOLD_REPEAT_S = 1.0
"""While a failsafe lasts, HOLD is asked for again this often (s)."""


class NavReading(NamedTuple):
    """A navigation solution with the age of its newest position fix, and its latitude and
    longitude when the source has them (None: computed from ``nav`` about the origin)."""

    nav: NavSolution
    fix_age_s: float
    source: str
    lat_deg: float | None = None
    lon_deg: float | None = None


class NavigationSource(Protocol):
    """Where positions and headings come from."""

    def read(self, now: float, references: tuple[float, float] | None) -> NavReading | None:
        """The solution at ``now`` (monotonic s); ``references``: the ``(u_ref, r_ref)``
        sent over the last period, None when nothing was. None while there is none yet."""


class TelemetryNavigation:
    """The autopilot's own solution, from its MAVLink telemetry."""

    def __init__(self, vehicle, origin: tuple[float, float]) -> None:
        self._vehicle = vehicle
        self._origin = origin

    def read(self, now: float, references: tuple[float, float] | None) -> NavReading | None:
        snap = self._vehicle.snapshot()
        nav = snap.navigation(self._origin)
        if nav is None or not all(math.isfinite(v) for v in nav):
            return None  # none yet, or a corrupt message: no navigation, hence no command
        age = max(0.0, now - min(snap.position_at, snap.attitude_at))
        return NavReading(nav, age, "mavlink", snap.lat_deg, snap.lon_deg)


class NmeaNavigation:
    """NMEA 0183 fixes through the project's EKF (:class:`usvgnc.runtime.nmea.NmeaNavigator`
    over its :class:`~usvgnc.runtime.nmea.NmeaReader`); the references sent drive the
    filter's prediction (nothing sent: its hold model)."""

    def __init__(self, navigator, reader) -> None:
        self.navigator = navigator
        self.reader = reader

    def read(self, now: float, references: tuple[float, float] | None) -> NavReading | None:
        if references is None:
            self.navigator.set_references(None)
        else:
            self.navigator.set_references(*references)
        nav = self.navigator.solution(now)
        if nav is None or not all(math.isfinite(v) for v in nav):
            return None
        return NavReading(nav, max(0.0, self.navigator.fix_age_s(now)), "nmea")

    def close(self) -> None:
        self.reader.close()


class LatencyStats:
    """Step latencies (the last ``window`` of them) and the deadlines missed."""

    def __init__(self, window: int = 10_000) -> None:
        self._lat = collections.deque(maxlen=window)
        self.missed = 0
        self._cached: tuple[float, float] | None = None
        self._at = -math.inf

    def add(self, latency_s: float, missed: bool) -> None:
        self._lat.append(latency_s)
        self.missed += int(missed)

    def percentile(self, q: float) -> float:
        """The ``q``-th percentile of the latencies (s); 0 with none yet."""
        return float(np.percentile(np.fromiter(self._lat, float), q)) if self._lat else 0.0

    def percentiles(self, now: float, every_s: float = 1.0) -> tuple[float, float]:
        """``(p50, p99)``, recomputed at most every ``every_s`` (a percentile over the
        whole window costs more than a guidance step)."""
        if now - self._at >= every_s or self._cached is None:
            self._cached = (self.percentile(50), self.percentile(99))
            self._at = now
        return self._cached


@dataclass
class RunSummary:
    """How a run went."""

    steps: int = 0
    commands_sent: int = 0
    end_reason: str = ""
    p50_s: float = 0.0
    p99_s: float = 0.0
    missed: int = 0
    events: list[tuple[float, str, str]] = field(default_factory=list)


class Runtime:
    """One ``usvgnc run``: see the module docstring.

    Parameters
    ----------
    cfg : RunConfig
    vehicle : MavlinkVehicle
        An open link (or an object with its methods).
    base_dir, source : where the configuration came from (mission files are relative to
        ``base_dir``; ``source`` names the file in error messages).
    nav_factory : callable, optional
        ``nav_factory(origin) -> NavigationSource``; default: the autopilot's telemetry.
    log : LogWriter, optional
        Receives every topic message.
    supervisor : SupervisorLink, optional
        Receives every topic message; its commands are applied.
    on_update : callable, optional
        ``on_update(runtime)`` after each period (the live view).
    config_text : str
        The configuration file's text, for the log's ``/meta``.
    """

    def __init__(self, cfg, vehicle, *, base_dir=None, source: str = "<run config>",
                 nav_factory=None, log=None, supervisor=None, on_update=None,
                 config_text: str = "", clock=time.monotonic, sleep=time.sleep) -> None:
        self.cfg = cfg
        self.vehicle = vehicle
        self.base_dir = base_dir
        self.source = source
        self._nav_factory = nav_factory or (lambda origin: TelemetryNavigation(vehicle, origin))
        self.log = log
        self.supervisor = supervisor
        self.on_update = on_update
        self.config_text = config_text
        self.clock = clock
        self.sleep = sleep
        self.period_s = 1.0 / cfg.runtime.rate_hz
        self._time_scale = cfg.runtime.time_scale
        self.stats = LatencyStats()
        self.guidance_stats = LatencyStats()
        """Durations of the guidance steps alone (s)."""
        self.summary = RunSummary()
        self.latest: dict[str, dict] = {}
        self.origin: tuple[float, float] | None = None
        self.guidance: GuidanceRunner | None = None
        self._t0 = clock()
        self._loop_t0 = self._t0  # the first period's deadline (set again by run())
        self._commanding = False
        self._ever_commanded = False
        self._failsafe: str | None = None
        self._hold_pending = False
        self._last_hold_request = -math.inf
        self._last_mode: int | None = None
        self._last_armed: bool | None = None
        self._last_guidance_at: float | None = None
        self._u_ref = 0.0
        self._r_ref = 0.0
        self._stop_reason: str | None = None

    # ------------------------------------------------------------------ output
    def t(self) -> float:
        """Seconds since the run started (vehicle time: wall-clock time x ``time_scale``)."""
        return (self.clock() - self._t0) * self._time_scale

    def emit(self, topic: str, data: dict) -> None:
        """One topic message to the log, the supervisor and the live view."""
        self.latest[topic] = data
        if self.log is not None:
            self.log.write(topic, data)
        if self.supervisor is not None:
            self.supervisor.publish(topic, data)

    def event(self, kind: str, detail: str) -> None:
        """An ``/event`` message."""
        t = self.t()
        self.summary.events.append((t, kind, detail))
        self.emit("/event", {"t": t, "kind": kind, "detail": detail})

    # ------------------------------------------------------------------ set-up
    def start(self) -> None:
        """Wait for the autopilot, get the mission, build the guidance, log the start."""
        from_file = self.cfg.mission.resolved_source == "file"
        path = self._path(None) if from_file else None  # a bad file fails before the wait
        snap = self.vehicle.wait_heartbeat(self.cfg.link.heartbeat_wait_s)
        self._t0 = self.clock()
        self.event("link", f"connected to system {snap.system} ({self.vehicle.url}), "
                           f"mode {snap.mode_name}, {'armed' if snap.armed else 'disarmed'}")
        if not from_file:
            waypoints = self.vehicle.download_mission(self.cfg.mission.download_timeout_s)
            self.event("mission", f"downloaded {len(waypoints)} waypoints from the vehicle")
            path = self._path(waypoints)
        self.guidance = GuidanceRunner(self.cfg, path)
        self.guidance.warm_up()
        self.nav_source = self._nav_factory(self.origin)
        self.emit("/meta", {
            "t": self.t(), "version": __version__, "source": "run",
            "law": self.cfg.guidance.law, "plant": self.cfg.vehicle.model,
            "rate_hz": self.cfg.runtime.rate_hz / self._time_scale,  # per vehicle second
            "origin_lat_deg": self.origin[0],
            "origin_lon_deg": self.origin[1],
            "start_unix_s": time.time() - (self.clock() - self._t0),
            "config": self.config_text})
        self.emit("/path", path_message(path, self.t()))
        self.event("mission", f"path of {path.length:.1f} m about origin "
                              f"{self.origin[0]:.7f}, {self.origin[1]:.7f}")
        if self.cfg.runtime.take_control:
            self.vehicle.set_mode(MODE_GUIDED)
            self.event("mode", "asked for GUIDED (take_control = true)")

    def _path(self, waypoints):
        path = mission_path(self.cfg, self.base_dir, self.source, waypoints)
        self.origin = path.geodetic_origin or self.cfg.geo.origin
        if self.origin is None:
            raise ConfigError(f"{self.source}: geo.origin: a mission in local metres needs "
                              "the geodetic origin of its frame (geo.origin = [lat, lon])")
        return path

    # ------------------------------------------------------------------ the loop
    def run(self) -> RunSummary:
        """Start, then run periods until the mission ends, ``duration_s`` passes, the
        supervisor stops it or Ctrl-C; HOLD is asked for on every way out once commanded."""
        try:
            self.start()
            next_deadline = self._loop_t0 = self.clock()  # duration_s counts from here
            while self._stop_reason is None:
                now = self.clock()
                if now < next_deadline:
                    self.sleep(next_deadline - now)
                self.step(next_deadline)
                next_deadline += self.period_s
                now = self.clock()
                if now > next_deadline:  # overran: skip the periods already gone
                    skipped = math.ceil((now - next_deadline) / self.period_s)
                    self.stats.missed += skipped
                    next_deadline += skipped * self.period_s
        except KeyboardInterrupt:
            self._stop_reason = "interrupted (Ctrl-C)"
            raise
        except BaseException as exc:
            self._stop_reason = self._stop_reason or f"error: {exc}"
            raise
        finally:
            self._finish()
        return self.summary

    def _finish(self) -> None:
        if self._ever_commanded:
            snap = self.vehicle.snapshot()
            if snap.mode == MODE_GUIDED or self._commanding:
                self.vehicle.request_hold()
                self._emit_safe("stop", "asked for HOLD on exit")
        self.summary.end_reason = self._stop_reason or "stopped"
        self.summary.p50_s = self.stats.percentile(50)
        self.summary.p99_s = self.stats.percentile(99)
        self.summary.missed = self.stats.missed
        self._emit_safe("stop", f"run ended: {self.summary.end_reason}")

    def _emit_safe(self, kind: str, detail: str) -> None:
        try:
            self.event(kind, detail)
        except (OSError, ValueError):
            pass  # the log is closed or its disk is gone: the summary still has it

    def step(self, deadline: float) -> None:
        """One period whose start was due at ``deadline`` (monotonic s)."""
        now = self.clock()
        t = (now - self._t0) * self._time_scale
        self._apply_operator_commands()
        snap = self.vehicle.snapshot()
        self._track_mode(snap)
        reading = self.nav_source.read(now, (self._u_ref, self._r_ref) if self._commanding
                                       else None)
        reason = self._reason_not_to_command(snap, reading, now)
        if reason in ("link_lost", "stale_nav"):
            self._failsafe_hold(reason, now)
        else:
            self._failsafe = None
            reason = self._after_failsafe(snap, reason, now)
        if reading is not None:
            self.emit("/navigation", self._navigation_message(t, reading))
        sent = False
        if reason == "guided":
            sent = self._guide(t, now, reading)
        else:
            self._last_guidance_at = None
            if self._commanding:
                self.event("mode", f"stopped commanding: {reason.replace('_', ' ')}")
            self._commanding = False
        self.emit("/command", {"t": t, "vx": self._u_ref if sent else 0.0,
                               "yaw_rate": self._r_ref if sent else 0.0, "sent": sent,
                               "reason": reason})
        self._timing(t, deadline)
        self.summary.steps += 1
        duration = self.cfg.runtime.duration_s
        looped = (now - self._loop_t0) * self._time_scale
        if duration is not None and looped >= duration and self._stop_reason is None:
            self._stop_reason = f"duration_s = {duration:g} s reached"
        if self.on_update is not None:
            self.on_update(self)

    def _reason_not_to_command(self, snap, reading: NavReading | None, now: float) -> str:
        if snap.heartbeat_at is None or now - snap.heartbeat_at > self.cfg.link.link_timeout_s:
            return "link_lost"
        if reading is None or reading.fix_age_s > self.cfg.runtime.nav_timeout_s:
            return "stale_nav"
        if snap.mode != MODE_GUIDED:
            return "not_guided"
        if not snap.armed:
            return "disarmed"
        if self.guidance.finished and self.guidance.state.mode == MODE_STOP:
            return "mission_done"
        return "guided"

    def _after_failsafe(self, snap, reason: str, now: float) -> str:
        """Once a failsafe has asked for HOLD, commanding waits until the vehicle has been
        seen out of GUIDED: an operator's selection of GUIDED, not a link that came back,
        resumes it. Meanwhile HOLD is asked for again every second."""
        if not self._hold_pending:
            return reason
        if snap.mode != MODE_GUIDED:
            self._hold_pending = False
            return reason
        if now - self._last_hold_request >= _HOLD_REPEAT_S:
            self.vehicle.request_hold()
            self._last_hold_request = now
        return "failsafe_hold"

    def _failsafe_hold(self, reason: str, now: float) -> None:
        """Stale navigation or a lost link while we were commanding: ask for HOLD at once,
        and every second while the vehicle stays in GUIDED (or cannot be heard). A vehicle
        we were not commanding (waiting for navigation, or in another's hands) is left as
        it is."""
        snap = self.vehicle.snapshot()
        if self._failsafe != reason:
            self._failsafe = reason
            self._hold_pending = self._hold_pending or self._commanding
            if self._commanding:
                self.event("failsafe", {"link_lost": "link lost", "stale_nav":
                                        "navigation stale"}[reason] + ": asking for HOLD")
        if reason == "stale_nav" and snap.mode != MODE_GUIDED:
            self._hold_pending = False  # out of GUIDED: in HOLD, or an operator took over
        if self._hold_pending and now - self._last_hold_request >= _HOLD_REPEAT_S:
            self.vehicle.request_hold()
            self._last_hold_request = now

    def _guide(self, t: float, now: float, reading: NavReading) -> bool:
        dt = self.period_s if self._last_guidance_at is None else \
            min(max(now - self._last_guidance_at, 0.2 * self.period_s), 3.0 * self.period_s)
        self._last_guidance_at = now
        t0 = time.perf_counter()
        out = self.guidance.step(reading.nav, dt * self._time_scale)
        self.guidance_stats.add(time.perf_counter() - t0, False)
        self._u_ref, self._r_ref = out.u_ref, out.r_ref
        e = out.errors
        self.emit("/guidance", {
            "t": t, "s": e.s, "s_dot": e.s_dot, "s1": e.s1, "y1": e.y1, "beta": e.beta,
            "phi": e.phi, "c_c": e.c_c, "psi_f": e.psi_f, "x_p": e.x_p, "y_p": e.y_p,
            "u_ref": out.u_ref, "r_ref": out.r_ref, "mode": out.mode, "leg": out.leg,
            "direction": out.direction})
        if not self._commanding:
            self.event("mode", "commanding: GUIDED and armed, navigation fresh")
        self._commanding = True
        self._ever_commanded = True
        if out.mode == MODE_STOP:
            self.vehicle.send_velocity(0.0, 0.0, int(t * 1000))
            self.vehicle.request_hold()
            self.event("end", "path end: stop, asked for HOLD")
            self._commanding = False
            self._stop_reason = "mission complete"
            return True
        sent = self.vehicle.send_velocity(out.u_ref, out.r_ref, int(t * 1000))
        self.summary.commands_sent += int(sent)
        return sent

    def _track_mode(self, snap) -> None:
        if snap.mode != self._last_mode and snap.mode is not None:
            self.event("mode", f"vehicle mode {mode_name(snap.mode)}")
            self._last_mode = snap.mode
        if snap.armed != self._last_armed and snap.heartbeat_at is not None:
            self.event("armed", "armed" if snap.armed else "disarmed")
            self._last_armed = snap.armed

    def _navigation_message(self, t: float, reading: NavReading) -> dict:
        n = reading.nav
        lat, lon = reading.lat_deg, reading.lon_deg
        if lat is None or lon is None:
            lat, lon = ned_to_geodetic(n.x, n.y, self.origin[0], self.origin[1])
        return {"t": t, "x": n.x, "y": n.y, "psi": n.psi, "u": n.u, "r": n.r, "vx": n.vx,
                "vy": n.vy, "current_n": n.current_n, "current_e": n.current_e,
                "lat_deg": float(lat), "lon_deg": float(lon),
                "fix_age_s": float(reading.fix_age_s), "source": reading.source}

    def _timing(self, t: float, deadline: float) -> None:
        done = self.clock()
        latency = done - deadline
        missed = latency > self.period_s
        self.stats.add(latency, missed)
        p50, p99 = self.stats.percentiles(done)
        self.emit("/timing", {"t": t, "latency_s": latency, "period_s": self.period_s,
                              "missed": self.stats.missed, "p50_s": p50, "p99_s": p99})

    # ------------------------------------------------------------------ operator
    def _apply_operator_commands(self) -> None:
        if self.supervisor is None:
            return
        for cmd in self.supervisor.commands():
            kind = cmd.get("command")
            if kind == "stop":
                self.event("operator", "stop from the supervisor: asking for HOLD")
                self.vehicle.request_hold()
                self._stop_reason = "stopped by the operator"
            elif kind == "path":
                self._replace_path(cmd)
            else:
                self.event("operator", f"ignored unknown command {kind!r}")

    def _replace_path(self, cmd: dict) -> None:
        from usvgnc.sim.scenario import Scenario, build_path, parse_scenario

        origin = cmd.get("origin")
        if origin is not None and tuple(float(v) for v in origin) != tuple(self.origin):
            self.event("operator", f"new path refused: its origin {list(origin)} is not the "
                                   f"run's {list(self.origin)}")
            return
        table = cmd.get("path")
        if isinstance(table, dict) and table.get("kind") == "file":
            self.event("operator", "new path refused: send the points, not a file name")
            return
        try:
            section = parse_scenario({"path": table}, "supervisor", model=Scenario).path
            path = build_path(section, None, "supervisor")
        except ConfigError as exc:
            self.event("operator", f"new path refused: {exc}")
            return
        self.guidance.replace_path(path)
        self.emit("/path", path_message(path, self.t()))
        self.event("path", f"new path from the supervisor: {path.length:.1f} m")
