"""One simulated run written to a directory (``usvgnc simulate``, SPEC 3.1).

``DIR/trajectory.csv`` (SPEC 3.2 columns first), ``DIR/metrics.json`` and ``DIR/plot.png``.
Everything is computed in memory first; files appear only when all of them are ready, each
written to a temporary name and renamed, so a failure never leaves half a result.
"""

from __future__ import annotations

import io
import json
import os
from pathlib import Path as FsPath

import matplotlib.pyplot as plt
import numpy as np

from usvgnc.metrics.basic import run_metrics
from usvgnc.sim.kernel import COLUMNS
from usvgnc.sim.scenario import Scenario
from usvgnc.sim.simulate import SimResult, simulate
from usvgnc.viz.runplot import plot_run

__all__ = ["render_outputs", "run_to_dir", "trajectory_csv", "write_files"]


def trajectory_csv(result: SimResult) -> str:
    """CSV text of the trajectory, one row per step, columns of :data:`COLUMNS`."""
    buf = io.StringIO()
    data = np.column_stack([result.columns[c] for c in COLUMNS])
    np.savetxt(buf, data, delimiter=",", header=",".join(COLUMNS), comments="", fmt="%.9g")
    return buf.getvalue()


def render_outputs(result: SimResult, title: str = "") -> dict[str, bytes]:
    """The three output files of a run, as bytes keyed by file name."""
    metrics = run_metrics(result.columns)
    fig = plot_run(result.columns, result.path, title)
    png = io.BytesIO()
    fig.savefig(png, format="png", dpi=110)
    plt.close(fig)
    return {
        "trajectory.csv": trajectory_csv(result).encode(),
        "metrics.json": (json.dumps(metrics, indent=2) + "\n").encode(),
        "plot.png": png.getvalue(),
    }


def write_files(out_dir: FsPath, files: dict[str, bytes]) -> None:
    """Write ``files`` (paths relative to ``out_dir`` -> bytes), each atomically: to a
    temporary name in its final directory (created), then renamed."""
    root = FsPath(out_dir)
    for rel, data in files.items():
        dest = root / rel
        dest.parent.mkdir(parents=True, exist_ok=True)
        tmp = dest.with_name(f".{dest.name}.tmp")
        tmp.write_bytes(data)
        os.replace(tmp, dest)


def run_to_dir(scenario: Scenario, out_dir: FsPath, base_dir: FsPath | None = None,
               source: str = "<scenario>") -> dict:
    """Simulate a scenario, write its outputs to ``out_dir`` and return its metrics."""
    result = simulate(scenario, base_dir, source)
    files = render_outputs(result, title=source)
    write_files(FsPath(out_dir), files)
    return json.loads(files["metrics.json"])
