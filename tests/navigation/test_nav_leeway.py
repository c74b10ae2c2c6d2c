"""The EKF with the vehicle's leeway in its process model (issue 13): consistent on a run
whose truth slides in its turns.

Truth: Charlie with the first-order sway model on (``tau_v v_r' = -k_v u_r r - v_r``,
:mod:`usvgnc.vehicles.charlie`), driven open loop by a slowly varying rudder that turns it
at up to about 7 deg/s (leeway up to 0.15 m/s), plus the white disturbances the filter's
process noise stands for (as in ``test_nav_consistency.py``). The filter models the steady
leeway ``v_r = -k_v u_r r``; the average NEES over the Monte Carlo must lie in its
two-sided 95 % chi-square region (Bar-Shalom et al. 2001, Sec. 5.4.2). The same filter
with the sway neglected is overconfident on the same runs: the leeway term is what makes
it consistent.
"""

import math

import numpy as np
import pytest
from nav_truth import DT, run_filter, simulate_truth, wavy_rudder
from scipy.stats import chi2

from usvgnc.navigation.ekf import NX, ekf_params_from_vehicle, nees
from usvgnc.navigation.step import make_nav_params
from usvgnc.vehicles.charlie import CHARLIE_DEFAULT

N_RUNS = 16
DURATION = 150.0
TRANSIENT = 50.0
SEED = 1313
SWAY = CHARLIE_DEFAULT._replace(sway=True, k_v=1.2, tau_v=0.5)

_P = ekf_params_from_vehicle(CHARLIE_DEFAULT)
Q_DEFAULT = (_P.q_pos, _P.q_psi, _P.q_u, _P.q_r, _P.q_current)


def monte_carlo(leeway: bool) -> np.ndarray:
    n = round(DURATION / DT)
    params = make_nav_params(DT, vehicle=SWAY, leeway=leeway)
    assert params.ekf.k_v == (SWAY.k_v if leeway else 0.0)
    out = np.empty((N_RUNS, n))
    peak_v = 0.0
    for i, child in enumerate(np.random.SeedSequence(SEED).spawn(N_RUNS)):
        rng = np.random.default_rng(child)
        rudder = wavy_rudder(n, rng.uniform(0.04, 0.07), rng.uniform(50.0, 90.0),
                             rng.uniform(0.0, 2.0 * math.pi))
        speed, bearing = rng.uniform(0.0, 0.2), rng.uniform(0.0, 2.0 * math.pi)
        truth = simulate_truth(n, rudder, current=(speed * math.cos(bearing),
                                                   speed * math.sin(bearing)),
                               psi0=rng.uniform(-math.pi, math.pi), q=Q_DEFAULT, rng=rng,
                               vp=SWAY)
        peak_v = max(peak_v, float(np.abs(truth.veh[:, 4]).max()))
        rep, _ = run_filter(truth, rng, params=params)
        out[i] = nees(rep.xhat, rep.P, truth.x)
    assert peak_v > 0.08  # the truth does slide
    return out


@pytest.fixture(scope="module")
def with_leeway():
    return monte_carlo(True)


def _window_mean(all_nees: np.ndarray) -> np.ndarray:
    t = DT * np.arange(all_nees.shape[1])
    return all_nees.mean(axis=0)[t >= TRANSIENT]


def test_nees_with_the_leeway_modelled_lies_in_the_95_percent_region(with_leeway):
    lo, hi = chi2.ppf([0.025, 0.975], N_RUNS * NX) / N_RUNS
    avg = _window_mean(with_leeway)
    assert lo < avg.mean() < hi, avg.mean()
    assert np.mean((avg > lo) & (avg < hi)) > 0.8


def test_neglecting_the_leeway_makes_the_filter_overconfident(with_leeway):
    _, hi = chi2.ppf([0.025, 0.975], N_RUNS * NX) / N_RUNS
    without = _window_mean(monte_carlo(False))
    assert without.mean() > hi
    assert without.mean() > 1.5 * _window_mean(with_leeway).mean()
