"""``usvgnc run``: bad configurations exit 2 with one line, a silent link exits 1, and the
live view shows what an operator needs."""

from __future__ import annotations

import pytest
from fake_autopilot import WAYPOINTS
from mavlink_peers import free_port
from typer.testing import CliRunner

from usvgnc.cli.main import app
from usvgnc.cli.run import status_table
from usvgnc.errors import ConfigError
from usvgnc.runtime.bench import InProcessVehicle
from usvgnc.runtime.config import parse_run_config
from usvgnc.runtime.core import mission_path
from usvgnc.runtime.loop import Runtime


def _run(tmp_path, text: str):
    cfg = tmp_path / "run.toml"
    cfg.write_text(text)
    return cfg, CliRunner().invoke(app, ["run", str(cfg)])


def test_unknown_key_is_one_line_exit_2(tmp_path):
    cfg, res = _run(tmp_path, '[mission]\nfile = "m.waypoints"\n[runtime]\nrate = 5\n')
    assert res.exit_code == 2
    assert res.output.strip() == f"error: {cfg}: runtime.rate: unknown key"


def test_missing_mission_file_fails_before_waiting_for_the_vehicle(tmp_path):
    port = free_port()
    cfg, res = _run(tmp_path, f'[link]\nmavlink = "udpin:127.0.0.1:{port}"\n'
                              '[mission]\nfile = "nowhere.waypoints"\n')
    assert res.exit_code == 2
    lines = res.output.strip().splitlines()
    assert lines[-1].startswith(f"error: {cfg}: mission.file: ")
    assert "nowhere.waypoints" in lines[-1]


def test_a_silent_link_exits_1_with_one_line(tmp_path):
    (tmp_path / "m.waypoints").write_text(WAYPOINTS)
    port = free_port()
    _cfg, res = _run(tmp_path, f'[link]\nmavlink = "udpin:127.0.0.1:{port}"\n'
                               'heartbeat_wait_s = 0.3\n[mission]\nfile = "m.waypoints"\n')
    assert res.exit_code == 1
    assert res.output.strip().splitlines()[-1] == (
        f"error: udpin:127.0.0.1:{port}: no heartbeat from an autopilot in 0.3 s")


def test_the_live_view_names_mode_errors_references_and_timing():
    cfg = parse_run_config({"mission": {"source": "vehicle"},
                            "runtime": {"duration_s": 0.35, "live": False}}, "<test>")
    runtime = Runtime(cfg, InProcessVehicle(), source="<test>")
    runtime.run()
    from rich.console import Console

    console = Console(width=120, record=True)
    console.print(status_table(runtime))
    text = console.export_text()
    for word in ("GUIDED, ARMED", "commanding", "yes (guided)", "y1 ", "u* 0.", "p99",
                 "missed 0", "run ended: duration_s = 0.35 s reached"):
        assert word in text, (word, text)


def test_a_bad_link_url_is_one_line_exit_2(tmp_path):
    (tmp_path / "m.waypoints").write_text(WAYPOINTS)
    cfg, res = _run(tmp_path, '[link]\nmavlink = "udpin:127.0.0.1:99999"\n'
                              '[mission]\nfile = "m.waypoints"\n')
    assert res.exit_code == 2
    assert res.output.strip().splitlines()[-1] == (
        f"error: {cfg}: link.mavlink udpin:127.0.0.1:99999: port must be an integer in "
        "1..65535 (got '99999')")


def test_a_loop_on_an_open_mission_is_refused_before_anything_is_commanded():
    open_line = [(44.400, 8.930), (44.402, 8.930), (44.402, 8.932)]
    closed = [*open_line, open_line[0]]
    for legs in (0, 2):
        cfg = parse_run_config({"mission": {"source": "vehicle", "end": "loop",
                                            "legs": legs}}, "run.toml")
        with pytest.raises(ConfigError, match=r"^run\.toml: mission\.end: end = 'loop' on an "
                                              r"open path"):
            mission_path(cfg, None, "run.toml", open_line)
        assert mission_path(cfg, None, "run.toml", closed).closed
    once = parse_run_config({"mission": {"source": "vehicle", "end": "loop", "legs": 1}}, "r")
    assert not mission_path(once, None, "r", open_line).closed  # one traversal: no restart


def test_keys_only_a_simulation_uses_are_named_in_one_note(tmp_path):
    (tmp_path / "m.waypoints").write_text(WAYPOINTS)
    port = free_port()
    cfg, res = _run(tmp_path, f'[link]\nmavlink = "udpin:127.0.0.1:{port}"\n'
                              'heartbeat_wait_s = 0.3\n[mission]\nfile = "m.waypoints"\n'
                              '[control]\ndelay_s = 0.3\nyaw_rate_limit_deg_s = 8.0\n'
                              '[navigation]\ngps_sigma_m = 2.0\ncompass_bias_deg = 1.0\n')
    assert res.exit_code == 1  # nobody answers the link
    notes = [line for line in res.output.splitlines() if line.startswith("note:")]
    assert notes == [f"note: {cfg}: control.delay_s, navigation.compass_bias_deg: only a "
                     "simulation uses these keys; they have no effect on this run"]


def test_no_note_when_the_file_sets_only_what_a_run_uses():
    from usvgnc.runtime.config import simulation_only_keys

    cfg = parse_run_config({"mission": {"source": "vehicle"},
                            "control": {"yaw_rate_limit_deg_s": 8.0},
                            "navigation": {"gps_sigma_m": 2.0}}, "<test>")
    assert simulation_only_keys(cfg) == []


def test_the_nmea_filter_is_tuned_by_the_pasted_filter_table():
    from usvgnc.runtime.session import nmea_filter_params

    base = nmea_filter_params(parse_run_config({"mission": {"source": "vehicle"}}, "<t>"))
    cfg = parse_run_config({"mission": {"source": "vehicle"}, "navigation": {
        "gps_sigma_m": 3.0, "gps_latency_s": 0.5,
        "filter": {"q_pos": 0.02, "gate_prob": 0.99, "compensate_gps_latency": True}}}, "<t>")
    tuned = nmea_filter_params(cfg)
    assert tuned.q_pos == 0.02 != base.q_pos
    assert tuned.gps_latency_s == 0.5 and tuned.p0_u == base.p0_u
    assert tuned.sigma_gps == 3.0 != base.sigma_gps and tuned.gate_gps != base.gate_gps
    off = parse_run_config({"mission": {"source": "vehicle"}, "navigation": {
        "gps_latency_s": 0.5, "filter": {"compensate_gps_latency": False}}}, "<t>")
    assert nmea_filter_params(off).gps_latency_s == 0.0
    drag = parse_run_config({"mission": {"source": "vehicle"}, "navigation": {
        "filter": {"surge_drag_scale": 1.2}}}, "<t>")
    m, m0 = nmea_filter_params(drag).model, base.model
    assert (m.k_u, m.k_uu) == (1.2 * m0.k_u, 1.2 * m0.k_uu) and m.I_r == m0.I_r
