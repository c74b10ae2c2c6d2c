"""Path-following metrics (paper Sec. 5)."""

from usvgnc.metrics.basic import convergence_index, rms, run_metrics

__all__ = ["convergence_index", "rms", "run_metrics"]
