"""Run-level path-following metrics (paper Sec. 5, simplest forms), computed online.

The metrics are defined once, by the accumulator :func:`accumulate` that consumes one
trajectory record at a time. :func:`run_metrics` feeds it a whole recorded trajectory;
the batched simulator feeds it each step as it goes, without keeping the trajectory. Both
therefore agree by construction.

Definitions (``band`` defaults to :data:`CONVERGED_Y1_M`):

- ``max_abs_y1_m``: max |y1| while following the path (mode 0, before any path-end
  action: after it, y1 is measured from the end point's tangent and means nothing);
- ``t_converged_s``: the first instant from which |y1| <= band holds for the rest of the
  following part; None when the run never settles. The U-turn at the start of a reversed
  leg (``mission.end = "reverse"``), or after a line inversion, takes the vehicle out of the
  band, so in such runs this is the convergence after the last U-turn (docs/metrics.md);
- ``max_abs_y1_after_convergence_m``, ``rms_y1_after_convergence_m``: over that part;
- ``mean_surge_m_s`` (water-relative surge), ``mean_ground_speed_m_s``: over the run;
- ``distance_along_path_m``: travel of the virtual target summed over legs,
  ``sum |s'| dt`` while following, without the steps in which the target is held at the
  path start (``s = 0`` while the law asks ``s' < 0``: the vehicle is behind the start);
  ``distance_over_ground_m``: length of the vehicle's track, ``sum |p_k - p_(k-1)|``;
- ``legs_started``; ``ended_following_s``: when the path-end action began (None if never);
- ``nav_degraded_s``: time spent in the degraded-navigation safe action (no GPS fix for
  longer than the timeout), ``nav_degraded_first_s`` its first instant (None if never);
- ``fault_t_s``: the first instant the run left physics (None if never), as
  :func:`usvgnc.sim.simulate.run_fault` judges a recorded run: a non-finite state, path
  point or error (``x, y, psi, u, v, r, s, s', y1``), a ground speed beyond
  :data:`~usvgnc.sim.simulate.RUN_BOUNDS`, or a path point faster than its bound plus its
  gap closing ``|s1| / dt`` while it moves. The batch has no record to check afterwards,
  so it flags a faulted run here; its other metrics are then not to be trusted.
"""

from __future__ import annotations

import math
from typing import NamedTuple

import numpy as np

from usvgnc._jit import kernel, standalone_kernel
from usvgnc.geo.planar import planar_norm
from usvgnc.sim.kernel import (
    C_GROUND_SPEED,
    C_LEG,
    C_MODE,
    C_NAV_DEGRADED,
    C_S_DOT,
    C_T,
    C_U,
    C_X,
    C_Y,
    C_Y1,
    COLUMNS,
)
from usvgnc.sim.simulate import RUN_BOUNDS

_C_S = COLUMNS.index("s")
_C_S1 = COLUMNS.index("s1")
_C_PSI = COLUMNS.index("psi")
_C_V = COLUMNS.index("v")
_C_R = COLUMNS.index("r")
_GROUND_BOUND = RUN_BOUNDS.ground_speed_m_s
_TARGET_BOUND = RUN_BOUNDS.target_speed_m_s

__all__ = ["CONVERGED_Y1_M", "METRIC_KEYS", "RunAccumulator", "accumulate",
           "initial_accumulator", "metrics_from_accumulator", "metrics_records",
           "metrics_table", "run_metrics"]

CONVERGED_Y1_M = 1.0
"""Default band for convergence: |y1| stays below this from the convergence instant on."""


class RunAccumulator(NamedTuple):
    """Running sums of :func:`accumulate` (see the module docstring for the metrics)."""

    rows: int
    t_first: float
    t_last: float
    following: bool
    t_end_follow: float
    max_abs_y1: float
    pending: bool
    t_converged: float
    conv_max: float
    conv_sum_sq: float
    conv_rows: int
    sum_u: float
    sum_ground_speed: float
    sum_abs_s_dot: float
    distance: float
    x_prev: float
    y_prev: float
    legs: float
    degraded_rows: int
    t_first_degraded: float
    t_fault: float


