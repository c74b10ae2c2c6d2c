"""One-run figure: path and trajectory, and the time series of the paper's Figs. 11-12
(y1; u* and u; psi; r* and r; delta)."""

from __future__ import annotations

import matplotlib

matplotlib.use("Agg")

import matplotlib.pyplot as plt
import numpy as np
from matplotlib.figure import Figure

from usvgnc.paths.core import Path

__all__ = ["plot_run", "plot_xy"]


def plot_xy(ax, path: Path, x: np.ndarray, y: np.ndarray, label: str = "vehicle") -> None:
    """Plot a path and a trajectory in NED: east to the right, north up."""
    p = path.sample(max(path.length / 2000.0, 0.25))
    ax.plot(p[:, 1], p[:, 0], "k--", lw=1.0, label="desired path")
    ax.plot(y, x, "C0", lw=1.2, label=label)
    ax.plot(y[0], x[0], "C0o", ms=4)
    ax.set_xlabel("east y (m)")
    ax.set_ylabel("north x (m)")
    ax.set_aspect("equal", adjustable="datalim")
    ax.grid(True, lw=0.3)
    ax.legend(loc="best", fontsize=8)


def plot_run(columns: dict[str, np.ndarray], path: Path, title: str = "") -> Figure:
    """Figure with the trajectory on the left and five stacked time series on the right."""
    fig = plt.figure(figsize=(13, 8), layout="constrained")
    grid = fig.add_gridspec(5, 2, width_ratios=[1.0, 1.3])
    ax_xy = fig.add_subplot(grid[:, 0])
    plot_xy(ax_xy, path, columns["x"], columns["y"])
    if title:
        ax_xy.set_title(title, fontsize=10)
    t = columns["t"]
    deg = np.degrees
    series = [
        ("y1 (m)", [(columns["y1"], "y1")]),
        ("surge (m/s)", [(columns["u_ref"], "u*"), (columns["u"], "u")]),
        ("psi (deg)", [(deg(columns["psi"]), "psi")]),
        ("yaw rate (deg/s)", [(deg(columns["r_ref"]), "r*"), (deg(columns["r"]), "r")]),
        ("delta (deg)", [(deg(columns["delta"]), "delta")]),
    ]
    axes = [fig.add_subplot(grid[i, 1]) for i in range(5)]
    for ax, (ylabel, lines) in zip(axes, series, strict=True):
        for k, (values, label) in enumerate(lines):
            ax.plot(t, values, f"C{k}", lw=1.0, label=label)
        ax.set_ylabel(ylabel, fontsize=9)
        ax.grid(True, lw=0.3)
        if len(lines) > 1:
            ax.legend(loc="upper right", fontsize=7)
    for ax in axes[:-1]:
        ax.sharex(axes[-1])
        ax.tick_params(labelbottom=False)
    axes[-1].set_xlabel("t (s)")
    return fig
