"""Import of paths from the files users have (SPEC 2.6, 3.3 ``kind = "file"``).

The file type is chosen by the extension:

``.csv``
    A header row, then one point a row: columns ``x,y`` (local NED metres, x north,
    y east) or ``lat,lon`` (degrees; ``latitude,longitude`` also accepted). Other columns
    are ignored.
``.geojson``, ``.json``
    A ``LineString`` geometry, or a ``Feature`` / ``FeatureCollection`` holding exactly one
    ``LineString``. Coordinates are ``[lon, lat(, alt)]`` (RFC 7946).
``.gpx``
    The track points ``trk/trkseg/trkpt`` (all segments, in file order) or, for a file
    without a track, the route points ``rte/rtept``.
``.plan``
    A QGroundControl plan (JSON): the ``SimpleItem`` entries of ``mission.items`` with
    command 16 (``MAV_CMD_NAV_WAYPOINT``), latitude ``params[4]``, longitude ``params[5]``.
    Complex items (surveys, corridor scans) are skipped.
``.waypoints``, ``.txt``
    The ``QGC WPL 110`` text format: a header line, then tab-separated rows ``index,
    current, frame, command, p1, p2, p3, p4, lat, lon, alt, autocontinue``. Rows with
    command 16 are taken, except row index 0: by the ArduPilot / Mission Planner /
    QGroundControl convention it is the home position, not a waypoint, and it is skipped.
    Only global frames (0, 3, 5, 6, 10, 11) are accepted, since other frames do not hold
    latitude and longitude.

Geodetic points are mapped to the local NED plane (WGS84, heights ignored) about
``origin = (lat_deg, lon_deg)``; without an origin, the first point of the file is the
origin, so the path starts at (0, 0). ``origin`` is ignored for local ``x,y`` CSV files.

Each format says by default what its points are. Dense tracks (CSV, GeoJSON, GPX tracks)
become :meth:`Path.from_points`: the points are the samples, corners included, and the
curvature comes from the geometry, so a few points far apart make sharp corners that no boat
can follow. Waypoint lists (GPX routes, ``.plan``, WPL) become
:func:`~usvgnc.paths.builders.polyline`: straight legs between the points, corners rounded at
``turn_radius_m``. ``as_waypoints`` overrides the default for any format: ``True`` reads a
CSV or GeoJSON file of a few hand-placed corners as waypoints (what a route drawn in a
spreadsheet or on a map usually is), ``False`` reads a route as samples. A radius too large
for a leg is an error, not silently reduced; its message numbers the corners among the
waypoints taken from the file (0 = the first waypoint).

Every error is a :class:`~usvgnc.errors.PathError` with a one-line message that starts with
the file name, e.g. ``"mission.plan: no NAV_WAYPOINT items"``.

Limits (:mod:`usvgnc._validation`): a regular file (a FIFO, a device or a directory is
refused, nothing blocks) of at most 50 MiB; JSON nested at most 32 deep; at most 1,000,000
points; local points within 100 km of the origin (geodetic points are mapped, then held to
the same bound); waypoint lists at most 200 km long (they are resampled every 0.5 m); CSV
fields at most 131,072 characters; GPX without entity declarations.
"""

from __future__ import annotations

import csv
import io
import json
import math
import os
import xml.etree.ElementTree as ET
from pathlib import Path as FilePath

import numpy as np

from usvgnc._validation import (
    ECHO_CHARS,
    MAX_COORD_M,
    MAX_NESTING,
    MAX_PATH_LENGTH_M,
    MAX_POINTS,
    UnreadableFileError,
    clean,
    echo,
    nesting_depth,
    not_a_regular_file,
    read_text_file,
)
from usvgnc.errors import PathError
from usvgnc.geo.geodesy import geodetic_to_ned
from usvgnc.paths.builders import polyline
from usvgnc.paths.core import Path

__all__ = ["PATH_FILE_SUFFIXES", "load_path_file"]

PATH_FILE_SUFFIXES = (".csv", ".geojson", ".json", ".gpx", ".plan", ".waypoints", ".txt")
_NAV_WAYPOINT = 16
_WPL_GLOBAL_FRAMES = frozenset({0, 3, 5, 6, 10, 11})


class _FileError(Exception):
    """A problem in the file; turned into a PathError that names the file."""


