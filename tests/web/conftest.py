"""Fixtures of the browser tests: the web server in a thread, and headless chromium.

The browser is Debian's chromium (``/usr/bin/chromium``) driven by Playwright's Python API.
Where it (or Playwright) is missing the tests are skipped with the reason, except in CI
(the ``CI`` environment variable set), where they fail: CI must run them.
"""

from __future__ import annotations

import os
import shutil
import socket
import threading
import time
from collections.abc import Iterator
from dataclasses import dataclass, field
from pathlib import Path

import pytest

CHROMIUM = "/usr/bin/chromium"
TOKEN = "browser-test-token-0123456789"
"""The session token of the test server (what ``usvgnc serve --token`` would set)."""
CHROMIUM_ARGS = ["--no-sandbox", "--disable-gpu", "--disable-background-networking",
                 "--disable-component-update", "--disable-sync", "--no-first-run",
                 "--disable-default-apps", "--disable-extensions"]
VIEWPORT = {"width": 1440, "height": 900}
SERVER_START_TIMEOUT_S = 20.0
PAGE_TIMEOUT_MS = 10_000
"""Longest wait for anything on a page (the server's kernels are compiled, or loaded from
numba's cache, before the first page opens)."""


def pytest_configure(config):
    config.addinivalue_line("markers", "browser: drives a headless browser (Playwright)")


def _unavailable(reason: str):
    if os.environ.get("CI"):
        pytest.fail(f"{reason} (CI is set: the browser tests must run)")
    pytest.skip(reason)


@dataclass
class LiveServer:
    """A running ``create_app(TOKEN)`` server: its base URL and the page's URL."""

    base_url: str
    token: str
    app: object

    @property
    def page_url(self) -> str:
        return f"{self.base_url}/?token={self.token}"

    @property
    def ws_url(self) -> str:
        return self.base_url.replace("http://", "ws://", 1)


@pytest.fixture(scope="session")
def live_server() -> Iterator[LiveServer]:
    """The web GUI's server on a free loopback port, run by uvicorn in a thread."""
    import uvicorn

    import usvgnc
    from usvgnc.cli.serve import UVICORN_WS
    from usvgnc.web.server import create_app

    # compile (or load) the simulator's kernels now, not during a page's first run
    usvgnc.simulate({"path": {"kind": "line", "points": [[0.0, 0.0], [50.0, 0.0]]},
                     "simulation": {"duration": 1.0}})
    app = create_app(TOKEN)
    sock = socket.socket(socket.AF_INET, socket.SOCK_STREAM)
    sock.bind(("127.0.0.1", 0))
    port = sock.getsockname()[1]
    config = uvicorn.Config(app, ws=UVICORN_WS, log_level="warning", access_log=False,
                            lifespan="off")  # as usvgnc serve runs it
    server = uvicorn.Server(config)
    thread = threading.Thread(target=server.run, kwargs={"sockets": [sock]},
                              name="usvgnc-test-server", daemon=True)
    thread.start()
    deadline = time.monotonic() + SERVER_START_TIMEOUT_S
    while not server.started:
        if not thread.is_alive() or time.monotonic() > deadline:
            sock.close()
            raise RuntimeError("the test server did not start")
        time.sleep(0.02)
    try:
        yield LiveServer(f"http://127.0.0.1:{port}", TOKEN, app)
    finally:
        server.should_exit = True
        thread.join(timeout=10)
        sock.close()


@pytest.fixture(scope="module")
def browser() -> Iterator[object]:
    """Headless chromium (Debian's), one per test module.

    Not one per session: while Playwright's sync API runs it holds an asyncio loop running
    in the main thread, and ``asyncio.run`` in a later module's test would fail."""
    if not Path(CHROMIUM).exists() and not shutil.which("chromium"):
        _unavailable(f"{CHROMIUM} is missing (apt-get install chromium)")
    try:
        from playwright.sync_api import sync_playwright
    except ImportError:
        _unavailable("playwright (python) is not installed (pip install playwright)")
    with sync_playwright() as pw:
        b = pw.chromium.launch(executable_path=CHROMIUM, headless=True, args=CHROMIUM_ARGS)
        try:
            yield b
        finally:
            b.close()


@dataclass
class PageLog:
    """What a page did: every request and WebSocket URL, console errors, uncaught
    exceptions."""

    requests: list[str] = field(default_factory=list)
    console_errors: list[str] = field(default_factory=list)
    page_errors: list[str] = field(default_factory=list)


@pytest.fixture
def gui(browser, live_server):
    """A fresh page of the GUI (its own browser context), loaded and ready, and its log."""
    context = browser.new_context(viewport=VIEWPORT, accept_downloads=True)
    page = context.new_page()
    page.set_default_timeout(PAGE_TIMEOUT_MS)
    log = PageLog()
    page.on("request", lambda req: log.requests.append(req.url))
    page.on("websocket", lambda ws: log.requests.append(ws.url))
    page.on("console", lambda msg: log.console_errors.append(msg.text)
            if msg.type == "error" else None)
    page.on("pageerror", lambda exc: log.page_errors.append(str(exc)))
    page.goto(live_server.page_url)
    page.wait_for_function("() => window.usvgnc && window.usvgnc.state().ready")
    try:
        yield page, log
    finally:
        context.close()
