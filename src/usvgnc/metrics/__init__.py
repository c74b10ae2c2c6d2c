"""Path-following metrics (paper Sec. 5)."""

from usvgnc.metrics.basic import CONVERGED_Y1_M, METRIC_KEYS, rms, run_metrics

__all__ = ["CONVERGED_Y1_M", "METRIC_KEYS", "rms", "run_metrics"]
