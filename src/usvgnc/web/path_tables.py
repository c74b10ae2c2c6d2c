"""``[path]`` tables over HTTP: validation, previews, import of uploads, export to files.

A request names a path as a ``[path]`` table of a scenario (``{"kind": "polyline",
"points": [[x, y], ...], "turn_radius": 10.0}``, local NED metres) and optionally the
geodetic ``origin = [lat_deg, lon_deg]`` of its local frame. Tables are validated as
scenario files are (:func:`usvgnc.sim.scenario.parse_scenario`, the same one-line
messages, the source named ``<request>``) and built with
:func:`usvgnc.sim.scenario.build_path`. ``kind = "file"`` is refused: it would read a file
of the server's disk; files are uploaded to ``/api/path/import`` instead, which reads them
with :func:`usvgnc.paths.io.load_path_file` and answers a table.
"""

from __future__ import annotations

import math
import re
import tempfile
from collections.abc import Mapping
from pathlib import Path as FsPath
from typing import Any

import numpy as np

from usvgnc.errors import ConfigError, PathError
from usvgnc.geo.angles import wrap_angle
from usvgnc.paths.core import Path
from usvgnc.paths.export import (
    EXPORT_FORMATS,
    GEODETIC_FORMATS,
    MEDIA_TYPES,
    WAYPOINT_FORMATS,
    write_path,
)
from usvgnc.paths.io import load_path_file
from usvgnc.sim.scenario import build_path, parse_scenario

__all__ = ["MAX_COORDINATE_M", "MAX_PATH_LENGTH_M", "MAX_PREVIEW_POINTS", "REQUEST_SOURCE",
           "PathRequest", "check_origin", "check_web_path", "export_path", "import_upload",
           "parse_path_request", "preview"]

REQUEST_SOURCE = "<request>"
"""The name of a request body in one-line messages (a file's name in the CLI's)."""
MAX_PREVIEW_POINTS = 2000
"""Most samples in a preview (the path's own samples, evenly thinned)."""
MAX_PATH_LENGTH_M = 100_000.0
"""Longest path the server builds (m): about 200,000 samples at the builders' 0.5 m."""
MAX_COORDINATE_M = 1e7
"""Farthest a path's point may lie from the local origin (m); a local plane 10,000 km
across means nothing (and larger numbers overflow)."""

_WAYPOINT_KINDS = ("line", "polyline", "spline")
_POINT_KINDS = (*_WAYPOINT_KINDS, "points")
_SAFE_NAME = re.compile(r"[^A-Za-z0-9._-]+")


class PathRequest:
    """A validated ``{"path": {...}, "origin": ...}`` body: the ``[path]`` section (a
    pydantic model), the built :class:`Path` and the origin (or None)."""

    def __init__(self, section, path: Path, origin: tuple[float, float] | None):
        self.section = section
        self.path = path
        self.origin = origin

    @property
    def table(self) -> dict[str, Any]:
        """The ``[path]`` table with every key (defaults filled in), JSON types."""
        return self.section.model_dump(mode="json")


def check_origin(value, source: str = REQUEST_SOURCE,
                 key: str = "origin") -> tuple[float, float] | None:
    """``value`` as ``(lat_deg, lon_deg)``, or None for None; :class:`ConfigError`
    unless it is two finite numbers, a latitude in [-90, 90] and a longitude in
    [-180, 180]."""
    if value is None:
        return None
    ok = (isinstance(value, list | tuple) and len(value) == 2
          and all(isinstance(v, int | float) and not isinstance(v, bool) for v in value))
    if ok:
        lat, lon = float(value[0]), float(value[1])
        ok = math.isfinite(lat) and math.isfinite(lon) and abs(lat) <= 90 and abs(lon) <= 180
    if not ok:
        raise ConfigError(f"{source}: {key}: must be null or [lat_deg, lon_deg], latitude "
                          f"within [-90, 90] and longitude within [-180, 180] "
                          f"(got {value!r})")
    return lat, lon


def _coordinates(section) -> list[tuple[str, np.ndarray]]:
    """``(key, (N, 2) array)`` of the positions a ``[path]`` section names."""
    out = []
    for key in ("points", "center", "origin"):
        value = getattr(section, key, None)
        if value is not None and section.kind != "file":
            out.append((key, np.asarray(value, dtype=float).reshape(-1, 2)))
    return out


