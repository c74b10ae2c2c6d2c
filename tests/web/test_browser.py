"""The web page in a real browser (headless chromium via Playwright), against the server.

What an operator does: draw a path by clicking the map, run it and watch the vehicle,
the plots and the metrics; import a file, be told why a bad one is refused; supervise a
live run and stop it. The truth the page is checked against is computed here
independently: the same scenario through :func:`usvgnc.simulate`, the same GPX file through
the geodesy of :mod:`usvgnc.geo.geodesy`, the commands as a fake runtime receives them.

With ``USVGNC_SCREENSHOT=docs/img/gui.png`` the side-by-side test writes the screenshot of
the README and docs/gui.md there.
"""

from __future__ import annotations

import json
import math
import os
import re
import time
from pathlib import Path

import numpy as np
import pytest

import usvgnc
from usvgnc.geo.geodesy import geodetic_to_ned, ned_to_geodetic
from usvgnc.paths.io import load_path_file
from usvgnc.sim.scenario import Scenario

pytestmark = pytest.mark.browser

ROOT = Path(__file__).resolve().parents[2]
STATIC = ROOT / "src" / "usvgnc" / "web" / "static"
DURATION_S = 60.0
RUN_COLOR_A = (0x82, 0x50, 0xDF)  # app.js COLORS.A
MAIN_TESTIDS = ("map", "run", "pause", "reset", "import-file", "metrics", "error")


# ----------------------------------------------------------------------------- helpers
def state(page) -> dict:
    return page.evaluate("() => window.usvgnc.state()")


def map_centre(page) -> tuple[float, float]:
    box = page.get_by_test_id("map").bounding_box()
    return box["x"] + box["width"] / 2, box["y"] + box["height"] / 2


def click_map(page, offsets_px, **kwargs) -> None:
    """Click the map at offsets (right, down) in CSS pixels from its centre."""
    cx, cy = map_centre(page)
    for dx, dy in offsets_px:
        page.mouse.click(cx + dx, cy + dy, **kwargs)


def set_field(page, key: str, value) -> None:
    """Type a value into the scenario form's field of a dotted key."""
    field = page.locator(f'input[data-key="{key}"]').first
    field.fill(str(value))
    field.dispatch_event("change")


def wait_preview(page) -> None:
    page.wait_for_function("() => { const s = window.usvgnc.state();"
                           " return s.preview !== null && s.preview.n > 1; }")


def assert_clean(log, server, refused=()) -> None:
    """Every request went to the server's origin; nothing went wrong in the page.

    ``refused``: HTTP statuses the test provoked; chromium logs each such answer as a
    console error ("Failed to load resource"), which is then no fault of the page.
    """
    own = (server.base_url + "/", "blob:" + server.base_url + "/", server.ws_url + "/")
    foreign = [u for u in log.requests if not u.startswith(own)]
    assert not foreign, f"requests outside the server's origin: {foreign}"
    assert not log.page_errors, log.page_errors
    expected = tuple(f"the server responded with a status of {code} " for code in refused)
    errors = [m for m in log.console_errors
              if not (m.startswith("Failed to load resource") and any(e in m for e in expected))]
    assert not errors, errors


ZIGZAG_PX = [(-240, 120), (-80, -60), (60, 40), (240, -120)]


def draw_path(page, size=1.0) -> list[list[float]]:
    """Click four waypoints of a zig-zag; the path's points as the page holds them."""
    click_map(page, [(dx * size, dy * size) for dx, dy in ZIGZAG_PX])
    wait_preview(page)
    return state(page)["path"]["points"]


def wait_playing(page) -> dict:
    page.wait_for_function("() => { const r = window.usvgnc.state().run;"
                           " return r !== null && r.t > 0; }")
    return state(page)["run"]


