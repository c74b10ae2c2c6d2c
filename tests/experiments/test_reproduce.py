"""Section 5 campaign in simulation: trial segmentation, ``usvgnc reproduce``, shipped
reference tables (usvgnc.experiments.trials, .reproduce, usvgnc.cli.reproduce)."""

from __future__ import annotations

import csv
import dataclasses
import itertools
import math
import re
from pathlib import Path

import numpy as np
import pytest
import typer
from typer.testing import CliRunner

from usvgnc.cli.reproduce import register
from usvgnc.experiments.reproduce import (
    PHRASES_TEMPLATE,
    REFERENCE_FILES,
    TABLE_COLUMNS,
    load_reference,
    render_report,
    run_reproduction,
    table_csv,
)
from usvgnc.experiments.trials import (
    CROSS_TOL_M,
    LineGroup,
    bell_scenario,
    leg_metrics,
    line_scenario,
    line_trial_metrics,
    measured_columns,
    oscillates,
    run_line_trials,
)
from usvgnc.metrics.maneuvers import MANEUVER_KEYS
from usvgnc.sim.simulate import simulate

SHARED_REFERENCE = Path(__file__).resolve().parents[2].parent / "shared" / "reference"

# Paper numbers the report must quote (Table III means, overshoot means: Sec. 5).
PAPER_NUMBERS = ("11.27", "16.78", "307.61", "8.73", "84.44", "2.39", "0.73")


def _app() -> typer.Typer:
    app = typer.Typer()

    @app.callback()
    def _root() -> None:
        """Throwaway root so that ``reproduce`` stays a subcommand."""

    register(app)
    return app


@pytest.fixture(scope="module")
def quick_out(tmp_path_factory) -> tuple[Path, object]:
    out = tmp_path_factory.mktemp("reproduce") / "out"
    result = CliRunner().invoke(_app(), ["reproduce", "--out", str(out), "--quick"])
    return out, result


# ----------------------------------------------------------------------------- segmentation


def test_line_trial_segmentation_finds_every_manoeuvre_in_order():
    uturns = 3
    sc = line_scenario(60.0, False, uturns, steady_s=30.0, duration=600.0)
    cols = simulate(sc).columns
    inversions = np.flatnonzero(np.diff(cols["inversions"])) + 1
    assert inversions.size == uturns
    rows = line_trial_metrics(cols)
    assert len(rows) == uturns + 1  # the approach, then one per inversion
    assert [r["uturn"] for r in rows] == [False] + [True] * uturns
    t_E = [r["t_E"] for r in rows]
    assert t_E[0] == 0.0
    np.testing.assert_allclose(t_E[1:], cols["t"][inversions])
    for r in rows:
        assert set(MANEUVER_KEYS) <= set(r)
        assert r["t_E"] < r["t_T"] <= r["t_S"] < r["t_end"]
    for prev, nxt in itertools.pairwise(rows):
        assert prev["t_end"] == pytest.approx(nxt["t_E"])
    assert all(math.isnan(rows[0][k]) for k in ("L_par_m", "L_perp_m", "A_uturn_m2"))
    for r in rows[1:]:
        # A U-turn at the yaw-rate limit at about 1 m/s: metres, not centimetres or km.
        assert 3.0 < r["L_perp_m"] < 40.0
        assert 1.0 < r["L_par_m"] < 40.0
        assert r["A_uturn_m2"] > 10.0
        assert r["A_ss_m"] < 0.5