def _length_bound_m(section) -> float:
    """About the length of the path a ``[path]`` section builds (m): the legs between its
    points (a spline is about as long), the arc's length; 0 for the fixed-size bell."""
    if section.kind == "arc":
        return section.radius * math.radians(abs(section.sweep_deg))
    points = getattr(section, "points", None)
    if points is None:
        return 0.0
    p = np.asarray(points, dtype=float)
    return float(np.sum(np.hypot(*np.diff(p, axis=0).T)))


def check_web_path(section, source: str) -> None:
    """:class:`ConfigError` for a ``[path]`` section the server does not build:
    ``kind = "file"`` (a request cannot make the server read its own files), points
    beyond :data:`MAX_COORDINATE_M` and paths longer than :data:`MAX_PATH_LENGTH_M` (their
    samples would fill the memory)."""
    if section.kind == "file":
        raise ConfigError(f"{source}: path.kind: 'file' is not accepted over the web (it "
                          "would read a file on the server); upload the file to "
                          "/api/path/import and send the path it answers")
    for key, p in _coordinates(section):
        if not np.all(np.abs(p) <= MAX_COORDINATE_M):
            raise ConfigError(f"{source}: path.{key}: coordinates must be within "
                              f"{MAX_COORDINATE_M:g} m of the local origin")
    if section.kind == "arc" and not section.radius <= MAX_COORDINATE_M:
        raise ConfigError(f"{source}: path.radius: must be at most {MAX_COORDINATE_M:g} m "
                          f"(got {section.radius:g})")
    length = _length_bound_m(section)
    if not length <= MAX_PATH_LENGTH_M:
        raise ConfigError(f"{source}: path: about {length:.6g} m long; the web server builds "
                          f"paths up to {MAX_PATH_LENGTH_M:.0f} m (use the command line for "
                          "longer ones)")


def parse_path_request(body: Any, source: str = REQUEST_SOURCE, *,
                       keys: tuple[str, ...] = ("path", "origin")) -> PathRequest:
    """Validate a ``{"path": {...}, "origin": [lat, lon] | null}`` body and build its path.

    Parameters
    ----------
    body : Any
        The decoded JSON body.
    source : str
        The body's name in messages.
    keys : tuple of str
        The keys a body may have (``path`` is required).

    Raises
    ------
    ConfigError
        One line naming the key: not an object, an unknown key, a bad table, a path
        that cannot be built, ``kind = "file"``, or a bad origin.
    """
    if not isinstance(body, Mapping):
        raise ConfigError(f"{source}: (top level): must be an object with the keys "
                          f"{', '.join(keys)}")
    for key in body:
        if key not in keys:
            raise ConfigError(f"{source}: {key}: unknown key")
    if "path" not in body:
        raise ConfigError(f"{source}: path: missing required key")
    sc = parse_scenario({"path": body["path"]}, source)
    check_web_path(sc.path, source)
    origin = check_origin(body.get("origin"), source)
    return PathRequest(sc.path, build_path(sc.path, None, source), origin)


def preview(path: Path) -> dict[str, Any]:
    """What a page draws of a path: ``{"s", "x", "y", "psi_f", "curvature"}`` lists (m, m,
    m, rad in (-pi, pi], 1/m) of at most :data:`MAX_PREVIEW_POINTS` of its samples (the
    first and last included), ``length_m``, ``closed`` and ``n_samples`` (the path's own
    count)."""
    a = path.arrays
    n = path.n_samples
    keep = np.arange(n) if n <= MAX_PREVIEW_POINTS else \
        np.unique(np.linspace(0, n - 1, MAX_PREVIEW_POINTS).round().astype(np.int64))
    psi = np.array([wrap_angle(float(v)) for v in a.psi[keep]])
    return {"s": a.s[keep].tolist(), "x": a.x[keep].tolist(), "y": a.y[keep].tolist(),
            "psi_f": psi.tolist(), "curvature": a.c[keep].tolist(),
            "length_m": float(a.length), "closed": bool(a.closed), "n_samples": n}


# ---------------------------------------------------------------------------- import
def _safe_name(filename: str | None) -> str:
    """A file name for the upload's temporary copy: the base name of ``filename`` with
    only letters, digits, ``.``, ``_``, ``-`` (the messages name it)."""
    base = re.split(r"[\\/]", filename or "")[-1]
    name = _SAFE_NAME.sub("_", base).lstrip(".") or "upload"
    if len(name) > 100:
        stem, dot, suffix = name.rpartition(".")
        name = (stem[: 90] + dot + suffix[:9]) if dot else name[:100]
    return name


