"""The slowly varying sea current (issue 13, ``[current] sigma_m_s``, ``tau_s``): per
component a first-order Gauss-Markov process about the constant part, seen by the plant
and the truth of every step; off by default."""

import math

import numpy as np
import pytest

from usvgnc.errors import ConfigError
from usvgnc.experiments.batch import run_batch
from usvgnc.metrics import run_metrics
from usvgnc.sim.disturbance import DisturbanceParams, current_step, initial_current
from usvgnc.sim.scenario import parse_scenario
from usvgnc.sim.simulate import simulate

LINE = {"kind": "line", "points": [[0.0, 0.0], [4000.0, 0.0]]}


def _autocorr(x, lag):
    x = x - x.mean()
    return float(np.dot(x[:-lag], x[lag:]) / np.dot(x, x))


def test_the_varying_part_has_the_stated_variance_and_correlation_time():
    dt, n, tau, sigma = 0.5, 400_000, 20.0, 0.1
    dp = DisturbanceParams(False, 0.0, 0.0, 0.0, 0.0, 10.0, sigma, tau)
    g_n, g_e = initial_current(dp, 5)
    rng = 12345.0
    out = np.empty((n, 2))
    for k in range(n):
        out[k] = g_n, g_e
        g_n, g_e, rng = current_step(dp, g_n, g_e, rng, dt)
    rel = 4.0 * math.sqrt(2.0 / (n * dt / (2.0 * tau)))  # 4 standard errors
    assert np.var(out[:, 0]) == pytest.approx(sigma**2, rel=rel)
    assert np.var(out[:, 1]) == pytest.approx(sigma**2, rel=rel)
    assert _autocorr(out[:, 0], 1) == pytest.approx(math.exp(-dt / tau), abs=2e-3)
    assert _autocorr(out[:, 1], round(tau / dt)) == pytest.approx(math.exp(-1.0), abs=0.05)
    assert abs(np.corrcoef(out[:, 0], out[:, 1])[0, 1]) < 0.05


def _run(current, mode="ideal", duration=600.0):
    return simulate(parse_scenario({"path": LINE, "current": current,
                                    "navigation": {"mode": mode},
                                    "simulation": {"duration": duration, "dt": 0.1,
                                                   "seed": 4}}, "s.toml")).columns


def test_the_boat_drifts_with_the_current_of_each_step():
    c = _run({"north": 0.05, "sigma_m_s": 0.05, "tau_s": 30.0}, duration=1500.0)
    # ideal navigation reports the true current of the step: its statistics
    cn, ce = c["current_n_hat"], c["current_e_hat"]
    assert np.std(cn) == pytest.approx(0.05, rel=0.35)  # 50 correlation times
    assert np.mean(cn) == pytest.approx(0.05, abs=0.03)
    assert _autocorr(cn, 300) == pytest.approx(math.exp(-1.0), abs=0.2)
    # ... and it is the current the boat moves in: the ground velocity (eq. 1) of the
    # record is the water velocity plus it
    vx = c["u"] * np.cos(c["psi"]) - c["v"] * np.sin(c["psi"]) + cn
    vy = c["u"] * np.sin(c["psi"]) + c["v"] * np.cos(c["psi"]) + ce
    assert np.max(np.abs(np.hypot(vx, vy) - c["U"])) < 1e-9
    dx = np.diff(c["x"]) / 0.1
    assert np.mean(np.abs(dx - vx[1:])) < 0.01  # RK4 over each step, current held


def test_off_by_default_and_bit_identical():
    a, b = _run({"north": 0.1}, "ekf", 60.0), _run({"north": 0.1, "sigma_m_s": 0.0}, "ekf",
                                                      60.0)
    assert all((a[k] == b[k]).all() for k in a)


def test_single_and_batch_agree_with_a_varying_current():
    sc = parse_scenario({"path": LINE, "initial": {"y": -8.0},
                         "current": {"east": 0.05, "sigma_m_s": 0.05, "tau_s": 60.0},
                         "environment": {"gust_yaw_sigma_deg_s2": 0.5},
                         "navigation": {"mode": "ekf"}, "simulation": {"duration": 40.0}},
                        "s.toml")
    assert run_batch([sc])[0] == run_metrics(simulate(sc).columns)
    ideal = sc.model_copy(update={"navigation": sc.navigation.model_copy(
        update={"mode": "ideal"})})
    assert run_batch([ideal])[0] == run_metrics(simulate(ideal).columns)


@pytest.mark.parametrize(("current", "line"), [
    ({"sigma_m_s": 0.6}, "current.sigma_m_s: Input should be less than or equal to 0.5"),
    ({"tau_s": 1.0}, "current.tau_s: Input should be greater than or equal to 10"),
    ({"north": 0.5, "sigma_m_s": 0.2}, "current.sigma_m_s: a current of 1.35 m/s is not "
                                       "slower than the surge"),
])
def test_bad_currents_are_refused_in_one_line(current, line):
    with pytest.raises(ConfigError, match=line) as info:
        parse_scenario({"path": LINE, "current": current}, "s.toml")
    assert "\n" not in str(info.value)
