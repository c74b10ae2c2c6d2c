"""The runtime's link to a supervising ``usvgnc serve`` page.

:class:`SupervisorLink` connects to the server's ``/ws/runtime`` WebSocket as the run's
publisher (the session token in the ``Authorization`` header), sends every topic message
as ``{"topic": ..., "data": ...}`` and collects the operator's commands (``{"command":
"stop"}``, ``{"command": "path", "path": {...}, "origin": ...}``) for the loop to apply.
It runs on a thread of its own, so the guidance loop never waits for the network: the
outgoing queue is bounded (the oldest messages are dropped when the server is slow) and a
lost server is retried every ``retry_s`` without touching the run.
"""

from __future__ import annotations

import json
import queue
import threading

__all__ = ["SupervisorLink"]


class SupervisorLink:
    """Publish a run to ``url`` with ``token``; see the module docstring."""

    def __init__(self, url: str, token: str, *, retry_s: float = 2.0,
                 max_queue: int = 1000) -> None:
        self.url = url
        self._token = token
        self._retry_s = retry_s
        self._out: queue.Queue = queue.Queue(maxsize=max_queue)
        self._commands: queue.Queue = queue.Queue()
        self._stop = threading.Event()
        self.connected = threading.Event()
        self.dropped = 0
        self.last_error = ""
        self._thread = threading.Thread(target=self._run, name="supervisor", daemon=True)
        self._thread.start()

    def publish(self, topic: str, data: dict) -> None:
        """Queue one message (never blocks; the oldest is dropped when full)."""
        item = json.dumps({"topic": topic, "data": data}, allow_nan=False)
        while True:
            try:
                self._out.put_nowait(item)
                return
            except queue.Full:
                try:
                    self._out.get_nowait()
                    self.dropped += 1
                except queue.Empty:
                    pass  # the sender thread emptied it meanwhile: put again

    def commands(self) -> list[dict]:
        """The operator's commands received since the last call."""
        out = []
        while True:
            try:
                out.append(self._commands.get_nowait())
            except queue.Empty:
                return out

    def _run(self) -> None:
        from websockets.exceptions import WebSocketException
        from websockets.sync.client import connect

        while not self._stop.is_set():
            try:
                with connect(self.url, open_timeout=5, proxy=None,
                             additional_headers={"Authorization": f"Bearer {self._token}"}
                             ) as ws:
                    self.connected.set()
                    self._pump(ws)
            except (OSError, WebSocketException, TimeoutError) as exc:
                self.last_error = f"{type(exc).__name__}: {exc}"
            finally:
                self.connected.clear()
            self._stop.wait(self._retry_s)

    def _pump(self, ws) -> None:
        while not self._stop.is_set():
            try:
                item = self._out.get(timeout=0.05)
            except queue.Empty:
                item = None
            if item is not None:
                ws.send(item)
            try:
                while True:
                    text = ws.recv(timeout=0)
                    self._receive(text)
            except TimeoutError:
                pass  # nothing from the server this turn

    def _receive(self, text) -> None:
        try:
            cmd = json.loads(text)
        except (TypeError, ValueError):
            self.last_error = "the server sent a frame that is not JSON"
            return
        if isinstance(cmd, dict):
            self._commands.put(cmd)

    def close(self) -> None:
        """Stop the thread and close the connection (what is still queued is dropped)."""
        self._stop.set()
        self._thread.join(timeout=5.0)
