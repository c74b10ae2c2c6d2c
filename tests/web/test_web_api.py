"""The web GUI's HTTP API (SPEC 3.6): token on every protected route, the CLI's one-line
messages, the same metrics and files as ``usvgnc simulate``, path import and export, size
limits, security headers, and ``usvgnc serve``'s bind address and token."""

import json
import math
import re
import socket
import threading
import time
import warnings

import numpy as np
import pytest
from fastapi.routing import APIRoute, APIWebSocketRoute
from starlette.exceptions import StarletteDeprecationWarning
from typer.testing import CliRunner

import usvgnc
from usvgnc.api import DEMO_SCENARIO
from usvgnc.cli.main import app as cli_app
from usvgnc.cli.serve import exposure_warning, is_loopback, page_url, token_problem
from usvgnc.experiments.outputs import COLUMN_INFO
from usvgnc.guidance import LAWS
from usvgnc.paths.builders import polyline
from usvgnc.paths.export import EXPORT_FORMATS
from usvgnc.paths.io import load_path_file
from usvgnc.sim.scenario import Scenario, build_path, parse_scenario
from usvgnc.vehicles import PLANTS
from usvgnc.web import server as web_server
from usvgnc.web.runs import RunStore
from usvgnc.web.server import STATIC_DIR, create_app

with warnings.catch_warnings():  # starlette would rather have httpx2 than httpx
    warnings.simplefilter("ignore", StarletteDeprecationWarning)
    from fastapi.testclient import TestClient
    from starlette.testclient import WebSocketDenialResponse

TOKEN = "test-token-0123456789abcdef"
AUTH = {"Authorization": f"Bearer {TOKEN}"}
ORIGIN = [44.4, 8.9]
LINE = {"kind": "line", "points": [[0.0, 0.0], [400.0, 0.0]]}
SMALL = {"path": LINE, "initial": {"x": 0.0, "y": -30.0, "psi_deg": 90.0},
         "simulation": {"duration": 60.0}}
"""The 60 s line approach of tests/conftest.py, as a dict."""
CORNERS = [[0.0, 0.0], [150.0, 10.0], [200.0, 160.0], [60.0, 240.0]]


@pytest.fixture(scope="module")
def client():
    with TestClient(create_app(TOKEN)) as c:
        yield c


def finite(value):
    """metrics with NaN as None (JSON has no NaN)."""
    if isinstance(value, dict):
        return {k: finite(v) for k, v in value.items()}
    return None if isinstance(value, float) and not math.isfinite(value) else value


def toml_text(doc: dict) -> str:
    """A scenario dict (tables of scalars and lists) as TOML text."""
    lines = []
    for table, keys in doc.items():
        lines.append(f"[{table}]")
        lines += [f"{key} = {json.dumps(value)}" for key, value in keys.items()]
    return "\n".join(lines) + "\n"


def cli_simulate(tmp_path, doc: dict):
    file = tmp_path / "scenario.toml"
    file.write_text(toml_text(doc))
    out = tmp_path / "out"
    result = CliRunner().invoke(cli_app, ["simulate", str(file), "--out", str(out)])
    return file, out, result


# ---------------------------------------------------------------------------- the token
def test_health_needs_no_token_and_names_the_version(client):
    r = client.get("/api/health")
    assert r.status_code == 200
    assert r.json() == {"status": "ok", "version": usvgnc.__version__}


CONTRACT_ROUTES = {
    ("GET", "/api/scenario/schema"), ("GET", "/api/scenario/default"), ("GET", "/api/laws"),
    ("POST", "/api/path/preview"), ("POST", "/api/path/import"), ("POST", "/api/path/export"),
    ("POST", "/api/simulate"), ("GET", "/api/runs"), ("GET", "/api/runs/{run_id}/trajectory.csv"),
    ("GET", "/api/runs/{run_id}/metrics.json"), ("GET", "/api/live"),
    ("POST", "/api/live/stop"), ("POST", "/api/live/path"), ("WS", "/ws/runtime"),
    ("WS", "/ws/live"),
}


