"""The runtime's supervisor link: topic messages out, the operator's commands in, applied
by the loop (stop asks for HOLD and ends the run; a new path is followed from its start)."""

from __future__ import annotations

import json
import threading
import time

import pytest
from websockets.sync.server import serve

from usvgnc.runtime.bench import InProcessVehicle
from usvgnc.runtime.config import parse_run_config
from usvgnc.runtime.loop import Runtime
from usvgnc.runtime.supervise import SupervisorLink


class _Server:
    """A WebSocket server standing in for ``usvgnc serve``'s /ws/runtime."""

    def __init__(self) -> None:
        self.received: list[dict] = []
        self.headers: list[str | None] = []
        self.to_send: list[dict] = []
        self._srv = serve(self._handler, "127.0.0.1", 0)
        self.port = self._srv.socket.getsockname()[1]
        self._thread = threading.Thread(target=self._srv.serve_forever, daemon=True)
        self._thread.start()

    def _handler(self, ws) -> None:
        self.headers.append(ws.request.headers.get("Authorization"))
        while True:
            while self.to_send:
                ws.send(json.dumps(self.to_send.pop(0)))
            try:
                self.received.append(json.loads(ws.recv(timeout=0.02)))
            except TimeoutError:
                continue
            except Exception:
                return

    def close(self) -> None:
        self._srv.shutdown()
        self._thread.join(timeout=5.0)


@pytest.fixture
def server():
    srv = _Server()
    yield srv
    srv.close()


def _wait(cond, timeout_s: float = 5.0) -> None:
    t0 = time.monotonic()
    while not cond():
        assert time.monotonic() - t0 < timeout_s, "timed out"
        time.sleep(0.01)


def test_messages_reach_the_server_with_the_token_and_commands_come_back(server):
    link = SupervisorLink(f"ws://127.0.0.1:{server.port}/ws/runtime", "s3cret")
    try:
        _wait(link.connected.is_set)
        link.publish("/event", {"t": 0.0, "kind": "link", "detail": "hello"})
        _wait(lambda: server.received)
        assert server.received[0] == {"topic": "/event",
                                      "data": {"t": 0.0, "kind": "link", "detail": "hello"}}
        assert server.headers == ["Bearer s3cret"]
        server.to_send.append({"command": "stop"})
        got: list[dict] = []
        _wait(lambda: got.extend(link.commands()) or got)
        assert got == [{"command": "stop"}]
    finally:
        link.close()


def test_a_full_queue_drops_the_oldest_and_never_blocks():
    link = SupervisorLink("ws://127.0.0.1:9/none", "t", retry_s=60.0, max_queue=3)
    try:
        for k in range(10):
            link.publish("/event", {"t": float(k), "kind": "link", "detail": ""})
        assert link.dropped == 7
    finally:
        link.close()


def test_the_loop_follows_a_new_path_and_stops_on_the_operators_command(server):
    cfg = parse_run_config({"mission": {"source": "vehicle"},
                            "runtime": {"duration_s": 20.0, "live": False}}, "<test>")
    link = SupervisorLink(f"ws://127.0.0.1:{server.port}/ws/runtime", "t")
    vehicle = InProcessVehicle()
    runtime = Runtime(cfg, vehicle, source="<test>", supervisor=link)
    thread = threading.Thread(target=runtime.run, daemon=True)
    try:
        _wait(link.connected.is_set)
        thread.start()
        _wait(lambda: runtime.summary.steps > 2, 180.0)  # a cold cache compiles first
        server.to_send.append({"command": "path", "origin": None, "path": {
            "kind": "line", "points": [[0.0, 0.0], [0.0, 300.0]]}})
        _wait(lambda: any(k == "path" for _t, k, _d in runtime.summary.events))
        assert runtime.guidance.path.length == pytest.approx(300.0)
        server.to_send.append({"command": "path", "path": {"kind": "file", "file": "/etc/x"}})
        _wait(lambda: any("refused" in d for _t, _k, d in runtime.summary.events))
        server.to_send.append({"command": "stop"})
        thread.join(timeout=5.0)
        assert not thread.is_alive()
        assert runtime.summary.end_reason == "stopped by the operator"
        assert vehicle.hold_requests >= 1
        topics = {m["topic"] for m in server.received}
        assert {"/meta", "/path", "/navigation", "/guidance", "/command", "/timing",
                "/event"} <= topics
    finally:
        runtime._stop_reason = runtime._stop_reason or "test over"
        thread.join(timeout=5.0)
        link.close()
