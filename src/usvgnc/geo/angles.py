"""Angle conventions (SPEC 2.1).

Headings are measured from north, clockwise positive (NED). Every angle inside the code is
in radians and wrapped to the half-open interval (-pi, pi]. Degrees appear only at the
edges (configuration, reports) and always carry a ``_deg`` suffix there.
"""

import math

from usvgnc._jit import kernel

__all__ = ["angle_diff", "deg", "rad", "rotate", "wrap_angle"]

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


_SMALL_ANGLE = 0.1
"""Below this |increment| (rad), :func:`rotate` uses the Taylor series of cos and sin."""


@kernel
def rotate(cos0, sin0, a):
    """``(cos(t0 + a), sin(t0 + a))`` from ``cos t0``, ``sin t0`` and an increment ``a``.

    For ``|a| <= 0.1`` rad the increment's cosine and sine come from their Taylor series
    to the a^8 and a^9 terms: the first omitted terms (a^10/10!, a^11/11!) are below
    3e-17, under the rounding of a double, so this is exact to rounding at a fraction of
    the cost of two transcendental calls. Larger increments call cos and sin.
    """
    if abs(a) > _SMALL_ANGLE:
        ca = math.cos(a)
        sa = math.sin(a)
    else:
        a2 = a * a
        ca = 1.0 - a2 * (0.5 - a2 * (1.0 / 24.0 - a2 * (1.0 / 720.0 - a2 / 40320.0)))
        sa = a * (1.0 - a2 * (1.0 / 6.0 - a2 * (1.0 / 120.0 - a2 * (1.0 / 5040.0
                                                                   - a2 / 362880.0))))
    return cos0 * ca - sin0 * sa, sin0 * ca + cos0 * sa


def deg(a_rad: float) -> float:
    """Radians to degrees (edges only: reports, GUI)."""
    return math.degrees(a_rad)


def rad(a_deg: float) -> float:
    """Degrees to radians (edges only: configuration)."""
    return math.radians(a_deg)
