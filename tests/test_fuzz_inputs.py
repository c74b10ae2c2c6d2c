"""Property-based fuzzing of what users write (issue 14): scenario tables and path files.

The contract, for any input: either it validates and a run of it has finite output in
every column, or it is refused with one :class:`ConfigError` / :class:`PathError` whose
message is one line naming its source. Never another exception, never a NaN.

Scenarios are a valid scenario with one or two of its keys mutated: wrong types
(strings, booleans, tables, arrays), NaN, infinities, huge, tiny and negative numbers,
values scaled from the valid one, unknown keys, missing keys, other path kinds with drawn
geometry. Path files (CSV, GeoJSON, GPX, QGroundControl ``.plan``, ``.waypoints``) are a
valid file of drawn points, then truncated, given huge numbers, nested deeply, given NUL
bytes or bytes that are not UTF-8.

CI runs 200 examples in all (120 scenarios, 80 path files), derandomized. The ``slow``
tests draw ``USVGNC_FUZZ_EXAMPLES`` examples each, over every guidance law and plant
(each (law, plant, navigation) pair compiles its closed loop once, about a minute); they
are skipped without that variable. The runs are cut to :data:`STEPS` steps: validation is
what is under test, and a short run shows that what it accepts builds and steps.
"""

from __future__ import annotations

import copy
import json
import math
import os
import tempfile
from pathlib import Path

import numpy as np
import pytest
from hypothesis import HealthCheck, event, given, settings
from hypothesis import strategies as st

from usvgnc.errors import ConfigError, PathError
from usvgnc.guidance import LAWS
from usvgnc.paths.io import load_path_file
from usvgnc.sim.scenario import parse_scenario
from usvgnc.sim.simulate import simulate
from usvgnc.vehicles import PLANTS

SOURCE = "fuzz-scenario.toml"
STEPS = 50
"""Steps of each run: enough for every sensor, controller and guidance update to run."""

SLOW_EXAMPLES = int(os.environ.get("USVGNC_FUZZ_EXAMPLES", "0") or 0)

LINE = {"kind": "line", "points": [[0.0, 0.0], [400.0, 0.0]]}
BASE = {
    "vehicle": {"model": "charlie", "sway": True, "params": {
        "m_u": 7.062698, "k_u": -0.2, "k_uu": -0.8, "k_nndd": -0.5, "I_r": 0.6, "k_r": -0.5,
        "k_rr": -2.0, "k_n": 0.002, "delta_max_deg": 30.0, "delta_rate_max_deg_s": 40.0,
        "n_min": 0.62, "n_max": 1.25, "k_v": 1.0, "tau_v": 2.0}},
    "initial": {"x": 0.0, "y": -30.0, "psi_deg": 90.0, "u": 1.0},
    "current": {"north": 0.1, "east": -0.1},
    "path": LINE,
    "guidance": {"law": "lapierre", "rate_hz": 10.0, "k1": 0.2, "k2": 1.0, "k_phi": 0.3,
                 "psi_a_deg": 60.0, "use_current": False},
    "speed": {"u_bar": 1.0, "adaptation": True, "u_min": 0.6, "u_max": 1.0, "horizon": 15.0,
              "r_sat_deg_s": 7.5, "k_u": 20.0},
    "control": {"omega_u": 0.5, "zeta_u": 1.0, "omega_r": 0.2, "zeta_r": 0.9,
                "yaw_rate_limit_deg_s": 6.0},
    "navigation": {"mode": "ideal", "gps_rate_hz": 1.0, "gps_sigma_m": 1.0,
                   "compass_rate_hz": 10.0, "compass_sigma_deg": 1.0, "gyro_rate_hz": 10.0,
                   "gps_timeout_s": 10.0, "degraded_speed": 0.6},
    "mission": {"end": "reverse", "legs": 2, "final": "circle",
                "circle_yaw_rate_deg_s": 6.0, "circle_speed": 0.6},
    "simulation": {"duration": 300.0, "dt": 0.1, "seed": 1},
}
BASE_EKF = copy.deepcopy(BASE)
BASE_EKF["navigation"].update({
    "mode": "ekf", "gps_latency_s": 0.2, "gps_outlier_prob": 0.05, "gps_outlier_m": 50.0,
    "compass_bias_deg": 1.0, "gyro_sigma_deg_s": 0.2,
    "gps_outage": [{"start": 1.0, "end": 3.0}],
    "filter": {"q_pos": 1e-3, "q_psi": 1e-6, "q_u": 1e-3, "q_r": 1e-4, "q_current": 1e-6,
               "gate_prob": 0.999}})


