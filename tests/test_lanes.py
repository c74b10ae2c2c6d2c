"""The batch's vehicles against the scalar simulator, when their runs diverge.

Vehicles of one kind (law, plant, navigation mode) run in one compiled loop of the batch,
``usvgnc.experiments.batch.LANE_WIDTH`` at a time (today one: see that constant for why
no wider lanes). Whatever the grouping, each vehicle must compute what the single-vehicle
simulator computes from the same kernels: here for every law on every plant, in batches
where one vehicle reaches its path end while the others follow on, the guidance runs at
different rates, and one vehicle's state is a NaN while the others' are not.

Tolerance: every trajectory column within 1e-9 of the scalar run (the two share every
kernel and no fast-math, so the difference is in fact zero); NaN where, and only where,
the scalar run has NaN.
"""

import math

import numpy as np
import pytest

from usvgnc.experiments.batch import (
    LANE_WIDTH,
    accumulate_batch,
    batch_metrics,
    build_batch,
    record_batch,
)
from usvgnc.guidance import LAWS
from usvgnc.guidance.mission import MODE_FOLLOW, MODE_STOP
from usvgnc.metrics import run_metrics
from usvgnc.sim.kernel import COLUMNS, allocate_record, run_closed_loop
from usvgnc.sim.scenario import parse_scenario
from usvgnc.sim.simulate import build_sim, path_arrays_for, simulate
from usvgnc.vehicles import PLANTS

DURATION_S = 40.0
TOL = 1e-9
C_MODE = COLUMNS.index("mode")


def _scenario(law, plant, case):
    u = PLANTS[plant].cruise_u
    spec = {
        "vehicle": {"model": plant},
        "guidance": {"law": law},
        "speed": {"u_bar": u, "u_max": u},
        "simulation": {"duration": DURATION_S},
    }
    if case == "short":  # reaches the end of its 20 m line early and stops there
        spec.update(path={"kind": "line", "points": [[0.0, 0.0], [20.0, 0.0]]},
                    initial={"x": 0.0, "y": -3.0, "psi_deg": 0.0, "u": u},
                    mission={"end": "stop"})
    elif case == "long":  # follows a line it never reaches the end of; guidance at 2 Hz
        spec.update(path={"kind": "line", "points": [[0.0, 0.0], [800.0, 0.0]]},
                    initial={"x": 0.0, "y": 15.0, "psi_deg": 20.0, "u": u})
        spec["guidance"]["rate_hz"] = 2.0
    else:  # round a closed circle, speed adaptation on
        spec.update(path={"kind": "arc", "center": [0.0, 0.0], "radius": 30.0,
                          "start_deg": 0.0, "sweep_deg": 360.0},
                    initial={"x": 40.0, "y": 0.0, "psi_deg": 90.0, "u": u},
                    mission={"end": "loop", "legs": 0})
        spec["speed"] = {"adaptation": True, "u_bar": u, "u_max": u, "u_min": 0.6 * u}
    return parse_scenario(spec)


CASES = ("short", "long", "circle")
PAIRS = [(law, plant) for plant in PLANTS for law in LAWS]


def _scalar(sc):
    single = simulate(sc)
    return np.column_stack([single[c] for c in COLUMNS])


def _assert_same(batch_run, scalar_run, where):
    assert batch_run.shape == scalar_run.shape, where
    nan = np.isnan(scalar_run)
    assert np.array_equal(np.isnan(batch_run), nan), where
    diff = np.abs(np.where(nan, 0.0, batch_run - scalar_run))
    worst = np.unravel_index(np.argmax(diff), diff.shape)
    assert diff[worst] <= TOL, (where, COLUMNS[worst[1]], worst[0], diff[worst])


def test_lane_width_is_reported():
    assert isinstance(LANE_WIDTH, int) and LANE_WIDTH >= 1


def test_every_law_and_plant_with_divergent_modes_matches_the_scalar_runs():
    # one batch for all pairs and cases: kinds interleave, each compiles its own loop
    scs = [_scenario(law, plant, case) for law, plant in PAIRS for case in CASES]
    traj = record_batch(scs, threads=2)
    for i, sc in enumerate(scs):
        law, plant, case = sc.guidance.law, sc.vehicle.model, CASES[i % len(CASES)]
        _assert_same(traj[i], _scalar(sc), f"{law} on {plant}, {case}")
        modes = set(np.unique(traj[i, :, C_MODE]).tolist())
        if case == "short":
            assert MODE_STOP in modes, (law, plant)  # this one reached its end...
        else:
            assert modes == {MODE_FOLLOW}, (law, plant, case)  # ...while these did not


def _fault_batch(law, plant):
    scs = [_scenario(law, plant, case) for case in CASES] * 2
    return scs, build_batch(scs)


def _scalar_from_state(sc, st):
    """The scalar simulator's trajectory from ``st`` (the batch's possibly faulty state)."""
    sp, path, _, noise = build_sim(sc)
    out = allocate_record(round(sc.simulation.duration / sc.simulation.dt) + 1)
    run_closed_loop(sp, path_arrays_for(sc, path), noise, st, out)
    return out


@pytest.mark.parametrize("plant", list(PLANTS))
def test_a_nan_in_one_vehicle_stays_in_that_vehicle(plant):
    scs, batch = _fault_batch("lapierre", plant)
    (group,) = batch.groups
    faulty = 4  # the second "long" run; its twin (vehicle 1) starts from a clean state
    position = int(np.flatnonzero(group.rows == faulty)[0])
    group.state_rows[position, 0] = math.nan  # leaf 0 of SimState: the vehicle's x
    acc = accumulate_batch(batch, threads=2)
    metrics = batch_metrics(batch, acc)
    for i, sc in enumerate(scs):
        if i == faulty:
            continue
        assert metrics[i] == run_metrics(simulate(sc).columns), (plant, i)
    # the faulty vehicle computes what the scalar simulator computes from that state
    _, _, st, _ = build_sim(scs[faulty])
    bad = _scalar_from_state(scs[faulty], st._replace(veh=st.veh._replace(x=math.nan)))
    assert np.isnan(bad[:, COLUMNS.index("x")]).all()
    expected = run_metrics({c: bad[:, j] for j, c in enumerate(COLUMNS)})
    assert metrics[faulty] == expected
    assert metrics[faulty] != metrics[1]


def test_a_nan_in_one_ekf_vehicle_stays_in_that_vehicle():
    scs = [parse_scenario({
        "path": {"kind": "line", "points": [[0.0, 0.0], [800.0, 0.0]]},
        "initial": {"x": 0.0, "y": -10.0 - k, "psi_deg": 0.0},
        "navigation": {"mode": "ekf"},
        "simulation": {"duration": DURATION_S, "seed": k},
    }) for k in range(3)]
    batch = build_batch(scs)
    (group,) = batch.groups
    faulty = int(group.rows[1])
    st = group.states[1]
    group.states[1] = st._replace(veh=st.veh._replace(psi=math.nan))
    metrics = batch_metrics(batch, accumulate_batch(batch, threads=2))
    for i, sc in enumerate(scs):
        if i != faulty:
            assert metrics[i] == run_metrics(simulate(sc).columns), i
    bad = _scalar_from_state(scs[faulty], group.states[1])
    assert metrics[faulty] == run_metrics({c: bad[:, j] for j, c in enumerate(COLUMNS)})