def protected_routes(app):
    """``(method, path)`` of every route of the app under /api or /ws but the health check;
    any other route must be one of the public ones."""
    routes = set()
    for route in app.routes:
        path = route.path
        if not path.startswith(("/api", "/ws")):
            assert path in ("/", "/openapi.json", "/static"), f"unexpected public route {path}"
            continue
        if isinstance(route, APIWebSocketRoute):
            routes.add(("WS", path))
        else:
            assert isinstance(route, APIRoute), path
            routes |= {(m, path) for m in route.methods if (m, path) != ("GET", "/api/health")}
    return routes


def test_every_protected_route_refuses_requests_without_the_right_token(client):
    routes = protected_routes(client.app)
    assert CONTRACT_ROUTES <= routes
    for method, path in sorted(routes):
        url = path.replace("{run_id}", "0123456789ab")
        for headers, query in (({}, ""), ({"Authorization": "Bearer wrong-token"}, ""),
                               ({"Authorization": TOKEN}, ""), ({}, "?token=wrong"),
                               ({}, f"?token={TOKEN[:-1]}")):
            if method == "WS":
                with pytest.raises(WebSocketDenialResponse) as denied, \
                        client.websocket_connect(url + query, headers=headers):
                    pass
                assert denied.value.status_code == 401, (path, headers, query)
                continue
            r = client.request(method, url + query, headers=headers, json={"path": LINE})
            assert r.status_code == 401, (method, path, headers, query)
            assert r.headers["www-authenticate"] == "Bearer"
            assert "token" in r.json()["detail"]


def test_the_token_goes_in_a_bearer_header_or_the_query(client):
    assert client.get("/api/laws", headers=AUTH).status_code == 200
    assert client.get("/api/laws", headers={"Authorization": f"bearer {TOKEN}"}).status_code \
        == 200
    assert client.get(f"/api/laws?token={TOKEN}").status_code == 200


def test_unknown_api_paths_are_protected_too(client):
    assert client.get("/api/nothing-here").status_code == 401
    assert client.get("/api/nothing-here", headers=AUTH).status_code == 404


def test_the_page_and_the_schema_are_public(client):
    assert client.get("/openapi.json").status_code == 200
    if (STATIC_DIR / "index.html").is_file():
        r = client.get("/")
        assert r.status_code == 200
        assert r.headers["content-type"].startswith("text/html")


def test_an_empty_token_is_refused():
    with pytest.raises(ValueError, match="non-empty"):
        create_app("")


# ---------------------------------------------------------------------------- headers
def test_security_headers_and_no_cors(client):
    for r in (client.get("/api/health"), client.get("/openapi.json"),
              client.get("/api/laws", headers=AUTH)):
        csp = r.headers["content-security-policy"]
        assert "default-src 'self'" in csp and "connect-src 'self'" in csp
        assert "frame-ancestors 'none'" in csp
        assert "unsafe-inline" not in csp and "unsafe-eval" not in csp and "*" not in csp
        assert r.headers["referrer-policy"] == "no-referrer"  # the token is in the URL
        assert r.headers["x-content-type-options"] == "nosniff"
        assert r.headers["x-frame-options"] == "DENY"
    assert client.get("/api/laws", headers=AUTH).headers["cache-control"] == "no-store"
    preflight = client.options("/api/simulate", headers={
        "Origin": "http://evil.example", "Access-Control-Request-Method": "POST"})
    assert "access-control-allow-origin" not in preflight.headers
    r = client.get("/api/laws", headers={**AUTH, "Origin": "http://evil.example"})
    assert "access-control-allow-origin" not in r.headers


def test_interactive_docs_that_load_from_a_cdn_are_off(client):
    assert client.get("/docs").status_code == 404
    assert client.get("/redoc").status_code == 404