def _paths(doc, prefix=()):
    """Every key path of ``doc`` (tables, leaves, array elements)."""
    out = []
    items = doc.items() if isinstance(doc, dict) else enumerate(doc)
    for key, value in items:
        out.append((*prefix, key))
        if isinstance(value, dict | list):
            out.extend(_paths(value, (*prefix, key)))
    return out


def _get(doc, path):
    for key in path:
        doc = doc[key]
    return doc


def _set(doc, path, value):
    _get(doc, path[:-1])[path[-1]] = value


# ---------------------------------------------------------------------------- values
EXTREMES = [0.0, -0.0, 5e-324, 1e-320, 1e-300, -1e-300, 1e-9, 1e-3, -1.0, 1e6, -1e6, 1e30,
            1e308, -1e308, math.nan, math.inf, -math.inf, 2**63, -(2**63), 2**70]
NUMBERS = st.one_of(
    st.sampled_from(EXTREMES),
    st.floats(allow_nan=True, allow_infinity=True),
    st.integers(min_value=-(2**70), max_value=2**70),
)
STRINGS = st.one_of(
    st.sampled_from(["0.1", "1", "false", "true", "nan", "inf", "", "1e308", "[bold]x[/]",
                     ":x:", "a\nb", "\x00", "ideal", "line", "lapierre", "ekf"]),
    st.text(max_size=12),
)
NESTED = st.recursive(NUMBERS | st.booleans(), lambda inner: st.lists(inner, max_size=3)
                      | st.dictionaries(st.text(max_size=4), inner, max_size=3), max_leaves=8)
VALUES = st.one_of(NUMBERS, STRINGS, st.booleans(), st.none(), NESTED)
FACTORS = [-1.0, 0.0, 1e-6, 0.01, 0.5, 0.999, 1.001, 2.0, 10.0, 1e3, 1e6]


def _coordinate():
    return st.one_of(*[st.floats(-500.0, 500.0)] * 4,
                     st.sampled_from([-1e5, 1e5, 1e5 + 1, 1e308]))


POINT = st.lists(_coordinate(), min_size=2, max_size=2)
PATHS = st.one_of(
    st.builds(lambda p: {"kind": "line", "points": p}, st.lists(POINT, min_size=2, max_size=2)),
    st.builds(lambda p: {"kind": "points", "points": p}, st.lists(POINT, min_size=0,
                                                                  max_size=6)),
    st.builds(lambda p, r: {"kind": "polyline", "points": p, "turn_radius": r},
              st.lists(POINT, min_size=2, max_size=5), NUMBERS | st.floats(0.1, 50.0)),
    st.builds(lambda p: {"kind": "spline", "points": p}, st.lists(POINT, min_size=2,
                                                                  max_size=5)),
    st.builds(lambda c, r, a, s: {"kind": "arc", "center": c, "radius": r, "start_deg": a,
                                  "sweep_deg": s},
              POINT, NUMBERS | st.floats(0.1, 200.0), NUMBERS | st.floats(-360, 360),
              NUMBERS | st.floats(-720, 720)),
    st.builds(lambda v, o, h: {"kind": "bell", "variant": v, "origin": o, "heading_deg": h},
              st.sampled_from(["paper", "sharp", "round"]), POINT,
              NUMBERS | st.floats(-360, 360)),
    st.builds(lambda f: {"kind": "file", "file": f},
              st.sampled_from(["route.csv", "missing.csv", "a\x00b.csv", "", "route.kml",
                               ".", "route.geojson"])),
)


