"""Wind and gusts (issue 13, ``[environment]``, usvgnc.sim.disturbance): the gust is a
first-order Gauss-Markov process with the stated variance and correlation time, a steady
wind moment is held by the stated rudder, and the single and batched runs agree."""

import math

import numpy as np
import pytest

from usvgnc.errors import ConfigError
from usvgnc.experiments.batch import run_batch
from usvgnc.metrics import run_metrics
from usvgnc.sim.disturbance import DisturbanceParams, gust_step, initial_gusts, minstd_next
from usvgnc.sim.scenario import parse_scenario
from usvgnc.sim.simulate import build_sim, simulate
from usvgnc.vehicles.charlie import CHARLIE_DEFAULT

LINE = {"kind": "line", "points": [[0.0, 0.0], [2000.0, 0.0]]}


def _series(dp, n, dt, seed=3):
    g_u, g_r, rng = initial_gusts(dp, seed)
    out = np.empty((n, 2))
    for k in range(n):
        out[k] = g_u, g_r
        g_u, g_r, rng = gust_step(dp, g_u, g_r, rng, dt)
    return out


def _autocorr(x, lag):
    x = x - x.mean()
    return float(np.dot(x[:-lag], x[lag:]) / np.dot(x, x))


@pytest.mark.parametrize("tau", [2.0, 8.0])
def test_a_gust_has_the_stated_variance_and_correlation_time(tau):
    dt, n = 0.1, 400_000
    dp = DisturbanceParams(True, 0.0, 0.0, 0.03, 0.02, tau)
    g = _series(dp, n, dt)
    # about n dt / (2 tau) independent samples: the variance to within 4 standard errors
    rel = 4.0 * math.sqrt(2.0 / (n * dt / (2.0 * tau)))
    assert np.var(g[:, 0]) == pytest.approx(0.03**2, rel=rel)
    assert np.var(g[:, 1]) == pytest.approx(0.02**2, rel=rel)
    assert abs(np.mean(g[:, 0])) < 4.0 * 0.03 * math.sqrt(2.0 * tau / (n * dt))
    # autocorrelation exp(-lag / tau): one step, and one correlation time
    assert _autocorr(g[:, 0], 1) == pytest.approx(math.exp(-dt / tau), abs=2e-3)
    assert _autocorr(g[:, 0], round(tau / dt)) == pytest.approx(math.exp(-1.0), abs=0.05)
    # the two gusts are independent
    assert abs(np.corrcoef(g[:, 0], g[:, 1])[0, 1]) < 0.05


def test_the_generator_is_uniform_and_never_zero():
    x, us = 12345.0, []
    for _ in range(20_000):
        x, u = minstd_next(x)
        us.append(u)
    us = np.array(us)
    assert 0.0 < us.min() and us.max() < 1.0
    assert us.mean() == pytest.approx(0.5, abs=0.01)
    assert float(x) == int(x)  # exact integer state, as the batch rows need


def test_no_wind_by_default():
    sp, _, st, _ = build_sim(parse_scenario({"path": LINE}, "s.toml"))
    assert not sp.disturbance.on and st.gust_u == st.gust_r == 0.0


def test_a_steady_wind_moment_is_held_by_the_rudder_of_eq_6():
    # I_r r' = k_r r + k_rr r|r| + k_n n^2 + n^2 delta + I_r a_r = 0 on the line (r = 0):
    # delta = -(k_n n^2 + I_r a_r) / n^2
    a_r = math.radians(1.5)
    sc = parse_scenario({"path": LINE, "environment": {"wind_yaw_deg_s2": 1.5},
                         "speed": {"adaptation": False},
                         "simulation": {"duration": 300.0}}, "s.toml")
    c = simulate(sc).columns
    m = CHARLIE_DEFAULT.model
    n = c["n"][-1]
    expected = -(m.k_n * n * n + m.I_r * a_r) / (n * n)
    assert c["delta"][-1] == pytest.approx(expected, abs=2e-3)
    assert abs(c["y1"][-1]) < 0.05  # the guidance holds the line


def test_single_and_batch_agree_with_wind_and_gusts():
    sc = parse_scenario({"path": LINE, "initial": {"y": -8.0},
                         "environment": {"wind_surge_m_s2": -0.01, "wind_yaw_deg_s2": 0.5,
                                         "gust_surge_sigma_m_s2": 0.01,
                                         "gust_yaw_sigma_deg_s2": 0.5, "gust_tau_s": 5.0},
                         "navigation": {"mode": "ekf"}, "simulation": {"duration": 40.0}},
                        "s.toml")
    assert run_batch([sc])[0] == run_metrics(simulate(sc).columns)


def test_environment_keys_are_validated():
    with pytest.raises(ConfigError, match=r"environment\.gust_tau_s: Input should be "
                                          r"greater than or equal to 0\.5"):
        parse_scenario({"path": LINE, "environment": {"gust_tau_s": 0.1}}, "s.toml")
