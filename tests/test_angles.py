"""Angle conventions: wrap to (-pi, pi], differences, at the pole (+-180 deg)."""

import math

from hypothesis import given
from hypothesis import strategies as st

from usvgnc.geo import angle_diff, deg, rad, rotate, wrap_angle


def test_wrap_at_the_pole():
    assert wrap_angle(math.pi) == math.pi
    assert wrap_angle(-math.pi) == math.pi
    assert wrap_angle(3 * math.pi) == math.pi
    assert wrap_angle(0.0) == 0.0
    assert abs(wrap_angle(-1e-300)) < 1e-299  # tiny negatives stay tiny


def test_angle_diff_crosses_the_cut():
    assert math.isclose(angle_diff(rad(179.0), rad(-179.0)), rad(-2.0), abs_tol=1e-12)
    assert math.isclose(angle_diff(rad(-179.0), rad(179.0)), rad(2.0), abs_tol=1e-12)


def test_degree_edges():
    assert deg(math.pi) == 180.0
    assert rad(90.0) == math.pi / 2


@given(st.floats(min_value=-1e4, max_value=1e4, allow_nan=False))
def test_wrap_range_and_equivalence(a):
    w = wrap_angle(a)
    assert -math.pi < w <= math.pi
    # same direction: differ by a multiple of 2 pi
    k = (a - w) / (2 * math.pi)
    assert abs(k - round(k)) < 1e-9 * max(1.0, abs(a))


@given(st.floats(min_value=-math.pi, max_value=math.pi),
       st.floats(min_value=-0.5, max_value=0.5))
def test_rotate_equals_the_cosine_and_sine_of_the_sum(t0, a):
    # small increments use the Taylor series (exact to rounding), larger ones cos/sin
    c, s = rotate(math.cos(t0), math.sin(t0), a)
    assert math.isclose(c, math.cos(t0 + a), abs_tol=1e-15)
    assert math.isclose(s, math.sin(t0 + a), abs_tol=1e-15)


def test_rotate_series_at_its_limit():
    # at |a| = 0.1 the first omitted terms (a^10/10!, a^11/11!) are below 3e-17
    for a in (0.1, -0.1, 1e-8, 0.0):
        c, s = rotate(1.0, 0.0, a)
        assert abs(c - math.cos(a)) <= 2.3e-16 and abs(s - math.sin(a)) <= 2.3e-16
