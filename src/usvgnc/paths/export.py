"""Export of paths to the files users have: the writers that :mod:`usvgnc.paths.io` reads.

Each writer turns a list of points in the local NED plane (m, x north, y east) into the text
of one file; :func:`load_path_file` reads every file written here back to the same points
(within the round-off of the geodetic projection, well under a millimetre).

``csv``
    A header row and one point a row: ``x,y`` (m) without an origin, ``lat,lon`` (deg)
    with one.
``geojson``
    A ``FeatureCollection`` of one ``Feature`` whose geometry is a ``LineString`` of
    ``[lon, lat]`` (RFC 7946). Needs an origin.
``gpx``
    GPX 1.1: waypoints as a route ``rte/rtept``, samples as a track ``trk/trkseg/trkpt``
    (the reader takes a route as waypoints and a track as samples). Needs an origin.
``plan``
    A QGroundControl plan: one ``SimpleItem`` ``MAV_CMD_NAV_WAYPOINT`` (command 16, frame 3,
    latitude ``params[4]``, longitude ``params[5]``) per point, the origin as planned home,
    vehicle type surface boat, firmware ArduPilot. Needs an origin.
``waypoints``
    ``QGC WPL 110`` (Mission Planner, QGroundControl, MAVProxy): row 0 the home position
    (the origin), then one ``NAV_WAYPOINT`` row per point, frame 3, tab-separated. Needs an
    origin.

Geodetic files place the points about ``origin = (lat_deg, lon_deg)``, the WGS84 position
of the local origin ``x = y = 0`` (:func:`usvgnc.geo.geodesy.ned_to_geodetic`, heights
zero). Latitudes and longitudes are written with 10 decimals (about 0.01 mm).

Every error is a :class:`~usvgnc.errors.PathError` with a one-line message that starts
with the format's name, e.g. ``"gpx: needs a geodetic origin [lat_deg, lon_deg] ..."``.
"""

from __future__ import annotations

import json
import math
import os
import xml.etree.ElementTree as ET
from pathlib import Path as FilePath

import numpy as np

from usvgnc.errors import PathError
from usvgnc.geo.geodesy import ned_to_geodetic
from usvgnc.paths.core import Path

__all__ = ["EXPORT_FORMATS", "GEODETIC_FORMATS", "MEDIA_TYPES", "WAYPOINT_FORMATS",
           "path_csv", "path_geojson", "path_gpx", "path_plan", "path_wpl", "save_path_file",
           "write_path"]

EXPORT_FORMATS = {"csv": ".csv", "geojson": ".geojson", "gpx": ".gpx", "plan": ".plan",
                  "waypoints": ".waypoints"}
"""Format name -> file extension of the files written here."""
GEODETIC_FORMATS = ("geojson", "gpx", "plan", "waypoints")
"""Formats that hold latitude and longitude only: they need a geodetic origin."""
WAYPOINT_FORMATS = ("plan", "waypoints")
"""Formats that hold waypoints only (the reader rounds their corners)."""
MEDIA_TYPES = {"csv": "text/csv", "geojson": "application/geo+json",
               "gpx": "application/gpx+xml", "plan": "application/json",
               "waypoints": "text/plain"}
"""Format name -> media type of the file."""

_NAV_WAYPOINT = 16
_FRAME_GLOBAL = 0
_FRAME_GLOBAL_RELATIVE_ALT = 3
_MAV_TYPE_SURFACE_BOAT = 11
_MAV_AUTOPILOT_ARDUPILOTMEGA = 3
_GPX_NS = "http://www.topografix.com/GPX/1/1"


# ---------------------------------------------------------------------------- inputs
def _points(fmt: str, points) -> np.ndarray:
    """``points`` as a finite (N >= 2, 2) float array (a :class:`Path`: its samples)."""
    if isinstance(points, Path):
        return np.column_stack([points.arrays.x, points.arrays.y])
    try:
        p = np.asarray(points, dtype=float)
    except (TypeError, ValueError):
        raise PathError(f"{fmt}: points must be a list of [x, y] pairs in metres") from None
    if p.ndim != 2 or p.shape[1] != 2:
        raise PathError(f"{fmt}: points must be a list of [x, y] pairs in metres")
    if p.shape[0] < 2:
        raise PathError(f"{fmt}: needs at least 2 points, got {p.shape[0]}")
    if not np.all(np.isfinite(p)):
        i = int(np.flatnonzero(~np.all(np.isfinite(p), axis=1))[0])
        raise PathError(f"{fmt}: point {i}: NaN or infinite coordinate")
    return p