# ---------------------------------------------------------------------------- size limits
def test_bodies_over_2_mb_get_413(client):
    big = b'{"path": "' + b"x" * (2 * 1024 * 1024) + b'"}'
    r = client.post("/api/path/preview", headers=AUTH, content=big)
    assert r.status_code == 413
    assert r.json() == {"detail": "request body over 2 MB"}
    r = client.post("/api/path/import", headers=AUTH,
                    files={"file": ("big.csv", b"x,y\n" + b"1.0,2.0\n" * 300_000)})
    assert r.status_code == 413


def test_bodies_of_unknown_length_are_counted(client):
    def chunks():
        for _ in range(40):
            yield b" " * 65536

    r = client.post("/api/simulate", headers=AUTH, content=chunks())
    assert r.status_code == 413


def test_a_body_under_the_limit_is_read(client):
    body = b" " * (2 * 1024 * 1024 - 20) + b"[1]"
    r = client.post("/api/path/preview", headers=AUTH, content=body)
    assert r.status_code == 422
    assert r.json()["detail"].startswith("<request>: (top level): must be an object")


# ---------------------------------------------------------------------------- about
def test_schema_default_and_laws(client):
    assert client.get("/api/scenario/schema", headers=AUTH).json() == \
        Scenario.model_json_schema()
    default = client.get("/api/scenario/default", headers=AUTH).json()["scenario"]
    assert set(default) == set(Scenario.model_fields)
    assert parse_scenario(default) == parse_scenario(DEMO_SCENARIO)
    laws = client.get("/api/laws", headers=AUTH).json()
    assert laws["laws"] == list(LAWS)
    assert laws["plants"] == list(PLANTS)
    assert set(laws["law_summaries"]) == set(LAWS)


# ---------------------------------------------------------------------------- simulate
BAD_SCENARIOS = [
    ({"path": LINE, "guidance": {"k1": -1}}, "guidance.k1: Input should be greater than or "
                                             "equal to 0 (got -1)"),
    ({"path": LINE, "guidance": {"k9": 1}}, "guidance.k9: unknown key"),
    ({"path": LINE, "guidance": {"psi_a_deg": 120}}, "guidance.psi_a_deg:"),
    ({"guidance": {"k1": 0.2}}, "path: missing required key"),
    ({"path": {"kind": "line", "points": [[0, 0], [0, 0]]}}, "path: needs at least 2 distinct"),
    ({"path": LINE, "speed": {"u_min": 1.2}}, "speed:"),
    ({"path": LINE, "simulation": {"dt": 0.3}}, "guidance.rate_hz"),
]


@pytest.mark.parametrize(("doc", "message"), BAD_SCENARIOS)
def test_bad_scenarios_get_422_with_the_cli_message(client, tmp_path, doc, message):
    before = client.get("/api/runs", headers=AUTH).json()
    r = client.post("/api/simulate", headers=AUTH, json=doc)
    assert r.status_code == 422
    detail = r.json()["detail"]
    assert message in detail and "\n" not in detail
    file, out, result = cli_simulate(tmp_path, doc)
    assert result.exit_code == 2
    cli_line = result.stderr.strip()
    assert cli_line == f"error: {file}: " + detail.removeprefix("<scenario>: ")
    assert not out.exists()
    assert client.get("/api/runs", headers=AUTH).json() == before  # nothing changed


@pytest.mark.parametrize(("body", "detail"), [
    (b"[1, 2]", "<scenario>: (top level): a scenario is an object of its tables"),
    (b"{", "<scenario>: (top level): invalid JSON (line 1: "),
    (b'{"path": {"kind": "line", "points": [[0, 0], [NaN, 1]]}}',
     "<scenario>: (top level): invalid JSON (NaN is not a JSON number)"),
    (b"\xff\xfe", "<scenario>: (top level): the body is not UTF-8 text"),
    (json.dumps({"path": {"kind": "file", "file": "/etc/passwd"}}).encode(),
     "<scenario>: path.kind: 'file' is not accepted over the web"),
])
def test_bodies_that_are_no_scenario_get_422(client, body, detail):
    r = client.post("/api/simulate", headers=AUTH, content=body)
    assert r.status_code == 422
    assert r.json()["detail"].startswith(detail)


