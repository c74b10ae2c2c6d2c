"""Run-level metrics on synthetic trajectories with hand-computed answers."""

import math

import numpy as np

from usvgnc.metrics import run_metrics
from usvgnc.metrics.basic import (
    _accumulate_rows,
    initial_accumulator,
    metrics_from_accumulator,
    metrics_records,
    metrics_table,
)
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


def test_metrics_of_many_runs_at_once_equal_the_runs_one_by_one():
    settled = columns(y1=0.1, u=1.0, U=1.0, s_dot=1.0)
    y1 = np.full(101, 0.2)
    y1[-1] = 3.0  # leaves the band on the last row: never settles
    unsettled = columns(y1=y1)
    data = [np.column_stack([c[k] for k in COLUMNS]) for c in (settled, unsettled)]
    accs = [_accumulate_rows(initial_accumulator(), d, 1.0) for d in data]
    accs.append(initial_accumulator())  # a run of no rows at all
    table = metrics_table(np.array([tuple(a) for a in accs]), [0.1, 0.1, 0.2], 1.0)
    records = metrics_records(table)
    assert records == [metrics_from_accumulator(a, dt, 1.0)
                       for a, dt in zip(accs, (0.1, 0.1, 0.2), strict=True)]
    assert records[0] == run_metrics(settled) and records[1] == run_metrics(unsettled)
    assert records[1]["t_converged_s"] is None and records[1]["max_abs_y1_m"] == 3.0
    empty = records[2]
    assert empty["duration_s"] == 0.0 and empty["max_abs_y1_m"] is None
    assert empty["t_converged_s"] is None and empty["legs_started"] == 0
    assert table["legs_started"].dtype == np.int64 and math.isnan(table["t_converged_s"][1])
