"""``usvgnc reproduce --out DIR [--quick] [--navigation ideal|ekf] [--replicates N]``.

Registered on the main app by :func:`register`. Runs the paper's Section 5 campaign in
simulation and writes ``DIR/report.md``, ``DIR/tables/*.csv`` and ``DIR/figures/*.png``
(:mod:`usvgnc.experiments.reproduce`), all or nothing. Exit 0 on success; 2 on bad input
or an output directory that cannot be written, with one line; 3 when a run leaves physics
(one line); 130 on Ctrl-C (one line, nothing written).
"""

from __future__ import annotations

import time
from pathlib import Path
from typing import Annotated

import typer

from usvgnc.cli._common import console, err_console
from usvgnc.cli._common import fail as _fail
from usvgnc.errors import USVError

__all__ = ["DEFAULT_MODEL", "DEFAULT_NAVIGATION", "MODELS", "register", "reproduce"]

MODELS = ("fidelity", "practical")
DEFAULT_MODEL = "fidelity"
"""Model of ``usvgnc reproduce`` when ``--model`` is not given: the adopted lag-and-leeway
set (issue 13, docs/fidelity.md)."""

DEFAULT_NAVIGATION = "ekf"
"""Navigation of ``usvgnc reproduce`` when ``--navigation`` is not given: the EKF, as on
the real boat (paper Sec. 5); ``ideal`` gives the noise-free runs."""


def reproduce(
    out: Annotated[Path | None, typer.Option(
        "--out", "-o", help="Output directory (required).")] = None,
    quick: Annotated[bool, typer.Option(
        help="Fewer manoeuvres and runs (every table is still written).")] = False,
    navigation: Annotated[str, typer.Option(
        help="What guidance sees: ideal (true state) or ekf (estimates).")]
    = DEFAULT_NAVIGATION,
    seed: Annotated[int, typer.Option(help="Base seed of the runs.", min=0)] = 1,
    replicates: Annotated[int | None, typer.Option(
        help="Noise replicates of the straight-line campaign, pooled in the means "
             "(default: 3 with the EKF, 1 with ideal navigation or --quick).", min=1)]
    = None,
    calibrated: Annotated[bool, typer.Option(
        help="Apply the set in usvgnc/data/charlie_calibrated.toml (written by "
             "scripts/calibrate.py) as overrides, on the practical model (implies "
             "--model practical).")]
    = False,
    model: Annotated[str, typer.Option(
        help="fidelity: the adopted lag-and-leeway set of usvgnc/data/"
             "charlie_fidelity.toml (docs/fidelity.md); practical: the defaults, eqs. 5-6 "
             "with ideal actuators and no sway.")]
    = DEFAULT_MODEL,
) -> None:
    """Reproduce the paper's Section 5 in simulation: report.md, tables/ and figures/."""
    try:
        from usvgnc.experiments.single import run_interruptible
    except KeyboardInterrupt:
        _fail(f"interrupted; nothing was written to {out}", code=130)
    run_interruptible(lambda: _reproduce(out, quick, navigation, seed, calibrated, model,
                                         replicates), out, _fail)


def _reproduce(out: Path | None, quick: bool, navigation: str, seed: int,
               calibrated: bool, model: str = DEFAULT_MODEL,
               replicates: int | None = None) -> None:
    from rich.progress import BarColumn, Progress, TextColumn, TimeElapsedColumn

    from usvgnc.errors import RunFault
    from usvgnc.experiments.reproduce import NAVIGATION_MODES
    from usvgnc.experiments.reproduce import reproduce as run
    from usvgnc.experiments.single import check_out_dir

    if out is None:
        _fail("--out: missing required option (the output directory)")
    if model not in MODELS:
        _fail(f"--model: must be one of {', '.join(MODELS)} (got {model!r})")
    if navigation not in NAVIGATION_MODES:
        _fail(f"--navigation: must be one of {', '.join(NAVIGATION_MODES)} "
              f"(got {navigation!r})")
    if out.exists() and not out.is_dir():
        _fail(f"--out: {out} exists and is not a directory")
    try:
        check_out_dir(out, foreign_ok=True, probe=True)
    except USVError as exc:
        _fail(str(exc))
    bar = Progress(TextColumn("{task.description:<24}"), BarColumn(),
                   TextColumn("{task.completed}/{task.total}"), TimeElapsedColumn(),
                   console=err_console)
    job = bar.add_task("starting", total=5)

    def progress(stage: str, done: int, total: int) -> None:
        bar.update(job, description=stage, completed=done, total=total)

    overrides = None
    if model == "fidelity" and not calibrated:
        from usvgnc.experiments.fidelity import load_fidelity

        try:
            overrides = load_fidelity()
        except (OSError, KeyError, ValueError) as exc:
            _fail(f"--model fidelity: cannot read usvgnc/data/charlie_fidelity.toml ({exc})")
    if calibrated:
        from usvgnc.experiments.calibrate import load_calibrated

        try:
            overrides = load_calibrated()
        except (OSError, KeyError, ValueError) as exc:
            _fail(f"--calibrated: cannot read usvgnc/data/charlie_calibrated.toml ({exc})")
    start = time.perf_counter()
    try:
        with bar:
            try:
                run(out, quick=quick, navigation=navigation, seed=seed, overrides=overrides,
                    replicates=replicates, progress=progress)
            except BaseException:
                bar.live.transient = True  # the error line alone, not a stale bar
                raise
    except RunFault as exc:
        _fail(str(exc), code=3)
    except USVError as exc:
        _fail(str(exc))
    except OSError as exc:
        _fail(f"{out}: cannot write ({exc.strerror or exc}); nothing was written there")
    console.print(f"Wrote {out}/report.md, {out}/tables/ and {out}/figures/ "
                  f"in {time.perf_counter() - start:.1f} s", soft_wrap=True)


def register(app: typer.Typer) -> None:
    """Add the ``reproduce`` command to ``app``."""
    app.command("reproduce")(reproduce)
