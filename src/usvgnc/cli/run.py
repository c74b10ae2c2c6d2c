"""``usvgnc run CONFIG.toml``: the real-time guidance loop against a vehicle.

Registered on the main app by :func:`register`. Exit 0 when the run ends (mission done,
``duration_s``, the supervisor's stop); 2 on a bad configuration (one line naming the file,
the key and the problem); 1 when the vehicle does not answer; 130 on Ctrl-C (after asking
the vehicle for HOLD and closing the log).
"""

from __future__ import annotations

import math
import time
from pathlib import Path
from typing import Annotated

import typer
from rich.live import Live
from rich.table import Table
from rich.text import Text

from usvgnc.cli._common import console, err_console
from usvgnc.cli._common import fail as _fail
from usvgnc.errors import USVError

__all__ = ["register", "run", "status_table"]

_REFRESH_S = 0.25


def _fmt(value, spec: str, unit: str = "") -> str:
    if value is None or (isinstance(value, float) and not math.isfinite(value)):
        return "-"
    return f"{value:{spec}}{unit}"


def status_table(runtime) -> Table:
    """The live view of a run: link, mode, navigation, errors, references, timing, events."""
    snap = runtime.vehicle.snapshot()
    nav = runtime.latest.get("/navigation", {})
    gui = runtime.latest.get("/guidance", {})
    cmd = runtime.latest.get("/command", {})
    tim = runtime.latest.get("/timing", {})
    now = runtime.clock()
    hb_age = None if snap.heartbeat_at is None else now - snap.heartbeat_at
    r_ref_deg_s = math.degrees(gui["r_ref"]) if "r_ref" in gui else None
    rows = [
        ("link", f"{runtime.vehicle.url}  heartbeat {_fmt(hb_age, '.1f', ' s')} ago"),
        ("vehicle", f"{snap.mode_name}, {'ARMED' if snap.armed else 'disarmed'}"),
        ("commanding", f"{'yes' if cmd.get('sent') else 'no'} ({cmd.get('reason', '-')})"),
        ("navigation", f"{nav.get('source', '-')}  fix age "
                       f"{_fmt(nav.get('fix_age_s'), '.1f', ' s')}  x {_fmt(nav.get('x'), '.1f')}"
                       f"  y {_fmt(nav.get('y'), '.1f')} m"),
        ("errors", f"y1 {_fmt(gui.get('y1'), '+.2f', ' m')}  "
                   f"s {_fmt(gui.get('s'), '.1f', ' m')}"),
        ("references", f"u* {_fmt(gui.get('u_ref'), '.2f', ' m/s')}  r* "
                       f"{_fmt(r_ref_deg_s, '+.2f', ' deg/s')}"),
        ("loop", f"p50 {_fmt(tim.get('p50_s', 0.0) * 1e3, '.2f', ' ms')}  p99 "
                 f"{_fmt(tim.get('p99_s', 0.0) * 1e3, '.2f', ' ms')}  missed "
                 f"{tim.get('missed', 0)}  steps {runtime.summary.steps}"),
    ]
    table = Table(show_header=False, box=None, pad_edge=False)
    table.add_column(style="bold", no_wrap=True)
    table.add_column()
    for name, value in rows:
        table.add_row(Text(name), Text(value))
    for t, kind, detail in runtime.summary.events[-5:]:
        table.add_row(Text(f"{t:7.1f} s"), Text(f"{kind}: {detail}"))
    return table


def run(
    config: Annotated[Path, typer.Argument(
        metavar="CONFIG.toml", help="Run configuration: link, mission, guidance, runtime, "
                                    "log (docs/runtime.md).")],
) -> None:
    """Guide a vehicle in real time over MAVLink: GUIDED velocity and yaw-rate targets from
    the project's guidance, only while the autopilot is in GUIDED and armed."""
    from usvgnc.runtime.config import simulation_only_keys
    from usvgnc.runtime.session import run_session
    from usvgnc.runtime.vehicle import LinkError

    live = Live(console=err_console, auto_refresh=False, transient=False)
    last = [0.0]

    def on_start(runtime) -> None:
        ignored = simulation_only_keys(runtime.cfg)
        if ignored:
            err_console.print(f"note: {config}: {', '.join(ignored)}: only a simulation uses "
                              "these keys; they have no effect on this run",
                              highlight=False, markup=False, soft_wrap=True)
        err_console.print(f"Waiting for a heartbeat on {runtime.vehicle.url} ...",
                          highlight=False, markup=False, soft_wrap=True)
        if runtime.cfg.runtime.live and err_console.is_terminal:
            live.start()

    def on_update(runtime) -> None:
        now = time.monotonic()
        if live.is_started and now - last[0] >= _REFRESH_S:
            last[0] = now
            live.update(status_table(runtime), refresh=True)

    try:
        try:
            summary = run_session(config, on_update=on_update, on_start=on_start)
        finally:
            if live.is_started:
                live.stop()
    except KeyboardInterrupt:
        _fail("interrupted: asked the vehicle for HOLD, log closed", code=130)
    except LinkError as exc:
        _fail(str(exc), code=1)
    except USVError as exc:
        _fail(str(exc))
    except OSError as exc:
        _fail(f"{config}: {exc}", code=1)
    console.print(
        f"Run ended: {summary.end_reason}. {summary.steps} periods, {summary.commands_sent} "
        f"targets sent; latency p50 {summary.p50_s * 1e3:.2f} ms, p99 "
        f"{summary.p99_s * 1e3:.2f} ms, {summary.missed} deadlines missed.",
        soft_wrap=True, highlight=False, markup=False)


def register(app: typer.Typer) -> None:
    """Add the ``run`` command to ``app``."""
    app.command("run")(run)
