"""The web GUI's server (SPEC 3.6): the HTTP API, the live relay and the page.

:func:`create_app` builds the FastAPI application that ``usvgnc serve`` runs with uvicorn.
Every ``/api/*`` and ``/ws/*`` route but ``GET /api/health`` needs the session token
(:mod:`usvgnc.web.security`); bodies over 2 MB get 413; bad input gets 422 with
``{"detail": "<one line>"}``, the command line's message (a scenario is named
``<scenario>`` as in :func:`usvgnc.simulate`, other bodies ``<request>``). Simulations run
in worker threads (two at a time) so the server keeps answering, and are bounded:
at most :data:`MAX_STEPS` steps a run. Nothing the API does reads or writes the server's
files, except the upload's temporary copy.

Routes (JSON; SI units, local NED, points ``[x_north_m, y_east_m]``):

- ``GET /api/health``, ``GET /api/scenario/schema``, ``GET /api/scenario/default``,
  ``GET /api/laws``
- ``POST /api/path/preview``, ``POST /api/path/import`` (multipart),
  ``POST /api/path/export?format=...``
- ``POST /api/simulate[?every=N]``, ``GET /api/runs``, ``GET /api/runs/{id}/trajectory.csv``,
  ``GET /api/runs/{id}/metrics.json``
- ``GET /api/live``, ``POST /api/live/stop``, ``POST /api/live/path``, ``WS /ws/runtime``,
  ``WS /ws/live`` (:mod:`usvgnc.web.live`)
- ``GET /`` the page, ``/static/...`` its files, ``GET /openapi.json``
"""

from __future__ import annotations

import json
import logging
import math
from pathlib import Path as FsPath
from typing import Annotated, Any, Literal

import anyio
from fastapi import FastAPI, File, Form, Query, Request, UploadFile, WebSocket
from fastapi.exceptions import RequestValidationError
from fastapi.openapi.utils import get_openapi
from fastapi.responses import FileResponse, JSONResponse, Response
from fastapi.staticfiles import StaticFiles
from pydantic import TypeAdapter

from usvgnc import __version__
from usvgnc.api import DEMO_SCENARIO, DEMO_SOURCE, Run, prepare
from usvgnc.errors import ConfigError, USVError
from usvgnc.guidance import LAWS
from usvgnc.sim.scenario import PathSection, Scenario, parse_scenario
from usvgnc.sim.simulate import n_rows
from usvgnc.vehicles import PLANTS
from usvgnc.web.jsonsafe import column_list, finite_or_none
from usvgnc.web.live import LiveRelay, NoRuntimeError
from usvgnc.web.path_tables import (
    REQUEST_SOURCE,
    check_origin,
    check_web_path,
    export_path,
    import_upload,
    parse_path_request,
    preview,
)
from usvgnc.web.runs import RunStore
from usvgnc.web.security import MAX_BODY_BYTES, BodyLimit, SecurityHeaders, TokenGuard

__all__ = ["MAX_RETURNED_ROWS", "MAX_STEPS", "SCENARIO_SOURCE", "STATIC_DIR",
           "TARGET_RETURNED_ROWS", "create_app"]

SCENARIO_SOURCE = "<scenario>"
"""The name of a scenario body in messages (as :func:`usvgnc.simulate` names a dict)."""
MAX_STEPS = 200_000
"""Most steps (``duration / dt``) of a run the server simulates; longer runs are for the
command line."""
TARGET_RETURNED_ROWS = 10_000
"""Without ``every``, the trajectory returned is thinned to about this many rows."""
MAX_RETURNED_ROWS = 50_000
"""Most trajectory rows one response returns (``every`` must thin to this)."""
STATIC_DIR = FsPath(__file__).parent / "static"
"""The page's files (``index.html``, scripts, styles)."""

_SIMULATIONS_AT_ONCE = 2
_log = logging.getLogger("usvgnc.web")
_LOCATIONS = ("query", "body", "path", "header", "cookie")


