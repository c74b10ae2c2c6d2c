"""``usvgnc run`` with ``[nmea]``: positions and headings from NMEA 0183 over UDP, through
the project's EKF, drive the guidance; the autopilot only takes the targets. When the
sentences stop, the navigation goes stale and HOLD is asked for."""

from __future__ import annotations

import math
import socket
import threading
import time

from fake_autopilot import WAYPOINTS, FakeAutopilot
from mavlink_peers import free_port
from nmea_sentences import gga, hdt

from usvgnc.geo.geodesy import ned_to_geodetic
from usvgnc.runtime.config import parse_run_config
from usvgnc.runtime.loop import Runtime
from usvgnc.runtime.mavlink_common import MODE_GUIDED, MODE_HOLD
from usvgnc.runtime.session import nmea_navigation
from usvgnc.runtime.vehicle import MavlinkVehicle


class _NmeaTalker:
    """Sends GGA (5 Hz) and HDT (10 Hz) of the fake autopilot's boat, plus garbage."""

    def __init__(self, ap: FakeAutopilot, port: int) -> None:
        self.ap = ap
        self.port = port
        self.on = True
        self._stop = threading.Event()
        self._sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self._thread = threading.Thread(target=self._loop, daemon=True)
        self._thread.start()

    def _send(self, line: str) -> None:
        self._sock.sendto((line + "\r\n").encode(), ("127.0.0.1", self.port))

    def _loop(self) -> None:
        k = 0
        t0 = time.monotonic()
        while not self._stop.wait(0.1):
            if not self.on:
                continue
            lat, lon = ned_to_geodetic(self.ap.x, self.ap.y, *self.ap.origin)
            self._send(hdt(self.ap.psi))
            if k % 2 == 0:
                self._send(gga(time.monotonic() - t0, float(lat), float(lon)))
            if k % 10 == 5:
                self._send("$GPGGA,garbage*00")
            k += 1

    def close(self) -> None:
        self._stop.set()
        self._thread.join(timeout=2.0)
        self._sock.close()


def test_nmea_navigation_drives_the_guidance_and_its_silence_asks_for_hold(tmp_path):
    mission = tmp_path / "mission.waypoints"
    mission.write_text(WAYPOINTS)
    port = free_port()
    nmea_port = free_port()
    cfg = parse_run_config({
        "link": {"mavlink": f"udpin:127.0.0.1:{port}", "heartbeat_wait_s": 10},
        "mission": {"file": str(mission)},
        "nmea": {"url": f"udpin:127.0.0.1:{nmea_port}"},
        "runtime": {"rate_hz": 10.0, "nav_timeout_s": 1.0, "duration_s": 30.0, "live": False},
    }, "test.toml")
    vehicle = MavlinkVehicle(cfg.link.mavlink)
    ap = FakeAutopilot(port)
    ap.send_position = False  # the autopilot's telemetry is not used
    ap.set_state(mode=MODE_GUIDED, armed=True)
    sources = []

    def nav_factory(origin):
        sources.append(nmea_navigation(cfg, origin))
        return sources[-1]

    runtime = Runtime(cfg, vehicle, source="test.toml", nav_factory=nav_factory)
    thread = threading.Thread(target=runtime.run, daemon=True)
    talker = _NmeaTalker(ap, nmea_port)
    try:
        thread.start()
        t0 = time.monotonic()
        while len(ap.setpoints) < 30:
            assert time.monotonic() - t0 < 20.0, "no targets from NMEA navigation"
            time.sleep(0.05)
        nav = runtime.latest["/navigation"]
        assert nav["source"] == "nmea"
        assert math.hypot(nav["x"] - ap.x, nav["y"] - ap.y) < 1.0  # exact fixes: close
        assert abs(math.remainder(nav["psi"] - ap.psi, 2 * math.pi)) < math.radians(2.0)
        assert ap.x > 0.5  # it moves up the first leg
        counters = sources[0].reader.counters
        assert counters["garbage"] + counters["checksum"] >= 1
        assert counters["accepted"] >= 20
        talker.on = False
        t_quiet = time.monotonic()
        while not any(m == MODE_HOLD and t > t_quiet for t, m in ap.mode_requests):
            assert time.monotonic() - t_quiet < 1.0 + 1.0 + 0.5, "no HOLD on stale NMEA"
            time.sleep(0.02)
    finally:
        runtime._stop_reason = runtime._stop_reason or "test over"
        thread.join(timeout=5.0)
        talker.close()
        ap.close()
        vehicle.close()
        for s in sources:
            s.close()
