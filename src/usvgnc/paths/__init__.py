"""Paths: the generic sampled representation (paper Sec. 3.2), builders and file import."""

from usvgnc.paths.builders import arc, bell, line, polyline, spline
from usvgnc.paths.core import Path, PathArrays, PathPoint
from usvgnc.paths.io import load_path_file

__all__ = ["Path", "PathArrays", "PathPoint", "arc", "bell", "line", "load_path_file",
           "polyline", "spline"]
