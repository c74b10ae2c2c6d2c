"""Validation as a contract (issue 14): each bad input of the issue's list, and its kin, is
refused with the one line that names the file, the dotted key and the problem."""

import math
import os
import sys

import pytest
from typer.testing import CliRunner

from usvgnc.cli.main import app
from usvgnc.errors import ConfigError, PathError
from usvgnc.paths.io import load_path_file
from usvgnc.sim.scenario import build_path, load_scenario, parse_scenario, read_toml

LINE = {"kind": "line", "points": [[0.0, 0.0], [400.0, 0.0]]}
SRC = "s.toml"


def refused(data) -> str:
    with pytest.raises(ConfigError) as info:
        parse_scenario(data, SRC)
    msg = str(info.value)
    assert "\n" not in msg
    return msg


def on_line(**sections):
    return {"path": LINE, **sections}


# ---------------------------------------------------------------------------- ranges
RANGES = [
    # the tracebacks
    (on_line(simulation={"dt": 1e-320}),
     "s.toml: simulation.dt: Input should be greater than or equal to 0.0001 (got 1e-320)"),
    (on_line(guidance={"k1": 1e308}),
     "s.toml: guidance.k1: Input should be less than or equal to 10 (got 1e+308)"),
    ({"path": {"kind": "line", "points": [[0, 0], [1e308, 1e308]]}},
     "s.toml: path.points.1.0: Input should be less than or equal to 100000 (got 1e+308)"),
    (on_line(mission={"circle_speed": 1e308}),
     "s.toml: mission.circle_speed: Input should be less than or equal to 3 (got 1e+308)"),
    ({"path": {"kind": "arc", "center": [0, 0], "radius": 1e308, "sweep_deg": 90}},
     "s.toml: path.radius: Input should be less than or equal to 10000 (got 1e+308)"),
    ({"path": {"kind": "arc", "center": [0, 0], "radius": 10, "sweep_deg": 1e308}},
     "s.toml: path.sweep_deg: Input should be less than or equal to 3600 (got 1e+308)"),
    ({"path": {"kind": "arc", "center": [0, 0], "radius": 10, "sweep_deg": 90,
               "start_deg": 1e308}},
     "s.toml: path.start_deg: Input should be less than or equal to 360 (got 1e+308)"),
    ({"path": {"kind": "bell", "origin": [1e308, 0]}},
     "s.toml: path.origin.0: Input should be less than or equal to 100000 (got 1e+308)"),
    ({"path": {"kind": "file", "file": "a\x00b.csv"}},
     "s.toml: path.file: the file name contains a NUL byte"),
    # NaN outputs and absurd results
    (on_line(initial={"x": math.nan}), "s.toml: initial.x: must be a finite number (got nan)"),
    (on_line(initial={"psi_deg": math.inf}),
     "s.toml: initial.psi_deg: must be a finite number (got inf)"),
    (on_line(mission={"circle_yaw_rate_deg_s": math.nan}),
     "s.toml: mission.circle_yaw_rate_deg_s: must be a finite number (got nan)"),
    (on_line(guidance={"k2": 1e6}),
     "s.toml: guidance.k2: Input should be less than or equal to 100 (got 1000000.0)"),
    (on_line(control={"omega_r": 1e308}),
     "s.toml: control.omega_r: Input should be less than or equal to 10 (got 1e+308)"),
    (on_line(vehicle={"params": {"I_r": 1e-300}}),
     "s.toml: vehicle.params.I_r: Input should be greater than or equal to 0.05 (got 1e-300)"),
    (on_line(navigation={"mode": "ekf", "filter": {"q_pos": 1e-300}}),
     "s.toml: navigation.filter.q_pos: Input should be greater than or equal to 0.00000001 "
     "(got 1e-300)"),
    (on_line(navigation={"gps_outlier_prob": 1.0}),
     "s.toml: navigation.gps_outlier_prob: Input should be less than or equal to 0.5 "
     "(got 1.0)"),
    (on_line(navigation={"gps_outage": [{"start": 1.0, "end": math.inf}]}),
     "s.toml: navigation.gps_outage.0.end: must be a finite number (got inf)"),
    # the wrong line: an inf vehicle coefficient is the scenario's, not "navigation"'s
    (on_line(vehicle={"params": {"m_u": math.inf}}),
     "s.toml: vehicle.params.m_u: must be a finite number (got inf)"),
    (on_line(vehicle={"model": "otter", "params": {"T_yaw": -math.inf}}),
     "s.toml: vehicle.params.T_yaw: must be a finite number (got -inf)"),
]


