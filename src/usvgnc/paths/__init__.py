"""Paths: the generic sampled representation (paper Sec. 3.2), builders and file import."""

from usvgnc.paths.core import Path, PathArrays, PathPoint

__all__ = ["Path", "PathArrays", "PathPoint"]