# ----------------------------------------------------------------------------- tests
def test_static_files_name_no_other_origin():
    """No URL of another host, no inline script or handler (the server's CSP forbids them)."""
    files = sorted(STATIC.iterdir())
    assert {f.name for f in files} >= {"index.html", "app.js", "style.css"}
    for f in files:
        text = f.read_text()
        if f.suffix == ".svg":
            text = text.replace('xmlns="http://www.w3.org/2000/svg"', "")
        assert not re.search(r"\b(?:https?|wss?|ftp)://|//[a-z0-9-]+\.[a-z]{2,}/", text,
                             re.I), f.name
        if f.suffix == ".css":
            assert "@import" not in text and "url(" not in text, f.name
    html = (STATIC / "index.html").read_text()
    assert not re.search(r"<script(?![^>]*\bsrc=)[^>]*>", html)
    assert not re.search(r"\son[a-z]+\s*=", html, re.I)
    assert not re.search(r"\sstyle\s*=", html, re.I) and "<style" not in html
    for ref in re.findall(r'\b(?:src|href)="([^"]*)"', html):
        assert ref.startswith("/static/"), ref


def test_page_offers_its_controls_and_asks_nothing_outside(gui, live_server):
    page, log = gui
    for testid in MAIN_TESTIDS:
        assert page.get_by_test_id(testid).count() == 1, testid
    assert page.get_by_test_id("error").inner_text() == ""
    # the law and the plant are chosen at the top of the form
    assert page.locator('#main-settings select[data-key="guidance.law"]').count() == 1
    assert page.locator('#main-settings select[data-key="vehicle.model"]').count() == 1
    laws = page.locator('select[data-key="guidance.law"] option').all_inner_texts()
    assert set(laws) == set(Scenario.model_json_schema()["$defs"]
                            ["GuidanceSection"]["properties"]["law"]["enum"])
    # the form says units and ranges, from the schema
    u_bar = page.locator('input[data-key="speed.u_bar"]')
    assert (u_bar.get_attribute("min"), u_bar.get_attribute("max")) == ("0", "3")
    assert page.locator('[data-key="speed.u_bar"] .unit').first.text_content().strip() == "m/s"
    assert state(page)["path"]["n_points"] == 0
    assert_clean(log, live_server)


def test_page_without_the_token_says_so(browser, live_server):
    context = browser.new_context()
    try:
        page = context.new_page()
        page.goto(live_server.base_url + "/")
        error = page.get_by_test_id("error")
        error.wait_for(state="visible")
        assert "token" in error.inner_text()
    finally:
        context.close()


def test_clicks_draw_a_path_north_up_east_right(gui, live_server):
    page, log = gui
    v = state(page)["view"]
    offsets = [(-240, 120), (-80, -60), (60, 40), (240, -120)]
    click_map(page, offsets)
    wait_preview(page)
    s = state(page)
    assert s["path"]["kind"] == "polyline" and s["path"]["n_points"] == 4
    for (dx, dy), (n, e) in zip(offsets, s["path"]["points"], strict=True):
        # screen right is east, screen up is north, about the view's centre
        assert e == pytest.approx(v["center_e"] + dx / v["scale_px_m"], abs=0.02)
        assert n == pytest.approx(v["center_n"] - dy / v["scale_px_m"], abs=0.02)
    # right-click deletes a waypoint; undo brings it back
    cx, cy = map_centre(page)
    page.mouse.click(cx + offsets[1][0], cy + offsets[1][1], button="right")
    page.wait_for_function("() => window.usvgnc.state().path.n_points === 3")
    page.get_by_role("button", name="Undo").click()
    page.wait_for_function("() => window.usvgnc.state().path.n_points === 4")
    # a drag moves a waypoint, and does not add one
    page.mouse.move(cx + offsets[3][0], cy + offsets[3][1])
    page.mouse.down()
    page.mouse.move(cx + offsets[3][0] - 30, cy + offsets[3][1] + 20, steps=4)
    page.mouse.up()
    moved = state(page)["path"]["points"]
    assert len(moved) == 4
    assert moved[3][1] == pytest.approx(s["path"]["points"][3][1] - 30 / v["scale_px_m"], abs=0.05)
    # shift+click on a leg inserts a waypoint between its ends
    mid = ((offsets[0][0] + offsets[1][0]) / 2, (offsets[0][1] + offsets[1][1]) / 2)
    page.keyboard.down("Shift")
    page.mouse.click(cx + mid[0], cy + mid[1])
    page.keyboard.up("Shift")
    page.wait_for_function("() => window.usvgnc.state().path.n_points === 5")
    assert state(page)["path"]["points"][1][1] == pytest.approx(
        v["center_e"] + mid[0] / v["scale_px_m"], abs=0.05)
    # the path preview (curvature plot) comes from the server: a polyline of 10 m corners
    wait_preview(page)
    assert page.get_by_test_id("path-info").inner_text().startswith("length ")
    # the wheel zooms in about the cursor: the point under it stays there
    box = page.get_by_test_id("map").bounding_box()
    local = [box["width"] / 2 + 100, box["height"] / 2 - 50]
    under = page.evaluate("([x, y]) => window.usvgnc.toWorld(x, y)", local)
    page.mouse.move(box["x"] + local[0], box["y"] + local[1])
    page.mouse.wheel(0, -300)
    page.wait_for_function(f"() => window.usvgnc.state().view.scale_px_m > {v['scale_px_m']}")
    after = page.evaluate("([x, y]) => window.usvgnc.toWorld(x, y)", local)
    assert after == pytest.approx(under, abs=1e-6)
    assert state(page)["path"]["n_points"] == 5  # zooming edits nothing
    assert_clean(log, live_server)


