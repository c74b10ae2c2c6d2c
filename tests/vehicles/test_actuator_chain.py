"""The Charlie actuator chain (issue 13): rudder servo and propeller-speed lags.

Independent truth: the closed-form response of a first-order lag to a step held over
each step, ``x(t) = x_c + (x_0 - x_c) exp(-t / tau)``, and the rate limit ``|delta'| <=
delta_rate_max``; the kernels are driven directly, nothing else runs.
"""

import math

import numpy as np
import pytest

from usvgnc.errors import ConfigError
from usvgnc.sim.scenario import parse_scenario
from usvgnc.vehicles.charlie import CHARLIE_DEFAULT, VehicleState, actuator_step

DT = 0.02
LINE = {"kind": "line", "points": [[0.0, 0.0], [400.0, 0.0]]}


def at_rest(delta=0.0, n=1.0) -> VehicleState:
    return VehicleState(0.0, 0.0, 0.0, 1.0, 0.0, 0.0, delta, n)


def drive(p, commands, st=None):
    st = at_rest() if st is None else st
    out = np.empty((len(commands) + 1, 2))
    out[0] = st.delta, st.n
    for k, (d, n) in enumerate(commands):
        st = actuator_step(p, st, d, n, DT)
        out[k + 1] = st.delta, st.n
    return out


def test_the_rudder_rate_limit_is_never_exceeded():
    p = CHARLIE_DEFAULT._replace(servo_tau_s=0.3, delta_rate_max=math.radians(20.0))
    rng = np.random.default_rng(13)
    cmds = [(rng.uniform(-1.0, 1.0), 1.0) for _ in range(2000)]  # beyond the limits too
    out = drive(p, cmds)
    rate = np.abs(np.diff(out[:, 0])) / DT
    assert rate.max() <= p.delta_rate_max * (1 + 1e-12)
    assert np.abs(out[:, 0]).max() <= p.delta_max + 1e-15
    assert rate.max() > 0.99 * p.delta_rate_max  # the limit is reached: it is the limit


@pytest.mark.parametrize("tau", [0.2, 0.5, 1.0])
def test_the_servo_step_response_has_time_constant_tau(tau):
    # a step small enough for the rate limit never to act
    p = CHARLIE_DEFAULT._replace(servo_tau_s=tau, delta_rate_max=math.radians(360.0))
    step = math.radians(2.0)
    n_steps = round(5 * tau / DT)
    out = drive(p, [(step, 1.0)] * n_steps)
    t = DT * np.arange(n_steps + 1)
    np.testing.assert_allclose(out[:, 0], step * (1.0 - np.exp(-t / tau)), rtol=0,
                               atol=1e-12)
    k = round(tau / DT)
    assert out[k, 0] / step == pytest.approx(1.0 - math.exp(-1.0), abs=1e-12)


def test_a_large_step_is_rate_limited_then_exponential():
    tau = 0.5
    p = CHARLIE_DEFAULT._replace(servo_tau_s=tau, delta_rate_max=math.radians(10.0))
    out = drive(p, [(math.radians(25.0), 1.0)] * 400)
    d = np.diff(out[:, 0]) / DT
    assert np.allclose(d[:10], p.delta_rate_max)  # far from the target: at the rate limit
    assert out[-1, 0] == pytest.approx(math.radians(25.0), abs=1e-6)


@pytest.mark.parametrize("tau", [0.5, 2.0])
def test_the_propeller_follows_a_first_order_lag(tau):
    p = CHARLIE_DEFAULT._replace(prop_tau_s=tau)
    n_steps = round(4 * tau / DT)
    out = drive(p, [(0.0, 0.7)] * n_steps, st=at_rest(n=1.1))
    t = DT * np.arange(n_steps + 1)
    np.testing.assert_allclose(out[:, 1], 0.7 + (1.1 - 0.7) * np.exp(-t / tau), rtol=0,
                               atol=1e-12)


def test_the_propeller_command_is_clamped_before_the_lag():
    p = CHARLIE_DEFAULT._replace(prop_tau_s=0.5)
    out = drive(p, [(0.0, 99.0)] * 2000)
    assert out[:, 1].max() <= p.n_max + 1e-12
    assert out[-1, 1] == pytest.approx(p.n_max, abs=1e-9)


def test_the_defaults_are_the_ideal_actuators():
    assert CHARLIE_DEFAULT.servo_tau_s == 0.0 and CHARLIE_DEFAULT.prop_tau_s == 0.0
    p = CHARLIE_DEFAULT
    out = drive(p, [(math.radians(20.0), 0.8)] * 3)
    assert out[1, 1] == 0.8  # n follows at once
    assert out[1, 0] == pytest.approx(p.delta_rate_max * DT, abs=1e-15)  # at the rate limit


@pytest.mark.parametrize(("key", "value", "line"), [
    ("servo_tau_s", 2.5, "vehicle.params.servo_tau_s: Input should be less than or equal "
                         "to 2"),
    ("prop_tau_s", -0.1, "vehicle.params.prop_tau_s: Input should be greater than or equal "
                         "to 0"),
])
def test_actuator_keys_are_validated(key, value, line):
    with pytest.raises(ConfigError, match=line):
        parse_scenario({"path": LINE, "vehicle": {"params": {key: value}}}, "s.toml")


def test_actuator_keys_reach_the_plant():
    sc = parse_scenario({"path": LINE, "vehicle": {"params": {"servo_tau_s": 0.3,
                                                              "prop_tau_s": 1.5}}}, "s.toml")
    vp = sc.vehicle.plant_params()
    assert (vp.servo_tau_s, vp.prop_tau_s) == (0.3, 1.5)
