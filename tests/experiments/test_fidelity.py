"""Fidelity calibration (issue 13, usvgnc.experiments.fidelity): its targets come from the
paper's per-manoeuvre rows, its residuals are the documented ones, the shipped set is a
valid, bounded override that round-trips, and an evaluation is reproducible."""

from __future__ import annotations

import math

import numpy as np
import pytest

from usvgnc.experiments.calibrate import Target, residual, targets
from usvgnc.experiments.fidelity import (
    FIDELITY_FIXED,
    FIDELITY_PARAMETERS,
    _rows_by_group,
    fidelity_residual,
    fidelity_targets,
    fidelity_toml,
    group_statistics,
    load_fidelity,
    old_cost,
    overshoot_scale,
)
from usvgnc.experiments.trials import line_scenario


def _by(tg):
    return {(t.metric, t.psi_a_deg, t.adaptation): t.paper for t in tg}


def test_targets_are_the_old_ones_plus_every_group_steady_state_and_cycle():
    tg = fidelity_targets()
    assert len(tg) == 22 + 1 + 6 + 6
    by = _by(tg)
    assert _by(targets()).items() <= by.items()  # the 22 of the practical calibration
    # hand means of the paper's rows (Tables I-II)
    assert by[("A_ss_m", 30.0, False)] == pytest.approx(
        np.mean([0.23, 0.14, 0.17, 0.20, 0.14, 0.12]))
    assert by[("A_ss_m", 90.0, True)] == pytest.approx(
        np.mean([1.04, 0.73, 0.86, 1.26, 1.76, 0.96]))
    assert by[("overshoot_m", 90.0, False)] == pytest.approx(
        np.mean([7.90, 3.07, 6.05, 4.41, 3.12, 1.54]))
    # the limit cycle: every 90 deg manoeuvre with adaptation, no other
    cycles = {k: v for k, v in by.items() if k[0] == "limit_cycle"}
    assert cycles.pop(("limit_cycle", 90.0, True)) == 1.0
    assert set(cycles.values()) == {0.0}


def test_targets_rebuilt_from_the_rows_equal_the_tables():
    # the bootstrap resamples rows: with the rows as they are it must give the tables back
    # (the bootstrap then moves each published value by the resampled change)
    base = _by(fidelity_targets())
    rebuilt = _by(fidelity_targets(_rows_by_group()))
    assert base.keys() == rebuilt.keys()
    # one inconsistency of the paper: Table III's L_par at 60 deg with adaptation, 7.60 m,
    # is not the mean of Table II's rows 1-7 (8.73 m)
    assert base.pop(("L_par_m", 60.0, True)) == 7.60
    assert rebuilt.pop(("L_par_m", 60.0, True)) == pytest.approx(
        np.mean([9.48, 7.87, 7.68, 7.60, 7.15, 10.89, 10.47]))
    for k, v in base.items():
        assert rebuilt[k] == pytest.approx(v, abs=0.01), k  # Table III prints 2 decimals


def test_residual_definitions():
    ass = Target("A_ss_m", 90.0, True, 1.0, "x")
    cyc = Target("limit_cycle", 90.0, True, 1.0, "x")
    assert fidelity_residual(ass, math.e) == pytest.approx(1.0)
    assert fidelity_residual(ass, 0.0) == fidelity_residual(ass, math.nan) == 2.0
    assert fidelity_residual(cyc, 0.5) == pytest.approx(-0.5)
    for t in targets():  # the old ones are unchanged but for the overshoot's scale
        ours = 1.3 * t.paper + 0.1
        if t.metric == "overshoot_m":
            scale = overshoot_scale(t.psi_a_deg, t.adaptation)
            assert fidelity_residual(t, ours) == pytest.approx((ours - t.paper) / scale)
            assert fidelity_residual(t, math.nan) == 2.0
        else:
            assert fidelity_residual(t, ours) == residual(t, ours)


def test_overshoot_scales_are_the_standard_errors_of_the_papers_means():
    # by hand from Tables I-II: sample sd / sqrt(n) over the U-turns of the group
    table1_60 = [1.84, 3.39, 2.47, 3.81, 0.43]  # rows 2-6 (row 1 is the approach)
    table1_90 = [7.90, 3.07, 6.05, 4.41, 3.12, 1.54]
    table2_60 = [0.00, 1.76, 0.00, 1.11, 0.72, 0.94, 0.56]
    for rows, key in ((table1_60, (60.0, False)), (table1_90, (90.0, False)),
                      (table2_60, (60.0, True))):
        n = len(rows)
        mean = sum(rows) / n
        se = math.sqrt(sum((v - mean) ** 2 for v in rows) / (n - 1) / n)
        assert overshoot_scale(*key) == pytest.approx(max(se, 0.6), rel=1e-12)
    assert overshoot_scale(90.0, False) == pytest.approx(0.9406, abs=1e-4)
    # the other groups' means are known better than the settling rule resolves an
    # overshoot: the floor k e_min = 3 x 0.2 m
    for key in ((60.0, False), (60.0, True), (30.0, False), (30.0, True)):
        assert overshoot_scale(*key) == pytest.approx(0.6, rel=1e-12)


def test_old_cost_is_the_sum_of_squares_on_the_22_targets():
    perfect = {(t.metric, t.psi_a_deg, t.adaptation): t.paper for t in targets()}
    assert old_cost(perfect) == 0.0
    off = dict(perfect)
    off[("overshoot_m", 60.0, False)] += 2.0  # one overshoot residual of 1
    assert old_cost(off) == pytest.approx(1.0)


def test_the_shipped_set_is_bounded_valid_and_round_trips():
    values = load_fidelity()
    for p in FIDELITY_PARAMETERS:
        assert p.lower <= values[p.key] <= p.upper, p.key
    for k, v in FIDELITY_FIXED.items():
        assert values[k] == v
    sc = line_scenario(60.0, True, 1, navigation="ekf", overrides=values)
    vp = sc.vehicle.plant_params()
    assert vp.sway and vp.k_v == values["vehicle.params.k_v"]
    assert sc.control.delay_s == values["control.delay_s"]


def test_an_evaluation_is_reproducible():
    ov = {**FIDELITY_FIXED, "vehicle.params.k_v": 0.5, "control.delay_s": 0.2}
    a = group_statistics(ov, replicates=1, uturns=1, threads=1)
    b = group_statistics(ov, replicates=1, uturns=1, threads=2)
    assert a.keys() == b.keys()
    for k in a:
        assert (a[k] == b[k]) or (math.isnan(a[k]) and math.isnan(b[k])), k


def test_the_toml_writer_round_trips():
    from usvgnc.experiments.fidelity import FidelityFit

    tg = fidelity_targets()
    values = {**FIDELITY_FIXED, **{p.key: p.default for p in FIDELITY_PARAMETERS}}
    fit = FidelityFit(values, 1.0, 2.0, 0.5, 0.6, tg, {}, {}, [0.0] * len(tg),
                      intervals={p.key: (p.lower, p.upper) for p in FIDELITY_PARAMETERS})
    assert load_fidelity(fidelity_toml(fit)) == values
