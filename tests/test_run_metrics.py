"""Run-level metrics on synthetic trajectories with hand-computed answers."""

import math

import numpy as np

from usvgnc.metrics import run_metrics
from usvgnc.sim.kernel import COLUMNS


def columns(n=101, dt=0.1, **values):
    cols = {c: np.zeros(n) for c in COLUMNS}
    cols["t"] = np.arange(n) * dt
    cols["leg"][:] = 1.0
    for k, v in values.items():
        cols[k] = np.asarray(v, dtype=float) * np.ones(n)
    return cols


def test_straight_run_along_north():
    n = 101
    c = columns(n, x=np.arange(n) * 0.1, u=1.0, U=1.0, s_dot=1.0)
    m = run_metrics(c)
    assert m["duration_s"] == 10.0
    assert math.isclose(m["distance_over_ground_m"], 10.0)
    assert math.isclose(m["distance_along_path_m"], 101 * 0.1)  # sum |s'| dt over rows
    assert m["t_converged_s"] == 0.0 and m["max_abs_y1_m"] == 0.0
    assert m["mean_surge_m_s"] == 1.0 and m["ended_following_s"] is None


def test_convergence_after_the_last_excursion():
    y1 = np.zeros(101)
    y1[:30] = np.linspace(-5.0, -1.5, 30)  # outside the 1 m band up to index 29
    y1[30:] = 0.2
    y1[50] = -0.6
    m = run_metrics(columns(y1=y1))
    assert math.isclose(m["t_converged_s"], 3.0)
    assert m["max_abs_y1_m"] == 5.0
    assert math.isclose(m["max_abs_y1_after_convergence_m"], 0.6)
    expected_rms = math.sqrt((70 * 0.2**2 + 0.6**2) / 71)  # rows 30..100: 70 at 0.2, one at 0.6
    assert math.isclose(m["rms_y1_after_convergence_m"], expected_rms)


def test_never_settles_and_end_action():
    y1 = np.full(101, 3.0)
    mode = np.zeros(101)
    mode[80:] = 1.0  # circle from t = 8 s: not following any more
    y1[80:] = 50.0
    m = run_metrics(columns(y1=y1, mode=mode))
    assert m["t_converged_s"] is None and m["rms_y1_after_convergence_m"] is None
    assert m["max_abs_y1_m"] == 3.0  # only while following
    assert math.isclose(m["ended_following_s"], 8.0)
