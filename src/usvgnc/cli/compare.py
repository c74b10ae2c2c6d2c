"""``usvgnc compare [SPEC.toml] --out DIR [--engine local|dask]``.

Registered on the main app by :func:`register`. Guidance laws x scenarios x plants with
the Section 5 metrics (:mod:`usvgnc.experiments.compare`): writes ``DIR/compare.csv``,
``DIR/runs.csv``, ``DIR/report.md`` and ``DIR/figures/``, all computed before the first
file is written. Without a spec file: every registered law and plant on the whole
built-in suite.
Everything is written all or nothing (staged, then renamed into place). Exit 0 on
success; 2 on bad input (one line naming the file, the key and the problem) or an output
directory that cannot be written (one line naming it); 1 when the dask cluster loses the
work (one line); 130 on Ctrl-C (one line, nothing written).
"""

from __future__ import annotations

import time
from pathlib import Path
from typing import Annotated

import typer

from usvgnc.cli._common import COMPILE_NOTE, console, err_console
from usvgnc.cli._common import fail as _fail
from usvgnc.errors import USVError

__all__ = ["compare", "register"]


def compare(
    spec: Annotated[Path | None, typer.Argument(
        metavar="SPEC.toml",
        help="Comparison file: laws, plants, scenarios and overrides (docs/compare.md, "
             "examples/compare_quick.toml); omitted: every registered law and plant on "
             "the whole built-in suite.")] = None,
    out: Annotated[Path | None, typer.Option(
        "--out", "-o", help="Output directory (required).")] = None,
    engine: Annotated[str, typer.Option(help="Where runs execute: local or dask.")]
    = "local",
    address: Annotated[str | None, typer.Option(
        help="Dask scheduler address (tcp://host:8786); default: start a local cluster.")]
    = None,
    workers: Annotated[int | None, typer.Option(
        help="Threads (local) or worker processes of a local dask cluster (default: all "
             "cores).")] = None,
) -> None:
    """Compare guidance laws on identical scenarios: compare.csv, runs.csv, report.md and
    figures/ in --out."""
    try:
        from usvgnc.experiments.single import run_interruptible
    except KeyboardInterrupt:
        _fail(f"interrupted; nothing was written to {out}", code=130)
    run_interruptible(lambda: _compare(spec, out, engine, address, workers), out, _fail)


def _compare(spec: Path | None, out: Path | None, engine: str, address: str | None,
             workers: int | None) -> None:
    from rich.progress import (
        BarColumn,
        MofNCompleteColumn,
        Progress,
        TextColumn,
        TimeElapsedColumn,
    )

    from usvgnc.experiments.compare import (
        ENGINES,
        compare_to_dir,
        load_compare,
        parse_compare,
        plan_comparison,
    )
    from usvgnc.experiments.engines import CampaignRunError
    from usvgnc.experiments.single import check_out_dir

    if out is None:
        _fail("--out: missing required option (the output directory)")
    if engine not in ENGINES:
        _fail(f"--engine: must be one of {', '.join(ENGINES)} (got {engine!r})")
    if address is not None and engine != "dask":
        _fail("--address: needs --engine dask")
    if workers is not None and workers < 1:
        _fail(f"--workers: must be >= 1 (got {workers})")
    if out.exists() and not out.is_dir():
        _fail(f"--out: {out} exists and is not a directory")
    start = time.perf_counter()
    try:
        check_out_dir(out, foreign_ok=True, probe=True)
        plan = (load_compare(spec) if spec is not None
                else plan_comparison(parse_compare({}, "<built-in suite>"), "<built-in suite>"))
        console.print(f"Comparing {plan.matrix}: {plan.n_runs} runs ({plan.n_simulations} "
                      f"simulations), engine {engine}", soft_wrap=True)
        err_console.print(COMPILE_NOTE, soft_wrap=True, highlight=False)
        bar = Progress(TextColumn("simulations"), BarColumn(), MofNCompleteColumn(),
                       TimeElapsedColumn(), console=err_console)
        job = bar.add_task("simulations", total=plan.n_simulations)

        def progress(done: int, total: int) -> None:
            bar.update(job, completed=done, total=total)

        with bar:
            try:
                comp = compare_to_dir(plan, out, engine=engine, address=address,
                                      workers=workers, progress=progress)
            except BaseException:
                bar.live.transient = True  # the error line alone, not a stale bar
                raise
    except CampaignRunError as exc:
        _fail(str(exc), code=1)
    except USVError as exc:
        _fail(str(exc))
    except OSError as exc:
        _fail(f"{out}: cannot write ({exc.strerror or exc}); nothing was written there")
    n_fig = 2 * len(comp.plan.scenarios)
    console.print(f"Wrote {out}/compare.csv, runs.csv, report.md and {n_fig} figures in "
                  f"{time.perf_counter() - start:.1f} s", soft_wrap=True)


def register(app: typer.Typer) -> None:
    """Add the ``compare`` command to ``app``."""
    app.command("compare")(compare)
