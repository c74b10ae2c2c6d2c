"""The lateral-acceleration limit of turns (issue 13, ``[control]
lateral_accel_limit_m_s2``): ``|r*| <= min(r_max, a_lat / max(u, 0.2 m/s))``."""

import math

import pytest

from usvgnc.control.dynamic import charlie_control
from usvgnc.control.limits import U_FLOOR_M_S, yaw_rate_limit
from usvgnc.control.otter import otter_control
from usvgnc.errors import ConfigError
from usvgnc.sim.scenario import parse_scenario
from usvgnc.sim.simulate import controller_params, simulate, vehicle_params
from usvgnc.vehicles import actuator_step, charlie_rk4_step, steady_n_for_surge
from usvgnc.vehicles.charlie import VehicleState
from usvgnc.vehicles.otter import otter_initial_state

LINE = {"kind": "line", "points": [[0.0, 0.0], [400.0, 0.0]]}
R_MAX = math.radians(10.0)


def _cp(a_lat: float, model: str = "charlie"):
    sc = parse_scenario({"path": LINE, "vehicle": {"model": model},
                         "control": {"yaw_rate_limit_deg_s": 10.0,
                                     "lateral_accel_limit_m_s2": a_lat}}, "s.toml")
    return controller_params(sc, vehicle_params(sc)), vehicle_params(sc)


def test_the_limit_by_hand():
    assert yaw_rate_limit(R_MAX, 0.0, 1.0) == R_MAX  # off
    assert yaw_rate_limit(R_MAX, 0.08, 1.0) == pytest.approx(0.08)  # tighter: a / u
    assert yaw_rate_limit(R_MAX, 0.08, 0.4) == R_MAX  # a / u = 0.2 rad/s > r_max
    assert yaw_rate_limit(R_MAX, 0.02, 0.0) == pytest.approx(0.02 / U_FLOOR_M_S)  # floor
    assert yaw_rate_limit(R_MAX, 0.02, -1.0) == pytest.approx(0.02 / U_FLOOR_M_S)


def _steady_charlie_turn(a_lat: float, u_ref: float, seconds: float = 300.0,
                         dt: float = 0.05):
    """Charlie's controllers on the plant, asked for a turn far beyond any limit."""
    cp, vp = _cp(a_lat)
    s = VehicleState(0.0, 0.0, 0.0, u_ref, 0.0, 0.0, 0.0, steady_n_for_surge(vp, u_ref))
    iu = ir = 0.0
    for _ in range(round(seconds / dt)):
        n, delta, iu, ir, r_cmd = charlie_control(cp, u_ref, 1.0, s.u, s.r, s, iu, ir, dt)
        s = actuator_step(vp, s, delta, n, dt)
        s = charlie_rk4_step(vp, s, 0.0, 0.0, dt)
    return s, r_cmd


@pytest.mark.parametrize("u_ref", [1.0, 0.6])
def test_a_steady_turn_at_the_limit_has_u_r_equal_to_a_lat(u_ref):
    # a / u = 0.08 and 0.133 rad/s, both below r_max = 0.175 rad/s: the turn is held at
    # the lateral acceleration, radius u^2 / a (12.5 m at 1 m/s, 4.5 m at 0.6 m/s)
    s, r_cmd = _steady_charlie_turn(0.08, u_ref)
    assert s.u == pytest.approx(u_ref, rel=1e-3)
    assert s.u * s.r == pytest.approx(0.08, rel=2e-3)
    assert r_cmd == pytest.approx(0.08 / s.u, rel=1e-9)


def test_where_the_constant_limit_is_tighter_it_holds():
    # a / u = 0.3 rad/s > r_max at 1 m/s: the constant limit, as with the option off
    s_on, r_on = _steady_charlie_turn(0.3, 1.0, seconds=150.0)
    s_off, r_off = _steady_charlie_turn(0.0, 1.0, seconds=150.0)
    assert r_on == r_off == pytest.approx(R_MAX)
    assert s_on.r == s_off.r and s_on.r == pytest.approx(R_MAX, rel=2e-3)


def test_the_otter_obeys_the_same_limit():
    cp, vp = _cp(0.1, "otter")
    st = otter_initial_state(vp, 0.0, 0.0, 0.0, 1.5)
    *_, r_cmd = otter_control(cp, 1.5, 1.0, 1.5, 0.0, st, 0.0, 0.0, 0.1)
    assert r_cmd == pytest.approx(0.1 / 1.5)
    cp0, _ = _cp(0.0, "otter")
    *_, r_cmd0 = otter_control(cp0, 1.5, 1.0, 1.5, 0.0, st, 0.0, 0.0, 0.1)
    assert r_cmd0 == R_MAX


def test_off_by_default_and_bit_identical():
    base = {"path": LINE, "initial": {"y": -20.0},
            "simulation": {"duration": 40.0, "dt": 0.1}}
    a = simulate(parse_scenario(base, "s.toml")).columns
    b = simulate(parse_scenario({**base, "control": {"lateral_accel_limit_m_s2": 0.0}},
                                "s.toml")).columns
    assert all((a[k] == b[k]).all() for k in a)
    c = simulate(parse_scenario({**base, "control": {"lateral_accel_limit_m_s2": 0.03}},
                                "s.toml")).columns
    assert max(abs(c["u"] * c["r_cmd"])) <= 0.03 * (1 + 1e-9)
    assert max(abs(a["u"] * a["r_cmd"])) > 0.06  # without it the approach turns harder


@pytest.mark.parametrize(("value", "line"), [
    (-0.1, "control.lateral_accel_limit_m_s2: Input should be greater than or equal to 0"),
    (2.5, "control.lateral_accel_limit_m_s2: Input should be less than or equal to 2"),
    ("0.1", "control.lateral_accel_limit_m_s2: Input should be a valid number"),
])
def test_bad_limits_are_refused_in_one_line(value, line):
    with pytest.raises(ConfigError, match=line) as info:
        parse_scenario({"path": LINE, "control": {"lateral_accel_limit_m_s2": value}},
                       "s.toml")
    assert "\n" not in str(info.value)