@kernel
def initial_accumulator():
    """Accumulator before the first record (a :class:`RunAccumulator`)."""
    nan = math.nan
    return RunAccumulator(0, nan, nan, True, nan, 0.0, True, nan, 0.0, 0.0, 0, 0.0, 0.0,
                          0.0, 0.0, nan, nan, 0.0, 0, nan, nan)


@kernel
def _faulty(rec, following, dt):
    """Whether a record has left physics (the module docstring's ``fault_t_s``)."""
    total = (rec[C_X] + rec[C_Y] + rec[_C_PSI] + rec[C_U] + rec[_C_V] + rec[_C_R]
             + rec[_C_S] + rec[C_S_DOT] + rec[C_Y1])
    if not (total - total == 0.0):  # NaN or an infinity among them
        return True
    if rec[C_GROUND_SPEED] > _GROUND_BOUND:
        return True
    rate = _target_rate(rec[_C_S], rec[C_S_DOT])
    return following and rate > _TARGET_BOUND + abs(rec[_C_S1]) / dt


@kernel
def _target_rate(s, s_dot):
    """|s'| of the path point when it moves; 0 while it is held at the path start.

    The law's ``s'`` (eq. 9) is recorded as the law asks for it, but the target abscissa
    is kept in ``[0, s_max]`` (:mod:`usvgnc.guidance.mission`): with the vehicle behind the
    start (``s1 < 0``: at the first approach, or while the vehicle turns round at the start
    of a reversed leg) the law asks ``s' = U cos(beta) + k2 s1 < 0`` and the target stays
    at ``s = 0``. That is no travel along the path.
    """
    if s <= 0.0 and s_dot < 0.0:
        return 0.0
    return abs(s_dot)


@kernel
def accumulate(a, rec, band):
    """Fold one trajectory record (values in :data:`~usvgnc.sim.kernel.COLUMNS` order)."""
    t = rec[C_T]
    x = rec[C_X]
    y = rec[C_Y]
    distance = a.distance
    if a.rows > 0:
        distance += planar_norm(x - a.x_prev, y - a.y_prev)
    t_first = t if a.rows == 0 else a.t_first
    following = a.following and rec[C_MODE] == 0.0
    t_end_follow = a.t_end_follow
    max_abs = a.max_abs_y1
    pending = a.pending
    t_conv = a.t_converged
    conv_max = a.conv_max
    conv_sum_sq = a.conv_sum_sq
    conv_rows = a.conv_rows
    sum_abs_s_dot = a.sum_abs_s_dot
    if a.following and not following:
        t_end_follow = t
    if following:
        ay = abs(rec[C_Y1])
        max_abs = max(max_abs, ay)
        sum_abs_s_dot += _target_rate(rec[_C_S], rec[C_S_DOT])
        if ay > band:
            pending = True
            t_conv = math.nan
            conv_max = 0.0
            conv_sum_sq = 0.0
            conv_rows = 0
        else:
            if pending:
                t_conv = t
                pending = False
            conv_max = max(conv_max, ay)
            conv_sum_sq += ay * ay
            conv_rows += 1
    degraded = rec[C_NAV_DEGRADED] != 0.0
    t_first_degraded = a.t_first_degraded
    if degraded and a.degraded_rows == 0:
        t_first_degraded = t
    t_fault = a.t_fault
    if t_fault != t_fault:  # none yet
        dt = t - a.t_last if a.rows > 0 and t > a.t_last else math.inf
        if _faulty(rec, following, dt):
            t_fault = t
    return RunAccumulator(
        a.rows + 1, t_first, t, following, t_end_follow, max_abs, pending, t_conv,
        conv_max, conv_sum_sq, conv_rows, a.sum_u + rec[C_U],
        a.sum_ground_speed + rec[C_GROUND_SPEED], sum_abs_s_dot, distance, x, y,
        max(a.legs, rec[C_LEG]), a.degraded_rows + (1 if degraded else 0), t_first_degraded,
        t_fault,
    )


@standalone_kernel
def _accumulate_rows(a, data, band):
    for k in range(data.shape[0]):
        a = accumulate(a, data[k], band)
    return a


