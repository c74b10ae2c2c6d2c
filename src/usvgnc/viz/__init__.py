"""Figures (matplotlib, non-interactive): paths and time series as in the paper's figures."""

from usvgnc.viz.runplot import plot_run

__all__ = ["plot_run"]
