"""Live supervision through the web server: a fake ``usvgnc run`` publisher on
``/ws/runtime``, pages on ``/ws/live``, operator commands over HTTP. A real uvicorn server
(as ``usvgnc serve`` runs it) and the ``websockets`` client the runtime uses."""

import asyncio
import json
import math
import socket
import threading
import time

import httpx
import pytest
import uvicorn
from websockets.exceptions import ConnectionClosed, InvalidStatus
from websockets.sync.client import connect

from usvgnc.cli.serve import UVICORN_WS
from usvgnc.runtime.topics import TOPICS
from usvgnc.web.live import _QUEUE_MESSAGES, LiveRelay, _Subscriber
from usvgnc.web.server import create_app

TOKEN = "live-test-token-0123456789"
AUTH = {"Authorization": f"Bearer {TOKEN}"}
RECV_TIMEOUT_S = 5.0
NAV = {"t": 1.5, "x": 10.0, "y": -3.0, "psi": 0.2, "u": 1.0, "r": 0.01, "vx": 1.0,
       "vy": 0.2, "current_n": 0.0, "current_e": 0.0, "lat_deg": 44.4, "lon_deg": 8.9,
       "fix_age_s": 0.1, "source": "mavlink"}
TIMING = {"t": 1.5, "latency_s": 0.002, "period_s": 0.1, "missed": 0, "p50_s": 0.002,
          "p99_s": 0.004}
POLYLINE = {"kind": "polyline", "points": [[0.0, 0.0], [100.0, 0.0], [100.0, 80.0]],
            "turn_radius": 15.0}


class Server:
    """``create_app(TOKEN)`` served by uvicorn in a thread on a free loopback port."""

    def __init__(self):
        self.relay = LiveRelay()
        self.sock = socket.socket(socket.AF_INET, socket.SOCK_STREAM)
        self.sock.bind(("127.0.0.1", 0))
        self.port = self.sock.getsockname()[1]
        config = uvicorn.Config(create_app(TOKEN, supervisor=self.relay), ws=UVICORN_WS,
                                log_level="warning", lifespan="off")
        self.server = uvicorn.Server(config)
        self.thread = threading.Thread(target=self.server.run,
                                       kwargs={"sockets": [self.sock]}, daemon=True)
        self.http = httpx.Client(base_url=f"http://127.0.0.1:{self.port}", timeout=10.0,
                                 trust_env=False)

    def __enter__(self):
        self.thread.start()
        deadline = time.monotonic() + 20.0
        while not self.server.started:
            assert self.thread.is_alive() and time.monotonic() < deadline, "no server"
            time.sleep(0.01)
        return self

    def __exit__(self, *exc):
        self.http.close()
        self.server.should_exit = True
        self.thread.join(10)
        self.sock.close()

    def ws(self, route: str, *, token: str | None = TOKEN, header: bool = True):
        url = f"ws://127.0.0.1:{self.port}{route}"
        headers = {}
        if token is not None and header:
            headers["Authorization"] = f"Bearer {token}"
        elif token is not None:
            url += f"?token={token}"
        return connect(url, additional_headers=headers, proxy=None, open_timeout=5)

    def wait_until(self, predicate, what: str):
        deadline = time.monotonic() + RECV_TIMEOUT_S
        while not predicate():
            assert time.monotonic() < deadline, f"timed out waiting for {what}"
            time.sleep(0.01)


@pytest.fixture
def server():
    with Server() as s:
        yield s


def recv(ws) -> dict:
    return json.loads(ws.recv(timeout=RECV_TIMEOUT_S))


def publish(ws, topic: str, data: dict) -> None:
    ws.send(json.dumps({"topic": topic, "data": data}))


def connected_status(page) -> bool:
    message = recv(page)
    assert message["topic"] == "/status"
    return message["data"]["connected"]


def test_pages_get_the_runtime_messages_and_the_link_status(server):
    with server.ws("/ws/live", header=False) as page:  # pages send the token in the query
        assert connected_status(page) is False
        with server.ws("/ws/runtime") as runtime:
            assert connected_status(page) is True
            publish(runtime, "/navigation", NAV)
            publish(runtime, "/timing", TIMING)
            assert recv(page) == {"topic": "/navigation", "data": NAV}
            assert recv(page) == {"topic": "/timing", "data": TIMING}
            live = server.http.get("/api/live", headers=AUTH).json()
            assert live["connected"] is True
            assert live["latest"] == {"/navigation": NAV, "/timing": TIMING}
            # a page that comes late gets the status and the latest of each topic
            with server.ws("/ws/live") as late:
                assert connected_status(late) is True
                assert [recv(late) for _ in range(2)] == [
                    {"topic": "/navigation", "data": NAV}, {"topic": "/timing", "data": TIMING}]
                newer = {**NAV, "t": 1.6, "x": 10.1}
                publish(runtime, "/navigation", newer)
                assert recv(page)["data"] == newer
                assert recv(late)["data"] == newer
        assert connected_status(page) is False
    live = server.http.get("/api/live", headers=AUTH).json()
    assert live["connected"] is False
    assert live["latest"]["/navigation"]["t"] == 1.6  # the last known state stays


