"""Path file export (CSV, GeoJSON, GPX, QGC plan, QGC WPL): the reader reads back what the
writers write, and the files have the structure their tools expect."""

import json
import math
import xml.etree.ElementTree as ET

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from test_path_io import meridian_m_per_deg, parallel_m_per_deg

from usvgnc.errors import PathError
from usvgnc.paths.builders import polyline
from usvgnc.paths.export import (
    EXPORT_FORMATS,
    GEODETIC_FORMATS,
    path_csv,
    path_gpx,
    path_plan,
    path_wpl,
    save_path_file,
    write_path,
)
from usvgnc.paths.io import load_path_file

ORIGIN = (44.4, 8.9)  # Genoa harbour
POINTS = np.array([[0.0, 0.0], [120.0, 15.5], [180.25, 140.0], [60.0, 260.0], [-40.0, 200.0]])


def points_of(path) -> np.ndarray:
    return np.column_stack([path.arrays.x, path.arrays.y])


def write(tmp_path, fmt, points, origin=None, waypoints=False):
    file = tmp_path / ("p" + EXPORT_FORMATS[fmt])
    file.write_text(write_path(fmt, points, origin, waypoints=waypoints))
    return file


def test_local_csv_round_trips_exactly(tmp_path):
    file = write(tmp_path, "csv", POINTS)
    assert file.read_text().splitlines()[0] == "x,y"
    back = load_path_file(file)
    np.testing.assert_allclose(points_of(back), POINTS, rtol=0, atol=1e-6)
    assert back.geodetic_origin is None


@pytest.mark.parametrize("fmt", ["csv", *GEODETIC_FORMATS])
def test_geodetic_files_read_back_to_the_points(tmp_path, fmt):
    file = write(tmp_path, fmt, POINTS, ORIGIN)
    back = load_path_file(file, origin=ORIGIN, as_waypoints=False)
    np.testing.assert_allclose(points_of(back), POINTS, rtol=0, atol=1e-3)
    assert back.geodetic_origin == ORIGIN


def test_latitude_and_longitude_written_are_the_wgs84_ones(tmp_path):
    # 100 m north and 100 m east of the origin, by the radii of curvature of the ellipsoid
    # (independent of pymap3d; the plane's curvature is ~1e-3 m at 100 m, 1e-8 deg).
    text = path_csv([[0.0, 0.0], [100.0, 0.0], [0.0, 100.0]], ORIGIN)
    rows = [tuple(map(float, r.split(","))) for r in text.splitlines()[1:]]
    assert rows[0] == pytest.approx(ORIGIN, abs=1e-12)
    assert rows[1][0] - ORIGIN[0] == pytest.approx(100.0 / meridian_m_per_deg(ORIGIN[0]),
                                                   abs=1e-8)
    assert rows[1][1] == pytest.approx(ORIGIN[1], abs=1e-12)
    assert rows[2][1] - ORIGIN[1] == pytest.approx(100.0 / parallel_m_per_deg(ORIGIN[0]),
                                                   abs=1e-8)


@pytest.mark.parametrize(("fmt", "waypoints"), [("gpx", True), ("plan", None),
                                                ("waypoints", None)])
def test_waypoint_files_are_read_as_waypoints(tmp_path, fmt, waypoints):
    file = write(tmp_path, fmt, POINTS, ORIGIN, waypoints=bool(waypoints))
    read = load_path_file(file, origin=ORIGIN, turn_radius_m=12.0)
    expected = polyline(POINTS, 12.0)
    assert read.n_samples == expected.n_samples
    np.testing.assert_allclose(points_of(read), points_of(expected), rtol=0, atol=1e-3)


def test_gpx_samples_are_a_track_and_waypoints_a_route(tmp_path):
    ns = {"g": "http://www.topografix.com/GPX/1/1"}
    track = ET.fromstring(path_gpx(POINTS, ORIGIN, waypoints=False).encode())
    route = ET.fromstring(path_gpx(POINTS, ORIGIN, waypoints=True).encode())
    assert len(track.findall("g:trk/g:trkseg/g:trkpt", ns)) == len(POINTS)
    assert not track.findall(".//g:rtept", ns)
    assert len(route.findall("g:rte/g:rtept", ns)) == len(POINTS)
    assert not route.findall(".//g:trkpt", ns)
    samples = load_path_file(write(tmp_path, "gpx", POINTS, ORIGIN), origin=ORIGIN)
    np.testing.assert_allclose(points_of(samples), POINTS, rtol=0, atol=1e-3)