METRIC_KEYS = (
    "duration_s", "max_abs_y1_m", "t_converged_s", "convergence_band_m",
    "max_abs_y1_after_convergence_m", "rms_y1_after_convergence_m", "mean_surge_m_s",
    "mean_ground_speed_m_s", "distance_along_path_m", "distance_over_ground_m",
    "legs_started", "ended_following_s", "nav_degraded_s", "nav_degraded_first_s",
    "fault_t_s",
)
"""Keys of a metrics record, in order."""


def metrics_table(acc_rows: np.ndarray, dts, band: float) -> dict[str, np.ndarray]:
    """The metrics of many finished accumulators at once: one column per metric.

    ``acc_rows[i]`` holds the fields of a :class:`RunAccumulator` in order (its row,
    :mod:`usvgnc._rows`), ``dts[i]`` its step (s). A metric that does not exist for a run
    (a run that never settles has no convergence time) is NaN; ``legs_started`` is int64.
    This is the one definition of the metrics; :func:`metrics_from_accumulator` applies it
    to one run.
    """
    acc_rows = np.asarray(acc_rows, dtype=float).reshape(-1, len(RunAccumulator._fields))
    a = dict(zip(RunAccumulator._fields, acc_rows.T, strict=True))
    dts = np.broadcast_to(np.asarray(dts, dtype=float), a["rows"].shape)
    has_rows = a["rows"] > 0
    converged = (a["conv_rows"] > 0) & (a["pending"] == 0.0)
    n = np.maximum(a["rows"], 1.0)
    with np.errstate(invalid="ignore", divide="ignore"):
        rms_conv = np.sqrt(a["conv_sum_sq"] / a["conv_rows"])
    return {
        "duration_s": np.where(has_rows, a["t_last"] - a["t_first"], 0.0),
        "max_abs_y1_m": np.where(has_rows, a["max_abs_y1"], np.nan),
        "t_converged_s": np.where(converged, a["t_converged"], np.nan),
        "convergence_band_m": np.full(a["rows"].shape, float(band)),
        "max_abs_y1_after_convergence_m": np.where(converged, a["conv_max"], np.nan),
        "rms_y1_after_convergence_m": np.where(converged, rms_conv, np.nan),
        "mean_surge_m_s": a["sum_u"] / n,
        "mean_ground_speed_m_s": a["sum_ground_speed"] / n,
        "distance_along_path_m": a["sum_abs_s_dot"] * dts,
        "distance_over_ground_m": a["distance"].copy(),
        "legs_started": a["legs"].astype(np.int64),
        "ended_following_s": a["t_end_follow"].copy(),
        "nav_degraded_s": a["degraded_rows"] * dts,
        "nav_degraded_first_s": a["t_first_degraded"].copy(),
        "fault_t_s": a["t_fault"].copy(),
    }


def metrics_records(table: dict[str, np.ndarray]) -> list[dict]:
    """The rows of a :func:`metrics_table` as JSON-ready dicts (NaN becomes None)."""
    columns = {k: v.tolist() for k, v in table.items()}
    n = len(next(iter(columns.values()), []))
    return [{k: (None if isinstance(v[i], float) and not math.isfinite(v[i]) else v[i])
             for k, v in columns.items()} for i in range(n)]


def metrics_from_accumulator(a: RunAccumulator, dt: float, band: float) -> dict:
    """The JSON-ready metrics of a finished accumulator (NaN becomes None)."""
    row = np.array([tuple(a)], dtype=float)
    return metrics_records(metrics_table(row, dt, band))[0]


def run_metrics(columns: dict[str, np.ndarray], band_m: float = CONVERGED_Y1_M) -> dict:
    """Metrics of a recorded trajectory (columns of :data:`~usvgnc.sim.kernel.COLUMNS`)."""
    data = np.column_stack([np.asarray(columns[c], dtype=float) for c in COLUMNS])
    t = data[:, C_T]
    dt = float(t[1] - t[0]) if t.size > 1 else 0.0
    a = _accumulate_rows(initial_accumulator(), data, float(band_m))
    return metrics_from_accumulator(a, dt, band_m)


def rms(a: np.ndarray) -> float:
    """Root mean square (NaN for an empty array)."""
    return float(np.sqrt(np.mean(np.square(a)))) if a.size else math.nan