def import_upload(filename: str | None, content: bytes, origin=None, *,
                  turn_radius_m: float = 10.0,
                  as_waypoints: bool | None = None) -> dict[str, Any]:
    """Read an uploaded path file as :func:`usvgnc.paths.io.load_path_file` reads it.

    Parameters
    ----------
    filename : str
        The upload's name; its extension picks the format.
    content : bytes
        The file's content.
    origin : (lat_deg, lon_deg), optional
        Origin of the local frame for geodetic files (default: the file's first point).
    turn_radius_m : float, m
        Corner radius of waypoint lists.
    as_waypoints : bool, optional
        The points are waypoints (True) or samples (False); None: as the format says.

    Returns
    -------
    dict
        ``{"path": table, "origin": [lat, lon] | None, "preview": preview}``: the table is
        ``kind = "polyline"`` (the waypoints, ``turn_radius``) when the points were taken
        as waypoints, else ``kind = "points"`` (the samples), local NED metres about
        ``origin``; building it gives the path the reader built.

    Raises
    ------
    PathError
        The reader's one-line message, starting with the file's name.
    """
    name = _safe_name(filename)
    with tempfile.TemporaryDirectory(prefix="usvgnc-upload-") as folder:
        file = FsPath(folder) / name
        file.write_bytes(content)
        # The points themselves: the reader without corner rounding (cheap, and bounds the
        # length before a polyline is sampled). Read as the format says, the path is a
        # polyline of them when it differs from them.
        raw = load_path_file(file, origin, as_waypoints=False)
        if not raw.length <= MAX_PATH_LENGTH_M:
            raise PathError(f"{name}: about {raw.length:.6g} m long; the web server builds "
                            f"paths up to {MAX_PATH_LENGTH_M:.0f} m (use the command line "
                            "for longer ones)")
        read = raw if as_waypoints is False else load_path_file(
            file, origin, turn_radius_m=turn_radius_m, as_waypoints=as_waypoints)
    points = np.column_stack([raw.arrays.x, raw.arrays.y]).tolist()
    waypoints = as_waypoints if as_waypoints is not None else not (
        np.array_equal(read.arrays.x, raw.arrays.x)
        and np.array_equal(read.arrays.y, raw.arrays.y))
    table: dict[str, Any] = ({"kind": "polyline", "points": points,
                              "turn_radius": float(turn_radius_m)} if waypoints
                             else {"kind": "points", "points": points})
    origin_used = read.geodetic_origin
    return {"path": table, "origin": None if origin_used is None else list(origin_used),
            "preview": preview(read)}


# ---------------------------------------------------------------------------- export
def export_path(request: PathRequest, fmt: str,
                source: str = REQUEST_SOURCE) -> tuple[str, str, str]:
    """The file of a path in format ``fmt``: ``(text, media type, file name)``.

    Kinds with points (``line``, ``points``, ``polyline``, ``spline``) export those points
    (waypoints for line, polyline and spline: a GPX route; samples for points: a GPX
    track); ``arc`` and ``bell`` export their samples, which no waypoint format holds.
    CSV holds ``x,y`` without an origin and ``lat,lon`` with one; the other formats need
    the origin.

    Raises
    ------
    ConfigError
        Unknown format, a geodetic format without origin, samples in a waypoint format.
    """
    if fmt not in EXPORT_FORMATS:
        raise ConfigError(f"{source}: format: must be one of {', '.join(EXPORT_FORMATS)} "
                          f"(got {fmt!r})")
    kind = request.section.kind
    if fmt in GEODETIC_FORMATS and request.origin is None:
        raise ConfigError(f"{source}: origin: format {fmt!r} holds latitude and longitude: "
                          "give the origin [lat_deg, lon_deg] of the local frame")
    if kind in _POINT_KINDS:
        points = np.asarray(request.section.points, dtype=float)
    elif fmt in WAYPOINT_FORMATS:
        raise ConfigError(f"{source}: path.kind: a {kind!r} path has no waypoints to write "
                          f"in a {fmt!r} file; export it as csv, geojson or gpx")
    else:
        points = np.column_stack([request.path.arrays.x, request.path.arrays.y])
    try:
        text = write_path(fmt, points, request.origin, waypoints=kind in _WAYPOINT_KINDS,
                          name="usvgnc path")
    except PathError as exc:
        raise ConfigError(f"{source}: {exc}") from None
    return text, MEDIA_TYPES[fmt], "path" + EXPORT_FORMATS[fmt]
