"""The live supervision relay: one ``usvgnc run`` publisher, any number of pages.

The runtime connects to ``/ws/runtime`` and sends JSON text frames ``{"topic": T,
"data": {...}}`` with the topics of :mod:`usvgnc.runtime.topics`. The relay keeps the
latest message of each topic, forwards every message to the pages subscribed on
``/ws/live`` (NaN and infinities, which Python's ``json`` writes but browsers do not read,
as null), and tells them ``{"topic": "/status", "data": {"connected": bool}}`` when the
runtime connects or goes. Operator commands (``{"command": "stop"}``, ``{"command":
"path", ...}``) go the other way, to the runtime.

Only one runtime at a time: a second one is closed with code 1008 and a reason. A page that
reads too slowly loses its oldest queued messages (what it shows is the latest state),
never slows the runtime or the other pages. A frame that is no ``{"topic", "data"}`` object
of a known topic is dropped and logged (and counted in :meth:`LiveRelay.snapshot`).
"""

from __future__ import annotations

import asyncio
import contextlib
import json
import logging
import time
from typing import Any

from starlette.websockets import WebSocket, WebSocketDisconnect

from usvgnc.runtime.topics import TOPICS
from usvgnc.web.jsonsafe import finite_or_none

__all__ = ["STATUS_TOPIC", "LiveRelay", "NoRuntimeError"]

STATUS_TOPIC = "/status"
"""Topic of the relay's own messages to pages: ``{"connected": bool}``."""

_QUEUE_MESSAGES = 512
_POLICY_VIOLATION = 1008
_log = logging.getLogger("usvgnc.web.live")


class NoRuntimeError(RuntimeError):
    """No runtime is connected (or it went while a command was being sent)."""


class _Subscriber:
    """A page's queue of messages to send; the oldest go first when it is full."""

    def __init__(self) -> None:
        self.queue: asyncio.Queue[str] = asyncio.Queue(_QUEUE_MESSAGES)
        self.dropped = 0

    def put(self, text: str) -> None:
        while True:
            try:
                self.queue.put_nowait(text)
                return
            except asyncio.QueueFull:
                self.queue.get_nowait()
                self.dropped += 1


class LiveRelay:
    """Relay between one runtime publisher and the subscribed pages (module docstring)."""

    def __init__(self) -> None:
        self._publisher: WebSocket | None = None
        self._send_lock = asyncio.Lock()
        self._subscribers: set[_Subscriber] = set()
        self.latest: dict[str, Any] = {}
        self.rejected = 0
        self.connected_since_unix_s: float | None = None

    # ------------------------------------------------------------------ state
    @property
    def connected(self) -> bool:
        """Whether a runtime is connected."""
        return self._publisher is not None

    def snapshot(self) -> dict[str, Any]:
        """``{"connected", "latest": {topic: data}, "subscribers", "rejected",
        "connected_since_unix_s"}`` (what ``GET /api/live`` answers)."""
        return {"connected": self.connected, "latest": dict(self.latest),
                "subscribers": len(self._subscribers), "rejected": self.rejected,
                "connected_since_unix_s": self.connected_since_unix_s}

    def _broadcast(self, topic: str, data: Any) -> None:
        text = json.dumps({"topic": topic, "data": data})
        for sub in self._subscribers:
            sub.put(text)

    def _status(self) -> None:
        self._broadcast(STATUS_TOPIC, {"connected": self.connected})

    # ------------------------------------------------------------------ the runtime
    async def serve_runtime(self, ws: WebSocket) -> None:
        """Serve one runtime publisher until it disconnects."""
        await ws.accept()
        if self._publisher is not None:
            await ws.close(_POLICY_VIOLATION, "another runtime is already connected to this "
                                              "server; one at a time")
            return
        self._publisher = ws
        self.latest = {}
        self.connected_since_unix_s = time.time()
        _log.info("runtime connected")
        self._status()
        try:
            while True:
                message = await ws.receive()
                if message["type"] == "websocket.disconnect":
                    break
                text = message.get("text")
                if text is None:
                    self._reject("a binary frame (frames are JSON text)")
                else:
                    self._publish(text)
        finally:
            self._publisher = None
            self.connected_since_unix_s = None
            _log.info("runtime disconnected")
            self._status()

    def _publish(self, text: str) -> None:
        """Keep and forward one publisher frame; drop (and log) a malformed one."""
        try:
            message = json.loads(text)
        except json.JSONDecodeError as exc:
            return self._reject(f"not JSON ({exc.msg})")
        if not isinstance(message, dict) or set(message) != {"topic", "data"}:
            return self._reject("not a {\"topic\", \"data\"} object")
        topic, data = message["topic"], message["data"]
        if topic not in TOPICS:
            return self._reject(f"unknown topic {topic!r}")
        if not isinstance(data, dict):
            return self._reject(f"{topic}: data is not an object")
        data = finite_or_none(data)  # NaN (Python's json writes it) is no JSON for a page
        self.latest[topic] = data
        self._broadcast(topic, data)
        return None

    def _reject(self, why: str) -> None:
        self.rejected += 1
        _log.warning("runtime frame dropped: %s", why)

    async def command(self, command: dict[str, Any]) -> None:
        """Send ``command`` to the runtime as one JSON text frame.

        Raises
        ------
        NoRuntimeError
            No runtime is connected, or it went during the send.
        """
        ws = self._publisher
        if ws is None:
            raise NoRuntimeError("no runtime connected (usvgnc run with [supervise] url = "
                            "\"ws://HOST:PORT/ws/runtime\")")
        async with self._send_lock:
            try:
                await ws.send_text(json.dumps(command))
            except (WebSocketDisconnect, RuntimeError, OSError) as exc:
                raise NoRuntimeError(f"the runtime went while the command was sent ({exc})") \
                    from None
        _log.info("operator command sent: %s", command.get("command"))

    # ------------------------------------------------------------------ the pages
    async def serve_page(self, ws: WebSocket) -> None:
        """Serve one subscribed page until it disconnects: the status, the latest message of
        each topic, then every message as it comes."""
        await ws.accept()
        sub = _Subscriber()
        sub.put(json.dumps({"topic": STATUS_TOPIC, "data": {"connected": self.connected}}))
        for topic, data in self.latest.items():
            sub.put(json.dumps({"topic": topic, "data": data}))
        self._subscribers.add(sub)
        sender = asyncio.create_task(self._send_queue(ws, sub))
        try:
            while True:  # pages have nothing to say; this notices when they go
                message = await ws.receive()
                if message["type"] == "websocket.disconnect":
                    break
        finally:
            self._subscribers.discard(sub)
            sender.cancel()
            with contextlib.suppress(asyncio.CancelledError):
                await sender

    @staticmethod
    async def _send_queue(ws: WebSocket, sub: _Subscriber) -> None:
        try:
            while True:
                await ws.send_text(await sub.queue.get())
        except (WebSocketDisconnect, RuntimeError, OSError):
            return  # the page went; serve_page's receive sees it and cleans up