def test_simulate_gives_the_metrics_and_files_of_usvgnc_simulate(client, tmp_path):
    r = client.post("/api/simulate?every=1", headers=AUTH, json=SMALL)
    assert r.status_code == 200
    body = r.json()
    run = usvgnc.simulate(SMALL)
    assert body["metrics"] == finite(run.metrics)
    assert body["rows"] == len(run.trajectory) == 601 and body["every"] == 1
    assert list(body["trajectory"]) == list(run.trajectory.columns)
    for name in ("t", "x", "y", "psi", "y1", "u_ref", "r_ref"):
        np.testing.assert_array_equal(body["trajectory"][name], run.trajectory[name])
    assert body["columns"] == {name: {"unit": COLUMN_INFO[name][0],
                                      "description": COLUMN_INFO[name][1]}
                               for name in run.trajectory.columns}
    assert body["path"]["length_m"] == pytest.approx(400.0)
    assert body["origin"] is None

    _file, out, result = cli_simulate(tmp_path, SMALL)
    assert result.exit_code == 0, result.output
    assert body["metrics"] == finite(json.loads((out / "metrics.json").read_text()))
    run_id = body["run_id"]
    metrics = client.get(f"/api/runs/{run_id}/metrics.json", headers=AUTH)
    assert metrics.content == (out / "metrics.json").read_bytes()
    assert "attachment" in metrics.headers["content-disposition"]
    trajectory = client.get(f"/api/runs/{run_id}/trajectory.csv", headers=AUTH)
    assert trajectory.headers["content-type"].startswith("text/csv")
    assert trajectory.content == (out / "trajectory.csv").read_bytes()


def test_every_thins_the_trajectory_not_the_metrics(client):
    full = client.post("/api/simulate", headers=AUTH, json=SMALL).json()
    thin = client.post("/api/simulate?every=25", headers=AUTH, json=SMALL).json()
    assert full["every"] == 1  # 601 rows: no thinning by default
    assert thin["every"] == 25
    assert thin["trajectory"]["t"] == full["trajectory"]["t"][::25]
    assert len(thin["trajectory"]["t"]) == math.ceil(601 / 25)
    assert thin["metrics"] == full["metrics"]


def test_long_runs_are_refused_and_large_ones_thinned(client):
    doc = {**SMALL, "simulation": {"duration": 30_000.0, "dt": 0.1}}
    r = client.post("/api/simulate", headers=AUTH, json=doc)
    assert r.status_code == 422
    assert r.json()["detail"] == (
        "<scenario>: simulation.duration: 30000 s at dt = 0.1 s is 300000 steps; the web "
        "server runs at most 200000 (shorten the run or use usvgnc simulate)")
    doc = {**SMALL, "simulation": {"duration": 6000.0, "dt": 0.1}}
    r = client.post("/api/simulate?every=1", headers=AUTH, json=doc)
    assert r.status_code == 422
    assert "every: 1 returns 60001 of the 60001 rows; at most 50000: use every >= 2" in \
        r.json()["detail"]
    body = client.post("/api/simulate", headers=AUTH, json=doc).json()
    assert body["every"] == 7 and len(body["trajectory"]["t"]) == math.ceil(60001 / 7)


def test_query_parameters_are_checked(client):
    r = client.post("/api/simulate?every=0", headers=AUTH, json=SMALL)
    assert r.status_code == 422
    assert r.json() == {"detail": "<request>: every: Input should be greater than or equal "
                                  "to 1 (got '0')"}
    r = client.post("/api/simulate?every=many", headers=AUTH, json=SMALL)
    assert r.status_code == 422 and r.json()["detail"].startswith("<request>: every: ")