def test_the_estimate_basis_measures_the_navigation_solution_not_the_boat():
    # A noise-free run whose "true" track is then moved 0.4 m north of the line (the line
    # runs east, so x is the cross-track direction), its estimate left where it was: the
    # estimate basis must give the run's own A_ss, the true basis 0.4 m more.
    sc = line_scenario(60.0, False, 1, steady_s=30.0, duration=300.0)
    cols = simulate(sc).columns
    est = {**cols, "x_hat": cols["x"].copy(), "y_hat": cols["y"].copy(),
           "y1_hat": cols["y1"].copy()}
    moved = {**est, "x": cols["x"] + 0.4}
    tol = CROSS_TOL_M["ekf"]  # the crossing of a track settled 0.4 m off the line
    on_estimate = line_trial_metrics(moved, tol, basis="estimate")
    on_truth = line_trial_metrics(moved, tol, basis="true")
    reference = line_trial_metrics(cols, tol)
    turn = 1
    assert on_estimate[turn]["A_ss_m"] == pytest.approx(reference[turn]["A_ss_m"], abs=1e-12)
    assert reference[turn]["A_ss_m"] < 0.05
    assert on_truth[turn]["A_ss_m"] == pytest.approx(0.4, abs=0.05)
    # With ideal navigation the estimate is the true state: both bases agree.
    assert line_trial_metrics(cols, basis="estimate") == line_trial_metrics(cols)
    bare = {k: v for k, v in cols.items() if not k.endswith("_hat")}
    with pytest.raises(ValueError, match="x_hat, y_hat, y1_hat"):
        measured_columns(bare, "estimate")
    with pytest.raises(ValueError, match="basis"):
        measured_columns(cols, "gps")


def test_leg_metrics_on_the_estimate_read_y1_hat():
    sc = bell_scenario("sharp", False, legs=1, duration=400.0)
    cols = simulate(sc).columns
    shifted = {**cols, "y1_hat": cols["y1"] - 0.3}
    legs_est = leg_metrics(shifted, CROSS_TOL_M["ekf"], basis="estimate")
    legs_true = leg_metrics(shifted, CROSS_TOL_M["ekf"], basis="true")
    # |y1 - 0.3| over a steady state that keeps y1 within centimetres of 0: 0.3 m more.
    assert legs_est[0]["A_ss_m"] - legs_true[0]["A_ss_m"] == pytest.approx(0.3, abs=0.05)


def test_run_line_trials_pads_missing_manoeuvres_and_reports_the_approach():
    groups = [LineGroup(60.0, False, 1, report_approach=True), LineGroup(30.0, True, 2)]
    trials = run_line_trials(groups)  # the campaign's steady period (STEADY_S)
    assert [len(t.rows) for t in trials] == [2, 2]
    assert [r["uturn"] for r in trials[0].rows] == [False, True]
    assert all(t.complete for t in trials)
    assert all(math.isfinite(r["L_perp_m"]) for t in trials for r in t.rows if r["uturn"])


def test_leg_metrics_of_a_bell_run_measure_each_end_of_path_uturn():
    sc = bell_scenario("sharp", True, legs=2, duration=900.0)
    cols = simulate(sc).columns
    mode = cols["mode"]
    stop = int(np.flatnonzero(mode != 0)[0])
    legs = leg_metrics({k: v[:stop] for k, v in cols.items()})
    assert [leg["leg"] for leg in legs] == [1, 2]
    assert math.isnan(legs[0]["uturn_diameter_m"])
    assert 4.0 < legs[1]["uturn_diameter_m"] < 30.0
    assert legs[1]["t_E"] < legs[1]["t_T"] <= legs[1]["t_S"] < legs[1]["t_end"]
    assert all(leg["path_length_m"] > 100.0 for leg in legs)


def test_oscillates_tells_a_limit_cycle_from_noise_and_from_a_decay():
    t = np.arange(0.0, 200.0, 0.1)
    rng = np.random.default_rng(0)
    assert oscillates(1.5 * np.sin(2.0 * np.pi * t / 40.0))
    assert not oscillates(0.3 * rng.standard_normal(t.size))
    assert not oscillates(np.full(t.size, 0.8))
    assert not oscillates(0.2 * np.sin(2.0 * np.pi * t / 40.0))


# ----------------------------------------------------------------------------- reproduce