def load_path_file(file_path: str | os.PathLike, origin=None, *, turn_radius_m: float = 10.0,
                   step_m: float = 0.5, as_waypoints: bool | None = None) -> Path:
    """Read a path file and return it as a :class:`Path` in local NED metres.

    Parameters
    ----------
    file_path : str or os.PathLike
        The file; its extension picks the format (see the module docstring).
    origin : (lat_deg, lon_deg), optional
        Origin of the local NED plane for geodetic files; by default the first point of the
        file. Ignored for CSV files in local ``x,y`` metres.
    turn_radius_m : float, m
        Corner radius of the arcs that round the corners of waypoint lists.
    step_m : float, m
        Sample spacing of the rounded polyline built from waypoint lists.
    as_waypoints : bool, optional
        ``True``: the points are waypoints (corners to round at ``turn_radius_m``);
        ``False``: they are the path's samples; ``None`` (default): as the format says
        (waypoints for GPX routes, ``.plan`` and WPL files, samples otherwise).

    Returns
    -------
    Path

    Raises
    ------
    PathError
        Unreadable or malformed file, unknown extension, too few points, bad origin, or a
        path that cannot be built; the message starts with the file name.
    """
    fp = FilePath(file_path)
    name = clean(fp.name, 300)
    suffix = fp.suffix.lower()
    if as_waypoints is not None and not isinstance(as_waypoints, bool):
        raise PathError(f"{name}: as_waypoints must be True, False or None, "
                        f"got {echo(as_waypoints)}")
    readers = {".csv": _read_csv, ".geojson": _read_geojson, ".json": _read_geojson,
               ".gpx": _read_gpx, ".plan": _read_plan, ".waypoints": _read_wpl,
               ".txt": _read_wpl}
    if suffix not in readers:
        what = not_a_regular_file(fp)
        if what is not None:
            raise PathError(f"{name}: is {what}, not a regular file")
        raise PathError(f"{name}: unknown path file type {echo(suffix)} "
                        f"(expected one of {', '.join(PATH_FILE_SUFFIXES)})")
    try:
        text = read_text_file(fp, encoding="utf-8-sig")
    except FileNotFoundError:
        raise PathError(f"{name}: cannot read file (No such file or directory)") from None
    except UnreadableFileError as exc:
        if str(exc).startswith("not a UTF-8"):
            raise PathError(f"{name}: not a UTF-8 text file") from None
        raise PathError(f"{name}: {exc}") from None
    try:
        kind, points = readers[suffix](text)
        if len(points) < 2:
            raise _FileError(f"needs at least 2 points, found {len(points)}")
        if len(points) > MAX_POINTS:
            raise _FileError(f"{len(points):,} points, more than the {MAX_POINTS:,} a path "
                             "may have")
        geodetic = None
        if kind != "local":
            points, geodetic = _to_ned(points, origin)
        _within_bounds(points, "local" if kind == "local" else "mapped")
        waypoints = kind == "waypoints" if as_waypoints is None else as_waypoints
        if waypoints:
            length = float(np.sum(np.hypot(*np.diff(points, axis=0).T)))
            if length > MAX_PATH_LENGTH_M:
                raise _FileError(f"the waypoints span {length / 1000:,.1f} km, more than the "
                                 f"{MAX_PATH_LENGTH_M / 1000:,.0f} km a waypoint path may "
                                 "have (it is sampled every 0.5 m)")
        path = polyline(points, turn_radius_m, step_m) if waypoints else \
            Path.from_points(points)
        path.geodetic_origin = geodetic
        return path
    except _FileError as exc:
        raise PathError(clean(f"{name}: {exc}")) from None
    except PathError as exc:
        raise PathError(clean(f"{name}: {str(exc).removeprefix('path: ')}")) from None


def _within_bounds(points: np.ndarray, kind: str) -> None:
    """Refuse a point farther than :data:`MAX_COORD_M` from the origin along x or y."""
    far = np.max(np.abs(points), axis=1) > MAX_COORD_M
    if np.any(far):
        i = int(np.flatnonzero(far)[0])
        x, y = points[i]
        where = "" if kind == "local" else " once mapped about the origin"
        raise _FileError(f"point {i} lies at x = {x:.6g} m, y = {y:.6g} m{where}: paths must "
                         f"stay within {MAX_COORD_M / 1000:g} km of the origin")