@st.composite
def mutated_scenarios(draw, laws=("lapierre",), plants=("charlie",)):
    """A valid scenario with one or two keys mutated (module docstring)."""
    data = copy.deepcopy(draw(st.sampled_from([BASE, BASE_EKF])))
    law = draw(st.sampled_from(laws))
    plant = draw(st.sampled_from(plants))
    if law != "lapierre":
        for key in ("k1", "k2", "k_phi", "psi_a_deg", "use_current"):
            data["guidance"].pop(key)
        data["guidance"]["law"] = law
    if plant != "charlie":
        data["vehicle"] = {"model": plant}
        data["control"] = {}
        data["speed"].update(u_bar=PLANTS[plant].cruise_u, u_max=PLANTS[plant].cruise_u)
    for _ in range(draw(st.integers(1, 2))):
        keys = _paths(data)
        op = draw(st.sampled_from(["value", "value", "scaled", "scaled", "scaled", "unknown",
                                   "drop", "path"]))
        key = draw(st.sampled_from(keys))
        if op == "value":
            _set(data, key, draw(VALUES))
        elif op == "scaled":
            old = _get(data, key)
            if isinstance(old, int | float) and not isinstance(old, bool):
                _set(data, key, old * draw(st.sampled_from(FACTORS)) + draw(
                    st.sampled_from([0.0, 1e-9, -1e-9])))
        elif op == "unknown":
            table = _get(data, key[:-1])
            if isinstance(table, dict):
                table[draw(st.sampled_from(["k9", "speed", "guid\nance", "x"]))] = draw(VALUES)
        elif op == "drop":
            parent = _get(data, key[:-1])
            if isinstance(parent, dict):
                parent.pop(key[-1])
        else:
            data["path"] = draw(PATHS)
    return data


def _one_line(exc: Exception, source: str) -> None:
    msg = str(exc)
    assert "\n" not in msg and "\r" not in msg, msg
    assert msg.startswith(source + ": "), msg
    assert len(msg) < 2500, msg


def _short(sc):
    """``sc`` cut to :data:`STEPS` steps (the keys are validated as given)."""
    sim = sc.simulation.model_copy(update={"duration": STEPS * sc.simulation.dt})
    return sc.model_copy(update={"simulation": sim})


def _assert_finite(result) -> None:
    assert len(result) == STEPS + 1
    for name, col in result.columns.items():
        assert np.all(np.isfinite(col)), (name, col)


def check_scenario_contract(data, base_dir: Path, source: str = SOURCE) -> str:
    """The contract for one scenario mapping; what happened ("scenario ran", or refused
    and at which key)."""
    try:
        sc = parse_scenario(data, source)
        result = simulate(_short(sc), base_dir, source)
    except (ConfigError, PathError) as exc:
        _one_line(exc, source)
        return f"scenario refused: {str(exc)[len(source) + 2:].split(':')[0]}"
    _assert_finite(result)
    return "scenario ran"


@pytest.fixture(scope="module")
def files_dir(tmp_path_factory):
    """A directory holding one good path file of each kind the scenarios name."""
    d = tmp_path_factory.mktemp("fuzz-files")
    (d / "route.csv").write_text("x,y\n0,0\n100,0\n100,100\n", encoding="utf-8")
    (d / "route.geojson").write_text(json.dumps(
        {"type": "LineString", "coordinates": [[8.9, 44.4], [8.901, 44.401]]}),
        encoding="utf-8")
    return d


FUZZ_SETTINGS = {"deadline": None, "derandomize": True, "database": None,
                 "suppress_health_check": [HealthCheck.too_slow, HealthCheck.data_too_large,
                                           HealthCheck.filter_too_much]}


@settings(max_examples=120, **FUZZ_SETTINGS)
@given(data=mutated_scenarios())
def test_a_mutated_scenario_runs_finite_or_is_refused_in_one_line(files_dir, data):
    event(check_scenario_contract(data, files_dir))


def test_the_unmutated_bases_validate_and_run(files_dir):
    # the mutations start from scenarios that pass: the refusals are the mutations' doing
    assert check_scenario_contract(copy.deepcopy(BASE), files_dir) == "scenario ran"
    assert check_scenario_contract(copy.deepcopy(BASE_EKF), files_dir) == "scenario ran"


@pytest.mark.slow
@pytest.mark.skipif(not SLOW_EXAMPLES, reason="set USVGNC_FUZZ_EXAMPLES=N to fuzz N "
                                              "scenarios over every law and plant")
@settings(max_examples=max(SLOW_EXAMPLES, 1), **FUZZ_SETTINGS)
@given(data=mutated_scenarios(laws=tuple(LAWS), plants=tuple(PLANTS)))
def test_slow_mutated_scenarios_of_every_law_and_plant(files_dir, data):
    event(check_scenario_contract(data, files_dir))


# ---------------------------------------------------------------------------- path files
LAT0, LON0 = 44.4, 8.9
OFFSET = st.floats(-0.01, 0.01)
FAR = st.sampled_from([(0.0, 0.0), (1e-12, 0.0), (2.0, 0.0), (0.0, 100.0), (100.0, 0.0)])
COUNT = st.sampled_from([0, 1, 2, 3, 3, 4, 5, 6])
NUMBER_TEXT = st.one_of(
    st.sampled_from(["1e400", "-1e308", "9" * 400, "nan", "inf", "-0", "0x10", "1_0", "",
                     " ", "1e-320", "١٢", "\x00"]),
    st.floats(allow_nan=True, allow_infinity=True).map(repr),
)