def test_run_shows_the_vehicle_moving_the_plots_and_the_metrics(gui, live_server):
    page, log = gui
    points = draw_path(page)
    set_field(page, "simulation.duration", DURATION_S)
    page.get_by_test_id("run").click()
    first = wait_playing(page)
    wall0 = time.monotonic()
    page.wait_for_timeout(700)
    second = state(page)["run"]
    wall1 = time.monotonic()
    plot0 = page.get_by_test_id("plot-y1").screenshot()
    page.wait_for_timeout(300)
    plot1 = page.get_by_test_id("plot-y1").screenshot()

    # the same scenario simulated here: the page shows that run, at the time it says
    expected = usvgnc.simulate({"path": {"kind": "polyline", "points": points,
                                         "turn_radius": 10.0},
                                "simulation": {"duration": DURATION_S}})
    traj = expected.trajectory
    assert second["t_end"] == pytest.approx(DURATION_S)
    for snap in (first, second):
        x = np.interp(snap["t"], traj["t"], traj["x"])
        y = np.interp(snap["t"], traj["t"], traj["y"])
        assert snap["vehicle"]["x"] == pytest.approx(x, abs=1e-6)
        assert snap["vehicle"]["y"] == pytest.approx(y, abs=1e-6)
    assert second["t"] > first["t"] + 1.0  # 10x speed-up: about 7 s of run in 0.7 s
    moved_m = math.hypot(second["vehicle"]["x"] - first["vehicle"]["x"],
                         second["vehicle"]["y"] - first["vehicle"]["y"])
    assert moved_m > 1.0
    assert (second["frames"] - first["frames"]) / (wall1 - wall0) >= 10.0  # map redraws
    assert second["plot_t"] > first["plot_t"]
    assert plot0 != plot1  # the time series grew on the canvas

    # the metrics panel holds the run's metrics
    for key in ("max_abs_y1_m", "rms_y1_after_convergence_m", "mean_surge_m_s"):
        cell = page.locator(f'[data-testid=metrics] tr[data-metric="{key}"] td').first
        assert float(cell.inner_text()) == pytest.approx(expected.metrics[key], rel=2e-3,
                                                         abs=1e-9)
    assert state(page)["metrics"][0]["max_abs_y1_m"] == pytest.approx(
        expected.metrics["max_abs_y1_m"], rel=1e-9)

    # pause stops the clock; the boat is drawn where the state says it is
    page.get_by_test_id("pause").click()
    paused = state(page)["run"]
    assert not paused["playing"]
    page.wait_for_timeout(150)
    assert state(page)["run"]["t"] == paused["t"]
    rgb = page.evaluate("""([n, e]) => {
        const [sx, sy] = window.usvgnc.toScreen(n, e);
        const c = document.querySelector('[data-testid=map]');
        const k = c.width / c.getBoundingClientRect().width;
        return Array.from(c.getContext('2d').getImageData(
            Math.round(sx * k), Math.round(sy * k), 1, 1).data).slice(0, 3); }""",
                        [paused["vehicle"]["x"], paused["vehicle"]["y"]])
    assert max(abs(a - b) for a, b in zip(rgb, RUN_COLOR_A, strict=True)) <= 40, rgb
    # step moves one sample on, reset goes back to the start
    page.get_by_test_id("step").click()
    stepped = state(page)["run"]["t"]
    assert stepped == pytest.approx(traj["t"][np.searchsorted(traj["t"], paused["t"],
                                                              side="right")], abs=1e-9)
    page.get_by_test_id("reset").click()
    reset = state(page)["run"]
    assert reset["t"] == 0 and not reset["playing"]
    assert reset["vehicle"]["x"] == pytest.approx(traj["x"][0], abs=1e-9)

    # the trajectory downloads as the server's trajectory.csv
    with page.expect_download() as info:
        page.get_by_role("button", name="trajectory A (CSV)").click()
    header = Path(info.value.path()).read_text().splitlines()[0].split(",")
    assert header[:18] == ["t", "x", "y", "psi", "u", "v", "r", "U", "chi", "s", "s1", "y1",
                           "beta", "phi", "u_ref", "r_ref", "n", "delta"]
    assert_clean(log, live_server)