def test_one_runtime_at_a_time(server):
    with server.ws("/ws/runtime") as first:
        with server.ws("/ws/runtime") as second, pytest.raises(ConnectionClosed) as closed:
            second.recv(timeout=RECV_TIMEOUT_S)
        assert closed.value.rcvd.code == 1008
        assert "another runtime is already connected" in closed.value.rcvd.reason
        publish(first, "/navigation", NAV)  # the first one is still served
        server.wait_until(lambda: "/navigation" in server.relay.latest, "the first runtime")
    server.wait_until(lambda: not server.relay.connected, "the disconnect")
    with server.ws("/ws/runtime"):  # and once it is gone, another may come
        server.wait_until(lambda: server.relay.connected, "the new runtime")
        assert server.relay.latest == {}  # a new run starts with nothing


@pytest.mark.parametrize("route", ["/ws/runtime", "/ws/live"])
def test_websockets_without_the_token_get_401(server, route):
    for token, header in ((None, True), ("wrong-token", True), ("wrong-token", False)):
        with pytest.raises(InvalidStatus) as refused:
            server.ws(route, token=token, header=header)
        assert refused.value.response.status_code == 401
    assert not server.relay.connected


def test_stop_goes_to_the_runtime_and_needs_a_post_with_the_token(server):
    assert server.http.post("/api/live/stop", headers=AUTH).status_code == 409
    with server.ws("/ws/runtime") as runtime:
        server.wait_until(lambda: server.relay.connected, "the runtime")
        assert server.http.post("/api/live/stop").status_code == 401
        assert server.http.get("/api/live/stop", headers=AUTH).status_code == 405
        r = server.http.post("/api/live/stop", headers=AUTH)
        assert r.status_code == 200 and r.json() == {"sent": "stop"}
        assert recv(runtime) == {"command": "stop"}
        with pytest.raises(TimeoutError):  # exactly one command went
            runtime.recv(timeout=0.2)


def test_a_new_path_is_validated_then_sent(server):
    body = {"path": POLYLINE, "origin": [44.4, 8.9]}
    r = server.http.post("/api/live/path", headers=AUTH, json=body)
    assert r.status_code == 409
    assert r.json()["detail"].startswith("no runtime connected")
    with server.ws("/ws/runtime") as runtime:
        server.wait_until(lambda: server.relay.connected, "the runtime")
        for bad, detail in (
                ({"path": {"kind": "polyline", "points": [[0, 0]]}}, "<request>: path.points"),
                ({"path": {"kind": "file", "file": "/etc/passwd"}}, "<request>: path.kind"),
                ({"path": POLYLINE, "origin": [44.4]}, "<request>: origin: "),
                ({"path": {**POLYLINE, "turn_radius": 400.0}}, "<request>: path: turn_radius")):
            r = server.http.post("/api/live/path", headers=AUTH, json=bad)
            assert r.status_code == 422 and r.json()["detail"].startswith(detail)
        assert server.http.post("/api/live/path", json=body).status_code == 401
        r = server.http.post("/api/live/path", headers=AUTH, json=body)
        assert r.status_code == 200
        assert r.json()["sent"] == "path"
        assert r.json()["preview"]["length_m"] > 150.0
        # the refused paths sent nothing: the first command is the good one
        assert recv(runtime) == {"command": "path", "path": POLYLINE, "origin": [44.4, 8.9]}
        line = {"kind": "line", "points": [[0, 0], [50, 0]]}
        server.http.post("/api/live/path", headers=AUTH, json={"path": line})
        assert recv(runtime) == {"command": "path", "path": {
            "kind": "line", "points": [[0.0, 0.0], [50.0, 0.0]]}, "origin": None}


