#!/usr/bin/env python
"""Fit Charlie's lag and leeway to all of the paper's Tables I-III under EKF navigation.

Writes ``src/usvgnc/data/charlie_fidelity.toml`` (the set ``usvgnc reproduce`` uses) and
``docs/fidelity-fit.md`` (see :mod:`usvgnc.experiments.fidelity`). Deterministic: the
same command gives the same numbers (seeded search, common random numbers).

Usage: ``nice -n 10 python scripts/calibrate_fidelity.py`` from the repository root
(5-8 minutes on 2 cores).
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

from rich.console import Console

from usvgnc.experiments.fidelity import FIDELITY_PARAMETERS, write_fidelity

ROOT = Path(__file__).resolve().parents[1]


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--docs", type=Path, default=ROOT / "docs" / "fidelity-fit.md")
    parser.add_argument("--data", type=Path,
                        default=ROOT / "src" / "usvgnc" / "data" / "charlie_fidelity.toml")
    parser.add_argument("--threads", type=int, default=None)
    parser.add_argument("--lhs-points", type=int, default=None)
    parser.add_argument("--maxiter", type=int, default=None)
    args = parser.parse_args(argv)
    options = {k: v for k, v in (("lhs_points", args.lhs_points),
                                 ("maxiter", args.maxiter)) if v is not None}
    console = Console(stderr=True)
    with console.status("fitting") as status:
        def progress(n: int, best: float) -> None:
            status.update(f"fitting: {n} evaluations, best cost {best:.3f}")

        fit = write_fidelity(args.docs, args.data, threads=args.threads, progress=progress,
                             **options)
    console.print(f"cost {fit.start_cost:.3f} (start) -> {fit.cost:.3f} (fitted); on the "
                  f"22 targets of docs/calibration.md {fit.start_old_cost:.3f} -> "
                  f"{fit.old_cost:.3f}; {fit.evaluations} evaluations, {fit.seconds:.0f} s")
    for p in FIDELITY_PARAMETERS:
        lo, hi = fit.intervals.get(p.key, (float("nan"), float("nan")))
        console.print(f"  {p.key:<34} {p.default:>8g} -> {fit.values[p.key]:<8.4g} "
                      f"[{lo:.3g}, {hi:.3g}]")
    console.print(f"wrote {args.docs} and {args.data}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
