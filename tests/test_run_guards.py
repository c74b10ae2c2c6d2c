"""Run-time guards: a run that leaves physics (a non-finite value, a speed beyond
RUN_BOUNDS) is a RunFault with one line saying when and what; exit 3 on the command line,
nothing written (usvgnc.sim.simulate.run_fault / check_run, usvgnc.api, usvgnc simulate)."""

import math
import pickle

import numpy as np
import pytest
from typer.testing import CliRunner

import usvgnc
import usvgnc.api
from conftest import LINE_APPROACH_TOML
from usvgnc.cli.main import app
from usvgnc.errors import RunFault, USVError
from usvgnc.metrics import run_metrics
from usvgnc.sim.kernel import COLUMNS
from usvgnc.sim.simulate import RUN_BOUNDS, check_run, run_fault

DT = 0.1


def columns(n=100, **overrides):
    """A hand-made record of ``n`` rows: a vehicle at 1 m/s along the x axis following a
    line (mode 0), the target 1 m/s ahead; ``overrides`` replace whole columns."""
    t = np.arange(n) * DT
    cols = {name: np.zeros(n) for name in COLUMNS}
    cols.update(t=t, x=t.copy(), u=np.ones(n), U=np.ones(n), s=t + 1.0, s_dot=np.ones(n),
                x_hat=t.copy(), u_hat=np.ones(n), leg=np.ones(n), direction=np.ones(n))
    for name, value in overrides.items():
        cols[name] = value
    return cols


def with_value(name, k, value, n=100):
    col = columns(n)[name].copy()
    col[k] = value
    return col


# ------------------------------------------------------------------ the check itself
def test_a_run_within_physics_has_no_fault():
    assert run_fault(columns()) is None
    check_run(columns())  # does not raise


def test_the_bounds_are_the_documented_physical_ones():
    # 20 m/s: an order of magnitude above the Otter's ~3 m/s top speed (docstring).
    assert RUN_BOUNDS.ground_speed_m_s == 20.0
    assert RUN_BOUNDS.target_speed_m_s == 50.0


def test_a_non_finite_state_names_the_instant_and_the_value():
    x = with_value("x", 37, math.nan)
    x[38:] = math.nan
    fault = run_fault(columns(x=x), "scenario.toml")
    assert str(fault) == "scenario.toml: at t = 3.7 s the vehicle state became non-finite " \
                         "(x = nan)"
    assert (fault.t_s, fault.quantity) == (pytest.approx(3.7), "x")
    assert math.isnan(fault.value)
    with pytest.raises(RunFault, match=r"^scenario.toml: at t = 3.7 s ") as info:
        check_run(columns(x=x), "scenario.toml")
    assert isinstance(info.value, USVError)


def test_the_earliest_fault_wins_and_the_part_of_the_loop_is_named():
    # a reference goes infinite one row before the state: the reference is the news
    cols = columns(r_ref=with_value("r_ref", 10, -math.inf),
                   psi=with_value("psi", 11, math.nan))
    assert str(run_fault(cols)) == ("<scenario>: at t = 1 s the speed and yaw-rate "
                                    "references became non-finite (r_ref = -inf)")
    # in one row, the state comes before what it feeds (COLUMNS order)
    cols = columns(r_ref=with_value("r_ref", 10, math.inf), y=with_value("y", 10, math.inf))
    assert run_fault(cols).quantity == "y"
    cols = columns(x_hat=with_value("x_hat", 5, math.nan))
    assert "the navigation estimate became non-finite (x_hat = nan)" in str(run_fault(cols))
    cols = columns(y1=with_value("y1", 5, math.nan))
    assert "the guidance became non-finite (y1 = nan)" in str(run_fault(cols))
    cols = columns(delta=with_value("delta", 5, math.nan))
    assert "the actuators became non-finite" in str(run_fault(cols))


def test_a_target_faster_than_the_bound_while_following_is_a_fault():
    s_dot = with_value("s_dot", 20, 101.1)
    fault = run_fault(columns(s_dot=s_dot), "a.toml")
    assert str(fault).startswith("a.toml: at t = 2 s the virtual target moved along the "
                                 "path at 101.1 m/s (bound 50 m/s plus |s1| / dt = 0 m/s)")
    assert (fault.quantity, fault.value) == ("s_dot", 101.1)
    # backwards counts as well: |s'|
    assert run_fault(columns(s_dot=with_value("s_dot", 20, -60.0, n=100),
                             s=np.full(100, 50.0))).value == -60.0
    # exactly at the bound is allowed
    assert run_fault(columns(s_dot=with_value("s_dot", 20, 50.0))) is None


