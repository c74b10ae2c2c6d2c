"""Latency of the real-time loop (``usvgnc bench --runtime``, ``benchmarks/``).

The real :class:`~usvgnc.runtime.loop.Runtime` runs at a fixed rate against an in-process
vehicle that is always GUIDED and armed (a kinematic boat that follows the targets it is
sent), so every period does the whole work of a boat's period: telemetry to local NED,
guidance, the target, the topic messages and, when ``log_dir`` is given, the MCAP log. No
network is involved: what is measured is our loop, not a link.

Figures per rate: the step latency (from the period's deadline to the end of its work:
the sleep's overshoot included) and the guidance step alone (the compiled
:func:`~usvgnc.guidance.mission.guidance_step`), p50 and p99 in ms, and the deadlines
missed. Compilation is excluded (the loop warms the kernel up before its first period).
"""

from __future__ import annotations

import math
import tempfile
import time
from pathlib import Path as FsPath

from usvgnc.runtime.config import parse_run_config
from usvgnc.runtime.loop import Runtime
from usvgnc.runtime.mavlink_common import MODE_GUIDED
from usvgnc.runtime.vehicle import VehicleSnapshot

__all__ = ["InProcessVehicle", "runtime_latency"]

_ORIGIN = (44.40, 8.93)
_SQUARE_LATLON = [(44.400, 8.930), (44.402, 8.930), (44.402, 8.9325), (44.400, 8.9325),
                  (44.400, 8.930)]


def _flat_geodetic(north_m: float, east_m: float) -> tuple[float, float]:
    """Latitude and longitude of a local point, flat earth about the origin (a stand-in for
    the receiver's fix: its cost is not the loop's)."""
    r_earth_m = 6_371_000.0
    lat0, lon0 = _ORIGIN
    return (lat0 + math.degrees(north_m / r_earth_m),
            lon0 + math.degrees(east_m / (r_earth_m * math.cos(math.radians(lat0)))))


class InProcessVehicle:
    """A vehicle without a link: always GUIDED and armed, moving as its targets say."""

    url = "in-process"

    def __init__(self, clock=time.monotonic) -> None:
        self._clock = clock
        self._x = -20.0
        self._y = 5.0
        self._psi = 0.3
        self._vx = 0.0
        self._r = 0.0
        self._at = clock()
        self.targets = 0
        self.hold_requests = 0
        self._advance()

    def _advance(self) -> None:
        """Move on to now, and fix the position (what a telemetry message would bring)."""
        now = self._clock()
        dt = now - self._at
        self._at = now
        self._psi = math.remainder(self._psi + self._r * dt, 2 * math.pi)
        self._x += self._vx * math.cos(self._psi) * dt
        self._y += self._vx * math.sin(self._psi) * dt
        self._latlon = _flat_geodetic(self._x, self._y)

    def snapshot(self) -> VehicleSnapshot:
        now = self._clock()
        lat, lon = self._latlon
        return VehicleSnapshot(1, MODE_GUIDED, True, now, lat, lon,
                               self._vx * math.cos(self._psi), self._vx * math.sin(self._psi),
                               now, self._psi, self._r, now)

    def wait_heartbeat(self, timeout_s: float) -> VehicleSnapshot:
        return self.snapshot()

    def download_mission(self, timeout_s: float) -> list[tuple[float, float]]:
        return list(_SQUARE_LATLON)

    def send_velocity(self, vx_m_s: float, yaw_rate_rad_s: float, time_boot_ms: int) -> bool:
        self._advance()
        self._vx, self._r = vx_m_s, yaw_rate_rad_s
        self.targets += 1
        return True

    def set_mode(self, custom_mode: int) -> bool:
        return True

    def request_hold(self) -> bool:
        self.hold_requests += 1
        return True


def _one_rate(rate_hz: float, duration_s: float, law: str, log_dir: FsPath | None) -> dict:
    cfg = parse_run_config({
        "mission": {"source": "vehicle", "end": "loop", "legs": 0},
        "guidance": {"law": law},
        "runtime": {"rate_hz": rate_hz, "duration_s": duration_s, "live": False},
    }, "<bench>")
    log = None
    if log_dir is not None:
        from usvgnc.runtime.log import LogWriter

        log = LogWriter(log_dir / f"bench_{rate_hz:g}hz.mcap")
    runtime = Runtime(cfg, InProcessVehicle(), source="<bench>", log=log)
    try:
        summary = runtime.run()
    finally:
        if log is not None:
            log.close()
    g = runtime.guidance_stats
    return {"step_p50_ms": summary.p50_s * 1e3, "step_p99_ms": summary.p99_s * 1e3,
            "guidance_p50_ms": g.percentile(50) * 1e3, "guidance_p99_ms": g.percentile(99) * 1e3,
            "missed": summary.missed, "periods": summary.steps}


def runtime_latency(rates_hz=(10.0, 100.0), duration_s: float = 5.0, law: str = "lapierre",
                    log: bool = True) -> dict:
    """``{"runtime_<rate>hz": {step_p50_ms, step_p99_ms, guidance_p50_ms, guidance_p99_ms,
    missed, periods}}`` for each rate, ``duration_s`` of real time each."""
    out = {}
    with tempfile.TemporaryDirectory() as tmp:
        for rate in rates_hz:
            out[f"runtime_{rate:g}hz"] = _one_rate(rate, duration_s, law,
                                                   FsPath(tmp) if log else None)
    return out