def test_a_geodetic_scenario_returns_latitude_and_longitude(client):
    doc = {**SMALL, "geo": {"origin": ORIGIN}}
    body = client.post("/api/simulate", headers=AUTH, json=doc).json()
    assert body["origin"] == ORIGIN
    assert body["trajectory"]["lat_deg"][0] == pytest.approx(ORIGIN[0], abs=1e-3)
    assert body["columns"]["lat_deg"]["unit"] == "deg"


def test_simulations_run_off_the_event_loop(monkeypatch):
    release = threading.Event()
    real_prepare = web_server.prepare

    def slow_prepare(data):
        assert release.wait(20), "the health check never came through"
        return real_prepare(data)

    monkeypatch.setattr(web_server, "prepare", slow_prepare)
    with TestClient(create_app(TOKEN)) as c:
        result = {}
        worker = threading.Thread(target=lambda: result.update(
            r=c.post("/api/simulate", headers=AUTH, json=SMALL)))
        worker.start()
        time.sleep(0.2)  # the simulation is under way, waiting on `release`
        t0 = time.monotonic()
        assert c.get("/api/health").status_code == 200
        answered_in_s = time.monotonic() - t0
        release.set()
        worker.join(30)
    assert answered_in_s < 5.0
    assert result["r"].status_code == 200


def test_runs_are_listed_newest_first_and_unknown_ones_are_404():
    with TestClient(create_app(TOKEN)) as c:
        ids = [c.post("/api/simulate", headers=AUTH, json=SMALL).json()["run_id"]
               for _ in range(2)]
        runs = c.get("/api/runs", headers=AUTH).json()["runs"]
        assert [r["run_id"] for r in runs] == ids[::-1]
        assert runs[0]["law"] == "lapierre" and runs[0]["rows"] == 601
        assert runs[0]["created"].endswith("+00:00")
        r = c.get("/api/runs/nope/metrics.json", headers=AUTH)
        assert r.status_code == 404
        assert r.json()["detail"].startswith("run 'nope': no such run")


def test_the_run_store_keeps_the_last_runs_within_its_row_budget():
    run = usvgnc.simulate(SMALL)  # 601 rows
    store = RunStore(max_runs=3, max_rows=1500)
    ids = [store.add(run).run_id for _ in range(4)]
    assert [r.run_id for r in store.newest_first()] == ids[:1:-1]  # the row budget: 2 runs
    store = RunStore(max_runs=2, max_rows=10**6)
    ids = [store.add(run).run_id for _ in range(3)]
    assert [r.run_id for r in store.newest_first()] == ids[:0:-1]
    assert store.get(ids[0]) is None
    store = RunStore(max_runs=2, max_rows=10)
    only = store.add(run)
    assert store.newest_first() == [only]  # the newest run always stays


# ---------------------------------------------------------------------------- paths
def test_preview_gives_the_built_paths_samples(client):
    table = {"kind": "polyline", "points": CORNERS, "turn_radius": 15.0}
    body = client.post("/api/path/preview", headers=AUTH, json={"path": table}).json()
    built = polyline(CORNERS, 15.0)
    assert body["n_samples"] == built.n_samples <= 2000
    np.testing.assert_array_equal(body["x"], built.arrays.x)
    np.testing.assert_array_equal(body["curvature"], built.arrays.c)
    assert body["length_m"] == pytest.approx(built.length)
    assert body["closed"] is False
    assert max(abs(v) for v in body["curvature"]) == pytest.approx(1 / 15.0)
    assert all(-math.pi < v <= math.pi for v in body["psi_f"])


def test_preview_of_a_long_path_is_thinned_to_2000_samples(client):
    square = [[0, 0], [500, 0], [500, 500], [0, 500], [0, 0]]
    table = {"kind": "polyline", "points": square, "turn_radius": 20.0}
    body = client.post("/api/path/preview", headers=AUTH, json={"path": table}).json()
    built = build_path(parse_scenario({"path": table}).path)
    assert body["n_samples"] == built.n_samples > 2000
    assert len(body["s"]) == 2000
    assert body["s"][0] == 0.0 and body["s"][-1] == pytest.approx(built.length)
    assert body["closed"] is True
    assert np.all(np.diff(body["s"]) > 0)