def _origin(fmt: str, origin) -> tuple[float, float]:
    if origin is None:
        raise PathError(f"{fmt}: needs a geodetic origin [lat_deg, lon_deg] (the WGS84 "
                        "position of x = y = 0); the points are in local metres")
    try:
        lat0, lon0 = (float(v) for v in origin)
    except (TypeError, ValueError):
        raise PathError(f"{fmt}: origin must be [lat_deg, lon_deg], got {origin!r}") from None
    if not (math.isfinite(lat0) and math.isfinite(lon0)) or abs(lat0) > 90.0 or \
            abs(lon0) > 180.0:
        raise PathError(f"{fmt}: origin must be a latitude within [-90, 90] and a longitude "
                        f"within [-180, 180] deg, got {origin!r}")
    return lat0, lon0


def _lat_lon(fmt: str, points, origin) -> tuple[np.ndarray, tuple[float, float]]:
    """``(N, 2)`` latitudes and longitudes (deg, longitude in [-180, 180)) of ``points``
    about ``origin``, and the origin."""
    p = _points(fmt, points)
    lat0, lon0 = _origin(fmt, origin)
    lat, lon = ned_to_geodetic(p[:, 0], p[:, 1], lat0, lon0)
    lon = (np.asarray(lon) + 180.0) % 360.0 - 180.0
    return np.column_stack([lat, lon]), (lat0, lon0)


def _deg(value: float) -> str:
    return f"{value:.10f}"


# ---------------------------------------------------------------------------- writers
def path_csv(points, origin=None) -> str:
    """CSV text: ``x,y`` (m) rows without ``origin``, ``lat,lon`` (deg) rows with one.

    Parameters
    ----------
    points : (N, 2) array_like or Path, m
        Points in order, local NED (x north, y east); a :class:`Path`: its samples.
    origin : (lat_deg, lon_deg), optional
        WGS84 position of the local origin; given, the file holds latitude and longitude.
    """
    if origin is None:
        p = _points("csv", points)
        return "x,y\n" + "".join(f"{x!r},{y!r}\n" for x, y in p.tolist())
    ll, _ = _lat_lon("csv", points, origin)
    return "lat,lon\n" + "".join(f"{_deg(a)},{_deg(b)}\n" for a, b in ll.tolist())


def path_geojson(points, origin, name: str = "usvgnc path") -> str:
    """GeoJSON text: a ``FeatureCollection`` of one ``LineString`` feature named ``name``,
    coordinates ``[lon, lat]`` (deg) of ``points`` (m, NED) about ``origin``."""
    ll, (lat0, lon0) = _lat_lon("geojson", points, origin)
    feature = {
        "type": "Feature",
        "properties": {"name": name, "origin_lat_deg": lat0, "origin_lon_deg": lon0},
        "geometry": {"type": "LineString",
                     "coordinates": [[round(b, 10), round(a, 10)] for a, b in ll.tolist()]},
    }
    return json.dumps({"type": "FeatureCollection", "features": [feature]}, indent=1) + "\n"


def path_gpx(points, origin, *, waypoints: bool, name: str = "usvgnc path") -> str:
    """GPX 1.1 text of ``points`` (m, NED) about ``origin``: a route (``rte/rtept``) of
    waypoints when ``waypoints``, else a track (``trk/trkseg/trkpt``) of samples."""
    ll, _ = _lat_lon("gpx", points, origin)
    root = ET.Element("gpx", {"version": "1.1", "creator": "usvgnc", "xmlns": _GPX_NS})
    if waypoints:
        parent = ET.SubElement(root, "rte")
        ET.SubElement(parent, "name").text = name
        tag = "rtept"
    else:
        trk = ET.SubElement(root, "trk")
        ET.SubElement(trk, "name").text = name
        parent = ET.SubElement(trk, "trkseg")
        tag = "trkpt"
    for a, b in ll.tolist():
        ET.SubElement(parent, tag, {"lat": _deg(a), "lon": _deg(b)})
    ET.indent(root)
    return ET.tostring(root, encoding="unicode", xml_declaration=True) + "\n"