def test_two_runs_side_by_side(gui, live_server):
    page, log = gui
    points = draw_path(page, size=0.4)  # corners within the minute
    set_field(page, "simulation.duration", DURATION_S)
    page.get_by_test_id("b-enabled").check()  # B: speed adaptation off (A has it on)
    page.get_by_test_id("run").click()
    page.wait_for_function("() => { const r = window.usvgnc.state().run;"
                           " return r !== null && r.t > 40; }")
    page.get_by_test_id("pause").click()
    s = state(page)
    a, b = s["run"]["vehicles"]
    assert (a["label"], b["label"]) == ("A", "B")
    assert math.hypot(a["x"] - b["x"], a["y"] - b["y"]) > 0.5  # adaptation slows A
    heads = page.locator("[data-testid=metrics] thead th").all_inner_texts()
    assert heads == ["metric", "run A", "run B"]
    expected_b = usvgnc.simulate({"path": {"kind": "polyline", "points": points,
                                           "turn_radius": 10.0},
                                  "speed": {"adaptation": False},
                                  "simulation": {"duration": DURATION_S}})
    assert s["metrics"][1]["mean_surge_m_s"] == pytest.approx(
        expected_b.metrics["mean_surge_m_s"], rel=1e-9)
    assert s["metrics"][0]["mean_surge_m_s"] < s["metrics"][1]["mean_surge_m_s"]
    shot = os.environ.get("USVGNC_SCREENSHOT")
    if shot:
        out = Path(shot) if Path(shot).is_absolute() else ROOT / shot
        out.parent.mkdir(parents=True, exist_ok=True)
        page.get_by_role("button", name="Fit").click()
        page.wait_for_timeout(100)
        page.screenshot(path=str(out))
    assert_clean(log, live_server)


GPX_ROUTE = [(44.40000, 8.93000), (44.40090, 8.93010), (44.40120, 8.93150),
             (44.40030, 8.93260)]


def _gpx(points) -> str:
    pts = "\n".join(f'    <rtept lat="{lat}" lon="{lon}"></rtept>' for lat, lon in points)
    return ('<?xml version="1.0" encoding="UTF-8"?>\n'
            '<gpx version="1.1" creator="test" xmlns="http://www.topografix.com/GPX/1/1">\n'
            f"  <rte>\n    <name>harbour</name>\n{pts}\n  </rte>\n</gpx>\n")