def test_reproduce_quick_writes_every_table_with_its_columns(quick_out):
    out, result = quick_out
    assert result.exit_code == 0, result.output
    for name, cols in TABLE_COLUMNS.items():
        with open(out / "tables" / name, newline="", encoding="utf-8") as f:
            rows = list(csv.reader(f))
        assert tuple(rows[0]) == cols, name
        assert len(rows) > 1, name
        assert all(len(r) == len(cols) for r in rows), name
    # The reference tables' own columns, exactly.
    for name in REFERENCE_FILES:
        assert tuple(load_reference(name)[0]) == TABLE_COLUMNS[name]
    with open(out / "tables" / "table1_line_no_adaptation.csv", encoding="utf-8") as f:
        t1 = list(csv.DictReader(f))
    # Test 1 is the approach: no U-turn values, as in the paper.
    assert t1[0]["n"] == "1"
    assert t1[0]["L_par_m"] == t1[0]["L_perp_m"] == t1[0]["A_uturn_m2"] == ""
    assert t1[1]["L_par_m"] != ""
    with open(out / "tables" / "table5_steady_state_means.csv", encoding="utf-8") as f:
        assert [r["case"] for r in csv.DictReader(f)] == ["straight_line", "generic_path"]
    figures = sorted(p.name for p in (out / "figures").iterdir())
    assert len(figures) == 6
    for name in figures:
        assert (out / "figures" / name).read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    assert not list(out.rglob(".*.tmp"))


def test_reproduce_report_quotes_the_paper_next_to_ours(quick_out):
    out, result = quick_out
    assert result.exit_code == 0, result.output
    report = (out / "report.md").read_text(encoding="utf-8")
    for number in PAPER_NUMBERS:
        assert number in report, number
    for heading in ("Table I.", "Table II.", "Table III.", "Table IV.", "Table V.",
                    "Discussion"):
        assert heading in report
    assert "the paper's are not printed in this table" in report
    for name in (out / "figures").iterdir():
        assert f"](figures/{name.name})" in report, name.name
    assert_reads_for_its_reader(report)


# Words a reader of the report cannot place: the state of the project's copy of the paper,
# the product spec's section numbers, "our"/"ours" for the simulation.
UNREADABLE = re.compile(r"held out|\bcop(y|ies|ying)\b|\bSPEC\b|\bours?\b", re.IGNORECASE)


def assert_reads_for_its_reader(report: str) -> None:
    assert UNREADABLE.search(report) is None, UNREADABLE.search(report)
    assert "$" not in report  # every placeholder of the templates was filled


@pytest.fixture(scope="module")
def quick_rep():
    return run_reproduction(quick=True, navigation="ideal")


def test_report_phrases_follow_the_run(quick_rep):
    # Markdown paragraphs wrap anywhere: compare the text with its whitespace collapsed.
    ideal = " ".join(render_report(quick_rep).split())
    assert "`usvgnc reproduce --quick` (fewer manoeuvres and runs)" in ideal
    assert "the default (calibrated) Charlie parameter set" in ideal
    assert "the simulation has none of these. " in ideal
    assert "Incomplete runs" not in ideal
    assert_reads_for_its_reader(ideal)

    trial = quick_rep.line[1]
    line = [*quick_rep.line[:1], dataclasses.replace(trial, complete=False),
            *quick_rep.line[2:]]
    changed = dataclasses.replace(
        quick_rep, quick=False, navigation="ekf",
        overrides={"control.yaw_rate_limit_deg_s": 7.0}, line=line, pooled=line)
    text = " ".join(render_report(changed).split())
    assert "Generated by `usvgnc reproduce`; navigation = `ekf`" in text
    assert "the defaults (docs/charlie-model.md) with `control.yaw_rate_limit_deg_s = 7.0`" \
        in text
    assert "not the identified one, with the overrides listed above." in text
    assert "the simulation has simulated sensor noise through the EKF" in text
    assert "The logs at sea had only the boat's navigation estimate; measured on it" in text
    adaptation = "with" if trial.group.adaptation else "no"
    assert (f"the missing rows are empty): straight line psi_a = "
            f"{trial.group.psi_a_deg:.0f} deg {adaptation} adaptation.") in text
    assert_reads_for_its_reader(text)