# ---------------------------------------------------------------------------- helpers
def _reject_constant(name: str):
    raise ValueError(f"{name} is not a JSON number")


def _json_body(raw: bytes, source: str) -> Any:
    """The decoded body; :class:`ConfigError` for anything that is not strict JSON."""
    try:
        return json.loads(raw.decode("utf-8"), parse_constant=_reject_constant)
    except UnicodeDecodeError:
        raise ConfigError(f"{source}: (top level): the body is not UTF-8 text") from None
    except json.JSONDecodeError as exc:
        raise ConfigError(f"{source}: (top level): invalid JSON (line {exc.lineno}: "
                          f"{exc.msg})") from None
    except ValueError as exc:
        raise ConfigError(f"{source}: (top level): invalid JSON ({exc})") from None


def _json_response(payload: Any, status_code: int = 200) -> Response:
    return Response(json.dumps(payload, allow_nan=False, separators=(",", ":")),
                    status_code=status_code, media_type="application/json")


def _attachment(content: bytes | str, media_type: str, filename: str) -> Response:
    return Response(content, media_type=media_type,
                    headers={"Content-Disposition": f'attachment; filename="{filename}"'})


def _validation_line(exc: RequestValidationError) -> str:
    """The first problem of a request FastAPI refused, as one ``<request>: key: problem``
    line."""
    errors = exc.errors()
    if not errors:
        return f"{REQUEST_SOURCE}: (top level): invalid request"
    err = errors[0]
    loc = [str(p) for p in err.get("loc", ())]
    if loc and loc[0] in _LOCATIONS:
        loc = loc[1:]
    msg = err.get("msg", "invalid value")
    if err.get("type") == "missing":
        msg = "missing required field"
    elif isinstance(err.get("input"), str | int | float | bool):
        msg = f"{msg} (got {err['input']!r})"
    return f"{REQUEST_SOURCE}: {'.'.join(loc) or '(top level)'}: {msg}"


def _body_schema(description: str, properties: dict, example: dict,
                 required=("path",)) -> dict:
    return {"requestBody": {"required": True, "content": {"application/json": {
        "schema": {"type": "object", "description": description, "properties": properties,
                   "required": list(required)},
        "example": example}}}}


_ORIGIN_SCHEMA = {"anyOf": [{"type": "null"}, {
    "type": "array", "items": {"type": "number"}, "minItems": 2, "maxItems": 2,
    "description": "[lat_deg, lon_deg] of the local NED origin (WGS84)"}]}
_PATH_SCHEMA = {"type": "object", "description": "a [path] table of a scenario (see "
                "GET /api/scenario/schema, property path)"}
_PATH_BODY = _body_schema(
    "a [path] table and the geodetic origin of its frame",
    {"path": _PATH_SCHEMA, "origin": _ORIGIN_SCHEMA},
    {"path": {"kind": "polyline", "points": [[0, 0], [100, 0], [100, 80]], "turn_radius": 10},
     "origin": [44.4, 8.93]})
_SCENARIO_BODY = _body_schema(
    "a scenario: the tables of a scenario file as JSON, TOML keys (GET "
    "/api/scenario/schema)", {"path": _PATH_SCHEMA},
    {"path": {"kind": "line", "points": [[0, 0], [400, 0]]},
     "initial": {"x": 0, "y": -30, "psi_deg": 90}, "simulation": {"duration": 60}})


