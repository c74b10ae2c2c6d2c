"""One-run figure: path and trajectory, and the time series of the paper's Figs. 11-12
(y1; u* and u; psi; r* and r; delta)."""

from __future__ import annotations

import matplotlib

matplotlib.use("Agg")

import matplotlib.pyplot as plt
import numpy as np
from matplotlib.figure import Figure

from usvgnc.paths.core import Path

__all__ = ["N_PANELS", "has_estimate", "plot_run", "plot_time_series", "plot_xy", "time_series"]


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


N_PANELS = 5
"""Panels of the time-series figures (Figs. 11-12)."""


def has_estimate(columns, name: str) -> bool:
    """The run has an estimate of ``name`` that differs from the true value (EKF)."""
    est = columns.get(f"{name}_hat")
    return est is not None and not np.array_equal(est, columns[name])


def time_series(columns) -> list[tuple[str, list[tuple[np.ndarray, str]]]]:
    """The panels of the paper's Figs. 11-12 as ``(ylabel, [(values, label), ...])``.

    From top to bottom: ``y1``; ``u*`` and ``u``; ``psi`` (unwrapped, continuous through
    +-180 deg); ``r*`` as guidance computes it and, where present (``r_cmd``), as limited
    for the controller, and ``r``; ``delta``. Estimates (``u_hat``, ``psi_hat``,
    ``r_hat``) are added where they differ from the truth.
    """
    deg = np.degrees
    psi = [(deg(np.unwrap(columns["psi"])), "psi")]
    if has_estimate(columns, "psi"):
        psi.append((deg(np.unwrap(columns["psi_hat"])), "psi est."))
    surge = [(columns["u_ref"], "u*"), (columns["u"], "u")]
    if has_estimate(columns, "u"):
        surge.append((columns["u_hat"], "u est."))
    yaw = [(deg(columns["r_ref"]), "r* (guidance)")]
    if "r_cmd" in columns:
        yaw.append((deg(columns["r_cmd"]), "r* (limited)"))
    yaw.append((deg(columns["r"]), "r"))
    if has_estimate(columns, "r"):
        yaw.append((deg(columns["r_hat"]), "r est."))
    return [("y1 (m)", [(columns["y1"], "y1")]), ("surge (m/s)", surge), ("psi (deg)", psi),
            ("yaw rate (deg/s)", yaw), ("delta (deg)", [(deg(columns["delta"]), "delta")])]


def plot_time_series(axes, columns) -> None:
    """Draw :func:`time_series` on ``axes`` (one per panel, top to bottom)."""
    t = columns["t"]
    for ax, (ylabel, lines) in zip(axes, time_series(columns), strict=True):
        for k, (values, label) in enumerate(lines):
            ax.plot(t, values, f"C{k}", lw=1.0, label=label)
        ax.set_ylabel(ylabel, fontsize=9)
        ax.grid(True, lw=0.3)
        if len(lines) > 1:
            ax.legend(loc="upper right", fontsize=7)
    axes[-1].set_xlabel("t (s)")


def plot_run(columns: dict[str, np.ndarray], path: Path, title: str = "") -> Figure:
    """Figure with the trajectory on the left and five stacked time series on the right."""
    fig = plt.figure(figsize=(13, 8), layout="constrained")
    grid = fig.add_gridspec(N_PANELS, 2, width_ratios=[1.0, 1.3])
    ax_xy = fig.add_subplot(grid[:, 0])
    plot_xy(ax_xy, path, columns["x"], columns["y"])
    if title:
        ax_xy.set_title(title, fontsize=10)
    axes = [fig.add_subplot(grid[i, 1]) for i in range(N_PANELS)]
    for ax in axes[:-1]:
        ax.sharex(axes[-1])
        ax.tick_params(labelbottom=False)
    plot_time_series(axes, columns)
    return fig