def test_a_target_closing_a_gap_may_run_as_fast_as_the_gap_per_step():
    # 30 m behind, dt = 0.1 s: up to 50 + 300 m/s is the law closing its gap, not a fault
    gap = columns(s1=with_value("s1", 20, 30.0), s_dot=with_value("s_dot", 20, 349.0))
    assert run_fault(gap) is None
    fast = columns(s1=with_value("s1", 20, 30.0), s_dot=with_value("s_dot", 20, 351.0))
    assert "(bound 50 m/s plus |s1| / dt = 300 m/s)" in str(run_fault(fast))


def test_a_target_held_at_the_start_or_after_the_path_end_does_not_move():
    # held at s = 0 while the law asks s' < 0 (vehicle behind the start): no travel
    held = columns(s=np.zeros(100), s_dot=np.full(100, -80.0))
    assert run_fault(held) is None
    # the same rate with the target inside the path is travel
    assert run_fault(columns(s=np.full(100, 5.0), s_dot=np.full(100, -80.0))) is not None
    # after the path-end action (mode 1: circle) the law's rate is no motion of P
    mode = np.where(np.arange(100) >= 50, 1.0, 0.0)
    assert run_fault(columns(mode=mode, s_dot=np.where(mode == 1.0, 80.0, 1.0))) is None


def test_a_ground_speed_beyond_the_bound_is_a_fault():
    fault = run_fault(columns(U=with_value("U", 42, 25.0)), "b.toml")
    assert str(fault).startswith("b.toml: at t = 4.2 s the vehicle's speed over ground "
                                 "reached 25 m/s (bound 20 m/s)")
    assert fault.quantity == "U"


def test_at_one_instant_a_non_finite_value_comes_before_a_speed():
    cols = columns(U=with_value("U", 30, 30.0), s_dot=with_value("s_dot", 30, 60.0),
                   v=with_value("v", 30, math.nan))
    assert run_fault(cols).quantity == "v"
    cols = columns(U=with_value("U", 30, 30.0), s_dot=with_value("s_dot", 30, 60.0))
    assert run_fault(cols).quantity == "s_dot"
    cols = columns(U=with_value("U", 29, 30.0), s_dot=with_value("s_dot", 30, 60.0))
    assert run_fault(cols).quantity == "U"


@pytest.mark.parametrize("overrides", [
    {}, {"x": with_value("x", 37, math.nan)}, {"r_ref": with_value("r_ref", 3, math.inf)},
    {"x_hat": with_value("x_hat", 60, -math.inf), "y": with_value("y", 60, math.nan)},
    {"U": with_value("U", 42, 25.0), "v": with_value("v", 43, math.nan)}])
def test_the_record_gives_the_fault_of_its_columns(overrides):
    cols = columns(**overrides)
    record = np.column_stack([cols[name] for name in COLUMNS])
    views = {name: record[:, j] for j, name in enumerate(COLUMNS)}
    a, b = run_fault(cols), run_fault(views, record=record)
    assert (a is None) == (b is None)
    if a is not None:
        assert (str(a), a.t_s, a.quantity) == (str(b), b.t_s, b.quantity)


def test_a_fault_survives_pickling_with_its_fields():
    fault = run_fault(columns(x=with_value("x", 3, math.inf)))
    back = pickle.loads(pickle.dumps(fault))
    assert (str(back), back.t_s, back.quantity, back.value) == \
        (str(fault), fault.t_s, fault.quantity, fault.value)


# ------------------------------------------------------------------ through the API and CLI
@pytest.fixture
def diverging(monkeypatch):
    """The closed loop of usvgnc.simulate with its state turned NaN from t = 2.5 s on (as
    an overflowing integration would), whatever the scenario."""
    real = usvgnc.api.run_closed_loop

    def loop(sp, path, noise, st, out):
        real(sp, path, noise, st, out)
        out[25:, COLUMNS.index("x")] = math.nan

    monkeypatch.setattr(usvgnc.api, "run_closed_loop", loop)


