"""Heuristic speed adaptation (paper eqs. 10-11, with the documented erratum)."""

import math

from hypothesis import given
from hypothesis import strategies as st

from usvgnc.guidance import SpeedParams, adapted_speed
from usvgnc.guidance.speed import u1_yaw_rate_bound, u2_curvature_bound

P = SpeedParams(u_bar=1.0, u_min=0.6, u_max=1.0, r_sat=0.2, k_u=20.0, horizon=15.0,
                adaptation=True)


def test_eq10_reference_values():
    assert u1_yaw_rate_bound(P, 0.0) == 1.0  # U_max at r* = 0 (not U_max - U_min)
    assert math.isclose(u1_yaw_rate_bound(P, 0.1), 0.8)  # cos(pi/2) = 0: midpoint
    assert math.isclose(u1_yaw_rate_bound(P, -0.1), 0.8)  # symmetric in r*
    assert math.isclose(u1_yaw_rate_bound(P, 0.05), 0.6 + 0.2 * (1 + math.sqrt(0.5)))
    assert math.isclose(u1_yaw_rate_bound(P, 0.2), 0.6)
    assert math.isclose(u1_yaw_rate_bound(P, 5.0), 0.6)  # saturated, no cosine swing back


def test_eq11_reference_values():
    assert u2_curvature_bound(P, 0.0) == 1.0
    # c = 0.045 1/m (the bell path's mid turn): tanh(0.9) = 0.71629787...
    th = 0.7162978701990245
    assert math.isclose(u2_curvature_bound(P, 0.045), 0.6 + 0.4 * (1 - th * th), rel_tol=1e-12)
    assert math.isclose(u2_curvature_bound(P, 10.0), 0.6, abs_tol=1e-12)


def test_minimum_of_the_bounds_and_u_bar():
    assert math.isclose(adapted_speed(P, 0.1, 0.0), 0.8)
    assert math.isclose(adapted_speed(P._replace(u_bar=0.7), 0.0, 0.0), 0.7)
    assert adapted_speed(P._replace(adaptation=False), 0.5, 0.1) == 1.0


@given(r=st.floats(-10.0, 10.0), c=st.floats(0.0, 5.0), u_bar=st.floats(0.6, 1.5),
       u_max=st.floats(0.61, 2.0))
def test_reference_within_u_min_and_u_bar(r, c, u_bar, u_max):
    p = P._replace(u_bar=u_bar, u_max=u_max)
    u = adapted_speed(p, r, c)
    assert p.u_min - 1e-12 <= u <= u_bar + 1e-12
