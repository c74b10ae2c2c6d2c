"""``usvgnc simulate`` (SPEC 3.1-3.3): outputs, columns, bad input handling."""

import json
import subprocess
import sys

import numpy as np
import pytest
from typer.testing import CliRunner

from conftest import LINE_APPROACH_TOML
from usvgnc.cli.main import app

CONTRACT = ("t,x,y,psi,u,v,r,U,chi,s,s1,y1,beta,phi,u_ref,r_ref,n,delta").split(",")

GOOD = LINE_APPROACH_TOML


def invoke(*args):
    return CliRunner().invoke(app, list(args))


def test_simulate_writes_the_three_files(tmp_path):
    sc = tmp_path / "s.toml"
    sc.write_text(GOOD)
    out = tmp_path / "out"
    res = invoke("simulate", str(sc), "--out", str(out))
    assert res.exit_code == 0, res.output
    header = (out / "trajectory.csv").read_text().splitlines()[0].split(",")
    assert header[: len(CONTRACT)] == CONTRACT
    data = np.loadtxt(out / "trajectory.csv", delimiter=",", skiprows=1)
    assert data.shape == (601, len(header))
    assert data[0, header.index("y1")] == -30.0
    metrics = json.loads((out / "metrics.json").read_text())
    for key in ("max_abs_y1_m", "rms_y1_after_convergence_m", "mean_surge_m_s",
                "distance_along_path_m"):
        assert key in metrics
    assert metrics["max_abs_y1_m"] == 30.0
    assert (out / "plot.png").read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"


def test_minimal_scenario_is_just_a_path(tmp_path):
    sc = tmp_path / "s.toml"
    sc.write_text('[path]\nkind = "bell"\n[simulation]\nduration = 20.0\n')
    res = invoke("simulate", str(sc), "--out", str(tmp_path / "o"))
    assert res.exit_code == 0, res.output


BAD = [
    ("[path]\nkind = 'line'\npoints = [[0,0],[1,0]]\n[guidance]\nk9 = 1\n",
     "guidance.k9: unknown key"),
    ("[path]\nkind = 'line'\npoints = [[0,0],[1,0]]\n[guidance]\nk1 = 'fast'\n",
     "guidance.k1:"),
    ("[path]\nkind = 'line'\npoints = [[0,0],[1,0]]\n[guidance]\npsi_a_deg = 120\n",
     "guidance.psi_a_deg: Input should be less than or equal to 90 (got 120)"),
    ("[guidance]\nk1 = 0.2\n", "path: missing required key"),
    ("[path]\nkind = 'line'\npoints = [[0,0],[0,0]]\n", "path: needs at least 2 distinct"),
    ("[path]\nkind = 'wiggle'\n", "path:"),
    ("[path\n", "invalid TOML"),
    ("[path]\nkind = 'line'\npoints = [[0,0],[1,0]]\n[speed]\nu_min = 1.2\n", "speed:"),
    ("[path]\nkind = 'file'\nfile = 'nope.csv'\n", "nope.csv"),
]


@pytest.mark.parametrize(("text", "message"), BAD)
def test_bad_scenarios_exit_2_with_one_line_and_write_nothing(tmp_path, text, message):
    sc = tmp_path / "bad.toml"
    sc.write_text(text)
    out = tmp_path / "out"
    res = invoke("simulate", str(sc), "--out", str(out))
    assert res.exit_code == 2
    lines = [ln for ln in res.output.splitlines() if ln.strip()]
    assert len(lines) == 1, res.output
    assert str(sc) in lines[0] and message in lines[0], lines[0]
    assert "Traceback" not in res.output
    assert not out.exists()


def test_missing_file_is_a_clear_error(tmp_path):
    res = invoke("simulate", str(tmp_path / "nope.toml"), "--out", str(tmp_path / "o"))
    assert res.exit_code == 2
    assert "nope.toml: file not found" in res.output


def test_console_script_runs_the_built_in_default(tmp_path):
    proc = subprocess.run(
        [sys.executable, "-m", "usvgnc.cli.main", "simulate", "--out", str(tmp_path)],
        capture_output=True, text=True, timeout=300, check=False)
    assert proc.returncode == 0, proc.stderr
    assert (tmp_path / "plot.png").exists()
    metrics = json.loads((tmp_path / "metrics.json").read_text())
    assert metrics["legs_started"] >= 2  # the demo drives the bell path both ways


