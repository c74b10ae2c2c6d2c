"""``usvgnc`` command line: a shell over :mod:`usvgnc.api` and the experiments.

Exit status 0 on success, 2 on bad input with one line naming the file, the key and what
is wrong (never a traceback), or on an output directory that cannot be written (one line
naming it; nothing is left there); ``simulate`` exits 3 when the run leaves physics (a
non-finite state, a speed beyond its bound: one line saying when and what, nothing
written); 130 on Ctrl-C (one line; no partial output).
"""

from __future__ import annotations

import contextlib
import sys
from pathlib import Path
from typing import Annotated

import typer

from usvgnc import __version__
from usvgnc.cli._common import (
    BENCH_NOTE,
    COMPILE_NOTE,
    bench_rows,
    console,
    err_console,
    figures_table,
    run_rows,
)
from usvgnc.cli._common import fail as _fail
from usvgnc.cli.campaign import register as _register_campaign
from usvgnc.cli.compare import register as _register_compare
from usvgnc.cli.replay import register as _register_replay
from usvgnc.cli.reproduce import register as _register_reproduce
from usvgnc.cli.run import register as _register_run
from usvgnc.cli.serve import register as _register_serve
from usvgnc.cli.sitl import register as _register_sitl
from usvgnc.errors import USVError

app = typer.Typer(add_completion=False, no_args_is_help=True,
                  help="Path-following guidance, control and simulation for USVs.")


def _print_version(value: bool) -> None:
    if value:
        print(f"usvgnc {__version__}")
        raise typer.Exit()


@app.callback()
def _root(
    version: Annotated[bool, typer.Option(
        "--version", callback=_print_version, is_eager=True,
        help="Print the version and exit.")] = False,
) -> None:
    """Path-following guidance, control and simulation for USVs (Bibuli et al., JFR 2009)."""


@app.command()
def simulate(
    scenario: Annotated[Path | None, typer.Argument(
        help="Scenario file (TOML); omitted: the built-in demo on the paper's bell-shaped "
             "path.")] = None,
    out: Annotated[Path, typer.Option(
        "--out", "-o", help="Output directory: new, empty, or written by usvgnc before.")
    ] = Path("out"),
    fmt: Annotated[str, typer.Option(
        "--format", help="Trajectory file: csv, or parquet (units in its metadata).")] = "csv",
    every: Annotated[int, typer.Option(
        help="Keep every N-th row in the trajectory file and tracks (metrics use every "
             "row).")] = 1,
    track: Annotated[list[str] | None, typer.Option(
        help="Also export the track: geojson or gpx (repeat for both); needs the "
             "scenario's geodetic origin (geo.origin = lat, lon).")] = None,
    force: Annotated[bool, typer.Option(
        help="Write into a non-empty directory that usvgnc did not write.")] = False,
    mcap: Annotated[Path | None, typer.Option(
        "--mcap", metavar="FILE",
        help="Also write the run as an MCAP log (the topics of a run on a vehicle, "
             "for Foxglove and usvgnc replay).")] = None,
) -> None:
    """Simulate one run: trajectory (with columns.json: unit and meaning of each column),
    metrics.json and plot.png in --out."""
    try:
        from usvgnc.experiments.single import run_interruptible
    except KeyboardInterrupt:
        _fail(f"interrupted; nothing was written to {out}", code=130)
    run_interruptible(lambda: _simulate(scenario, out, fmt, every, track or [], force, mcap),
                      out, _fail)


def _simulate(scenario: Path | None, out: Path, fmt: str, every: int, track: list[str],
              force: bool, mcap: Path | None) -> None:
    """The work of ``usvgnc simulate``: exit 2 on bad input or an output that cannot be
    written, 3 when the run leaves physics (one line each)."""
    from usvgnc.api import prepare
    from usvgnc.errors import RunFault
    from usvgnc.experiments.single import check_out_dir, output_options
    from usvgnc.runtime.log import check_log_file, staged_simulation_log

    try:
        if scenario is None:
            console.print("No scenario given: running the built-in demo on the paper's "
                          "bell-shaped path.")
        with console.status("Reading the scenario, building the path..."):
            setup = prepare(scenario)
        output_options(fmt, every, track, setup.scenario.geodetic_origin, setup.source)
        check_out_dir(out, force, probe=True)
        if mcap is not None:
            check_log_file(mcap)
        sc = setup.scenario
        if setup.needs_compile:
            console.print(COMPILE_NOTE)
        with console.status("Simulating..."):
            run = setup.run()
            with contextlib.ExitStack() as both:  # the log and the directory, or neither
                if mcap is not None:
                    both.enter_context(staged_simulation_log(
                        mcap, run.trajectory, run.scenario, run.path, source=run.source,
                        origin=run.origin))
                run.save(out, format=fmt, every=every, track=track, force=force)
    except RunFault as exc:
        _fail(str(exc), code=3)
    except USVError as exc:
        _fail(str(exc))
    metrics = run.metrics
    written = [f"trajectory.{fmt}", "columns.json", "metrics.json", "plot.png",
               *(f"track.{t}" for t in dict.fromkeys(track))]
    console.print(f"Wrote {', '.join(written)} in {out}", soft_wrap=True, highlight=False)
    if mcap is not None:
        console.print(f"Wrote the MCAP log {mcap}", soft_wrap=True, highlight=False)
    if metrics.get("nav_degraded_s"):
        err_console.print(
            f"warning: navigation degraded (no GPS fix for longer than "
            f"navigation.gps_timeout_s) from t = {metrics['nav_degraded_first_s']:.1f} s, "
            f"{metrics['nav_degraded_s']:.1f} s in all: safe action "
            f"({sc.navigation.degraded_action})", markup=False, highlight=False)
    console.print(figures_table(run_rows(metrics), "metric"))