def test_import_gpx_then_a_bad_file_changes_nothing(gui, live_server, tmp_path):
    page, log = gui
    route = tmp_path / "harbour.gpx"
    route.write_text(_gpx(GPX_ROUTE))
    page.get_by_test_id("import-file").set_input_files(str(route))
    page.wait_for_function("() => window.usvgnc.state().path.n_points === 4")
    wait_preview(page)
    s = state(page)
    assert s["path"]["kind"] == "polyline"  # a GPX route: waypoints, corners rounded
    lat0, lon0 = GPX_ROUTE[0]
    for (lat, lon), (n, e) in zip(GPX_ROUTE, s["path"]["points"], strict=True):
        north, east = geodetic_to_ned(lat, lon, lat0, lon0)
        assert n == pytest.approx(float(north), abs=0.01)
        assert e == pytest.approx(float(east), abs=0.01)
    # the file's first point became the origin; the cursor readout gives lat/lon about it
    assert float(page.locator('input[data-key="geo.origin"]').first.input_value()) == lat0
    cx, cy = map_centre(page)
    page.mouse.move(cx + 37, cy - 23)
    n, e = page.evaluate("([x, y]) => window.usvgnc.toWorld(x, y)",
                         [37 + page.get_by_test_id("map").bounding_box()["width"] / 2,
                          -23 + page.get_by_test_id("map").bounding_box()["height"] / 2])
    text = page.locator("#readout-geo").inner_text()
    shown_lat, shown_lon = (float(part.split("°")[0]) for part in text.split("N")[0:2])
    lat, lon = ned_to_geodetic(n, e, lat0, lon0)
    north_err, east_err = geodetic_to_ned(shown_lat, shown_lon, float(lat), float(lon))
    assert math.hypot(float(north_err), float(east_err)) < 1.0
    # the readout's geodesy 2 km out, against the server's (the brief's 1 m bound)
    for north, east in [(1414.0, 1414.0), (-2000.0, 0.0), (0.0, -2000.0), (-1414.0, 1414.0)]:
        js_lat, js_lon = page.evaluate(
            "async ([o, n, e]) => (await import('/static/geo.js')).nedToGeodetic(o, n, e)",
            [[lat0, lon0], north, east])
        got_n, got_e = geodetic_to_ned(js_lat, js_lon, lat0, lon0)
        assert math.hypot(float(got_n) - north, float(got_e) - east) < 1.0

    # exported as GPX (about the same origin) it reads back as the same waypoints
    with page.expect_download() as info:
        page.get_by_role("button", name="GPX", exact=True).click()
    exported = tmp_path / "exported.gpx"
    info.value.save_as(exported)
    back = load_path_file(exported, (lat0, lon0), as_waypoints=False)
    assert np.column_stack([back.arrays.x, back.arrays.y]) == pytest.approx(
        np.array(s["path"]["points"]), abs=0.01)

    before = s["path"]
    bad = tmp_path / "garbage.gpx"
    bad.write_text("this is <not a gpx file")
    page.get_by_test_id("import-file").set_input_files(str(bad))
    error = page.get_by_test_id("error")
    error.wait_for(state="visible")
    message = error.inner_text()
    assert message.startswith("garbage.gpx") and "\n" not in message
    after = state(page)["path"]
    assert after["points"] == before["points"] and after["kind"] == before["kind"]
    assert after["version"] == before["version"]
    assert_clean(log, live_server, refused=(422,))


def test_bad_settings_are_named_next_to_their_field(gui, live_server):
    page, log = gui
    draw_path(page)
    page.locator('details[data-section="guidance"] > summary').click()
    set_field(page, "guidance.k1", -1)
    page.get_by_test_id("run").click()
    error = page.get_by_test_id("error")
    error.wait_for(state="visible")
    assert "guidance.k1" in error.inner_text()
    inline = page.locator('[data-error-for="guidance.k1"]')
    assert "greater than or equal to 0" in inline.inner_text()
    assert state(page)["run"] is None  # nothing ran
    # a path no boat can follow: the server's reason shows under the path
    set_field(page, "guidance.k1", 0.2)
    page.get_by_test_id("turn-radius").fill("500")
    page.get_by_test_id("turn-radius").dispatch_event("change")
    page.wait_for_function("() => document.querySelector('[data-testid=path-msg]')"
                           ".textContent.includes('too large')")
    assert state(page)["preview"] is None
    assert_clean(log, live_server, refused=(422,))


