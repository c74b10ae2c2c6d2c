"""Angle conventions (SPEC 2.1).

Headings are measured from north, clockwise positive (NED). Every angle inside the code is
in radians and wrapped to the half-open interval (-pi, pi]. Degrees appear only at the
edges (configuration, reports) and always carry a ``_deg`` suffix there.
"""

import math

from usvgnc._jit import kernel

__all__ = ["angle_diff", "deg", "rad", "wrap_angle"]

TWO_PI = 2.0 * math.pi


@kernel
def wrap_angle(a):
    """Wrap an angle to (-pi, pi].

    ``wrap_angle(pi) == pi`` and ``wrap_angle(-pi) == pi``: the interval is half-open at -pi.
    """
    if -math.pi < a <= math.pi:  # the common case, without a division
        return a
    # Python's float modulo is floored: w lands in [0, 2pi]; w == 0 maps to +pi so that
    # -pi is never returned, and w == 2pi (rounding of a tiny negative) is +pi too.
    w = (a + math.pi) % TWO_PI
    if w == 0.0:
        return math.pi
    return w - math.pi


@kernel
def angle_diff(a, b):
    """Smallest signed difference ``a - b`` wrapped to (-pi, pi]."""
    return wrap_angle(a - b)


def deg(a_rad: float) -> float:
    """Radians to degrees (edges only: reports, GUI)."""
    return math.degrees(a_rad)


def rad(a_deg: float) -> float:
    """Degrees to radians (edges only: configuration)."""
    return math.radians(a_deg)