def test_plan_is_a_qgroundcontrol_mission_of_nav_waypoints():
    doc = json.loads(path_plan(POINTS, ORIGIN))
    assert doc["fileType"] == "Plan"
    mission = doc["mission"]
    assert mission["plannedHomePosition"][:2] == list(ORIGIN)
    assert mission["vehicleType"] == 11  # MAV_TYPE_SURFACE_BOAT
    assert mission["firmwareType"] == 3  # MAV_AUTOPILOT_ARDUPILOTMEGA
    items = mission["items"]
    assert [i["command"] for i in items] == [16] * len(POINTS)
    assert [i["doJumpId"] for i in items] == list(range(1, len(POINTS) + 1))
    assert all(i["type"] == "SimpleItem" and len(i["params"]) == 7 for i in items)
    assert items[0]["params"][4:6] == pytest.approx(list(ORIGIN), abs=1e-12)


def test_wpl_has_home_row_zero_then_one_row_per_waypoint():
    lines = path_wpl(POINTS, ORIGIN).splitlines()
    assert lines[0] == "QGC WPL 110"
    rows = [ln.split("\t") for ln in lines[1:]]
    assert all(len(r) == 12 for r in rows)
    assert [int(r[0]) for r in rows] == list(range(len(POINTS) + 1))
    home = rows[0]
    assert (int(home[1]), int(home[3])) == (1, 16)  # current, NAV_WAYPOINT
    assert (float(home[8]), float(home[9])) == pytest.approx(ORIGIN, abs=1e-12)
    assert {int(r[2]) for r in rows[1:]} == {3}  # MAV_FRAME_GLOBAL_RELATIVE_ALT


@pytest.mark.parametrize("fmt", GEODETIC_FORMATS)
def test_geodetic_formats_need_an_origin(fmt):
    with pytest.raises(PathError, match=rf"^{fmt}: needs a geodetic origin"):
        write_path(fmt, POINTS)


@pytest.mark.parametrize(("points", "origin", "message"), [
    ([[0.0, 0.0]], None, "needs at least 2 points, got 1"),
    ([[0.0, 0.0], [math.nan, 1.0]], None, "point 1: NaN or infinite coordinate"),
    ([1.0, 2.0, 3.0], None, "points must be a list of"),
    (POINTS, (91.0, 0.0), "origin must be a latitude within"),
    (POINTS, (44.0, "east"), "origin must be"),
])
def test_bad_points_or_origin_are_one_line_errors(points, origin, message):
    with pytest.raises(PathError, match=message) as info:
        write_path("csv", points, origin)
    assert "\n" not in str(info.value)
    assert str(info.value).startswith("csv: ")


def test_unknown_format_and_extension_are_errors(tmp_path):
    with pytest.raises(PathError, match="unknown path export format 'kml'"):
        write_path("kml", POINTS)
    with pytest.raises(PathError, match=r"^route\.kml: unknown path file type '\.kml'"):
        save_path_file(tmp_path / "route.kml", POINTS)


def test_save_path_file_picks_the_format_by_extension(tmp_path):
    file = save_path_file(tmp_path / "mission.waypoints", POINTS, ORIGIN)
    assert file.read_text().startswith("QGC WPL 110\n")
    back = load_path_file(file, origin=ORIGIN, as_waypoints=False)
    np.testing.assert_allclose(points_of(back), POINTS, rtol=0, atol=1e-3)
    with pytest.raises(PathError, match=r"^track\.gpx: needs a geodetic origin"):
        save_path_file(tmp_path / "track.gpx", POINTS)


def test_a_path_object_exports_its_samples(tmp_path):
    path = polyline(POINTS, 10.0, step_m=5.0)
    file = save_path_file(tmp_path / "p.csv", path)
    np.testing.assert_allclose(points_of(load_path_file(file)), points_of(path), atol=1e-6)


_coordinate = st.floats(-5000.0, 5000.0, allow_nan=False)


@settings(max_examples=25, deadline=None)
@given(points=st.lists(st.tuples(_coordinate, _coordinate), min_size=2, max_size=12),
       lat0=st.floats(-70.0, 70.0), lon0=st.floats(-179.9, 179.9),
       fmt=st.sampled_from(["csv", *GEODETIC_FORMATS]))
def test_round_trip_anywhere_on_earth(tmp_path_factory, points, lat0, lon0, fmt):
    p = np.array(points)
    keep = np.concatenate([[True], np.hypot(*np.diff(p, axis=0).T) > 1e-2])
    p = p[keep]
    # the reader refuses a path that doubles back on itself, whatever the file
    if p.shape[0] < 2 or (p.shape[0] > 2 and np.min(np.hypot(*(p[2:] - p[:-2]).T)) < 1e-2):
        return
    file = tmp_path_factory.mktemp("rt") / ("p" + EXPORT_FORMATS[fmt])
    file.write_text(write_path(fmt, p, (lat0, lon0)))
    back = load_path_file(file, origin=(lat0, lon0), as_waypoints=False)
    np.testing.assert_allclose(points_of(back), p, rtol=0, atol=1e-3)
