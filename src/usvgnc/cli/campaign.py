"""``usvgnc campaign CAMPAIGN.toml --out DIR``: Monte Carlo campaigns.

Registered on the main app by :func:`register`. Exit 0 on success; 2 on bad input (one
line naming the file, the key and the problem) and on an output directory that cannot be
written (read-only, full: one line naming it); 1 when a started campaign cannot finish
(one line; finished chunks are kept); 130 on Ctrl-C (finished chunks are kept). Running
the same command again on the same ``--out`` resumes: every chunk on disk is verified
against the SHA-256 its manifest recorded, and one line on stderr says how many were
verified and how many are computed, and why (a damaged chunk is recomputed, never used).

Progress is counted in runs. The first chunk is a single run (with the automatic chunk
size), since it is the one that compiles the kernels: the bar moves as soon as that is
done, and a one-line note says why the first run takes long.
"""

from __future__ import annotations

from pathlib import Path
from typing import Annotated

import typer

from usvgnc.cli._common import COMPILE_NOTE, console, err_console
from usvgnc.cli._common import fail as _fail
from usvgnc.errors import USVError

__all__ = ["campaign", "register"]

def campaign(
    spec: Annotated[Path, typer.Argument(
        metavar="CAMPAIGN.toml",
        help="Campaign file: a base scenario and the keys to sweep and sample (see "
             "examples/campaign_gains.toml).")],
    out: Annotated[Path | None, typer.Option(
        "--out", "-o", help="Output directory (required); rerun on the same one to "
                            "resume.")] = None,
    engine: Annotated[str, typer.Option(help="Where runs execute: local, dask or ray.")]
    = "local",
    address: Annotated[str | None, typer.Option(
        help="Scheduler address (dask: tcp://host:8786; ray: host:6379 or auto); "
             "default: start a local cluster.")] = None,
    workers: Annotated[int | None, typer.Option(
        help="Worker processes of a local dask/ray cluster (default: all cores).")] = None,
    chunk_size: Annotated[int | None, typer.Option(
        help="Runs per chunk (default: one run first, then about five seconds of work per "
             "chunk, from the modelled cost of the runs); fixed when --out is created.")]
    = None,
) -> None:
    """Run a Monte Carlo campaign: writes runs.parquet and summary.md into --out.

    Rerun on the same --out to resume: finished chunks are verified (checksums) and kept;
    only missing or damaged ones are computed.
    """
    try:
        from usvgnc.experiments.campaign import load_campaign, run_campaign
        from usvgnc.experiments.engines import ENGINES, CampaignRunError
    except ImportError as exc:
        if exc.name in ("pandas", "pyarrow"):
            _fail("usvgnc campaign needs pandas and pyarrow: pip install 'usvgnc[cluster]'")
        raise
    from rich.progress import (
        BarColumn,
        MofNCompleteColumn,
        Progress,
        TextColumn,
        TimeElapsedColumn,
        TimeRemainingColumn,
    )

    if out is None:
        _fail("--out: missing required option (the output directory)")
    if engine not in ENGINES:
        _fail(f"--engine: must be one of {', '.join(ENGINES)} (got {engine!r})")
    try:
        camp = load_campaign(spec)
        console.print(f"Campaign {spec}: {camp.n_runs} runs, engine {engine}",
                      soft_wrap=True)
        if engine == "local" and workers is not None:
            err_console.print("note: --workers is for --engine dask or ray; the local engine "
                              "uses this process's threads", soft_wrap=True)
        bar = Progress(TextColumn("runs"), BarColumn(), MofNCompleteColumn(),
                       TimeElapsedColumn(), TimeRemainingColumn(), console=err_console)
        job = bar.add_task("runs", total=None)
        started = []

        def progress(done: int, total: int) -> None:
            if not started and done < total:  # work to do: say why the first run is slow
                started.append(done)
                bar.console.print(COMPILE_NOTE, markup=False, highlight=False,
                                  soft_wrap=True)
            bar.update(job, completed=done, total=total)

        with bar:
            try:
                result = run_campaign(camp, out, engine=engine, address=address,
                                      workers=workers, chunk_size=chunk_size,
                                      progress=progress, log=lambda line: bar.console.print(
                                          line, markup=False, highlight=False, soft_wrap=True))
            except BaseException:
                bar.live.transient = True  # the error line alone, not a stale bar
                raise
    except KeyboardInterrupt:
        _fail(f"interrupted; finished chunks are kept in {out / 'chunks'}: run the same "
              "command again to resume", code=130)
    except CampaignRunError as exc:
        _fail(str(exc), code=1)
    except USVError as exc:
        _fail(str(exc))
    skipped = result.n_chunks - len(result.computed)
    chunks = f"{result.n_chunks} chunk{'s' if result.n_chunks != 1 else ''}"
    console.print(f"Wrote {result.runs_file} ({result.n_runs} runs, {chunks}"
                  + (f", {skipped} already done" if skipped else "") + f") and "
                  f"{result.summary_file}", soft_wrap=True)
    if result.faulted:
        n = len(result.faulted)
        err_console.print(f"warning: {n} run{'s' if n != 1 else ''} left physics (first: run "
                          f"{result.faulted[0]}; fault_t_s in runs.parquet): their metrics "
                          "are not to be trusted", soft_wrap=True, markup=False,
                          highlight=False)


def register(app: typer.Typer) -> None:
    """Add the ``campaign`` command to ``app``."""
    app.command("campaign")(campaign)
