"""Batched runs: many scenarios in, one metrics record per run out.

This first version runs the compiled single-vehicle loop scenario by scenario; the
metrics are those of :func:`usvgnc.metrics.basic.run_metrics`.
"""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path as FsPath

from usvgnc.metrics.basic import run_metrics
from usvgnc.sim.scenario import Scenario
from usvgnc.sim.simulate import simulate

__all__ = ["run_batch"]


def run_batch(scenarios: Sequence[Scenario], base_dir: FsPath | None = None) -> list[dict]:
    """Simulate every scenario; return their metrics in the same order."""
    return [run_metrics(simulate(sc, base_dir).columns) for sc in scenarios]