@pytest.mark.parametrize(("data", "line"), RANGES, ids=[line for _, line in RANGES])
def test_out_of_range_values_are_refused_in_one_line(data, line):
    assert refused(data) == line


# ---------------------------------------------------------------------------- types
TYPES = [
    (on_line(simulation={"dt": "0.1"}),
     "s.toml: simulation.dt: Input should be a valid number (got '0.1')"),
    (on_line(speed={"adaptation": "false"}),
     "s.toml: speed.adaptation: Input should be a valid boolean (got 'false')"),
    (on_line(speed={"adaptation": 0}),
     "s.toml: speed.adaptation: Input should be a valid boolean (got 0)"),
    (on_line(simulation={"seed": True}),
     "s.toml: simulation.seed: Input should be a valid integer (got True)"),
    (on_line(guidance={"k1": False}),
     "s.toml: guidance.k1: Input should be a valid number (got False)"),
    (on_line(mission={"end": "reverse", "legs": 2.0}),
     "s.toml: mission.legs: Input should be a valid integer (got 2.0)"),
    (on_line(vehicle={"params": {"n_max": "1.3"}}),
     "s.toml: vehicle.params.n_max: Input should be a valid number (got '1.3')"),
    (on_line(speed=3), "s.toml: speed: must be a table (got 3)"),
    (on_line(speed={"u_bar": [1.0]}),
     "s.toml: speed.u_bar: Input should be a valid number (got an array)"),
    ({"path": {"kind": "line", "points": "0,0;1,0"}},
     "s.toml: path.points: must be an array (got '0,0;1,0')"),
    # a key or a value holding a newline stays on one line
    (on_line(**{"guid\nance": {}}), "s.toml: guid\\nance: unknown key"),
    (on_line(simulation={"dt": "x" * 500}),
     "s.toml: simulation.dt: Input should be a valid number (got 'xxxxxxxxxxxxxxxxxxxxxxxx"
     "xxxxxxxxxxxxxxxxxxxxxxxxxxxxxxxx...)"),
]


@pytest.mark.parametrize(("data", "line"), TYPES, ids=[line[:60] for _, line in TYPES])
def test_no_string_or_boolean_is_coerced(data, line):
    assert refused(data) == line


def test_integers_are_floats_and_arrays_are_pairs():
    # TOML writes `duration = 300`; Python callers pass tuples
    sc = parse_scenario({"path": {"kind": "line", "points": ((0, 0), (400, 0))},
                         "simulation": {"duration": 300}, "guidance": {"rate_hz": 10}}, SRC)
    assert sc.simulation.duration == 300.0 and isinstance(sc.simulation.duration, float)
    assert sc.path.points == ((0.0, 0.0), (400.0, 0.0))