@st.composite
def _geodetic_points(draw):
    n = draw(COUNT)
    pts = [(LAT0 + draw(OFFSET), LON0 + draw(OFFSET)) for _ in range(n)]
    if pts and draw(st.integers(0, 9)) == 0:  # a repeated, a far or an off-earth point
        dlat, dlon = draw(FAR)
        pts.insert(draw(st.integers(0, len(pts))), (pts[-1][0] + dlat, pts[-1][1] + dlon))
    return [(f"{a!r}", f"{b!r}") for a, b in pts]


def _maybe_bad(draw, pts):
    """Replace a drawn coordinate by a bad number's text, sometimes."""
    pts = [list(p) for p in pts]
    if pts and draw(st.integers(0, 2)) == 0:
        i = draw(st.integers(0, len(pts) - 1))
        pts[i][draw(st.integers(0, 1))] = draw(NUMBER_TEXT)
    return pts


@st.composite
def _csv(draw):
    local = draw(st.booleans())
    if local:
        pts = [(repr(draw(_coordinate())), repr(draw(_coordinate())))
               for _ in range(draw(COUNT))]
        header = "x,y"
    else:
        pts = draw(_geodetic_points())
        header = draw(st.sampled_from(["lat,lon", "latitude,longitude", "lon,lat", "a,b"]))
    rows = [",".join(p) for p in _maybe_bad(draw, pts)]
    if draw(st.integers(0, 9)) == 0:
        rows.append("1," + "7" * 140_000)  # beyond the csv module's field limit
    return ".csv", (header + "\n" + "\n".join(rows) + "\n").encode()


def _json_number(text):
    try:
        return float(text)
    except ValueError:
        return text


@st.composite
def _geojson(draw):
    pts = _maybe_bad(draw, draw(_geodetic_points()))
    coords = [[_json_number(b), _json_number(a)] for a, b in pts]
    geometry = {"type": "LineString", "coordinates": coords}
    wrap = draw(st.sampled_from(["none", "feature", "collection", "deep"]))
    if wrap == "feature":
        doc = {"type": "Feature", "geometry": geometry}
    elif wrap == "collection":
        doc = {"type": "FeatureCollection", "features": [{"type": "Feature",
                                                          "geometry": geometry}]}
    else:
        doc = geometry
    text = json.dumps(doc)
    if wrap == "deep":
        depth = draw(st.sampled_from([40, 5000, 100_000]))
        text = '{"type": "LineString", "coordinates": ' + "[" * depth + "]" * depth + "}"
    return draw(st.sampled_from([".geojson", ".json"])), text.encode()


@st.composite
def _gpx(draw):
    pts = _maybe_bad(draw, draw(_geodetic_points()))
    tag, outer = draw(st.sampled_from([("trkpt", "trk><trkseg"), ("rtept", "rte")]))
    body = "".join(f'<{tag} lat="{a}" lon="{b}"/>' for a, b in pts)
    close = "</trkseg></trk>" if tag == "trkpt" else "</rte>"
    text = f'<?xml version="1.0"?><gpx version="1.1"><{outer}>{body}{close}</gpx>'
    if draw(st.integers(0, 7)) == 0:
        text = ('<?xml version="1.0"?><!DOCTYPE gpx [<!ENTITY a "aaaaaaaaaa">'
                '<!ENTITY b "&a;&a;&a;&a;&a;&a;&a;&a;&a;&a;">]><gpx>&b;</gpx>')
    if draw(st.integers(0, 7)) == 0:
        text = "<gpx>" + "<a>" * 5000 + "</a>" * 5000 + "</gpx>"
    return ".gpx", text.encode()


@st.composite
def _plan(draw):
    pts = _maybe_bad(draw, draw(_geodetic_points()))
    items = [{"type": "SimpleItem", "command": 16,
              "params": [0, 0, 0, 0, _json_number(a), _json_number(b), 10]} for a, b in pts]
    if draw(st.booleans()):
        items.insert(0, {"type": "ComplexItem", "complexItemType": "survey"})
    return ".plan", json.dumps({"fileType": "Plan", "mission": {"items": items}}).encode()


