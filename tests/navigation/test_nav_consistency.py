"""Filter consistency: average NEES over a Monte Carlo of nominal runs.

Reference: Bar-Shalom, Li, Kirubarajan, "Estimation with Applications to Tracking and
Navigation", Wiley 2001, Sec. 5.4.2. If the filter is consistent, the NEES
``e_k^T P_k^-1 e_k`` of each run is chi-square with ``n_x = 7`` degrees of freedom, and
``N`` times its average over ``N`` independent runs is chi-square with ``N n_x``: the
two-sided 95 % acceptance region of the average is ``chi2.ppf([0.025, 0.975], N n_x) / N``.

Truth: the TRUE model (Charlie, eqs. 1, 5, 6, no sway) driven open loop by
``charlie_rk4_step`` with a steady propeller and a slowly varying rudder, a random
current, a random initial heading, plus the white disturbances that the filter's process
noise stands for, at the filter's default densities (``q_pos, q_psi, q_u, q_r,
q_current`` of :func:`usvgnc.navigation.ekf.ekf_params_from_vehicle`). That is the
honest setting for Q: Q is the strength of the disturbances the real boat sees, the test
checks that the filter's covariance then matches its actual errors. Without any
disturbance (the noise-free model), the filter must be conservative, never overconfident.
"""

import math

import numpy as np
import pytest
from nav_truth import DT, run_filter, simulate_truth, wavy_rudder
from scipy.stats import chi2

from usvgnc.navigation.ekf import NX, ekf_params_from_vehicle, nees, state_error
from usvgnc.vehicles.charlie import CHARLIE_DEFAULT

N_RUNS = 30
DURATION = 180.0
TRANSIENT = 60.0
SEED = 2009

_P = ekf_params_from_vehicle(CHARLIE_DEFAULT)
Q_DEFAULT = (_P.q_pos, _P.q_psi, _P.q_u, _P.q_r, _P.q_current)


def monte_carlo(disturbed: bool):
    """NEES (N, n) and per-component normalised squared errors (N, n, 7)."""
    n = round(DURATION / DT)
    all_nees = np.empty((N_RUNS, n))
    comp = np.empty((N_RUNS, n, NX))
    for i, child in enumerate(np.random.SeedSequence(SEED).spawn(N_RUNS)):
        rng = np.random.default_rng(child)
        rudder = wavy_rudder(n, rng.uniform(0.01, 0.04), rng.uniform(60.0, 120.0),
                             rng.uniform(0.0, 2.0 * math.pi))
        speed, bearing = rng.uniform(0.0, 0.3), rng.uniform(0.0, 2.0 * math.pi)
        current = (speed * math.cos(bearing), speed * math.sin(bearing))
        truth = simulate_truth(n, rudder, current=current,
                               psi0=rng.uniform(-math.pi, math.pi),
                               q=Q_DEFAULT if disturbed else None, rng=rng)
        rep, _ = run_filter(truth, rng)
        all_nees[i] = nees(rep.xhat, rep.P, truth.x)
        e = state_error(rep.xhat, truth.x)
        comp[i] = e**2 / np.diagonal(rep.P, axis1=1, axis2=2)
    return all_nees, comp


@pytest.fixture(scope="module")
def disturbed():
    return monte_carlo(True)


def test_average_nees_lies_in_the_95_percent_region(disturbed):
    all_nees, _ = disturbed
    lo, hi = chi2.ppf([0.025, 0.975], N_RUNS * NX) / N_RUNS
    t = DT * np.arange(all_nees.shape[1])
    avg = all_nees.mean(axis=0)[t >= TRANSIENT]
    # the time mean of the run average: 7.0 expected
    assert lo < avg.mean() < hi
    # instant by instant, about 95 % inside (successive instants are strongly correlated,
    # so the realised fraction scatters: 0.88-0.99 over seeds 1-5)
    assert np.mean((avg > lo) & (avg < hi)) > 0.85


def test_every_state_component_is_consistent(disturbed):
    # no compensating errors: each normalised squared error averages near 1
    _, comp = disturbed
    lo, hi = chi2.ppf([0.025, 0.975], N_RUNS) / N_RUNS
    t = DT * np.arange(comp.shape[1])
    per_state = comp[:, t >= TRANSIENT, :].mean(axis=(0, 1))
    assert np.all((per_state > lo) & (per_state < hi)), per_state


def test_noise_free_truth_is_never_overconfident():
    all_nees, _ = monte_carlo(False)
    _, hi = chi2.ppf([0.025, 0.975], N_RUNS * NX) / N_RUNS
    t = DT * np.arange(all_nees.shape[1])
    avg = all_nees.mean(axis=0)[t >= TRANSIENT]
    assert np.all(avg < hi)
    assert avg.mean() < NX  # conservative: Q covers disturbances that are absent here