@pytest.mark.parametrize(("body", "detail"), [
    ({"path": {"kind": "line", "points": [[0, 0]]}},
     "<request>: path.points.1: missing required key"),
    ({"path": {"kind": "spiral"}}, "<request>: path: "),
    ({"path": LINE, "colour": "red"}, "<request>: colour: unknown key"),
    ({"origin": ORIGIN}, "<request>: path: missing required key"),
    ({"path": LINE, "origin": [95, 0]}, "<request>: origin: must be null or [lat_deg, lon_deg]"),
    ({"path": {"kind": "file", "file": "/etc/passwd"}}, "<request>: path.kind: 'file' is not "),
    ({"path": {"kind": "polyline", "points": CORNERS, "turn_radius": 500}},
     "<request>: path: turn_radius 500 m is too large at corner"),
    # points within the 100 km of a local frame, but a path longer than the server builds
    ({"path": {"kind": "polyline", "points": [[0, 0], [90_000, 0], [0, 100]]}},
     "<request>: path: about 180000 m long; the web server builds paths up to 100000 m"),
    # the scenario's own ranges come first (the same lines as the command line's)
    ({"path": {"kind": "arc", "center": [0, 0], "radius": 1000, "sweep_deg": 36000}},
     "<request>: path.sweep_deg: Input should be less than or equal to 3600 (got 36000)"),
    ({"path": {"kind": "points", "points": [[0, 0], [1e300, 0]]}},
     "<request>: path.points.1.0: Input should be less than or equal to 100000 (got 1e+300)"),
    ({"path": {"kind": "bell", "origin": [0, 2e7]}},
     "<request>: path.origin.1: Input should be less than or equal to 100000 (got "
     "20000000.0)"),
])
def test_bad_paths_get_422_with_one_line(client, body, detail):
    for route in ("/api/path/preview", "/api/path/export?format=csv"):
        r = client.post(route, headers=AUTH, json=body)
        assert r.status_code == 422, route
        assert r.json()["detail"].startswith(detail), r.json()
        assert "\n" not in r.json()["detail"]


def import_file(client, name, content, origin=None, **fields):
    data = {k: str(v) for k, v in fields.items()}
    if origin is not None:
        data |= {"origin_lat_deg": repr(origin[0]), "origin_lon_deg": repr(origin[1])}
    return client.post("/api/path/import", headers=AUTH, files={"file": (name, content)},
                       data=data)


@pytest.mark.parametrize("fmt", list(EXPORT_FORMATS))
@pytest.mark.parametrize("kind", ["polyline", "points"])
def test_exported_files_import_back_to_the_same_points(client, tmp_path, fmt, kind):
    table = {"kind": kind, "points": CORNERS} | ({"turn_radius": 12.0} if kind == "polyline"
                                                 else {})
    origin = None if fmt == "csv" else ORIGIN
    r = client.post(f"/api/path/export?format={fmt}", headers=AUTH,
                    json={"path": table, "origin": origin})
    assert r.status_code == 200, r.json()
    name = "path" + EXPORT_FORMATS[fmt]
    assert r.headers["content-disposition"] == f'attachment; filename="{name}"'
    back = import_file(client, name, r.content, origin, turn_radius_m=12.0)
    assert back.status_code == 200, back.json()
    body = back.json()
    waypoint_file = fmt in ("plan", "waypoints") or (fmt == "gpx" and kind == "polyline")
    assert body["path"]["kind"] == ("polyline" if waypoint_file else "points")
    np.testing.assert_allclose(body["path"]["points"], CORNERS, rtol=0,
                               atol=1e-6 if origin is None else 1e-3)
    assert body["origin"] == origin
    # the table answered builds the path the reader reads from the file
    file = tmp_path / name
    file.write_bytes(r.content)
    read = load_path_file(file, origin, turn_radius_m=12.0)
    built = build_path(parse_scenario({"path": body["path"]}).path)
    np.testing.assert_allclose(built.arrays.x, read.arrays.x, atol=1e-9)
    np.testing.assert_allclose(body["preview"]["y"], read.arrays.y, atol=1e-9)


