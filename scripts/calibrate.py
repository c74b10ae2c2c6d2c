#!/usr/bin/env python
"""Fit a few Charlie parameters to the paper's straight-line trials (Tables I-III).

Writes ``docs/calibration.md`` and ``src/usvgnc/data/charlie_calibrated.toml`` (see
:mod:`usvgnc.experiments.calibrate`); the default parameter set is not changed.

Usage: ``python scripts/calibrate.py [--no-check]`` from the repository root.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

from rich.console import Console

from usvgnc.experiments.calibrate import PARAMETERS, write_calibration

ROOT = Path(__file__).resolve().parents[1]


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--no-check", action="store_true",
                        help="skip the EKF campaign with the fitted set")
    parser.add_argument("--docs", type=Path, default=ROOT / "docs" / "calibration.md")
    parser.add_argument("--data", type=Path,
                        default=ROOT / "src" / "usvgnc" / "data" / "charlie_calibrated.toml")
    args = parser.parse_args(argv)
    console = Console(stderr=True)
    with console.status("calibrating") as status:
        def progress(n: int, best: float) -> None:
            status.update(f"calibrating: {n} evaluations, best cost {best:.3f}")

        cal = write_calibration(args.docs, args.data, check=not args.no_check,
                                progress=progress)
    console.print(f"cost {cal.default_cost:.3f} (default) -> {cal.cost:.3f} (fitted), "
                  f"{cal.evaluations} evaluations, {cal.seconds:.0f} s")
    for p in PARAMETERS:
        console.print(f"  {p.key:<34} {p.default:>8g} -> {cal.values[p.key]:.4g}")
    console.print(f"wrote {args.docs} and {args.data}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
