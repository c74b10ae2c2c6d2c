"""The compass's first-order low-pass (issue 13, ``[navigation] compass_tau_s``):
``tau_c psi_c' = wrap(psi - psi_c)``, exact for a heading held over each step."""

import math

import numpy as np
import pytest

from usvgnc.errors import ConfigError
from usvgnc.navigation.sensors import SensorParams, compass_lag_step
from usvgnc.sim.scenario import parse_scenario
from usvgnc.sim.simulate import simulate

TAU = 1.5
DT = 0.1
LAG = SensorParams(compass_tau_s=TAU)


def _filter(psi: np.ndarray, p=LAG, psi0: float | None = None) -> np.ndarray:
    out = np.empty_like(psi)
    c = psi[0] if psi0 is None else psi0
    for k, v in enumerate(psi):
        c = compass_lag_step(p, c, float(v), DT)
        out[k] = c
    return out


def test_a_heading_step_is_followed_as_one_minus_exp():
    k = np.arange(200)
    out = _filter(np.full(200, 0.5), psi0=0.0)
    assert np.max(np.abs(out - 0.5 * (1.0 - np.exp(-(k + 1) * DT / TAU)))) < 1e-12


def test_in_a_steady_turn_the_compass_lags_by_r_times_about_tau():
    r = math.radians(6.0)
    psi = r * DT * np.arange(400)
    lag = float(np.angle(np.exp(1j * (psi - _filter(psi))))[-1])
    a = math.exp(-DT / TAU)
    assert lag == pytest.approx(r * DT * a / (1.0 - a), rel=1e-9)  # discrete, exact
    assert lag == pytest.approx(r * (TAU - DT / 2.0), rel=1e-3)  # the continuous lag


def test_it_turns_the_short_way_through_the_pole():
    psi = np.array([math.pi - 0.05] * 5 + [-math.pi + 0.05] * 200)
    out = _filter(psi)
    assert np.all(np.abs(out) > math.pi - 0.06)  # never swings through 0
    assert out[-1] == pytest.approx(-math.pi + 0.05, abs=1e-6)  # 0.1 exp(-20 / 1.5) left


def test_without_lag_the_compass_reads_the_heading_itself():
    assert compass_lag_step(SensorParams(), 0.3, -2.0, DT) == -2.0


LINE = {"kind": "line", "points": [[0.0, 0.0], [400.0, 0.0]]}
BASE = {"path": LINE, "initial": {"y": -20.0}, "simulation": {"duration": 60.0, "dt": DT}}


def _run(**nav):
    return simulate(parse_scenario({**BASE, "navigation": {"mode": "ekf", **nav}},
                                   "s.toml")).columns


def test_off_by_default_and_bit_identical_and_on_it_delays_the_heading_estimate():
    a, b = _run(), _run(compass_tau_s=0.0)
    assert all((a[k] == b[k]).all() for k in a)
    c = _run(compass_tau_s=2.0, gyro_rate_hz=0.0)
    # without a gyro the estimate follows the lagged compass: in the approach turn the
    # heading estimate trails the truth, in the direction of the turn
    turn = np.abs(c["r"]) > math.radians(3.0)
    err = np.angle(np.exp(1j * (c["psi"] - c["psi_hat"])))[turn]
    assert np.mean(err * np.sign(c["r"][turn])) > math.radians(2.0)
    d = _run(gyro_rate_hz=0.0)
    err0 = np.angle(np.exp(1j * (d["psi"] - d["psi_hat"])))[np.abs(d["r"]) > math.radians(3.0)]
    assert np.mean(np.abs(err0)) < np.mean(np.abs(err))


@pytest.mark.parametrize(("value", "line"), [
    (-1.0, "navigation.compass_tau_s: Input should be greater than or equal to 0"),
    (6.0, "navigation.compass_tau_s: Input should be less than or equal to 5"),
])
def test_bad_time_constants_are_refused_in_one_line(value, line):
    with pytest.raises(ConfigError, match=line) as info:
        parse_scenario({"path": LINE, "navigation": {"compass_tau_s": value}}, "s.toml")
    assert "\n" not in str(info.value)