def path_plan(points, origin, *, cruise_speed_m_s: float = 1.0) -> str:
    """QGroundControl plan text (JSON): one ``NAV_WAYPOINT`` ``SimpleItem`` per point of
    ``points`` (m, NED) about ``origin``, the origin as planned home position, for an
    ArduPilot surface boat cruising at ``cruise_speed_m_s``."""
    ll, (lat0, lon0) = _lat_lon("plan", points, origin)
    items = [{
        "AMSLAltAboveTerrain": None,
        "Altitude": 0,
        "AltitudeMode": 1,
        "autoContinue": True,
        "command": _NAV_WAYPOINT,
        "doJumpId": i + 1,
        "frame": _FRAME_GLOBAL_RELATIVE_ALT,
        # hold time, acceptance radius, pass radius, yaw (none: null), lat, lon, alt
        "params": [0, 0, 0, None, round(a, 10), round(b, 10), 0],
        "type": "SimpleItem",
    } for i, (a, b) in enumerate(ll.tolist())]
    doc = {
        "fileType": "Plan",
        "geoFence": {"circles": [], "polygons": [], "version": 2},
        "groundStation": "usvgnc",
        "mission": {
            "cruiseSpeed": float(cruise_speed_m_s),
            "firmwareType": _MAV_AUTOPILOT_ARDUPILOTMEGA,
            "globalPlanAltitudeMode": 1,
            "hoverSpeed": float(cruise_speed_m_s),
            "items": items,
            "plannedHomePosition": [lat0, lon0, 0],
            "vehicleType": _MAV_TYPE_SURFACE_BOAT,
            "version": 2,
        },
        "rallyPoints": {"points": [], "version": 2},
        "version": 1,
    }
    return json.dumps(doc, indent=4) + "\n"


def path_wpl(points, origin) -> str:
    """``QGC WPL 110`` text: row 0 the home position (``origin``), then one
    ``NAV_WAYPOINT`` row (frame 3, relative altitude 0) per point of ``points`` (m, NED)."""
    ll, (lat0, lon0) = _lat_lon("waypoints", points, origin)

    def row(index: int, current: int, frame: int, lat: float, lon: float) -> str:
        fields = (index, current, frame, _NAV_WAYPOINT, 0, 0, 0, 0, _deg(lat), _deg(lon), 0, 1)
        return "\t".join(str(f) for f in fields) + "\n"

    rows = [row(0, 1, _FRAME_GLOBAL, lat0, lon0)]
    rows += [row(i + 1, 0, _FRAME_GLOBAL_RELATIVE_ALT, a, b) for i, (a, b) in
             enumerate(ll.tolist())]
    return "QGC WPL 110\n" + "".join(rows)


def write_path(fmt: str, points, origin=None, *, waypoints: bool = False,
               name: str = "usvgnc path") -> str:
    """The text of a path file of format ``fmt`` (a key of :data:`EXPORT_FORMATS`).

    Parameters
    ----------
    fmt : {"csv", "geojson", "gpx", "plan", "waypoints"}
        The format.
    points : (N, 2) array_like or Path, m
        Points in order, local NED (x north, y east); a :class:`Path`: its samples.
    origin : (lat_deg, lon_deg), optional
        WGS84 position of the local origin; needed by :data:`GEODETIC_FORMATS`.
    waypoints : bool
        The points are waypoints (corners), not samples: a GPX file holds them as a route.
        ``plan`` and ``waypoints`` files always hold waypoints, CSV and GeoJSON files just
        points (the reader takes these as samples unless told otherwise).
    name : str
        Name of the route or track (GeoJSON, GPX).

    Returns
    -------
    str

    Raises
    ------
    PathError
        Unknown format, bad points, or a geodetic format without a (valid) origin.
    """
    if fmt == "csv":
        return path_csv(points, origin)
    if fmt == "geojson":
        return path_geojson(points, origin, name)
    if fmt == "gpx":
        return path_gpx(points, origin, waypoints=waypoints, name=name)
    if fmt == "plan":
        return path_plan(points, origin)
    if fmt == "waypoints":
        return path_wpl(points, origin)
    raise PathError(f"unknown path export format {fmt!r} "
                    f"(expected one of {', '.join(EXPORT_FORMATS)})")


def save_path_file(file_path: str | os.PathLike, points, origin=None, *,
                   waypoints: bool = False) -> FilePath:
    """Write ``points`` to ``file_path``, the format chosen by its extension
    (``.csv``, ``.geojson``, ``.gpx``, ``.plan``, ``.waypoints``); see :func:`write_path`.

    Returns
    -------
    pathlib.Path
        The file written.
    """
    fp = FilePath(file_path)
    by_suffix = {suffix: fmt for fmt, suffix in EXPORT_FORMATS.items()}
    fmt = by_suffix.get(fp.suffix.lower())
    if fmt is None:
        raise PathError(f"{fp.name}: unknown path file type {fp.suffix.lower()!r} "
                        f"(expected one of {', '.join(EXPORT_FORMATS.values())})")
    try:
        text = write_path(fmt, points, origin, waypoints=waypoints, name=fp.stem)
    except PathError as exc:
        raise PathError(f"{fp.name}: {str(exc).removeprefix(fmt + ': ')}") from None
    try:
        fp.write_text(text, encoding="utf-8")
    except OSError as exc:
        raise PathError(f"{fp.name}: cannot write file ({exc.strerror or exc})") from None
    return fp