# ---------------------------------------------------------------------------- consistency
CONSISTENCY = [
    (on_line(vehicle={"params": {"n_min": 2.0}}),
     "s.toml: vehicle.params.n_min: n_min (2) must be < n_max (1.25)"),
    (on_line(vehicle={"params": {"k_u": 0.0, "k_uu": 0.0}}),
     "s.toml: vehicle.params.k_uu: k_u and k_uu cannot both be 0: without surge drag the "
     "boat has no top speed"),
    (on_line(vehicle={"params": {"k_u": -0.01, "k_uu": 0.0}}),
     "s.toml: vehicle.params.k_u: the top speed is 156 m/s (eq. 5 at n_max = 1.25, k_u = "
     "-0.01, k_uu = 0), outside 0.1 to 10 m/s"),
    (on_line(vehicle={"model": "otter", "params": {"cruise_u": 3.5}}),
     "s.toml: vehicle.params.cruise_u: cruise_u (3.5 m/s) must be < u_max (3.0864 m/s)"),
    # Charlie's top speed: k_uu u^2 + k_u u + n_max^2 = 0, u = 1.278 m/s; u_bar is lower
    (on_line(current={"north": -1.2}),
     "s.toml: current.north: a current of 1.2 m/s is not slower than the surge the vehicle "
     "is commanded, 1 m/s (speed.u_bar = 1 m/s, top speed of charlie 1.28 m/s): it could "
     "not make headway against it"),
    (on_line(current={"north": 1.0, "east": 1.0}, speed={"u_bar": 2.0, "u_max": 2.0}),
     "s.toml: current.north: a current of 1.41 m/s is not slower than the surge the "
     "vehicle is commanded, 1.28 m/s (speed.u_bar = 2 m/s, top speed of charlie 1.28 "
     "m/s): it could not make headway against it"),
    (on_line(mission={"end": "loop", "legs": 0}),
     "s.toml: mission.end: end = 'loop' on an open path would restart it at its start, with "
     "a jump of the path point that the guidance races back to the vehicle: close the path "
     "(last point = first) or use end = 'reverse'"),
    (on_line(mission={"end": "loop", "legs": 2}),
     "s.toml: mission.end: end = 'loop' on an open path would restart it at its start, with "
     "a jump of the path point that the guidance races back to the vehicle: close the path "
     "(last point = first) or use end = 'reverse'"),
    (on_line(guidance={"k2": 50.0}),
     "s.toml: guidance.k2: k2 x guidance period = 50 1/s x 0.1 s = 5 exceeds 1: the path "
     "point would overshoot at each update; lower k2 or raise guidance.rate_hz"),
    (on_line(guidance={"law": "los", "rate_hz": 1.0, "los": {"k_s": 2.0}}),
     "s.toml: guidance.los.k_s: k_s x guidance period = 2 1/s x 1 s = 2 exceeds 1: the path "
     "point would overshoot at each update; lower k_s or raise guidance.rate_hz"),
    # the Otter at dt = 1 s diverged to NaN: its yaw-rate loop (2.5 rad/s) and its yaw
    # damping at full differential thrust (8.84 1/s at 20.1 deg/s) are too fast for it
    (on_line(vehicle={"model": "otter"}, guidance={"rate_hz": 1.0}, simulation={"dt": 1.0}),
     "s.toml: simulation.dt: omega_r x dt = 2.5 rad/s x 1 s = 2.5 exceeds 1.5: the discrete "
     "loop cannot hold its design; use dt <= 0.6 s or a lower omega_r"),
    (on_line(vehicle={"model": "otter"}, control={"omega_r": 1.0}, guidance={"rate_hz": 2.0},
             simulation={"dt": 0.5}),
     "s.toml: simulation.dt: otter's fastest mode decays at 8.84 1/s (surge at 3.09 m/s, "
     "yaw at its full-turn rate 20.1 deg/s): dt = 0.5 s is too long for RK4 (rate x dt <= "
     "2.5); use dt <= 0.283 s"),
    # Charlie: |k_rr| r^2 + |k_r| r = n_max^2 (delta_max + |k_n|) gives r = 0.528 rad/s,
    # where (|k_r| + 2 |k_rr| r) / I_r = 4.35 1/s
    (on_line(guidance={"rate_hz": 1.0}, simulation={"dt": 1.0}),
     "s.toml: simulation.dt: charlie's fastest mode decays at 4.35 1/s (surge at 1.28 m/s, "
     "yaw at its full-turn rate 30.2 deg/s): dt = 1 s is too long for RK4 (rate x dt <= "
     "2.5); use dt <= 0.574 s"),
    # the surge at the initial speed, above the top speed: (0.2 + 2 x 10 x 3) / 2 = 30.1 1/s
    (on_line(vehicle={"params": {"m_u": 2.0, "k_uu": -10.0}}, initial={"u": 3.0}),
     "s.toml: simulation.dt: charlie's fastest mode decays at 30.1 1/s (surge at 3 m/s, "
     "yaw at its full-turn rate 30.2 deg/s): dt = 0.1 s is too long for RK4 (rate x dt <= "
     "2.5); use dt <= 0.0831 s"),
    (on_line(vehicle={"params": {"k_nndd": -1.0, "delta_max_deg": 60.0}}),
     "s.toml: vehicle.params.k_nndd: at full rudder the thrust falls to -0.0966 of its "
     "value (1 + k_nndd delta_max^2, eq. 5, k_nndd = -1, delta_max = 60 deg): it must keep "
     "at least 0.25, or the boat is driven astern, where eq. 5 does not hold"),
    (on_line(vehicle={"params": {"k_n": 0.3}}),
     "s.toml: vehicle.params.k_n: the yaw bias k_n n^2 needs 17.2 deg of rudder to cancel "
     "(eq. 6), more than half the rudder limit delta_max = 30 deg: the boat could not be "
     "steered"),
    (on_line(simulation={"duration": 86400.0, "dt": 1e-3}),
     "s.toml: simulation: duration / dt = 86400 s / 0.001 s gives 86,400,001 rows, more "
     "than the 2,000,000 a run may record (the whole record is held in memory, 26.3 GB "
     "here; --every and Parquet thin only the file written): shorten duration or enlarge "
     "dt"),
    (on_line(simulation={"duration": 0.05}),
     "s.toml: simulation: duration (0.05 s) must be at least one step dt (0.1 s)"),
    ({"path": {"kind": "polyline", "points": [[0, 0], [1e5, 0], [1e5, 1e5], [0, 1e5]]}},
     "s.toml: path: the points span 300.0 km of path, more than the 200 km a polyline may "
     "have (it is sampled every 0.5 m)"),
    (on_line(speed={"u_min": 1.2}),
     "s.toml: speed: u_min (1.2) must be < u_max (1.0)"),
]


