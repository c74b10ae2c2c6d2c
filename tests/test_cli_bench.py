"""``usvgnc bench --json`` prints one JSON object with the SPEC 3.4 keys (not a timing test)."""

import json

from typer.testing import CliRunner

from usvgnc.cli.main import app


def test_bench_json_has_the_contract_keys():
    res = CliRunner().invoke(app, ["bench", "--json", "--quick", "--vehicles", "1",
                                   "--law", "lapierre", "--law", "los", "--plant", "charlie"])
    assert res.exit_code == 0, res.output
    data = json.loads(res.output.strip().splitlines()[-1])
    for key in ("single_steps_per_s", "batch_1thread_steps_per_s",
                "batch_all_cores_steps_per_s", "path_length_ratio"):
        assert data[key] > 0.0
    assert set(data["batch_all_cores_steps_per_s_by_law"]) == {"lapierre", "los"}
    assert set(data["batch_all_cores_steps_per_s_by_plant"]) == {"charlie"}
    assert min(data["batch_all_cores_steps_per_s_by_law"].values()) > 0.0
    for rate_hz in (10, 100):
        loop = data[f"runtime_{rate_hz}hz"]
        assert loop["periods"] >= rate_hz  # about 2 s of periods
        assert 0.0 < loop["guidance_p50_ms"] <= loop["guidance_p99_ms"]
        assert 0.0 < loop["step_p50_ms"] <= loop["step_p99_ms"]
        assert loop["missed"] >= 0


def test_bench_names_an_unknown_law():
    res = CliRunner().invoke(app, ["bench", "--law", "nope"])
    assert res.exit_code == 2
    assert "--law: unknown law 'nope'" in res.output


FIXED = {
    "single_steps_per_s": 3_677_452.718, "batch_1thread_steps_per_s": 4_000_000.0,
    "batch_all_cores_steps_per_s": 9_972_000.0, "batch_vehicles": 10_000, "threads": 2,
    "batch_over_single": 2.712, "path_length_ratio": 1.04,
    "per_step_100_point_path_ns": 271.9, "per_step_1e6_point_path_ns": 282.4,
    "batch_all_cores_steps_per_s_by_law": {"lapierre": 5_000_000.0, "los": 6_125_000.0},
    "batch_all_cores_steps_per_s_by_plant": {"charlie": 5_010_000.0},
}


def _table_rows(output: str) -> dict[str, list[str]]:
    rows = {}
    for line in output.splitlines():
        cells = [c.strip() for c in line.split("│")]
        if len(cells) == 4:
            if cells[0]:
                rows[cells[0]] = cells[1:]
            else:  # a wrapped meaning
                last = rows[next(reversed(rows))]
                last[2] = f"{last[2]} {cells[3]}"
    return rows


def test_bench_table_shows_units_and_meanings(monkeypatch):
    import usvgnc.experiments.bench as bench

    monkeypatch.setattr(bench, "run_benchmarks", lambda *a, **k: FIXED)
    res = CliRunner().invoke(app, ["bench"], terminal_width=200)
    assert res.exit_code == 0, res.output
    rows = _table_rows(res.output)
    # 3,677,452.718 steps/s is 3.68 million steps/s; ratios with two decimals; ns whole.
    assert rows["single vehicle"][:2] == ["3.68", "million steps/s"]
    assert rows["batch, 1 thread"][:2] == ["4.00", "million steps/s"]
    assert "10,000 vehicles" in rows["batch, 1 thread"][2]
    assert rows["batch, all threads"][:2] == ["9.97", "million steps/s"]
    assert "2 threads" in rows["batch, all threads"][2]
    assert rows["batch / single"][:2] == ["2.71", "x"]
    assert rows["path length ratio"][:2] == ["1.04", "x"]
    assert rows["step, 100-point path"][:2] == ["272", "ns"]
    assert rows["step, 1e6-point path"][:2] == ["282", "ns"]
    assert rows["law los"][:2] == ["6.12", "million steps/s"]  # 6.125 rounds half to even
    assert rows["law lapierre"][:2] == ["5.00", "million steps/s"]
    assert rows["plant charlie"][:2] == ["5.01", "million steps/s"]
    assert all(meaning for _, _, meaning in rows.values())
    assert "A step advances one vehicle by dt = 0.1 s" in res.output


def test_bench_table_of_a_real_quick_run():
    res = CliRunner().invoke(app, ["bench", "--quick", "--vehicles", "1", "--law", "lapierre",
                                   "--plant", "charlie"], terminal_width=200)
    assert res.exit_code == 0, res.output
    rows = _table_rows(res.output)
    assert {"single vehicle", "batch, 1 thread", "batch, all threads", "batch / single",
            "path length ratio", "law lapierre", "plant charlie"} <= set(rows)
    assert "1 vehicle at once" in rows["batch, 1 thread"][2]
    for label, (value, unit, _) in rows.items():
        if label.endswith("missed"):  # deadlines of the real-time loop: may be none
            assert int(value) >= 0 and unit == "deadlines", label
            continue
        if label.strip() == "record and loop":  # what the parts leave: may be nothing
            assert float(value) >= 0.0 and unit == "ns", label
            continue
        assert float(value) > 0.0, label
        assert unit in ("million steps/s", "x", "ns", "ms", "vehicles"), label
    for rate in ("10hz", "100hz"):
        assert float(rows[f"loop {rate} guidance p50"][0]) <= float(
            rows[f"loop {rate} guidance p99"][0])