# ---------------------------------------------------------------------------- geodesy
def _to_ned(latlon: np.ndarray, origin) -> tuple[np.ndarray, tuple[float, float]]:
    """NED points of ``latlon`` about ``origin`` (default: the first point), and the
    ``(lat_deg, lon_deg)`` origin used."""
    if origin is None:
        lat0, lon0 = latlon[0]
    else:
        try:
            lat0, lon0 = (float(v) for v in origin)
        except (TypeError, ValueError, OverflowError):
            raise _FileError(f"origin must be [lat, lon] in degrees, got {echo(origin)}") \
                from None
        if not (math.isfinite(lat0) and math.isfinite(lon0)):
            raise _FileError(f"origin must be finite, got {echo(origin)}")
    bad = (np.abs(latlon[:, 0]) > 90.0) | (np.abs(latlon[:, 1]) > 180.0)
    if np.any(bad):
        i = int(np.flatnonzero(bad)[0])
        raise _FileError(f"point {i}: latitude/longitude out of range "
                         f"({latlon[i, 0]:g}, {latlon[i, 1]:g})")
    try:
        n, e = geodetic_to_ned(latlon[:, 0], latlon[:, 1], lat0, lon0)
    except ValueError as exc:
        raise _FileError(str(exc).removeprefix("geodesy: ")) from None
    return np.column_stack([n, e]), (float(lat0), float(lon0))


def _finite_pair(a, b, where: str) -> tuple[float, float]:
    try:
        if isinstance(a, bool) or isinstance(b, bool):
            raise TypeError("a boolean is not a coordinate")
        pa, pb = float(a), float(b)
    except (TypeError, ValueError, OverflowError):
        raise _FileError(f"{where}: could not read a number in {echo(a)}, {echo(b)}") \
            from None
    if not (math.isfinite(pa) and math.isfinite(pb)):
        raise _FileError(f"{where}: NaN or infinite coordinate")
    return pa, pb


def _array(pairs: list[tuple[float, float]]) -> np.ndarray:
    return np.array(pairs, dtype=float).reshape(-1, 2)


# ---------------------------------------------------------------------------- readers
def _read_csv(text: str) -> tuple[str, np.ndarray]:
    reader = csv.reader(io.StringIO(text))
    try:
        rows = [r for r in reader if any(cell.strip() for cell in r)]
    except csv.Error as exc:
        raise _FileError(f"line {reader.line_num}: {_csv_problem(exc)}") from None
    if not rows:
        raise _FileError("empty file")
    header = [cell.strip().lower() for cell in rows[0]]
    columns = None
    for a, b, kind in (("x", "y", "local"), ("lat", "lon", "geodetic"),
                       ("latitude", "longitude", "geodetic")):
        if a in header and b in header:
            columns = header.index(a), header.index(b), kind
            break
    if columns is None:
        raise _FileError("header must name columns x,y or lat,lon, got "
                         f"{clean(','.join(header), ECHO_CHARS)}")
    ia, ib, kind = columns
    pairs = []
    for line_no, row in enumerate(rows[1:], start=2):
        if len(row) <= max(ia, ib):
            raise _FileError(f"row {line_no}: expected {len(header)} columns, got {len(row)}")
        pairs.append(_finite_pair(row[ia], row[ib], f"row {line_no}"))
    return kind, _array(pairs)


def _csv_problem(exc: csv.Error) -> str:
    msg = str(exc)
    if "field larger than field limit" in msg:
        return f"a field longer than {csv.field_size_limit():,} characters"
    return msg


def _load_json(text: str):
    try:
        doc = json.loads(text)
    except json.JSONDecodeError as exc:
        raise _FileError(f"invalid JSON (line {exc.lineno}: {exc.msg})") from None
    except RecursionError:
        raise _FileError(f"invalid JSON: nested deeper than {MAX_NESTING} levels") from None
    except ValueError as exc:  # e.g. an integer of more than 4300 digits
        raise _FileError(f"invalid JSON ({exc})") from None
    if nesting_depth(doc) is not None:
        raise _FileError(f"invalid JSON: nested deeper than {MAX_NESTING} levels")
    return doc


