"""Experiments: runs and campaigns that produce result files (trajectory, metrics, figures)."""

from usvgnc.experiments.single import run_to_dir

__all__ = ["run_to_dir"]