def test_simulate_raises_the_fault_rather_than_returning_nan(diverging):
    with pytest.raises(RunFault) as info:
        usvgnc.simulate({"path": {"kind": "line", "points": [[0, 0], [100, 0]]},
                         "simulation": {"duration": 5.0}})
    assert str(info.value) == ("<scenario>: at t = 2.5 s the vehicle state became "
                               "non-finite (x = nan)")


def test_the_cli_exits_3_with_one_line_and_writes_nothing(tmp_path, diverging):
    sc = tmp_path / "s.toml"
    sc.write_text(LINE_APPROACH_TOML)
    out = tmp_path / "out"
    res = CliRunner().invoke(app, ["simulate", str(sc), "--out", str(out)])
    assert res.exit_code == 3, res.output
    lines = [ln for ln in res.output.splitlines() if ln.strip()]
    assert lines == [f"error: {sc}: at t = 2.5 s the vehicle state became non-finite "
                     "(x = nan)"]
    assert not out.exists()
    assert sorted(p.name for p in tmp_path.iterdir()) == ["s.toml"]


def test_the_cli_keeps_an_earlier_run_when_the_new_one_faults(tmp_path, monkeypatch):
    sc = tmp_path / "s.toml"
    sc.write_text(LINE_APPROACH_TOML)
    out = tmp_path / "out"
    assert CliRunner().invoke(app, ["simulate", str(sc), "--out", str(out)]).exit_code == 0
    before = {p.name: p.read_bytes() for p in out.iterdir()}
    real = usvgnc.api.run_closed_loop

    def loop(sp, path, noise, st, out):
        real(sp, path, noise, st, out)
        out[7, COLUMNS.index("s_dot")] = 591.0

    monkeypatch.setattr(usvgnc.api, "run_closed_loop", loop)
    res = CliRunner().invoke(app, ["simulate", str(sc), "--out", str(out)])
    assert res.exit_code == 3, res.output
    assert f"{sc}: at t = 0.7 s the virtual target moved along the path at 591 m/s " \
           "(bound 50 m/s plus |s1| / dt = " in res.output
    assert {p.name: p.read_bytes() for p in out.iterdir()} == before


def test_a_target_restarted_behind_the_vehicle_is_refused_or_faulted():
    # A loop on an open line restarts the target at the start while the vehicle is at
    # the end: eq. 9 (s' = U cos(beta) + k2 s1, s1 = 100 m) races it back at ~100 m/s.
    # The contract: refused as input (exit 2), or faulted at run time (exit 3); never a
    # run whose "distance along the path" is ten times the distance travelled.
    scenario = {"path": {"kind": "line", "points": [[0.0, 0.0], [100.0, 0.0]]},
                "initial": {"x": 0.0, "y": 0.0}, "mission": {"end": "loop", "legs": 2},
                "simulation": {"duration": 150.0}}
    with pytest.raises(USVError) as info:
        usvgnc.simulate(scenario)
    if isinstance(info.value, RunFault):
        assert info.value.quantity == "s_dot"
        assert info.value.t_s == pytest.approx(100.1)
        assert abs(info.value.value) > 90.0
    else:
        assert "mission." in str(info.value)


# ------------------------------------------------------------------ the batch's flag
@pytest.mark.parametrize("cols", [
    columns(),
    columns(x=with_value("x", 37, math.nan)),
    columns(r=with_value("r", 12, math.inf)),
    columns(U=with_value("U", 42, 25.0)),
    columns(s_dot=with_value("s_dot", 20, 101.1)),
    columns(s1=with_value("s1", 20, 30.0), s_dot=with_value("s_dot", 20, 349.0)),
    columns(s1=with_value("s1", 20, 30.0), s_dot=with_value("s_dot", 20, 351.0)),
    columns(s=np.zeros(100), s_dot=np.full(100, -80.0)),
])
def test_the_metrics_flag_a_fault_where_the_check_of_the_record_finds_it(cols):
    # the batch keeps no record: its accumulator (the same as run_metrics') flags the
    # fault as run_fault would find it in the record
    fault = run_fault(cols)
    flagged = run_metrics(cols)["fault_t_s"]
    if fault is None:
        assert flagged is None
    else:
        assert flagged == pytest.approx(fault.t_s)
