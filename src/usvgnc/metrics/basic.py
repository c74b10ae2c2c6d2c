"""Run-level path-following metrics on a trajectory (paper Sec. 5, simplest forms).

All functions take plain arrays (SI units) so that they apply to simulated and logged
trajectories alike.
"""

from __future__ import annotations

import math

import numpy as np

__all__ = ["convergence_index", "rms", "run_metrics"]

CONVERGED_Y1_M = 1.0
"""Default band for convergence: |y1| stays below this from the convergence instant on."""


def convergence_index(y1: np.ndarray, band_m: float = CONVERGED_Y1_M) -> int | None:
    """First index after which ``|y1| <= band_m`` holds to the end; None if never."""
    outside = np.flatnonzero(np.abs(y1) > band_m)
    if outside.size == 0:
        return 0
    last = int(outside[-1])
    return last + 1 if last + 1 < y1.size else None


def rms(a: np.ndarray) -> float:
    """Root mean square (NaN for an empty array)."""
    return float(np.sqrt(np.mean(np.square(a)))) if a.size else math.nan


def _nan_to_none(d: dict) -> dict:
    return {k: (None if isinstance(v, float) and not math.isfinite(v) else v)
            for k, v in d.items()}


def run_metrics(columns: dict[str, np.ndarray], band_m: float = CONVERGED_Y1_M) -> dict:
    """Summary metrics of a run, JSON-ready (NaN becomes None).

    - ``max_abs_y1_m``: max |y1| while following the path (before any path-end action:
      after it, y1 is measured from the end point's tangent and means nothing).
    - ``t_converged_s``: first instant from which |y1| <= ``band_m`` to the end, only over
      the path-following part (mode 0); None when the run never settles.
    - ``max_abs_y1_after_convergence_m``, ``rms_y1_after_convergence_m``.
    - ``mean_surge_m_s`` (water-relative surge), ``mean_ground_speed_m_s``.
    - ``distance_along_path_m``: progress of the virtual target summed over legs,
      ``int |s'| dt`` while following.
    - ``distance_over_ground_m``, ``legs_started``, ``ended_following_s``: time at which
      the path-end action began (None if it never did).
    """
    t = columns["t"]
    y1 = columns["y1"]
    following = columns["mode"] == 0
    dt = float(t[1] - t[0]) if t.size > 1 else 0.0
    end_idx = np.flatnonzero(~following)
    n_follow = int(end_idx[0]) if end_idx.size else t.size
    y1_f = y1[:n_follow]
    k = convergence_index(y1_f, band_m)
    after = y1_f[k:] if k is not None else np.empty(0)
    steps = np.hypot(np.diff(columns["x"]), np.diff(columns["y"]))
    return _nan_to_none({
        "duration_s": float(t[-1] - t[0]) if t.size else 0.0,
        "max_abs_y1_m": float(np.max(np.abs(y1_f))) if y1_f.size else math.nan,
        "t_converged_s": float(t[k]) if k is not None and k < t.size else math.nan,
        "convergence_band_m": float(band_m),
        "max_abs_y1_after_convergence_m": float(np.max(np.abs(after))) if after.size
        else math.nan,
        "rms_y1_after_convergence_m": rms(after),
        "mean_surge_m_s": float(np.mean(columns["u"])),
        "mean_ground_speed_m_s": float(np.mean(columns["U"])),
        "distance_along_path_m": float(np.sum(np.abs(columns["s_dot"][:n_follow])) * dt),
        "distance_over_ground_m": float(np.sum(steps)),
        "legs_started": int(np.max(columns["leg"])),
        "ended_following_s": float(t[n_follow]) if n_follow < t.size else math.nan,
    })