@pytest.mark.parametrize(("data", "line"), CONSISTENCY, ids=[line[:70] for _, line in
                                                               CONSISTENCY])
def test_keys_that_disagree_are_refused_in_one_line(data, line):
    assert refused(data) == line


def test_loop_without_a_limit_is_fine_on_a_closed_path():
    circle = {"kind": "arc", "center": [0, 30], "radius": 30, "start_deg": 270,
              "sweep_deg": 360}
    square = {"kind": "polyline", "points": [[0, 0], [50, 0], [50, 50], [0, 50], [0, 0]]}
    for path in (circle, square):
        parse_scenario({"path": path, "mission": {"end": "loop", "legs": 0}}, SRC)


def test_loop_without_a_limit_on_an_open_path_file_is_refused_when_built(tmp_path):
    (tmp_path / "open.csv").write_text("x,y\n0,0\n100,0\n100,100\n")
    (tmp_path / "closed.csv").write_text("x,y\n0,0\n100,0\n100,100\n0,0\n")
    mission = {"end": "loop", "legs": 0}
    for name, ok in (("open.csv", False), ("closed.csv", True)):
        sc = parse_scenario({"path": {"kind": "file", "file": name}, "mission": mission}, SRC)
        if ok:
            assert build_path(sc.path, tmp_path, SRC, mission=sc.mission).closed
        else:
            with pytest.raises(ConfigError, match=r"^s\.toml: mission\.end: end = 'loop'"):
                build_path(sc.path, tmp_path, SRC, mission=sc.mission)


