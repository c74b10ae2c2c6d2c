"""Conventions: angles, degrees at the edges, frames (NED local tangent plane)."""

from usvgnc.geo.angles import angle_diff, deg, rad, rotate, wrap_angle
from usvgnc.geo.planar import planar_norm

__all__ = ["angle_diff", "deg", "planar_norm", "rad", "rotate", "wrap_angle"]