@st.composite
def _wpl(draw):
    pts = _maybe_bad(draw, draw(_geodetic_points()))
    rows = ["QGC WPL 110", f"0\t1\t0\t16\t0\t0\t0\t0\t{LAT0}\t{LON0}\t0\t1"]
    frame = draw(st.sampled_from([3, 3, 0, 1]))
    rows += [f"{i + 1}\t0\t{frame}\t16\t0\t0\t0\t0\t{a}\t{b}\t10\t1"
             for i, (a, b) in enumerate(pts)]
    return draw(st.sampled_from([".waypoints", ".txt"])), ("\n".join(rows) + "\n").encode()


@st.composite
def path_files(draw):
    """``(suffix, bytes)`` of a drawn path file, perhaps corrupted (module docstring)."""
    suffix, data = draw(st.one_of(_csv(), _geojson(), _gpx(), _plan(), _wpl()))
    corruption = draw(st.sampled_from(["none", "none", "none", "none", "truncate", "nul",
                                       "latin", "bom", "empty"]))
    if corruption == "truncate" and data:
        data = data[:draw(st.integers(0, len(data) - 1))]
    elif corruption == "nul":
        i = draw(st.integers(0, len(data)))
        data = data[:i] + b"\x00" + data[i:]
    elif corruption == "latin":
        i = draw(st.integers(0, len(data)))
        data = data[:i] + b"\xff\xfe\xe9" + data[i:]
    elif corruption == "bom":
        data = b"\xef\xbb\xbf" + data
    elif corruption == "empty":
        data = b""
    return suffix, data


def check_path_file_contract(suffix: str, data: bytes, as_waypoints=None) -> str:
    """The contract for one path file (read, then run; or refused): what happened."""
    with tempfile.TemporaryDirectory(prefix="usvgnc-fuzz-") as tmp:
        file = Path(tmp) / f"drawn{suffix}"
        file.write_bytes(data)
        try:
            path = load_path_file(file, as_waypoints=as_waypoints)
        except PathError as exc:
            _one_line(exc, file.name)
            return f"{suffix} refused"
        a = path.arrays
        for name in ("s", "x", "y", "psi", "c", "dc"):
            assert np.all(np.isfinite(getattr(a, name))), name
        assert np.max(np.abs(np.concatenate([a.x, a.y]))) <= 1e5 + 1e3
        scenario = {"path": {"kind": "file", "file": file.name,
                             "as_waypoints": as_waypoints},
                    "simulation": {"duration": 5.0}}
        check_scenario_contract(scenario, Path(tmp))
    return f"{suffix} read"


@settings(max_examples=80, **FUZZ_SETTINGS)
@given(file=path_files(), as_waypoints=st.sampled_from([None, None, True, False]))
def test_a_drawn_path_file_is_read_or_refused_in_one_line(file, as_waypoints):
    event(check_path_file_contract(*file, as_waypoints=as_waypoints))


def test_a_good_path_file_of_each_format_is_read():
    pts = [(LAT0, LON0), (LAT0 + 0.001, LON0), (LAT0 + 0.001, LON0 + 0.001)]
    good = {
        ".csv": "lat,lon\n" + "".join(f"{a},{b}\n" for a, b in pts),
        ".geojson": json.dumps({"type": "LineString",
                                "coordinates": [[b, a] for a, b in pts]}),
        ".gpx": "<gpx>" + "".join(f'<rtept lat="{a}" lon="{b}"/>' for a, b in pts)
                + "</gpx>",
        ".plan": json.dumps({"mission": {"items": [
            {"type": "SimpleItem", "command": 16, "params": [0, 0, 0, 0, a, b, 10]}
            for a, b in pts]}}),
        ".waypoints": "QGC WPL 110\n0\t1\t0\t16\t0\t0\t0\t0\t0\t0\t0\t1\n" + "".join(
            f"{i}\t0\t3\t16\t0\t0\t0\t0\t{a}\t{b}\t10\t1\n" for i, (a, b) in enumerate(pts, 1)),
    }
    for suffix, text in good.items():
        assert check_path_file_contract(suffix, text.encode()) == f"{suffix} read"


@pytest.mark.slow
@pytest.mark.skipif(not SLOW_EXAMPLES, reason="set USVGNC_FUZZ_EXAMPLES=N to fuzz N path "
                                              "files")
@settings(max_examples=max(SLOW_EXAMPLES, 1), **FUZZ_SETTINGS)
@given(file=path_files(), as_waypoints=st.sampled_from([None, True, False]))
def test_slow_drawn_path_files(file, as_waypoints):
    event(check_path_file_contract(*file, as_waypoints=as_waypoints))
