"""Charlie dynamics (eqs. 5-6), actuators and the gain-scheduled PI controllers."""

import math

import numpy as np
from hypothesis import given
from hypothesis import strategies as st

from usvgnc.control import pi_step, surge_control, yaw_rate_control
from usvgnc.sim.scenario import parse_scenario
from usvgnc.sim.simulate import controller_params, vehicle_params
from usvgnc.vehicles import (
    CHARLIE_DEFAULT,
    VehicleState,
    actuator_step,
    charlie_derivatives,
    charlie_rk4_step,
    steady_n_for_surge,
)

V = CHARLIE_DEFAULT
SC = parse_scenario({"path": {"kind": "line", "points": [[0, 0], [1, 0]]}})
CP = controller_params(SC, vehicle_params(SC))


def test_surge_equilibrium_of_eq5():
    n = steady_n_for_surge(V, 1.0)
    _, _, _, du, _, _ = charlie_derivatives(V, 0.0, 1.0, 0.0, 0.0, n, 0.0, 0.0, 0.0)
    assert abs(du) < 1e-12


def test_kinematics_with_current_eq1():
    dx, dy, dpsi, *_ = charlie_derivatives(V, math.pi / 2, 1.0, 0.0, 0.1, 1.0, 0.0, 0.2, -0.3)
    assert math.isclose(dx, 0.2, abs_tol=1e-12)  # heading east: no surge northward
    assert math.isclose(dy, 1.0 - 0.3)
    assert dpsi == 0.1


def test_rk4_matches_exponential_decay_of_linear_surge():
    # n = 0 and no quadratic drag: m_u u' = k_u u  ->  u(t) = u0 exp(k_u t / m_u)
    p = V._replace(model=V.model._replace(k_uu=0.0))
    st0 = VehicleState(0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 0.0)
    st1 = st0
    for _ in range(100):
        st1 = charlie_rk4_step(p, st1, 0.0, 0.0, 0.1)
    assert math.isclose(st1.u, math.exp(p.model.k_u * 10.0 / p.model.m_u), rel_tol=1e-8)
    # x is the integral of u
    m = p.model
    assert math.isclose(st1.x, m.m_u / -m.k_u * (1 - math.exp(m.k_u * 10.0 / m.m_u)),
                        rel_tol=1e-7)


def test_rudder_rate_and_angle_limits():
    st0 = VehicleState(0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 1.0)
    st1 = actuator_step(V, st0, 1.0, 2.0, 0.1)
    assert math.isclose(st1.delta, V.delta_rate_max * 0.1)
    assert st1.n == V.n_max
    for _ in range(100):
        st1 = actuator_step(V, st1, 1.0, 1.0, 0.1)
    assert st1.delta == V.delta_max


def test_sway_model_slides_out_of_the_turn():
    p = V._replace(sway=True)
    *_, dv, _ = charlie_derivatives(p, 0.0, 1.0, 0.0, 0.1, 1.0, 0.0, 0.0, 0.0)
    assert dv < 0.0  # starboard turn: leeway to port


def test_pi_anti_windup_freezes_the_integral_in_saturation():
    out, integ = pi_step(1.0, 1.0, 0.0, 5.0, 0.0, 0.1, -1.0, 1.0)
    assert out == 1.0 and integ == 0.0
    out, integ = pi_step(1.0, 1.0, 0.0, -0.5, 0.0, 0.1, -1.0, 1.0)
    assert out == -0.5 and math.isclose(integ, -0.05)


def _closed_loop_yaw(n, r_ref, seconds=20.0, dt=0.01, vehicle=V):
    st0 = VehicleState(0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, n)
    integ, r_hist = 0.0, []
    for _ in range(int(seconds / dt)):
        d_cmd, integ, _ = yaw_rate_control(CP, r_ref, st0.r, n, integ, dt, CP.r_ref_max)
        st0 = actuator_step(vehicle, st0, d_cmd, n, dt)
        st0 = charlie_rk4_step(vehicle, st0, 0.0, 0.0, dt)
        r_hist.append(st0.r)
    return np.array(r_hist), st0


def test_yaw_rate_loop_tracks_without_steady_error_at_two_speeds():
    # integral action: no steady error. With the calibrated omega_r = 0.2 rad/s the
    # proportional gain clamps at 0 (2 zeta omega I_r < |g'|): feedforward sets the yaw
    # rate within the plant's 1.2 s and the integral trims the rest with a slow pole
    # Ki / |g'| = 0.024 / 0.82 1/s (34 s): checked after 300 s.
    for n in (1.0, 0.65):
        r, st_end = _closed_loop_yaw(n, 0.08, seconds=300.0)
        assert abs(r[-1] - 0.08) < 1e-4
    # the rudder needed grows as 1/n^2 (paper, Figs. 11-12 discussion): by hand from eq. 6
    # at r' = 0, delta = -(k_r r + k_rr r|r|) / n^2 - k_n
    for n in (1.0, 0.65):
        _, st_end = _closed_loop_yaw(n, 0.08, seconds=300.0)
        expected = -(V.model.k_r * 0.08 + V.model.k_rr * 0.08**2) / n**2 - V.model.k_n
        assert math.isclose(st_end.delta, expected, rel_tol=1e-4)


def test_gain_scheduling_keeps_the_response_shape():
    # The closed-loop response r(t) is the same across n (poles stay put), as long as the
    # rudder is not rate-limited (the rate limit bites earlier at low n, larger delta).
    fast_rudder = V._replace(delta_rate_max=100.0)
    r_fast, _ = _closed_loop_yaw(1.0, 0.05, seconds=6.0, vehicle=fast_rudder)
    r_slow, _ = _closed_loop_yaw(0.7, 0.05, seconds=6.0, vehicle=fast_rudder)
    assert np.max(np.abs(r_fast - r_slow)) < 1e-3 * 0.05


def test_surge_loop_reaches_reference():
    st0 = VehicleState(0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 1.0)
    integ = 0.0
    for _ in range(600):
        n, integ = surge_control(CP, 0.6, st0.u, st0.delta, integ, 0.1)
        st0 = actuator_step(V, st0, 0.0, n, 0.1)
        st0 = charlie_rk4_step(V, st0, 0.0, 0.0, 0.1)
    assert abs(st0.u - 0.6) < 1e-3
    assert surge_control(CP, 0.0, 1.0, 0.0, 3.0, 0.1) == (0.0, 0.0)  # stop: props off


@given(u_ref=st.floats(0.01, 3.0), u=st.floats(0.0, 3.0), delta=st.floats(-0.6, 0.6),
       integ=st.floats(-100.0, 100.0))
def test_surge_command_within_propeller_limits(u_ref, u, delta, integ):
    n, _ = surge_control(CP, u_ref, u, delta, integ, 0.1)
    assert CP.n_min - 1e-12 <= n <= CP.n_max + 1e-12


@given(r_ref=st.floats(-5.0, 5.0), r=st.floats(-1.0, 1.0), n=st.floats(0.0, 1.3),
       integ=st.floats(-100.0, 100.0))
def test_rudder_command_within_limits(r_ref, r, n, integ):
    d, _, r_cmd = yaw_rate_control(CP, r_ref, r, n, integ, 0.1, CP.r_ref_max)
    assert abs(d) <= CP.delta_max + 1e-12
    assert abs(r_cmd) <= CP.r_ref_max