def test_nesting_of_a_mapping_is_limited():
    deep = {}
    inner = deep
    for _ in range(40):
        inner["a"] = {}
        inner = inner["a"]
    assert refused(on_line(vehicle={"params": deep})) == \
        "s.toml: vehicle.params" + ".a" * 30 + ": nested deeper than 32 levels"


# ---------------------------------------------------------------------------- files
def test_a_scenario_file_names_itself_and_the_key(tmp_path):
    f = tmp_path / "inf.toml"
    f.write_text('[path]\nkind = "bell"\n[vehicle.params]\nm_u = inf\n')
    with pytest.raises(ConfigError) as info:
        load_scenario(f)
    assert str(info.value) == f"{f}: vehicle.params.m_u: must be a finite number (got inf)"


@pytest.mark.parametrize(("depth", "line"), [
    (40, "a" + ".0" * 31 + ": nested deeper than 32 levels"),
    (5000, "invalid TOML: nested deeper than 32 levels"),
])
def test_deeply_nested_toml_is_one_line(tmp_path, depth, line):
    f = tmp_path / "deep.toml"
    f.write_text("a = " + "[" * depth + "]" * depth + "\n")
    with pytest.raises(ConfigError) as info:
        read_toml(f)
    assert str(info.value) == f"{f}: {line}"


@pytest.mark.skipif(not hasattr(os, "mkfifo"), reason="needs named pipes")
def test_special_files_are_refused_without_blocking(tmp_path):
    fifo = tmp_path / "pipe.toml"
    os.mkfifo(fifo)  # no writer: an ordinary open() for reading would wait forever
    cases = [(fifo, "is a FIFO (named pipe), not a regular file"),
             (tmp_path, "is a directory, not a regular file")]
    if os.path.exists("/dev/null"):
        cases.append(("/dev/null", "is a character device, not a regular file"))
    for file, problem in cases:
        with pytest.raises(ConfigError) as info:
            read_toml(file, "scenario")
        assert str(info.value) == f"{file}: cannot read scenario file: {problem}"
    csv = tmp_path / "pipe.csv"
    os.mkfifo(csv)
    with pytest.raises(PathError) as info:
        load_path_file(csv)
    assert str(info.value) == "pipe.csv: is a FIFO (named pipe), not a regular file"


def test_nul_in_a_file_name_and_bad_bytes_are_one_line(tmp_path):
    with pytest.raises(ConfigError) as info:
        read_toml("a\x00b.toml")
    assert str(info.value) == "a\\x00b.toml: cannot read file: the file name contains a NUL byte"
    f = tmp_path / "latin.toml"
    f.write_bytes(b"x = '\xe9'\n")
    with pytest.raises(ConfigError) as info:
        read_toml(f)
    assert str(info.value) == f"{f}: cannot read file: not a UTF-8 text file (byte 5)"


def test_files_over_50_mib_are_refused(tmp_path):
    f = tmp_path / "big.csv"
    with open(f, "wb") as fh:
        fh.truncate(50 * 1024 * 1024 + 1)  # sparse: no 50 MiB written
    with pytest.raises(PathError) as info:
        load_path_file(f)
    assert str(info.value) == "big.csv: larger than 50 MiB"