def test_import_takes_the_first_point_as_origin_and_as_waypoints_overrides(client):
    text = "lat,lon\n44.4,8.9\n44.401,8.9\n44.401,8.902\n"
    body = import_file(client, "track.csv", text.encode()).json()
    assert body["origin"] == [44.4, 8.9]
    assert body["path"]["points"][0] == [0.0, 0.0]
    assert body["path"]["kind"] == "points"
    body = import_file(client, "track.csv", text.encode(), as_waypoints="true",
                       turn_radius_m=20.0).json()
    assert body["path"] == {"kind": "polyline", "points": body["path"]["points"],
                            "turn_radius": 20.0}


@pytest.mark.parametrize(("name", "content", "fields", "detail"), [
    ("mission.plan", b"{}", {}, "mission.plan: not a QGroundControl plan"),
    ("route.kml", b"<kml/>", {}, "route.kml: unknown path file type '.kml'"),
    ("../../etc/evil.csv", b"a,b\n1,2\n", {}, "evil.csv: header must name columns"),
    ("p.csv", b"x,y\n0,0\n", {}, "p.csv: needs at least 2 points, found 1"),
    ("p.gpx", b"\xff\xfe", {}, "p.gpx: not a UTF-8 text file"),
    ("far.gpx", b'<gpx><rte><rtept lat="44" lon="8"/><rtept lat="49" lon="8"/></rte></gpx>', {},
     "far.gpx: point 1 lies at x = 555100 m"),
    ("p.csv", b"x,y\n0,0\n1,0\n", {"origin_lat_deg": 44.0}, "<request>: origin_lon_deg: give both"),
    ("p.csv", b"x,y\n0,0\n1,0\n", {"turn_radius_m": -1}, "<request>: turn_radius_m: "),
    ("p.csv", b"x,y\n0,0\n1,0\n", {"origin_lat_deg": 91, "origin_lon_deg": 0},
     "<request>: origin_lat_deg: "),
])
def test_bad_imports_get_422_with_one_line(client, name, content, fields, detail):
    r = import_file(client, name, content, **fields)
    assert r.status_code == 422
    assert r.json()["detail"].startswith(detail), r.json()
    assert "\n" not in r.json()["detail"]


def test_an_import_without_a_file_is_422(client):
    r = client.post("/api/path/import", headers=AUTH, data={"turn_radius_m": "5"})
    assert r.status_code == 422
    assert r.json() == {"detail": "<request>: file: missing required field"}


@pytest.mark.parametrize("fmt", ["geojson", "gpx", "plan", "waypoints"])
def test_geodetic_exports_need_an_origin(client, fmt):
    r = client.post(f"/api/path/export?format={fmt}", headers=AUTH, json={"path": LINE})
    assert r.status_code == 422
    assert r.json()["detail"] == (f"<request>: origin: format {fmt!r} holds latitude and "
                                  "longitude: give the origin [lat_deg, lon_deg] of the "
                                  "local frame")


def test_export_formats_and_sampled_kinds(client):
    r = client.post("/api/path/export?format=csv", headers=AUTH, json={"path": LINE})
    assert r.text == "x,y\n0.0,0.0\n400.0,0.0\n"
    r = client.post("/api/path/export?format=csv", headers=AUTH,
                    json={"path": LINE, "origin": ORIGIN})
    assert r.text.startswith("lat,lon\n44.4000000000,8.9000000000\n")
    bell = {"kind": "bell", "variant": "paper"}
    r = client.post("/api/path/export?format=gpx", headers=AUTH,
                    json={"path": bell, "origin": ORIGIN})
    assert r.status_code == 200 and "<trkpt" in r.text and "<rtept" not in r.text
    r = client.post("/api/path/export?format=plan", headers=AUTH,
                    json={"path": bell, "origin": ORIGIN})
    assert r.status_code == 422
    assert "a 'bell' path has no waypoints to write in a 'plan' file" in r.json()["detail"]
    r = client.post("/api/path/export?format=kml", headers=AUTH, json={"path": LINE})
    assert r.status_code == 422 and r.json()["detail"].startswith("<request>: format: ")