# ---------------------------------------------------------------------------- simulate
def _simulate(data: Any, every: int | None) -> tuple[Run, dict[str, Any]]:
    """Validate, bound and run a scenario (in a worker thread); the run and the
    response."""
    if not isinstance(data, dict):
        raise ConfigError(f"{SCENARIO_SOURCE}: (top level): a scenario is an object of its "
                          "tables")
    sc = parse_scenario(data, SCENARIO_SOURCE)
    check_web_path(sc.path, SCENARIO_SOURCE)
    rows = n_rows(sc)
    steps = rows - 1
    if steps > MAX_STEPS:
        raise ConfigError(
            f"{SCENARIO_SOURCE}: simulation.duration: {sc.simulation.duration:g} s at dt = "
            f"{sc.simulation.dt:g} s is {steps} steps; the web server runs at most "
            f"{MAX_STEPS} (shorten the run or use usvgnc simulate)")
    if every is None:
        every = max(1, math.ceil(rows / TARGET_RETURNED_ROWS))
    elif math.ceil(rows / every) > MAX_RETURNED_ROWS:
        raise ConfigError(
            f"{REQUEST_SOURCE}: every: {every} returns {math.ceil(rows / every)} of the "
            f"{rows} rows; at most {MAX_RETURNED_ROWS}: use every >= "
            f"{math.ceil(rows / MAX_RETURNED_ROWS)}")
    run = prepare(data).run()
    thinned = run.trajectory.iloc[::every]
    response = {
        "metrics": finite_or_none(run.metrics),
        "trajectory": {name: column_list(thinned[name].to_numpy()) for name in thinned.columns},
        "columns": run.columns,
        "path": preview(run.path),
        "every": every,
        "rows": rows,
        "origin": None if run.origin is None else list(run.origin),
    }
    return run, response