def test_malformed_runtime_frames_are_dropped_and_counted(server):
    with server.ws("/ws/live") as page:
        assert connected_status(page) is False
        with server.ws("/ws/runtime") as runtime:
            assert connected_status(page) is True
            runtime.send("not json")
            runtime.send(json.dumps({"topic": "/bogus", "data": {}}))
            runtime.send(json.dumps({"topic": "/navigation", "data": [1, 2]}))
            runtime.send(json.dumps({"topic": "/navigation", "data": NAV, "extra": 1}))
            runtime.send(b"\x00\x01")
            publish(runtime, "/navigation", NAV)
            assert recv(page) == {"topic": "/navigation", "data": NAV}
            assert server.relay.rejected == 5
            assert server.http.get("/api/live", headers=AUTH).json()["rejected"] == 5


def test_nan_from_the_runtime_reaches_pages_as_null(server):
    with server.ws("/ws/live") as page, server.ws("/ws/runtime") as runtime:
        assert connected_status(page) is False
        assert connected_status(page) is True
        runtime.send(json.dumps({"topic": "/timing", "data": {**TIMING, "p99_s": math.nan}}))
        text = page.recv(timeout=RECV_TIMEOUT_S)
        assert "NaN" not in text
        assert json.loads(text)["data"] == {**TIMING, "p99_s": None}


def test_every_runtime_topic_is_relayed(server):
    with server.ws("/ws/live") as page, server.ws("/ws/runtime") as runtime:
        assert connected_status(page) is False
        assert connected_status(page) is True
        for topic, fields in TOPICS.items():
            publish(runtime, topic, dict.fromkeys(fields, 0))
        got = {}
        while len(got) < len(TOPICS):
            message = recv(page)
            if message["topic"] != "/status":
                got[message["topic"]] = message["data"]
        assert set(got) == set(TOPICS)


def test_a_slow_page_loses_its_oldest_messages_not_the_newest():
    async def fill():
        sub = _Subscriber()
        for i in range(_QUEUE_MESSAGES + 10):
            sub.put(str(i))
        kept = [sub.queue.get_nowait() for _ in range(sub.queue.qsize())]
        return sub.dropped, kept

    dropped, kept = asyncio.run(fill())
    assert dropped == 10
    assert kept[0] == "10" and kept[-1] == str(_QUEUE_MESSAGES + 9)
    assert len(kept) == _QUEUE_MESSAGES


def test_a_page_that_goes_is_forgotten(server):
    with server.ws("/ws/live") as page:
        connected_status(page)
        server.wait_until(lambda: server.relay.snapshot()["subscribers"] == 1, "the page")
    server.wait_until(lambda: server.relay.snapshot()["subscribers"] == 0, "the page to go")
    with server.ws("/ws/runtime") as runtime:
        publish(runtime, "/navigation", NAV)  # nobody listens: nothing breaks
        server.wait_until(lambda: "/navigation" in server.relay.latest, "the message")


def test_the_real_runtime_is_supervised_stopped_and_given_a_new_path(server):
    """``usvgnc run``'s own loop and supervisor link (an in-process vehicle): the page
    sees its topics, a new path posted by the operator is followed, the stop ends it."""
    from usvgnc.runtime.bench import InProcessVehicle
    from usvgnc.runtime.config import parse_run_config
    from usvgnc.runtime.loop import Runtime
    from usvgnc.runtime.supervise import SupervisorLink

    cfg = parse_run_config({"mission": {"source": "vehicle"},
                            "runtime": {"duration_s": 30.0, "live": False}}, "<test>")
    link = SupervisorLink(f"ws://127.0.0.1:{server.port}/ws/runtime", TOKEN)
    vehicle = InProcessVehicle()
    runtime = Runtime(cfg, vehicle, source="<test>", supervisor=link)
    thread = threading.Thread(target=runtime.run, daemon=True)
    try:
        server.wait_until(link.connected.is_set, "the runtime's connection")
        thread.start()
        server.wait_until(lambda: "/guidance" in server.http.get(
            "/api/live", headers=AUTH).json()["latest"], "guidance on /api/live")
        res = server.http.post("/api/live/path", headers=AUTH, json={"path": POLYLINE})
        assert res.status_code == 200, res.text
        server.wait_until(lambda: any(k == "path" for _t, k, _d in runtime.summary.events),
                          "the new path")
        assert runtime.guidance.path.length == pytest.approx(
            100.0 + 80.0 - 2 * 15.0 + math.pi / 2 * 15.0, rel=1e-3)
        assert server.http.post("/api/live/stop", headers=AUTH).status_code == 200
        thread.join(timeout=5.0)
        assert runtime.summary.end_reason == "stopped by the operator"
        assert vehicle.hold_requests >= 1
    finally:
        runtime._stop_reason = runtime._stop_reason or "test over"
        thread.join(timeout=5.0)
        link.close()