# ---------------------------------------------------------------------------- usvgnc serve
@pytest.mark.parametrize("host", ["127.0.0.1", "localhost", "::1", "[::1]", "127.0.0.2"])
def test_loopback_addresses_bind_without_a_warning(host):
    assert is_loopback(host)
    assert exposure_warning(host, 8000) is None


@pytest.mark.parametrize("host", ["0.0.0.0", "::", "192.168.1.20", "boat-laptop.local"])
def test_other_addresses_warn_of_the_exposure(host):
    assert not is_loopback(host)
    warning = exposure_warning(host, 8080)
    assert warning.startswith(f"warning: serving on {host}")
    assert "port 8080" in warning and "\n" not in warning
    assert "anyone who can reach it and has the token can command a connected vehicle" in \
        warning


def test_page_url_and_tokens():
    assert page_url("127.0.0.1", 8000, "T" * 16) == f"http://127.0.0.1:8000/?token={'T' * 16}"
    assert page_url("::1", 8001, "abc").startswith("http://[::1]:8001/")
    assert token_problem("A-b_c.d~e0123456789") is None
    for bad in ("short", "has space in the token", "semi;colon;0123456789"):
        assert token_problem(bad).startswith("must be at least 16 characters among")


def serve_command(monkeypatch, *args):
    import uvicorn

    calls = []
    monkeypatch.setattr(uvicorn, "run", lambda app, **kw: calls.append((app, kw)))
    result = CliRunner().invoke(cli_app, ["serve", *args])
    return result, calls


def test_serve_binds_127_0_0_1_by_default_and_prints_the_url(monkeypatch):
    result, calls = serve_command(monkeypatch, "--port", "8765")
    assert result.exit_code == 0, result.output
    (app, kw), = calls
    assert kw["host"] == "127.0.0.1" and kw["port"] == 8765
    url = re.search(r"http://127\.0\.0\.1:8765/\?token=([A-Za-z0-9_-]+)", result.stdout)
    assert url and len(url.group(1)) >= 16
    assert result.stderr == ""
    with TestClient(app) as c:  # the app served takes the token printed
        assert c.get(f"/api/laws?token={url.group(1)}").status_code == 200
        assert c.get("/api/laws?token=something-else-entirely").status_code == 401


def test_serve_on_all_interfaces_warns_on_stderr(monkeypatch):
    token = "operator-token-2024-abc"
    result, calls = serve_command(monkeypatch, "--host", "0.0.0.0", "--port", "8766",
                                  "--token", token)
    assert result.exit_code == 0, result.output
    assert calls[0][1]["host"] == "0.0.0.0"
    lines = result.stderr.strip().splitlines()
    assert len(lines) == 1 and lines[0] == exposure_warning("0.0.0.0", 8766)
    assert f"?token={token}" in result.stdout


def test_serve_refuses_a_weak_token(monkeypatch):
    result, calls = serve_command(monkeypatch, "--token", "1234")
    assert result.exit_code == 2 and not calls
    assert result.stderr.strip() == ("error: --token: must be at least 16 characters among "
                                     "A-Z a-z 0-9 . _ ~ - (got 4 characters)")


def test_serve_says_so_when_the_port_is_taken(monkeypatch):
    with socket.socket() as taken:
        taken.bind(("127.0.0.1", 0))
        taken.listen()
        port = taken.getsockname()[1]
        result, calls = serve_command(monkeypatch, "--port", str(port))
    assert result.exit_code == 2 and not calls
    assert result.stderr.strip().startswith(f"error: --port {port}: cannot listen on "
                                            f"127.0.0.1:{port} (")