def test_degraded_navigation_is_reported(tmp_path):
    sc = tmp_path / "s.toml"
    sc.write_text(GOOD + '\n[navigation]\nmode = "ekf"\ngps_timeout_s = 5.0\n'
                  '[[navigation.gps_outage]]\nstart = 20.0\nend = 40.0\n')
    res = invoke("simulate", str(sc), "--out", str(tmp_path / "o"))
    assert res.exit_code == 0, res.output
    assert "warning: navigation degraded" in res.output
    metrics = json.loads((tmp_path / "o" / "metrics.json").read_text())
    assert 14.0 < metrics["nav_degraded_s"] <= 16.0  # 25..40 s, the last fix at 19 s
    assert 24.0 < metrics["nav_degraded_first_s"] < 26.0


def test_version_prints_the_package_version():
    import usvgnc

    res = invoke("--version")
    assert res.exit_code == 0, res.output
    assert res.output.strip() == f"usvgnc {usvgnc.__version__}"


@pytest.mark.parametrize("args", [("--help",), ("simulate", "--help"), ("bench", "--help")])
def test_help_is_in_users_words(args):
    res = invoke(*args)
    assert res.exit_code == 0, res.output
    assert "SPEC" not in res.output


@pytest.mark.parametrize("cold", [True, False])
def test_a_first_compilation_is_announced(tmp_path, monkeypatch, cold):
    from usvgnc import api

    monkeypatch.setattr(api.RunSetup, "needs_compile", property(lambda self: cold))
    sc = tmp_path / "s.toml"
    sc.write_text(GOOD)
    res = invoke("simulate", str(sc), "--out", str(tmp_path / "o"))
    assert res.exit_code == 0, res.output
    note = "Compiling kernels: about a minute the first time, cached afterwards."
    assert (note in res.output) is cold


def test_the_summary_gives_units_and_meanings(tmp_path):
    sc = tmp_path / "s.toml"
    sc.write_text(GOOD)
    res = invoke("simulate", str(sc), "--out", str(tmp_path / "o"))
    assert res.exit_code == 0, res.output
    metrics = json.loads((tmp_path / "o" / "metrics.json").read_text())
    row = next(ln for ln in res.output.splitlines() if ln.startswith("max_abs_y1_m"))
    cells = [c.strip() for c in row.split("│")]
    assert cells[:3] == ["max_abs_y1_m", f"{metrics['max_abs_y1_m']:.3f}", "m"]
    assert "cross-track" in cells[3]
    assert "distance_over_ground_m" in res.output


def test_a_file_name_with_an_emoji_code_is_printed_as_it_is(tmp_path):
    name = tmp_path / "a:x:b.toml"
    res = CliRunner().invoke(app, ["simulate", str(name), "--out", str(tmp_path / "o")])
    assert res.exit_code == 2
    assert f"{name}: file not found" in res.output
    assert "\N{CROSS MARK}" not in res.output


def _main_exit(capsys, args):
    """Exit status, stdout and stderr of the console script's entry point."""
    from usvgnc.cli.main import main

    with pytest.raises(SystemExit) as stop:
        main(args)
    out = capsys.readouterr()
    return stop.value.code, out.out, out.err


@pytest.mark.parametrize(("args", "what"), [
    (["simulate", "--every", "abc"], "Invalid value for '--every'"),
    (["simulate", "--bogus"], "No such option: --bogus"),
    (["campaign"], "Missing argument 'CAMPAIGN.toml'"),
    (["no-such-command"], "No such command 'no-such-command'"),
])
def test_a_usage_error_is_one_line_with_exit_2(capsys, args, what):
    code, out, err = _main_exit(capsys, args)
    assert code == 2
    assert out == ""
    assert err.count("\n") == 1 and err.startswith("error: usvgnc")
    assert what in err
    assert "--help" in err
    assert "╭" not in err and "Traceback" not in err


def test_no_arguments_print_the_help_and_help_exits_0(capsys):
    code, out, _ = _main_exit(capsys, [])
    assert code == 2 and "Commands" in out
    code, out, _ = _main_exit(capsys, ["simulate", "--help"])
    assert code == 0 and "--every" in out