def _live_messages(t: float) -> list[dict]:
    """One guidance step of a fake ``usvgnc run``: the topics of runtime/topics.py."""
    x, y = 12.0 + t, -7.5
    return [
        {"topic": "/navigation", "data": {
            "t": t, "x": x, "y": y, "psi": math.radians(10.0), "u": 0.93, "r": 0.01,
            "vx": 0.9, "vy": 0.1, "current_n": 0.0, "current_e": 0.0, "lat_deg": None,
            "lon_deg": None, "fix_age_s": 0.4, "source": "sim"}},
        {"topic": "/guidance", "data": {
            "t": t, "s": 10.0 + t, "s_dot": 0.9, "s1": 0.1, "y1": 1.234, "beta": 0.05,
            "phi": -0.02, "c_c": 0.0, "psi_f": 0.0, "x_p": x, "y_p": 0.0, "u_ref": 1.0,
            "r_ref": 0.02, "mode": 0, "leg": 0, "direction": 1}},
        {"topic": "/timing", "data": {"t": t, "latency_s": 0.002, "period_s": 0.1,
                                      "missed": 0, "p50_s": 0.0015, "p99_s": 0.004}},
    ]


def test_supervise_a_live_run_and_stop_it(gui, live_server):
    from playwright.sync_api import expect  # waits for the page to get there
    from websockets.sync.client import connect

    page, log = gui
    page.get_by_test_id("tab-live").click()
    expect(page.get_by_test_id("stop")).to_be_disabled()  # nothing to stop yet
    url = f"{live_server.ws_url}/ws/runtime?token={live_server.token}"
    with connect(url, open_timeout=5) as runtime:
        runtime.send(json.dumps({"topic": "/path", "data": {
            "t": 0.0, "s": [0.0, 100.0], "x": [0.0, 100.0], "y": [0.0, 0.0],
            "psi_f": [0.0, 0.0], "c_c": [0.0, 0.0], "closed": False, "length_m": 100.0}}))
        runtime.send(json.dumps({"topic": "/event", "data": {
            "t": 0.0, "kind": "mode", "detail": "GUIDED"}}))
        for k in range(5):
            for msg in _live_messages(0.1 * k):
                runtime.send(json.dumps(msg))
        page.wait_for_function("() => { const l = window.usvgnc.state().live;"
                               " return l.runtime_connected && l.trail === 5; }")
        live = state(page)["live"]
        assert live["vehicle"]["x"] == pytest.approx(12.4)
        assert live["vehicle"]["y"] == pytest.approx(-7.5)
        assert live["path_points"] == 2
        assert page.get_by_test_id("live-y1").inner_text() == "1.23 m"
        assert page.get_by_test_id("live-u").inner_text() == "0.93 / 1.00 m/s"
        assert page.get_by_test_id("live-mode").inner_text() == "GUIDED · follow"
        assert "p99 4.0 ms" in page.get_by_test_id("live-timing").inner_text()

        # STOP asks for a confirmation: the first click sends nothing
        stop = page.get_by_test_id("stop")
        expect(stop).to_be_enabled()
        stop.click()
        with pytest.raises(TimeoutError):
            runtime.recv(timeout=0.5)
        page.get_by_test_id("stop-cancel").click()
        stop.click()
        page.get_by_test_id("stop-confirm").click()
        assert json.loads(runtime.recv(timeout=5)) == {"command": "stop"}
        page.wait_for_function("() => document.querySelector('[data-testid=command-msg]')"
                               ".textContent.startsWith('stop sent')")

        # a drawn path goes to the vehicle only through the dialog's confirmation
        click_map(page, [(-100, 50), (120, -40)])
        wait_preview(page)
        drawn = state(page)["path"]["table"]
        page.get_by_test_id("upload-path").click()
        page.get_by_test_id("upload-cancel").click()
        with pytest.raises(TimeoutError):
            runtime.recv(timeout=0.5)
        page.get_by_test_id("upload-path").click()
        page.get_by_test_id("upload-confirm").click()
        command = json.loads(runtime.recv(timeout=5))
        assert command["command"] == "path"
        assert command["path"]["kind"] == "polyline"
        assert command["path"]["points"] == drawn["points"]
        assert command["origin"] is None
    page.wait_for_function("() => !window.usvgnc.state().live.runtime_connected")
    expect(page.get_by_test_id("stop")).to_be_disabled()
    assert_clean(log, live_server)