def _read_geojson(text: str) -> tuple[str, np.ndarray]:
    doc = _load_json(text)
    if not isinstance(doc, dict):
        raise _FileError("not a GeoJSON object")
    if doc.get("type") == "FeatureCollection":
        geometries = [f.get("geometry") for f in doc.get("features") or []
                      if isinstance(f, dict)]
    elif doc.get("type") == "Feature":
        geometries = [doc.get("geometry")]
    else:
        geometries = [doc]
    lines = [g for g in geometries if isinstance(g, dict) and g.get("type") == "LineString"]
    if len(lines) != 1:
        raise _FileError(f"expected exactly one LineString, found {len(lines)}")
    coords = lines[0].get("coordinates")
    if not isinstance(coords, list):
        raise _FileError("LineString has no coordinates list")
    pairs = []
    for i, c in enumerate(coords):
        if not isinstance(c, list) or len(c) < 2:
            raise _FileError(f"coordinate {i}: expected [lon, lat], got {echo(c)}")
        lon, lat = _finite_pair(c[0], c[1], f"coordinate {i}")
        pairs.append((lat, lon))
    return "geodetic", _array(pairs)


def _local(tag: str) -> str:
    return tag.rsplit("}", 1)[-1]


def _read_gpx(text: str) -> tuple[str, np.ndarray]:
    if "<!ENTITY" in text:
        raise _FileError("entity declarations (<!ENTITY ...>) are not read in GPX files")
    try:
        root = ET.fromstring(text)
    except ET.ParseError as exc:
        raise _FileError(f"invalid XML ({exc})") from None
    except RecursionError:
        raise _FileError("invalid XML: nested too deeply") from None
    if _local(root.tag) != "gpx":
        raise _FileError(f"not a GPX file (root element <{_local(root.tag)}>)")
    track = [el for el in root.iter() if _local(el.tag) == "trkpt"]
    route = [el for el in root.iter() if _local(el.tag) == "rtept"]
    if not track and not route:
        raise _FileError("no trkpt or rtept points")
    points = track or route
    tag = "trkpt" if track else "rtept"
    pairs = [_finite_pair(el.get("lat"), el.get("lon"), f"{tag} {i}")
             for i, el in enumerate(points)]
    return ("geodetic" if track else "waypoints"), _array(pairs)


def _read_plan(text: str) -> tuple[str, np.ndarray]:
    doc = _load_json(text)
    mission = doc.get("mission") if isinstance(doc, dict) else None
    items = mission.get("items") if isinstance(mission, dict) else None
    if not isinstance(items, list):
        raise _FileError("not a QGroundControl plan (no mission.items list)")
    pairs = []
    for i, item in enumerate(items):
        if not (isinstance(item, dict) and item.get("type") == "SimpleItem"
                and item.get("command") == _NAV_WAYPOINT):
            continue
        params = item.get("params")
        if not isinstance(params, list) or len(params) < 6:
            raise _FileError(f"mission item {i}: params must hold 7 values")
        pairs.append(_finite_pair(params[4], params[5], f"mission item {i}"))
    if not pairs:
        raise _FileError("no NAV_WAYPOINT items")
    return "waypoints", _array(pairs)


def _read_wpl(text: str) -> tuple[str, np.ndarray]:
    lines = text.splitlines()
    if not lines or not lines[0].strip().startswith("QGC WPL 110"):
        raise _FileError("not a QGC WPL 110 waypoint file (first line must be 'QGC WPL 110')")
    pairs = []
    for line_no, line in enumerate(lines[1:], start=2):
        fields = line.split()
        if not fields:
            continue
        if len(fields) != 12:
            raise _FileError(f"line {line_no}: expected 12 fields, got {len(fields)}")
        try:
            index, frame, command = int(fields[0]), int(fields[2]), int(fields[3])
        except ValueError:
            raise _FileError(f"line {line_no}: index, frame and command must be "
                             "integers") from None
        if index == 0 or command != _NAV_WAYPOINT:
            continue
        if frame not in _WPL_GLOBAL_FRAMES:
            raise _FileError(f"line {line_no}: frame {frame} does not hold latitude/longitude")
        pairs.append(_finite_pair(fields[8], fields[9], f"line {line_no}"))
    if not pairs:
        raise _FileError("no NAV_WAYPOINT items")
    return "waypoints", _array(pairs)
