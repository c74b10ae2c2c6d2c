"""``usvgnc sitl [SCENARIO.toml] --mavlink URL [--mavlink URL ...] [--speedup K]``.

Registered on the main app by :func:`register`. The scenario's plant (``[vehicle] model``)
in real time as an ArduPilot Rover boat over MAVLink (:mod:`usvgnc.runtime.sitl`), until
Ctrl-C, SIGTERM or ``--duration``. Without a scenario: Charlie at rest at 44.40 N, 8.93 E.
Exit 0 when stopped; 2 on bad input (one line naming the file or option and the problem).
"""

from __future__ import annotations

import signal
from pathlib import Path
from typing import Annotated

import typer

from usvgnc.cli._common import console, err_console
from usvgnc.cli._common import fail as _fail
from usvgnc.errors import USVError

__all__ = ["DEFAULT_MAVLINK", "register", "sitl"]

DEFAULT_MAVLINK = "udpout:127.0.0.1:14550"
"""Where a ground station listens by default (QGroundControl, MAVProxy
``--master=udpin:0.0.0.0:14550``, MAVSDK ``udpin://0.0.0.0:14550``)."""


def sitl(
    scenario: Annotated[Path | None, typer.Argument(
        metavar="[SCENARIO.toml]",
        help="Scenario file: the plant (vehicle.model), its start (initial.*: at rest "
             "unless initial.u says otherwise), current, sensor noise (navigation.*), "
             "AUTO's guidance law and speed, and geo.origin; omitted: Charlie at rest at "
             "44.40 N, 8.93 E.")] = None,
    mavlink: Annotated[list[str] | None, typer.Option(
        "--mavlink", metavar="URL",
        help="pymavlink connection (repeat for several): udpout:HOST:PORT (to a ground "
             "station), udpin:0.0.0.0:PORT (wait for one), tcpin:0.0.0.0:5760 (serve TCP, "
             "as ArduPilot's SITL), or a serial device. Default: "
             f"{DEFAULT_MAVLINK}.")] = None,
    speedup: Annotated[float, typer.Option(
        help="Simulated seconds per wall-clock second.")] = 1.0,
    rate_hz: Annotated[float, typer.Option(
        "--rate-hz", help="Telemetry rate of every link (Hz); ground stations may change "
                          "it per link.")] = 10.0,
    duration: Annotated[float | None, typer.Option(
        help="Stop after this much simulated time (s); default: run until Ctrl-C.")] = None,
) -> None:
    """Run the simulated boat in real time as an ArduPilot Rover over MAVLink (for ground
    stations and usvgnc run)."""
    from usvgnc.runtime.sitl import SitlVehicle
    from usvgnc.sim.autopilot import load_autopilot

    if duration is not None and not duration > 0:
        _fail(f"--duration: must be > 0 (got {duration:g})")
    urls = list(mavlink or [DEFAULT_MAVLINK])
    try:
        ap = load_autopilot(scenario)
        vehicle = SitlVehicle(ap, urls, speedup=speedup, rate_hz=rate_hz)
    except USVError as exc:
        _fail(str(exc))
    lat, lon = ap.origin
    console.print(f"SITL {ap.model} (system 1) on {', '.join(urls)}; origin {lat:.6f}, "
                  f"{lon:.6f}; speedup {speedup:g}x; Ctrl-C to stop", soft_wrap=True,
                  highlight=False, markup=False)
    previous = signal.signal(signal.SIGTERM, lambda *_: vehicle.request_stop())
    try:
        vehicle.run(duration)
    except KeyboardInterrupt:
        pass  # Ctrl-C is how a SITL is stopped: close the links below and exit 0
    finally:
        signal.signal(signal.SIGTERM, previous)
        vehicle.close()
    err_console.print(f"SITL stopped at t = {vehicle.t:.1f} s", highlight=False)


def register(app: typer.Typer) -> None:
    """Add the ``sitl`` command to ``app``."""
    app.command("sitl")(sitl)
