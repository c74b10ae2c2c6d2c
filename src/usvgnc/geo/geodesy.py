"""Geodetic coordinates to the local NED tangent plane and back (SPEC 2.1).

Geodetic input (GPS fixes, GeoJSON, GPX, mission files) is mapped to the local
north-east-down plane about a stated origin with :mod:`pymap3d` on the WGS84 ellipsoid:
the point at ``(lat, lon, alt)`` is expressed in the NED frame whose origin is
``(origin_lat, origin_lon, origin_alt)`` and the down component is dropped, so the plane
coordinates are

    (north, east, down) = R_NED(origin) (p_ECEF(lat, lon, alt) - p_ECEF(origin)),

``north`` and ``east`` in metres. Degrees appear here only because geodetic latitude and
longitude are degrees at the edges by convention; every output is SI.
"""

from __future__ import annotations

import numpy as np
import pymap3d

__all__ = ["geodetic_to_ned", "ned_to_geodetic"]

_INVERSE_ITERATIONS = 4


def _check_geodetic(lat_deg, lon_deg, what: str) -> tuple[np.ndarray, np.ndarray]:
    lat = np.asarray(lat_deg, dtype=float)
    lon = np.asarray(lon_deg, dtype=float)
    if not (np.all(np.isfinite(lat)) and np.all(np.isfinite(lon))):
        raise ValueError(f"geodesy: {what} latitude/longitude contain NaN or infinite values")
    if np.any(np.abs(lat) > 90.0):
        bad = lat[np.abs(lat) > 90.0].flat[0]
        raise ValueError(f"geodesy: {what} latitude must be within [-90, 90] deg, got {bad:g}")
    if np.any(np.abs(lon) > 360.0):
        bad = lon[np.abs(lon) > 360.0].flat[0]
        raise ValueError(f"geodesy: {what} longitude must be within [-360, 360] deg, got {bad:g}")
    return lat, lon


def geodetic_to_ned(lat_deg, lon_deg, origin_lat_deg, origin_lon_deg, alt=0.0, origin_alt=0.0):
    """Project geodetic points onto the local NED plane about an origin (vectorised).

    Parameters
    ----------
    lat_deg, lon_deg : float or array, deg
        Geodetic latitude and longitude (WGS84) of the points.
    origin_lat_deg, origin_lon_deg : float, deg
        Geodetic position of the origin of the local NED frame.
    alt : float or array, m
        Ellipsoidal height of the points.
    origin_alt : float, m
        Ellipsoidal height of the origin.

    Returns
    -------
    north_m, east_m : float or array, m
        NED plane coordinates (x north, y east), broadcast like the inputs.

    Raises
    ------
    ValueError
        NaN or out-of-range latitude/longitude.
    """
    lat, lon = _check_geodetic(lat_deg, lon_deg, "point")
    _check_geodetic(origin_lat_deg, origin_lon_deg, "origin")
    n, e, _ = pymap3d.geodetic2ned(lat, lon, alt, float(origin_lat_deg),
                                   float(origin_lon_deg), float(origin_alt))
    return n, e


def ned_to_geodetic(north_m, east_m, origin_lat_deg, origin_lon_deg, alt=0.0, origin_alt=0.0):
    """Inverse of :func:`geodetic_to_ned`: the point at height ``alt`` with these plane coordinates.

    :func:`geodetic_to_ned` drops the down component, so the inverse must find it again: the
    earth curves away from the tangent plane (about 8 m at 10 km). Starting from ``down = 0``
    it alternates ``(lat, lon) = ned2geodetic(north, east, down)`` and
    ``down = geodetic2ned(lat, lon, alt).down``; the error shrinks by a factor of about
    ``distance / earth radius`` per pass, so a few passes reach round-off.

    Parameters
    ----------
    north_m, east_m : float or array, m
        NED plane coordinates.
    origin_lat_deg, origin_lon_deg : float, deg
        Geodetic position of the origin of the local NED frame.
    alt : float or array, m
        Ellipsoidal height of the points sought.
    origin_alt : float, m
        Ellipsoidal height of the origin.

    Returns
    -------
    lat_deg, lon_deg : float or array, deg
        Geodetic latitude and longitude (WGS84).
    """
    n = np.asarray(north_m, dtype=float)
    e = np.asarray(east_m, dtype=float)
    if not (np.all(np.isfinite(n)) and np.all(np.isfinite(e))):
        raise ValueError("geodesy: north/east contain NaN or infinite values")
    _check_geodetic(origin_lat_deg, origin_lon_deg, "origin")
    lat0, lon0, h0 = float(origin_lat_deg), float(origin_lon_deg), float(origin_alt)
    d = np.zeros(np.broadcast(n, e).shape)
    for _ in range(_INVERSE_ITERATIONS):
        lat, lon, _ = pymap3d.ned2geodetic(n, e, d, lat0, lon0, h0)
        _, _, d = pymap3d.geodetic2ned(lat, lon, alt, lat0, lon0, h0)
    lat, lon, _ = pymap3d.ned2geodetic(n, e, d, lat0, lon0, h0)
    return lat, lon
