"""Figures of the paper's Section 5, drawn from simulated trials (``usvgnc reproduce``).

- :func:`fig7_approach_uturn`: approach to a straight line and the first U-turn, path and
  ``y1`` (paper Fig. 7);
- :func:`fig8_line_grid`: the straight-line trials, one panel per ``psi_a`` and speed
  adaptation setting (Fig. 8);
- :func:`fig_paths`: generic-path runs side by side, without and with adaptation
  (Figs. 9-10);
- :func:`fig_time_series`: ``y1``; ``u*`` and ``u``; ``psi``; ``r*`` and ``r``; ``delta``
  (Figs. 11-12).

Every function takes plain trajectory columns (SI, NED: ``x`` north, ``y`` east; plotted
east to the right, north up) and returns a :class:`matplotlib.figure.Figure`; nothing is
written here. Where the run used the EKF (``x_hat`` ... columns) the estimates are drawn
too, as the paper plots estimated quantities.
"""

from __future__ import annotations

import io
from collections.abc import Mapping, Sequence

import matplotlib

matplotlib.use("Agg")

import matplotlib.pyplot as plt
import numpy as np
from matplotlib.figure import Figure

from usvgnc.paths.core import Path
from usvgnc.viz.runplot import N_PANELS, has_estimate, plot_time_series

__all__ = [
    "fig7_approach_uturn",
    "fig8_line_grid",
    "fig_paths",
    "fig_time_series",
    "png_bytes",
]

Columns = Mapping[str, np.ndarray]


def png_bytes(fig: Figure, dpi: int = 100) -> bytes:
    """The figure as PNG bytes; the figure is closed."""
    buf = io.BytesIO()
    fig.savefig(buf, format="png", dpi=dpi)
    plt.close(fig)
    return buf.getvalue()


def _line_xy(ax, line: Sequence[Sequence[float]], x: np.ndarray, y: np.ndarray) -> None:
    """Draw the target line across the extent of the trajectory (east right, north up)."""
    (x0, y0), (x1, y1) = line
    d = np.array([x1 - x0, y1 - y0], dtype=float)
    d /= np.linalg.norm(d)
    along = (x - x0) * d[0] + (y - y0) * d[1]
    a = np.array([along.min() - 10.0, along.max() + 10.0])
    ax.plot(y0 + a * d[1], x0 + a * d[0], "k--", lw=1.0, label="target line", zorder=3)


def _finish_xy(ax, title: str = "") -> None:
    ax.set_xlabel("east y (m)")
    ax.set_ylabel("north x (m)")
    ax.set_aspect("equal", adjustable="datalim")
    ax.grid(True, lw=0.3)
    if title:
        ax.set_title(title, fontsize=9)


def _window(columns: Columns, t0: float, t1: float) -> np.ndarray:
    t = columns["t"]
    return (t >= t0) & (t <= t1)


def fig7_approach_uturn(columns: Columns, line, t_end: float, title: str = "") -> Figure:
    """Approach and first U-turn of a straight-line trial (paper Fig. 7).

    Top: the path, from the start to ``t_end`` (s; e.g. the end of the first U-turn
    manoeuvre), with the target line; bottom: the cross-track error ``y1`` w.r.t. the
    line as targeted (its sign flips at the inversion).
    """
    sel = _window(columns, -np.inf, t_end)
    x, y, t = columns["x"][sel], columns["y"][sel], columns["t"][sel]
    fig, (ax_xy, ax_y1) = plt.subplots(2, 1, figsize=(9, 7), layout="constrained",
                                       height_ratios=[1.4, 1.0])
    _line_xy(ax_xy, line, x, y)
    ax_xy.plot(y, x, "C0", lw=1.2, label="vehicle")
    ax_xy.plot(y[0], x[0], "C0o", ms=4)
    inv = np.flatnonzero(np.diff(columns["inversions"][sel])) + 1
    if inv.size:
        ax_xy.plot(y[inv], x[inv], "C3x", ms=7, label="inversion E")
    _finish_xy(ax_xy, title)
    ax_xy.legend(loc="best", fontsize=8)
    ax_y1.plot(t, columns["y1"][sel], "C0", lw=1.0)
    for i in inv:
        ax_y1.axvline(t[i], color="C3", lw=0.8, ls=":")
    ax_y1.set_xlabel("t (s)")
    ax_y1.set_ylabel("y1 (m)")
    ax_y1.grid(True, lw=0.3)
    return fig


def fig8_line_grid(panels: Sequence[tuple[str, Columns]], line, ncols: int = 2) -> Figure:
    """Straight-line trials, one panel per (``psi_a``, adaptation) case (paper Fig. 8).

    ``panels`` is a list of ``(title, columns)`` in row-major order (e.g. psi_a down the
    rows, without / with adaptation across).
    """
    nrows = max(1, -(-len(panels) // ncols))
    fig, axes = plt.subplots(nrows, ncols, figsize=(6.5 * ncols, 2.8 * nrows),
                             layout="constrained", squeeze=False)
    for ax, (title, cols) in zip(axes.flat, panels, strict=False):
        x, y = cols["x"], cols["y"]
        _line_xy(ax, line, x, y)
        ax.plot(y, x, "C0", lw=0.9)
        ax.plot(y[0], x[0], "C0o", ms=3)
        _finish_xy(ax, title)
    for ax in list(axes.flat)[len(panels):]:
        ax.set_visible(False)
    return fig


def _path_xy(ax, path: Path) -> None:
    p = path.sample(max(path.length / 2000.0, 0.25))
    ax.plot(p[:, 1], p[:, 0], "k--", lw=1.2, label="desired path", zorder=3)


def fig_paths(panels: Sequence[tuple[str, Columns, Path]], suptitle: str = "") -> Figure:
    """Generic-path runs side by side (paper Figs. 9-10): ``(title, columns, path)``.

    Draws the true path of the vehicle, and its estimate where the run has one.
    """
    fig, axes = plt.subplots(1, len(panels), figsize=(6.0 * len(panels), 6.0),
                             layout="constrained", squeeze=False)
    for ax, (title, cols, path) in zip(axes.flat, panels, strict=True):
        _path_xy(ax, path)
        ax.plot(cols["y"], cols["x"], "C0", lw=1.0, label="vehicle (true)")
        if has_estimate(cols, "x"):
            ax.plot(cols["y_hat"], cols["x_hat"], "C1", lw=0.7, alpha=0.8,
                    label="vehicle (estimated)")
        ax.plot(cols["y"][0], cols["x"][0], "C0o", ms=4)
        _finish_xy(ax, title)
        ax.legend(loc="best", fontsize=8)
    if suptitle:
        fig.suptitle(suptitle, fontsize=10)
    return fig


def fig_time_series(columns: Columns, title: str = "") -> Figure:
    """The guidance and navigation variables of a run (paper Figs. 11-12).

    From top to bottom: the range from the path ``y1``; reference and actual surge ``u*``
    and ``u``; heading ``psi``; reference and actual yaw rate ``r*`` and ``r``; rudder
    angle ``delta``. The heading is unwrapped (continuous through +-180 deg); ``r*`` is
    drawn as the guidance computes it and, where present (``r_cmd``), as limited to the
    yaw-rate limit for the controller. Estimates (``u_hat``, ``psi_hat``, ``r_hat``) are
    added where present.
    """
    fig, axes = plt.subplots(N_PANELS, 1, figsize=(10, 9), sharex=True, layout="constrained")
    plot_time_series(axes, columns)
    if title:
        axes[0].set_title(title, fontsize=10)
    return fig
