"""Path-following metrics (paper Sec. 5)."""

from usvgnc.metrics.basic import CONVERGED_Y1_M, METRIC_KEYS, rms, run_metrics
from usvgnc.metrics.maneuvers import (
    MANEUVER_KEYS,
    Maneuver,
    line_frame,
    maneuver_metrics,
    overshoot,
    path_following_metrics,
    segment_maneuvers,
    settling_index,
    steady_state_area,
    uturn_area,
    uturn_extent,
)

__all__ = [
    "CONVERGED_Y1_M",
    "MANEUVER_KEYS",
    "METRIC_KEYS",
    "Maneuver",
    "line_frame",
    "maneuver_metrics",
    "overshoot",
    "path_following_metrics",
    "rms",
    "run_metrics",
    "segment_maneuvers",
    "settling_index",
    "steady_state_area",
    "uturn_area",
    "uturn_extent",
]
