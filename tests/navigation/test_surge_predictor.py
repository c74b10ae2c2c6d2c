"""The filter's surge predictor with a drag identification error
(``[navigation.filter] surge_drag_scale``).

Truth by hand: Charlie's eq. 5 straight ahead, ``m_u u' = f (k_u u + k_uu u^2) + n^2``, has
the steady surge ``u* = (-f k_u - sqrt(f^2 k_u^2 - 4 f k_uu n^2)) / (2 f k_uu)`` (the
positive root, ``k_u, k_uu < 0``). With no measurement the filter's surge must settle
there; with the GPS the filter keeps the ground velocity and moves the predictor's error
into the estimated current, along the heading.
"""

import math

import numpy as np
import pytest

from usvgnc.errors import ConfigError
from usvgnc.navigation.ekf import IU, ekf_params_from_vehicle, ekf_predict, initial_ekf_state
from usvgnc.sim import parse_scenario, simulate
from usvgnc.vehicles.charlie import CHARLIE_DEFAULT, steady_n_for_surge
from usvgnc.vehicles.otter import OTTER_DEFAULT
from usvgnc.vehicles.plant import scale_surge_drag


def steady_surge(model, n: float, f: float) -> float:
    """The positive root of ``f (k_u u + k_uu u^2) + n^2 = 0`` (m/s)."""
    a, b = f * model.k_uu, f * model.k_u
    return (-b - math.sqrt(b * b - 4.0 * a * n * n)) / (2.0 * a)


def test_scaling_multiplies_the_surge_drag_only():
    m = CHARLIE_DEFAULT.model
    assert scale_surge_drag(m, 1.0) is m
    s = scale_surge_drag(m, 1.3)
    assert (s.k_u, s.k_uu) == (1.3 * m.k_u, 1.3 * m.k_uu)
    assert s._replace(k_u=m.k_u, k_uu=m.k_uu) == m
    o = OTTER_DEFAULT.model
    so = scale_surge_drag(o, 0.8)
    assert (so.X_u, so.X_uu) == (0.8 * o.X_u, 0.8 * o.X_uu)
    assert so._replace(X_u=o.X_u, X_uu=o.X_uu) == o


@pytest.mark.parametrize("factor", [0.0, -1.0, math.nan, math.inf])
def test_a_factor_that_is_not_positive_and_finite_is_refused(factor):
    with pytest.raises(ConfigError, match="surge drag scale"):
        scale_surge_drag(CHARLIE_DEFAULT.model, factor)


def test_a_model_without_drag_fields_is_refused():
    with pytest.raises(ConfigError, match="no surge drag coefficients"):
        scale_surge_drag((1.0, 2.0), 1.2)


@pytest.mark.parametrize("f", [0.7, 1.0, 1.3])
def test_without_measurements_the_filter_surge_settles_at_the_scaled_models_steady_value(f):
    n = steady_n_for_surge(CHARLIE_DEFAULT, 1.0)
    p = ekf_params_from_vehicle(CHARLIE_DEFAULT, surge_drag_scale=f)
    st = initial_ekf_state(p, 0.0, 0.0, 0.0, 1.0)
    for _ in range(1200):  # 120 s: over 20 surge time constants
        st = ekf_predict(p, st, n, 0.0, 0.1)
    expected = steady_surge(CHARLIE_DEFAULT.model, n, f)
    assert st.xhat[IU] == pytest.approx(expected, abs=1e-9)
    if f == 1.0:
        assert expected == pytest.approx(1.0, abs=1e-12)  # the boat's own steady surge
    else:
        assert (expected < 1.0) == (f > 1.0)


LINE = {"kind": "line", "points": [[0.0, 0.0], [2000.0, 0.0]]}


def _run(**filt):
    sc = {"path": LINE, "initial": {"y": 0.0, "psi_deg": 0.0},
          "navigation": {"mode": "ekf", "filter": filt},
          "simulation": {"duration": 300.0, "dt": 0.1, "seed": 3}}
    return simulate(parse_scenario(sc, "s.toml")).columns


def test_default_is_bit_identical_to_a_scale_of_one():
    a, b = _run(), _run(surge_drag_scale=1.0)
    assert all(np.array_equal(a[k], b[k], equal_nan=True) for k in a)


def test_on_a_straight_line_the_gps_moves_the_predictor_error_into_the_current():
    c = _run(surge_drag_scale=1.3)
    late = c["t"] > 200.0
    u, u_hat = c["u"][late].mean(), c["u_hat"][late].mean()
    n = c["n"][late].mean()
    # the surge estimate leans to the biased predictor's steady value ...
    assert u_hat < u - 0.04
    assert u_hat > steady_surge(CHARLIE_DEFAULT.model, n, 1.3) - 0.02
    # ... and the estimated current along the heading (north, on this line) holds the rest
    assert c["current_n_hat"][late].mean() == pytest.approx(u - u_hat, abs=0.02)
    assert abs(c["current_e_hat"][late].mean()) < 0.02


@pytest.mark.parametrize("value", [0.4, 2.5])
def test_out_of_range_scales_are_refused_in_one_line(value):
    with pytest.raises(ConfigError, match=r"navigation\.filter\.surge_drag_scale") as info:
        parse_scenario({"path": LINE, "navigation": {"filter": {"surge_drag_scale": value}}},
                       "s.toml")
    assert "\n" not in str(info.value)