@app.command()
def bench(
    json_out: Annotated[bool, typer.Option("--json", help="Print one JSON object.")] = False,
    vehicles: Annotated[int, typer.Option(help="Vehicles in the batch runs.", min=1)] = 10_000,
    quick: Annotated[bool, typer.Option(help="One repeat per figure.")] = False,
    law: Annotated[list[str] | None, typer.Option(
        help="A guidance law to time on Charlie (repeat the option; default: every law).")
    ] = None,
    plant: Annotated[list[str] | None, typer.Option(
        help="A plant to time with the paper's law (repeat the option; default: every plant).")
    ] = None,
) -> None:
    """Throughput of the closed loop: single vehicle, batch on 1 thread and all cores,
    the per-step cost on a 1,000,000-point versus a 100-point path, the batch on all
    cores by guidance law and by plant, and the latency of the real-time loop at 10 and
    100 Hz. Takes a few minutes (--quick: less)."""
    import json

    from usvgnc.experiments.bench import run_benchmarks
    from usvgnc.guidance import LAWS
    from usvgnc.vehicles import PLANTS

    for name, known, what in ((law, LAWS, "law"), (plant, PLANTS, "plant")):
        for n in name or ():
            if n not in known:
                _fail(f"--{what}: unknown {what} {n!r} (known: {', '.join(known)})")
    with console.status("Benchmarking (each loop compiles on first use: about a minute "
                        "each the first time, cached afterwards)..."):
        result = run_benchmarks(vehicles, quick=quick, laws=law, plants=plant)
    with console.status("Timing the real-time loop at 10 Hz and 100 Hz..."):
        from usvgnc.runtime.bench import runtime_latency

        result.update(runtime_latency(duration_s=2.0 if quick else 5.0))
    if json_out:
        print(json.dumps(result))
        return
    console.print(BENCH_NOTE, soft_wrap=True, highlight=False)
    console.print(figures_table(bench_rows(result)))


_register_campaign(app)
_register_compare(app)
_register_reproduce(app)
_register_sitl(app)
_register_serve(app)
_register_replay(app)
_register_run(app)


def usage_line(exc: typer.TyperException) -> str:
    """One line for a command-line usage error (an unknown option, a value that does not
    parse, a missing argument): the command, what is wrong and where to read more.

    >>> import typer
    >>> usage_line(typer.BadParameter("'abc' is not a number"))
    "usvgnc: Invalid value: 'abc' is not a number"
    """
    ctx = getattr(exc, "ctx", None)
    command = ctx.command_path if ctx is not None else "usvgnc"
    hint = f" (see '{command} --help')" if ctx is not None else ""
    what = " ".join(exc.format_message().split())
    return f"{command}: {what}{hint}"


def main(args: list[str] | None = None) -> None:
    """Console-script entry point.

    Typer's own usage errors (``--every abc``, an unknown option) are printed as one line
    (:func:`usage_line`) with exit status 2, like every other kind of bad input; with no
    arguments at all, the help.
    """
    try:
        code = app(args=args, prog_name="usvgnc", standalone_mode=False)
    except KeyboardInterrupt:
        err_console.print("interrupted")
        sys.exit(130)
    except typer.Abort:
        err_console.print("aborted")
        sys.exit(1)
    except typer.TyperException as exc:
        if type(exc).__name__ == "NoArgsIsHelpError":  # as typer itself tells it apart
            with contextlib.suppress(SystemExit):
                app(args=[*exc.ctx.command_path.split()[1:], "--help"], prog_name="usvgnc")
            sys.exit(2)
        err_console.print(f"error: {usage_line(exc)}", markup=False, highlight=False,
                          soft_wrap=True)
        sys.exit(getattr(exc, "exit_code", 2))
    sys.exit(code if isinstance(code, int) else 0)


if __name__ == "__main__":
    main()
