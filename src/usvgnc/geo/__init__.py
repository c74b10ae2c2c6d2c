"""Conventions: angles, degrees at the edges, frames (NED local tangent plane)."""

from usvgnc.geo.angles import angle_diff, deg, rad, rotate, wrap_angle

__all__ = ["angle_diff", "deg", "rad", "rotate", "wrap_angle"]
