"""The virtual-target Lyapunov law (paper eqs. 7-9) against analytical truth."""

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from usvgnc.geo import wrap_angle
from usvgnc.guidance import LapierreGains, NavSolution, lapierre_law
from usvgnc.paths import Path

GAINS = LapierreGains(k1=0.2, k2=1.0, k_phi=0.3, psi_a=math.radians(60.0), use_current=False)


def nav_at(x, y, psi, U, current=(0.0, 0.0), u=None):
    vx = U * math.cos(psi) + current[0]
    vy = U * math.sin(psi) + current[1]
    return NavSolution(x, y, psi, U if u is None else u, 0.0, vx, vy, *current)


def line():
    return Path.from_points([[0.0, 0.0], [1000.0, 0.0]]).arrays


def test_errors_in_the_serret_frenet_frame():
    # Line heading north; vehicle 5 m ahead of the target and 3 m to starboard (east).
    r, s_dot, s1, y1, beta, phi, c_c, psi_f, x_p, y_p, _ = lapierre_law(
        GAINS, nav_at(105.0, 3.0, 0.0, 1.0), line(), 100.0, 1, 0)
    assert math.isclose(s1, 5.0) and math.isclose(y1, 3.0)
    assert beta == 0.0 and psi_f == 0.0 and c_c == 0.0
    assert (x_p, y_p) == (100.0, 0.0)
    assert math.isclose(phi, -GAINS.psi_a * math.tanh(0.3 * 3.0))  # eq. 7
    assert math.isclose(s_dot, 1.0 + 1.0 * 5.0)  # eq. 9
    # eq. 8 by hand: phi' = -psi_a k_phi sech^2 * (U sin beta - c s' s1) = 0 here
    assert math.isclose(r, -0.2 * (0.0 - phi))


def test_on_the_path_with_the_tangent_heading_commands_nothing():
    r, s_dot, s1, y1, _beta, phi, *_ = lapierre_law(
        GAINS, nav_at(50.0, 0.0, 0.0, 1.0), line(), 50.0, 1, 0)
    assert r == 0.0 and s1 == 0.0 and y1 == 0.0 and phi == 0.0
    assert s_dot == 1.0


def test_curvature_feedforward_on_a_circle():
    # On a clockwise circle of radius R, on the path and tangent: r* = c_c s' = U / R.
    R = 40.0
    th = np.linspace(0.0, math.pi, 2000)
    p = Path.from_points(np.column_stack([R * np.sin(th), R * (1 - np.cos(th))])).arrays
    s = 30.0
    q_th = s / R
    nav = nav_at(R * math.sin(q_th), R * (1 - math.cos(q_th)), q_th, 1.0)
    r, _s_dot, s1, y1, _beta, _phi, _c_c, *_ = lapierre_law(GAINS, nav, p, s, 1, 0)
    assert abs(y1) < 1e-3 and abs(s1) < 1e-3
    assert math.isclose(r, 1.0 / R, rel_tol=2e-3)


def test_eta_from_the_current_is_eq2():
    g = GAINS._replace(use_current=True)
    # heading north at 1 m/s through water, 0.3 m/s current from behind: eta = u_r/U = 1/1.3
    nav = nav_at(10.0, 2.0, 0.0, 1.0, current=(0.3, 0.0), u=1.0)
    r_eta = lapierre_law(g, nav, line(), 10.0, 1, 0)[0]
    r_one = lapierre_law(GAINS, nav, line(), 10.0, 1, 0)[0]
    assert math.isclose(r_eta, r_one * 1.3, rel_tol=1e-12)


def _kinematic_run(gains, path, x, y, psi, U, dt, steps):
    """Unicycle with perfect yaw-rate tracking; returns V = (beta - phi)^2 / 2 per step."""
    sigma, hint, V = 0.0, 0, []
    sigma = 0.0
    for _ in range(steps):
        nav = nav_at(x, y, psi, U)
        r, s_dot, _s1, _y1, beta, phi, *_rest, hint = lapierre_law(gains, nav, path, sigma, 1,
                                                                    hint)
        V.append(0.5 * wrap_angle(beta - phi) ** 2)
        # exact integration of the unicycle over dt with r held
        if abs(r) > 1e-12:
            x += U / r * (math.sin(psi + r * dt) - math.sin(psi))
            y += -U / r * (math.cos(psi + r * dt) - math.cos(psi))
        else:
            x += U * dt * math.cos(psi)
            y += U * dt * math.sin(psi)
        psi = wrap_angle(psi + r * dt)
        sigma = min(max(sigma + s_dot * dt, 0.0), path.length)
    return np.array(V)


@settings(max_examples=40, deadline=None)
@given(
    x=st.floats(-40.0, 40.0), y=st.floats(-40.0, 40.0), psi=st.floats(-math.pi, math.pi),
    U=st.floats(0.3, 2.0), psi_a_deg=st.floats(10.0, 90.0), k1=st.floats(0.05, 1.0),
)
def test_lyapunov_function_never_increases(x, y, psi, U, psi_a_deg, k1):
    gains = GAINS._replace(k1=k1, psi_a=math.radians(psi_a_deg))
    path = Path.from_points([[-100.0, 0.0], [2000.0, 0.0]]).arrays
    V = _kinematic_run(gains, path, x, y, psi, U, dt=0.005, steps=6000)
    # V' = -2 k1 V in continuous time; the sampled law adds O(dt^2) slack only.
    dV = np.diff(V)
    assert np.all(dV <= 1e-9 + 1e-6 * V[:-1]), dV.max()
    # and it decays as exp(-2 k1 t): checked after t = min(10 s, 4 / k1), while V is still
    # well above the sampled law's floor (at k1 = 1, exp(-20) V0 would be ~1e-8: noise)
    # (1.5: O(dt) drift of the sampled law; a 10 % slower rate misses by exp(0.2 k1 t),
    # 2.2x from k1 = 0.4 on)
    t = min(10.0, 4.0 / k1)
    assert V[round(t / 0.005)] <= V[0] * math.exp(-2 * k1 * t) * 1.5 + 1e-10


@pytest.mark.parametrize("start", [(0.0, 0.0), (3.0, -2.0)])
def test_converges_from_the_centre_of_a_circle(start):
    # At the centre the closest point is undefined; the virtual target removes that singularity.
    R = 30.0
    th = np.linspace(0.0, 2 * math.pi, 1500)
    path = Path.from_points(np.column_stack([R * np.sin(th), R * (1 - np.cos(th))]))
    cx, cy = 0.0, R
    x, y = cx + start[0], cy + start[1]
    psi, U, dt = 0.0, 1.0, 0.05
    sigma, hint = path.project(x, y), 0
    a = path.arrays
    for _ in range(int(200 / dt)):
        nav = nav_at(x, y, psi, U)
        r, s_dot, _s1, y1, *_rest, hint = lapierre_law(GAINS, nav, a, sigma, 1, hint)
        x += U * dt * math.cos(psi)
        y += U * dt * math.sin(psi)
        psi = wrap_angle(psi + r * dt)
        sigma = (sigma + s_dot * dt) % a.length
    assert abs(math.hypot(x - cx, y - cy) - R) < 0.1
    assert abs(y1) < 0.1