PATH_FILES = [
    ("route.csv", "x,y\n0,0\n1," + "7" * 140_000 + "\n",
     "route.csv: line 3: a field longer than 131,072 characters"),
    ("route.csv", "x,y\n0,0\n1e400,0\n", "route.csv: row 3: NaN or infinite coordinate"),
    ("route.csv", "x,y\n0,0\n100001,0\n",
     "route.csv: point 1 lies at x = 100001 m, y = 0 m: paths must stay within 100 km of "
     "the origin"),
    ("route.csv", "[bold]secret[/bold] :x: " * 10 + "\n1,2\n",
     "route.csv: header must name columns x,y or lat,lon, got [bold]secret[/bold] :x: "
     "[bold]secret[/bold] :x: [bold]sec..."),
    ("route.geojson", '{"type": "LineString", "coordinates": ' + "[" * 100_000
     + "]" * 100_000 + "}", "route.geojson: invalid JSON: nested deeper than 32 levels"),
    ("route.geojson", '{"type": "LineString", "coordinates": ' + "[" * 40 + "]" * 40 + "}",
     "route.geojson: invalid JSON: nested deeper than 32 levels"),
    ("route.geojson", '{"type": "LineString", "coordinates": [[' + "9" * 400 + ", 1], [0, 1]]}",
     "route.geojson: coordinate 0: could not read a number in " + "9" * 57 + "..., 1"),
    ("route.gpx", '<?xml version="1.0"?><!DOCTYPE gpx [<!ENTITY a "aaaa">]><gpx>&a;</gpx>',
     "route.gpx: entity declarations (<!ENTITY ...>) are not read in GPX files"),
    ("route.plan", '{"mission": {"items": [{"type": "SimpleItem", "command": 16, '
     '"params": [0, 0, 0, 0, 44.4, 8.9, 0]}, {"type": "SimpleItem", "command": 16, '
     '"params": [0, 0, 0, 0, 46.4, 8.9, 0]}]}}',
     "route.plan: point 1 lies at x = 222234 m, y = -4.00178e-11 m once mapped about the "
     "origin: paths must stay within 100 km of the origin"),
]


@pytest.mark.parametrize(("name", "text", "line"), PATH_FILES,
                         ids=[line[:60] for _, _, line in PATH_FILES])
def test_bad_path_files_are_one_line(tmp_path, name, text, line):
    f = tmp_path / name
    f.write_text(text, encoding="utf-8")
    with pytest.raises(PathError) as info:
        load_path_file(f)
    assert str(info.value) == line


# ---------------------------------------------------------------------------- the CLI
def _simulate(tmp_path, scenario):
    out = tmp_path / "out"
    res = CliRunner().invoke(app, ["simulate", str(scenario), "--out", str(out)])
    lines = [ln for ln in res.output.splitlines() if ln.strip()]
    return res, lines, out


CLI = [
    ('[path]\nkind = "bell"\n[simulation]\ndt = "0.1"\n',
     "simulation.dt: Input should be a valid number (got '0.1')"),
    ('[path]\nkind = "file"\nfile = "a\\u0000b.csv"\n',
     "path.file: the file name contains a NUL byte"),
    ("a = " + "[" * 3000 + "]" * 3000 + "\n", "invalid TOML: nested deeper than 32 levels"),
    ('[path]\nkind = "bell"\n[simulation]\nduration = 86400.0\ndt = 0.001\n',
     "simulation: duration / dt = 86400 s / 0.001 s gives 86,400,001 rows"),
    ('[path]\nkind = "file"\nfile = "long.csv"\n',
     "path: long.csv: line 3: a field longer than 131,072 characters"),
]


@pytest.mark.parametrize(("text", "expected"), CLI, ids=[e[:50] for _, e in CLI])
def test_the_cli_exits_2_with_one_line_and_writes_nothing(tmp_path, text, expected):
    (tmp_path / "long.csv").write_text("x,y\n0,0\n1," + "7" * 140_000 + "\n")
    sc = tmp_path / "bad.toml"
    sc.write_text(text, encoding="utf-8")
    res, lines, out = _simulate(tmp_path, sc)
    assert res.exit_code == 2, res.output
    assert len(lines) == 1, res.output
    assert lines[0].startswith(f"error: {sc}: {expected}"), lines[0]
    assert not out.exists()


@pytest.mark.skipif(not hasattr(os, "mkfifo"), reason="needs named pipes")
def test_the_cli_refuses_a_fifo_at_once(tmp_path):
    fifo = tmp_path / "pipe.toml"
    os.mkfifo(fifo)
    res, lines, out = _simulate(tmp_path, fifo)
    assert res.exit_code == 2
    assert lines == [f"error: {fifo}: cannot read file: is a FIFO (named pipe), not a "
                     "regular file"]
    assert not out.exists()


