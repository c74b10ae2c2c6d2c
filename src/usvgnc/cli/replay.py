"""``usvgnc replay LOG.mcap --out DIR``: metrics and figures of a logged run.

Registered on the main app by :func:`register`. Reads a run's MCAP log (``usvgnc run``,
``usvgnc sitl`` + ``run``, ``usvgnc simulate --mcap``), even one cut short by a crash, and
writes the files of ``usvgnc simulate`` (:mod:`usvgnc.runtime.replay`). Problems found in
the log (not closed, damaged records) are warnings on stderr and in ``metrics.json``.
The files are written all or nothing (staged, then renamed into place). Exit 0 on
success; 2 on bad input (no such file, not an MCAP file, not a run log, a bad option or
directory, a directory that cannot be written: one line); 130 on Ctrl-C (one line,
nothing written).
"""

from __future__ import annotations

from pathlib import Path
from typing import Annotated

import typer

from usvgnc.cli._common import console, err_console, figures_table, run_rows
from usvgnc.cli._common import fail as _fail
from usvgnc.errors import USVError

__all__ = ["register", "replay"]


def replay(
    log: Annotated[Path, typer.Argument(metavar="LOG.mcap", help="The run's MCAP log.")],
    out: Annotated[Path | None, typer.Option(
        "--out", "-o", help="Output directory (required): new, empty, or written by "
                            "usvgnc before.")] = None,
    fmt: Annotated[str, typer.Option(
        "--format", help="Trajectory file: csv, or parquet (units in its metadata).")] = "csv",
    every: Annotated[int, typer.Option(
        help="Keep every N-th row in the trajectory file (metrics use every row).")] = 1,
    force: Annotated[bool, typer.Option(
        help="Write into a non-empty directory that usvgnc did not write.")] = False,
) -> None:
    """Replay a run's MCAP log: trajectory.csv, columns.json, metrics.json (with the log's
    events and loop timing under "runtime") and plot.png in --out."""
    try:
        from usvgnc.experiments.single import run_interruptible
    except KeyboardInterrupt:
        _fail(f"interrupted; nothing was written to {out}", code=130)
    run_interruptible(lambda: _replay(log, out, fmt, every, force), out, _fail)


def _replay(log: Path, out: Path | None, fmt: str, every: int, force: bool) -> None:
    from usvgnc.experiments.single import check_out_dir, output_options
    from usvgnc.runtime.replay import replay_to_dir

    if out is None:
        _fail("--out: missing required option (the output directory)")
    try:
        output_options(fmt, every, (), None, str(log))  # first, as replay_to_dir
        check_out_dir(out, force, probe=True)
        with console.status(f"Replaying {log}..."):
            result = replay_to_dir(log, out, format=fmt, every=every, force=force)
    except USVError as exc:
        _fail(str(exc))
    for line in result.log.problems():
        err_console.print(f"warning: {line}", markup=False, highlight=False, soft_wrap=True)
    runtime = result.metrics["runtime"]
    timing = runtime["timing"]
    console.print(f"Wrote trajectory.{fmt}, columns.json, metrics.json, plot.png in {out} "
                  f"({runtime['log']['guidance_steps']} guidance steps, source "
                  f"{runtime['source'] or 'unknown'})", soft_wrap=True, highlight=False)
    if timing["steps"]:
        console.print(f"Loop latency p50 {timing['latency_p50_s'] * 1e3:.2f} ms, p99 "
                      f"{timing['latency_p99_s'] * 1e3:.2f} ms, "
                      f"{timing['deadline_misses']} deadline misses", highlight=False)
    console.print(figures_table(run_rows(result.metrics), "metric"))


def register(app: typer.Typer) -> None:
    """Add the ``replay`` command to ``app``."""
    app.command("replay")(replay)