def test_the_means_pool_every_noise_replicate_and_the_tables_list_the_first():
    rep = run_reproduction(quick=True, navigation="ekf", seed=5, replicates=2)
    assert rep.replicates == 2 and len(rep.pooled) == 2 * len(rep.line)
    assert rep.pooled[:len(rep.line)] == rep.line
    # Replicate 1 is the campaign of base seed 5 + 10, simulated on its own.
    alone = run_reproduction(quick=True, navigation="ekf", seed=15, replicates=1)
    for a, b in zip(rep.pooled[len(rep.line):], alone.line, strict=True):
        np.testing.assert_array_equal(a.columns["x"], b.columns["x"])
    # Table I lists replicate 0; Table III's means pool both replicates' U-turns.
    t1 = rep.tables["table1_line_no_adaptation.csv"]
    first = [m["L_perp_m"] for tr in rep.line if not tr.group.adaptation for m in tr.rows]
    np.testing.assert_array_equal([r["L_perp_m"] for r in t1], first)
    t3 = {(r["metric"], r["psi_a_deg"]): r for r in rep.tables["table3_uturn_means.csv"]}
    pooled = [m["L_perp_m"] for tr in (*rep.line, *alone.line)
              if tr.group.psi_a_deg == 60.0 and not tr.group.adaptation
              for m in tr.rows if m["uturn"]]
    assert t3[("L_perp_m", 60.0)]["no_adaptation"] == pytest.approx(np.mean(pooled), rel=1e-12)
    text = " ".join(render_report(rep).split())
    assert "the first of 2 noise replicates of the straight-line campaign (base seeds 5, 15)" \
        in text
    with pytest.raises(ValueError, match="replicates"):
        run_reproduction(quick=True, navigation="ekf", replicates=0)


def test_every_phrase_of_the_template_is_named_once():
    from importlib import resources

    text = resources.files("usvgnc").joinpath("data", "templates",
                                              PHRASES_TEMPLATE).read_text(encoding="utf-8")
    names = re.findall(r"^## (\S+)$", text, flags=re.MULTILINE)
    assert len(names) == len(set(names))
    assert {"command_full", "command_quick", "ekf_band", "cause_lag"} <= set(names)


def test_reproduce_rejects_bad_options_with_one_line(tmp_path):
    runner = CliRunner()
    r = runner.invoke(_app(), ["reproduce", "--out", str(tmp_path), "--navigation", "gps"])
    assert r.exit_code == 2
    assert "--navigation" in r.output
    r = runner.invoke(_app(), ["reproduce"])
    assert r.exit_code == 2
    assert "--out" in r.output
    assert not (tmp_path / "report.md").exists()


def test_table_csv_leaves_unmeasured_cells_empty():
    row = {"n": 15, "psi_a_deg": 90.0, "L_par_m": 7.84, "L_perp_m": 7.14,
           "A_uturn_m2": 56.45, "overshoot_m": math.nan, "A_ss_m": 1.04}
    text = table_csv("table2_line_with_adaptation.csv", [row])
    assert text.splitlines()[1] == "15,90.00,7.840,7.140,56.450,,1.040"


# ----------------------------------------------------------------------------- reference


@pytest.mark.skipif(not SHARED_REFERENCE.is_dir(), reason="../shared/reference not present")
@pytest.mark.parametrize("name", REFERENCE_FILES)
def test_shipped_reference_tables_equal_the_shared_ones(name):
    from importlib import resources

    shipped = resources.files("usvgnc").joinpath("data", "reference", name).read_bytes()
    assert shipped == (SHARED_REFERENCE / name).read_bytes()


def test_the_report_lists_the_criteria_of_the_fidelity_issue(quick_rep):
    from usvgnc.experiments.reproduce import fidelity_checks

    checks = fidelity_checks(quick_rep)
    names = [c[0] for c in checks]
    assert names[0] == "mean overshoot, 60 deg, no adaptation (m)"
    assert any(n.startswith("Table III, largest deviation") for n in names)
    assert names[-1] == "L_perp without / with adaptation (30, 60 deg)"
    # the paper's own numbers pass its own bands
    ov = next(c for c in checks if c[0].startswith("mean overshoot, 60 deg, no"))
    assert "paper 2.39" in ov[2]
    report = render_report(quick_rep)
    assert "**Effects of the sea trials (docs/fidelity.md).**" in report
    assert "issue 13" not in report
    for name, *_ in checks:
        assert f"| {name} |" in report


def test_reproduce_refuses_an_unknown_model(tmp_path):
    r = CliRunner().invoke(_app(), ["reproduce", "--out", str(tmp_path), "--model", "x"])
    assert r.exit_code == 2
    assert "--model: must be one of fidelity, practical" in r.output
    assert not (tmp_path / "report.md").exists()