def test_echoed_file_content_is_printed_without_markup(tmp_path):
    target = tmp_path / "notes.txt"
    target.write_text("[bold red]secret[/bold red] line\n1,2\n")
    link = tmp_path / "route.csv"
    link.symlink_to(target)
    sc = tmp_path / "s.toml"
    sc.write_text('[path]\nkind = "file"\nfile = "route.csv"\n')
    res, lines, out = _simulate(tmp_path, sc)
    assert res.exit_code == 2
    assert lines == [f"error: {sc}: path: route.csv: header must name columns x,y or "
                     "lat,lon, got [bold red]secret[/bold red] line"]
    assert not out.exists()


@pytest.mark.skipif(sys.platform == "win32", reason="':' in a file name")
def test_a_file_name_is_printed_as_it_is(tmp_path):
    sc = tmp_path / "a:x:b.toml"
    sc.write_text('[path]\nkind = "bell"\n[guidance]\nk9 = 1\n')
    res, lines, out = _simulate(tmp_path, sc)
    assert res.exit_code == 2
    assert lines == [f"error: {sc}: guidance.k9: unknown key"]
    assert not out.exists()


# ---------------------------------------------------------------------------- the schema
def _models():
    """Every configuration model a scenario is validated with."""
    from pydantic import BaseModel

    from usvgnc.guidance import LAWS
    from usvgnc.sim.scenario import Scenario
    from usvgnc.vehicles import PLANTS

    seen, todo = [], [Scenario, *(s.section for s in LAWS.values()),
                      *(p.overrides for p in PLANTS.values())]
    while todo:
        model = todo.pop()
        if model in seen:
            continue
        seen.append(model)
        for field in model.model_fields.values():
            stack = [field.annotation]
            while stack:
                t = stack.pop()
                if isinstance(t, type) and issubclass(t, BaseModel):
                    todo.append(t)
                stack.extend(getattr(t, "__args__", ()))
    return seen


def test_every_number_of_every_section_has_a_documented_range():
    from annotated_types import Ge, Gt, Le, Lt

    unbounded = []
    for model in _models():
        assert model.model_config.get("strict") is True, model
        assert model.model_config.get("allow_inf_nan") is False, model
        assert model.model_config.get("extra") == "forbid", model
        for name, field in model.model_fields.items():
            if field.annotation not in (float, int, float | None, int | None):
                continue
            kinds = {type(m) for m in field.metadata}
            if not (kinds & {Ge, Gt} and kinds & {Le, Lt}):
                unbounded.append(f"{model.__name__}.{name}")
    assert not unbounded, unbounded


def test_a_check_across_sections_names_its_key_without_pydantic_words():
    assert refused(on_line(simulation={"dt": 0.5})) == (
        "s.toml: guidance.rate_hz: guidance.rate_hz = 10.0 must divide 1/simulation.dt = "
        "2 Hz")
    assert refused({"path": {"kind": "bell"}, "mission": {"kind": "line_inversion"}}) == (
        "s.toml: mission.kind: mission.kind = 'line_inversion' needs path.kind = 'line'")


@pytest.mark.skipif(sys.platform == "win32", reason="POSIX special files")
@pytest.mark.parametrize(("file", "what"), [(".", "a directory"),
                                            ("/dev/null", "a character device")])
def test_a_path_file_that_is_no_regular_file_is_named_as_such(tmp_path, file, what):
    sc = tmp_path / "s.toml"
    sc.write_text(f'[path]\nkind = "file"\nfile = "{file}"\n')
    res, lines, out = _simulate(tmp_path, sc)
    assert res.exit_code == 2
    assert len(lines) == 1 and lines[0].endswith(f": is {what}, not a regular file")
    assert not out.exists()