# ---------------------------------------------------------------------------- the app
def create_app(token: str, *, supervisor: LiveRelay | None = None,
               runs: RunStore | None = None, static_dir: FsPath | None = None,
               max_body_bytes: int = MAX_BODY_BYTES) -> FastAPI:
    """The web GUI's application.

    Parameters
    ----------
    token : str
        The session token every protected route needs.
    supervisor : LiveRelay, optional
        The live relay between a ``usvgnc run`` and the pages (default: a new one).
    runs : RunStore, optional
        Where simulated runs are kept (default: a new store of the last 20).
    static_dir : pathlib.Path, optional
        The page's files (default :data:`STATIC_DIR`).
    max_body_bytes : int
        Largest request body (bytes); larger ones get 413.

    Returns
    -------
    fastapi.FastAPI
    """
    if not isinstance(token, str) or not token:
        raise ValueError("the session token must be a non-empty string")
    relay = supervisor if supervisor is not None else LiveRelay()
    store = runs if runs is not None else RunStore()
    static = FsPath(static_dir) if static_dir is not None else STATIC_DIR
    limiter = anyio.CapacityLimiter(_SIMULATIONS_AT_ONCE)

    app = FastAPI(title="usvgnc", version=__version__, docs_url=None, redoc_url=None,
                  openapi_url="/openapi.json",
                  description="Path following for unmanned surface vehicles: simulate, "
                              "import and export paths, supervise a live run. Every /api "
                              "and /ws route but /api/health needs the session token.")
    app.state.relay = relay
    app.state.runs = store
    app.add_middleware(BodyLimit, max_bytes=max_body_bytes)
    app.add_middleware(TokenGuard, token=token)
    app.add_middleware(SecurityHeaders)

    async def in_thread(func, *args):
        return await anyio.to_thread.run_sync(func, *args, limiter=limiter)

    # ------------------------------------------------------------------ errors
    @app.exception_handler(USVError)
    async def _bad_input(request: Request, exc: USVError):
        return JSONResponse({"detail": str(exc)}, status_code=422)

    @app.exception_handler(RequestValidationError)
    async def _bad_request(request: Request, exc: RequestValidationError):
        return JSONResponse({"detail": _validation_line(exc)}, status_code=422)

    @app.exception_handler(Exception)
    async def _internal(request: Request, exc: Exception):
        _log.exception("internal error on %s %s", request.method, request.url.path)
        return JSONResponse({"detail": f"internal error ({type(exc).__name__}); see the "
                                       "server's log"}, status_code=500)

    # ------------------------------------------------------------------ about
    @app.get("/api/health", summary="Liveness and version (no token needed)")
    async def health() -> dict[str, str]:
        return {"status": "ok", "version": __version__}

    @app.get("/api/scenario/schema", summary="JSON schema of scenarios")
    async def scenario_schema() -> dict[str, Any]:
        return Scenario.model_json_schema()

    default = parse_scenario(DEMO_SCENARIO, DEMO_SOURCE).model_dump(mode="json")

    @app.get("/api/scenario/default",
             summary="A complete scenario, every key (the built-in demo)")
    async def scenario_default() -> dict[str, Any]:
        return {"scenario": default}

    @app.get("/api/laws", summary="Guidance laws and plants")
    async def laws() -> dict[str, Any]:
        return {"laws": list(LAWS), "plants": list(PLANTS),
                "law_summaries": {name: spec.summary for name, spec in LAWS.items()},
                "plant_summaries": {name: spec.summary for name, spec in PLANTS.items()}}

    # ------------------------------------------------------------------ paths
    @app.post("/api/path/preview", summary="Sample a [path] table",
              openapi_extra=_PATH_BODY)
    async def path_preview(request: Request) -> Response:
        body = _json_body(await request.body(), REQUEST_SOURCE)
        result = await in_thread(lambda: preview(parse_path_request(body).path))
        return _json_response(result)

    @app.post("/api/path/import", summary="Read a path file (multipart upload)")
    async def path_import(
        file: Annotated[UploadFile, File(description=".csv .geojson .json .gpx .plan "
                                                     ".waypoints .txt")],
        origin_lat_deg: Annotated[float | None, Form(ge=-90, le=90)] = None,
        origin_lon_deg: Annotated[float | None, Form(ge=-180, le=180)] = None,
        turn_radius_m: Annotated[float, Form(gt=0, le=10_000, allow_inf_nan=False)] = 10.0,
        as_waypoints: Annotated[bool | None, Form()] = None,
    ) -> Response:
        if (origin_lat_deg is None) != (origin_lon_deg is None):
            missing = "origin_lon_deg" if origin_lon_deg is None else "origin_lat_deg"
            raise ConfigError(f"{REQUEST_SOURCE}: {missing}: give both origin_lat_deg and "
                              "origin_lon_deg, or neither")
        origin = None if origin_lat_deg is None else check_origin(
            [origin_lat_deg, origin_lon_deg], REQUEST_SOURCE, "origin_lat_deg, origin_lon_deg")
        content = await file.read()
        result = await in_thread(lambda: import_upload(
            file.filename, content, origin, turn_radius_m=turn_radius_m,
            as_waypoints=as_waypoints))
        return _json_response(result)

    @app.post("/api/path/export", summary="A [path] table as a file",
              openapi_extra=_PATH_BODY, response_class=Response)
    async def path_export(
        request: Request,
        fmt: Annotated[Literal["csv", "geojson", "gpx", "plan", "waypoints"],
                       Query(alias="format")],
    ) -> Response:
        body = _json_body(await request.body(), REQUEST_SOURCE)
        text, media_type, filename = await in_thread(
            lambda: export_path(parse_path_request(body), fmt))
        return _attachment(text, media_type, filename)

    # ------------------------------------------------------------------ runs
    @app.post("/api/simulate", summary="Simulate a scenario", openapi_extra=_SCENARIO_BODY)
    async def simulate(
        request: Request,
        every: Annotated[int | None, Query(ge=1, le=1_000_000,
                                           description="keep every N-th row")] = None,
    ) -> Response:
        data = _json_body(await request.body(), SCENARIO_SOURCE)

        def work() -> str:  # in a worker thread, the rendering of the JSON too
            run, response = _simulate(data, every)
            stored = store.add(run)
            return json.dumps({"run_id": stored.run_id, **response}, allow_nan=False,
                              separators=(",", ":"))

        return Response(await in_thread(work), media_type="application/json")

    @app.get("/api/runs", summary="The last runs, newest first")
    async def list_runs() -> dict[str, Any]:
        return {"runs": [r.summary() for r in store.newest_first()]}

    def stored_run(run_id: str):
        stored = store.get(run_id)
        if stored is None:
            return None, JSONResponse({"detail": f"run {run_id!r}: no such run (the server "
                                                 f"keeps the last {store.max_runs})"},
                                      status_code=404)
        return stored, None

    @app.get("/api/runs/{run_id}/trajectory.csv", summary="trajectory.csv of a run",
             response_class=Response)
    async def run_trajectory(run_id: str) -> Response:
        stored, missing = stored_run(run_id)
        if missing is not None:
            return missing
        content = await in_thread(stored.trajectory_csv)
        return _attachment(content, "text/csv", f"trajectory-{stored.run_id}.csv")

    @app.get("/api/runs/{run_id}/metrics.json", summary="metrics.json of a run",
             response_class=Response)
    async def run_metrics(run_id: str) -> Response:
        stored, missing = stored_run(run_id)
        if missing is not None:
            return missing
        return _attachment(stored.metrics_json(), "application/json",
                           f"metrics-{stored.run_id}.json")

    # ------------------------------------------------------------------ live
    @app.get("/api/live", summary="The live run: connected, latest message of each topic")
    async def live() -> dict[str, Any]:
        return finite_or_none(relay.snapshot())

    def not_connected(exc: NoRuntimeError) -> JSONResponse:
        return JSONResponse({"detail": str(exc)}, status_code=409)

    @app.post("/api/live/stop", summary="Stop commanding the vehicle and ask for HOLD")
    async def live_stop() -> Response:
        try:
            await relay.command({"command": "stop"})
        except NoRuntimeError as exc:
            return not_connected(exc)
        return _json_response({"sent": "stop"})

    @app.post("/api/live/path", summary="Send a new path to the live run",
              openapi_extra=_PATH_BODY)
    async def live_path(request: Request) -> Response:
        body = _json_body(await request.body(), REQUEST_SOURCE)
        req = await in_thread(parse_path_request, body)
        command = {"command": "path", "path": req.table,
                   "origin": None if req.origin is None else list(req.origin)}
        try:
            await relay.command(command)
        except NoRuntimeError as exc:
            return not_connected(exc)
        return _json_response({"sent": "path", "path": command["path"],
                               "origin": command["origin"], "preview": preview(req.path)})

    @app.websocket("/ws/runtime")
    async def ws_runtime(ws: WebSocket) -> None:
        await relay.serve_runtime(ws)

    @app.websocket("/ws/live")
    async def ws_live(ws: WebSocket) -> None:
        await relay.serve_page(ws)

    # ------------------------------------------------------------------ the page
    @app.get("/", include_in_schema=False)
    async def page() -> Response:
        index = static / "index.html"
        if not index.is_file():
            return JSONResponse({"detail": f"the web page is not installed ({index} is "
                                           "missing)"}, status_code=404)
        return FileResponse(index, media_type="text/html")

    if static.is_dir():
        app.mount("/static", StaticFiles(directory=static), name="static")

    def openapi() -> dict[str, Any]:
        if app.openapi_schema is None:
            schema = get_openapi(title=app.title, version=app.version,
                                 description=app.description, routes=app.routes)
            schema.setdefault("components", {})["securitySchemes"] = {
                "bearer": {"type": "http", "scheme": "bearer"},
                "token": {"type": "apiKey", "in": "query", "name": "token"}}
            # the [path] tables of the bodies, as the scenario schema has them
            tables = TypeAdapter(PathSection).json_schema(
                ref_template="#/components/schemas/{model}")
            schema["components"].setdefault("schemas", {}).update(tables.pop("$defs", {}))
            for path, operations in schema.get("paths", {}).items():
                for op in operations.values():
                    op["security"] = [] if path == "/api/health" else \
                        [{"bearer": []}, {"token": []}]
                    body = op.get("requestBody", {}).get("content", {}).get(
                        "application/json", {}).get("schema", {})
                    if body.get("properties", {}).get("path") == _PATH_SCHEMA and \
                            path != "/api/simulate":
                        body["properties"]["path"] = {**tables, "description":
                                                      _PATH_SCHEMA["description"]}
            app.openapi_schema = schema
        return app.openapi_schema

    app.openapi = openapi
    return app
