"""Transport delay between the controllers and the actuators (issue 13, ``[control]
delay_s``): a delay of ``d`` shifts the actuator command series by exactly ``d``."""

import numpy as np
import pytest

from usvgnc.errors import ConfigError
from usvgnc.experiments.batch import run_batch
from usvgnc.metrics import run_metrics
from usvgnc.sim.kernel import DELAY_SLOTS, NO_COMMANDS, delayed_commands
from usvgnc.sim.scenario import parse_scenario
from usvgnc.sim.simulate import build_sim, simulate

LINE = {"kind": "line", "points": [[0.0, 0.0], [400.0, 0.0]]}


class _Sp:
    """The one field of SimParams the delay line reads."""

    def __init__(self, k):
        self.delay_steps = k


def _push_series(k: int, a: np.ndarray, b: np.ndarray):
    sc = parse_scenario({"path": LINE, "control": {"delay_s": 0.1 * k}}, "s.toml")
    sp, _, st, _ = build_sim(sc)
    assert sp.delay_steps == k
    out = np.empty((a.size, 2))
    for j in range(a.size):
        ca, cb, la, lb = delayed_commands(sp, st, a[j], b[j])
        out[j] = ca, cb
        st = st._replace(step=st.step + 1, cmds_a=la, cmds_b=lb)
    return out


@pytest.mark.parametrize("k", [0, 1, 4, DELAY_SLOTS - 1])
def test_a_delay_of_k_steps_shifts_the_commands_by_exactly_k(k):
    rng = np.random.default_rng(k)
    a = rng.uniform(0.6, 1.2, 200)
    b = rng.uniform(-0.5, 0.5, 200)
    out = _push_series(k, a, b)
    np.testing.assert_array_equal(out[k:, 0], a[:a.size - k])
    np.testing.assert_array_equal(out[k:, 1], b[:b.size - k])
    # before t = d: the first command (the boat's state at t < 0)
    np.testing.assert_array_equal(out[:k, 0], a[0])
    np.testing.assert_array_equal(out[:k, 1], b[0])


def test_the_initial_state_has_an_empty_delay_line():
    sc = parse_scenario({"path": LINE}, "s.toml")
    sp, _, st, _ = build_sim(sc)
    assert sp.delay_steps == 0 and st.cmds_a == NO_COMMANDS and st.cmds_b == NO_COMMANDS


def test_in_the_closed_loop_the_first_commands_are_held_for_the_delay():
    # ideal rudder servo (360 deg/s): the rudder applied is the command; with a 0.5 s delay
    # the first five steps all apply the first command
    base = {"path": LINE, "initial": {"y": -10.0},
            "vehicle": {"params": {"delta_rate_max_deg_s": 360.0}},
            "simulation": {"duration": 30.0, "dt": 0.1}}
    d0 = simulate(parse_scenario(base, "s.toml")).columns["delta"]
    d1 = simulate(parse_scenario({**base, "control": {"delay_s": 0.5}},
                                 "s.toml")).columns["delta"]
    assert np.all(np.isfinite(d1))
    assert d1[0] == d0[0] and np.all(d1[:5] == d1[0])
    assert not np.all(d0[:5] == d0[0])


@pytest.mark.parametrize(("delay", "dt", "line"), [
    (0.25, 0.1, "control.delay_s: delay_s = 0.25 s is not a whole number of steps dt"),
    (1.5, 0.05, "control.delay_s: delay_s = 1.5 s is 30 steps of dt = 0.05 s, more than "
                "the 15"),
    (2.0, 0.1, "control.delay_s: Input should be less than or equal to 1.5"),
])
def test_bad_delays_are_refused_in_one_line(delay, dt, line):
    with pytest.raises(ConfigError, match=line) as info:
        parse_scenario({"path": LINE, "control": {"delay_s": delay},
                        "simulation": {"dt": dt}}, "s.toml")
    assert "\n" not in str(info.value)


def test_single_and_batch_agree_with_every_option_on():
    sc = parse_scenario({"path": LINE, "initial": {"y": -8.0},
                         "control": {"delay_s": 0.3, "lateral_accel_limit_m_s2": 0.05},
                         "vehicle": {"sway": True,
                                     "params": {"servo_tau_s": 0.3, "prop_tau_s": 1.0}},
                         "navigation": {"mode": "ekf", "compass_tau_s": 1.0,
                                        "filter": {"surge_drag_scale": 1.3}},
                         "simulation": {"duration": 40.0}}, "s.toml")
    assert run_batch([sc])[0] == run_metrics(simulate(sc).columns)
