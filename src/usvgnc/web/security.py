"""What guards the web server: the session token, the request size limit, security headers.

Three plain ASGI middlewares, outermost first:

- :class:`SecurityHeaders` adds to every HTTP response a content security policy that lets
  the page load and connect to its own origin only (no inline script, no CDN), forbids
  framing and referrers (the token is in the page's URL), and ``Cache-Control: no-store``
  on the API.
- :class:`TokenGuard` refuses every ``/api/*`` and ``/ws/*`` request except
  ``GET /api/health`` without the session token (``Authorization: Bearer T`` or
  ``?token=T``): 401 for HTTP, and for a WebSocket an HTTP 401 denial response (or a close
  with code 1008 where the server cannot send one). Tokens are compared in constant time.
- :class:`BodyLimit` answers 413 to a request whose body exceeds the limit (2 MB), by its
  ``Content-Length`` or by counting the body as it arrives, before the app sees any of it.
"""

from __future__ import annotations

import json
import re
import secrets
from urllib.parse import parse_qs

__all__ = ["CONTENT_SECURITY_POLICY", "MAX_BODY_BYTES", "PUBLIC_ROUTES", "BodyLimit",
           "SecurityHeaders", "TokenGuard", "is_protected", "token_of"]

MAX_BODY_BYTES = 2 * 1024 * 1024
"""Largest request body accepted (bytes); larger ones get 413."""

PUBLIC_ROUTES = frozenset({("GET", "/api/health"), ("HEAD", "/api/health")})
"""``(method, path)`` under ``/api`` or ``/ws`` served without the token."""

CONTENT_SECURITY_POLICY = (
    "default-src 'self'; script-src 'self'; style-src 'self'; img-src 'self' data: blob:; "
    "font-src 'self'; connect-src 'self'{ws}; object-src 'none'; base-uri 'none'; "
    "form-action 'self'; frame-ancestors 'none'"
)
"""The page's policy; ``{ws}`` becomes ``ws://HOST wss://HOST`` of the request's host (older
browsers do not count WebSockets as 'self')."""

_HOST = re.compile(r"^[A-Za-z0-9.\-]+(:[0-9]{1,5})?$|^\[[0-9A-Fa-f:.]+\](:[0-9]{1,5})?$")
_STATIC_HEADERS = (
    (b"x-content-type-options", b"nosniff"),
    (b"x-frame-options", b"DENY"),
    (b"referrer-policy", b"no-referrer"),
    (b"cross-origin-opener-policy", b"same-origin"),
    (b"cross-origin-resource-policy", b"same-origin"),
    (b"permissions-policy", b"camera=(), microphone=(), geolocation=(), usb=(), serial=()"),
)


def is_protected(method: str, path: str) -> bool:
    """Whether a request needs the token: every ``/api/*`` and ``/ws/*`` path except the
    public ones (:data:`PUBLIC_ROUTES`)."""
    if (method.upper(), path) in PUBLIC_ROUTES:
        return False
    return path in ("/api", "/ws") or path.startswith(("/api/", "/ws/"))


def _header(scope, name: bytes) -> str | None:
    for key, value in scope.get("headers", ()):
        if key.lower() == name:
            return value.decode("latin-1")
    return None


def token_of(scope) -> str | None:
    """The token a request carries: its ``Authorization: Bearer`` header, else its
    ``token`` query parameter; None when it has neither."""
    auth = _header(scope, b"authorization")
    if auth is not None:
        scheme, _, value = auth.partition(" ")
        if scheme.lower() == "bearer" and value.strip():
            return value.strip()
    query = parse_qs(scope.get("query_string", b"").decode("latin-1"))
    values = query.get("token")
    return values[-1] if values else None


async def _send_json(send, status: int, detail: str, extra_headers=()) -> None:
    body = json.dumps({"detail": detail}).encode()
    await send({"type": "http.response.start", "status": status, "headers": [
        (b"content-type", b"application/json"), (b"content-length", str(len(body)).encode()),
        *extra_headers]})
    await send({"type": "http.response.body", "body": body})


class TokenGuard:
    """Refuse protected requests (:func:`is_protected`) without the session token."""

    def __init__(self, app, token: str):
        if not isinstance(token, str) or not token:
            raise ValueError("the session token must be a non-empty string")
        self.app = app
        self._token = token.encode()

    def _authorised(self, scope) -> bool:
        given = token_of(scope)
        return given is not None and secrets.compare_digest(given.encode(), self._token)

    async def __call__(self, scope, receive, send):
        kind = scope["type"]
        if kind not in ("http", "websocket"):
            return await self.app(scope, receive, send)
        method = scope.get("method", "GET") if kind == "http" else "GET"
        if not is_protected(method, scope["path"]) or self._authorised(scope):
            return await self.app(scope, receive, send)
        detail = "missing or wrong session token (Authorization: Bearer T, or ?token=T)"
        if kind == "http":
            return await _send_json(send, 401, detail, [(b"www-authenticate", b"Bearer")])
        # WebSocket: read the connect event, then refuse the handshake with an HTTP 401
        # where the server supports denial responses, else close with "policy violation".
        message = await receive()
        if message["type"] != "websocket.connect":
            return None
        if "websocket.http.response" in scope.get("extensions", {}):
            body = json.dumps({"detail": detail}).encode()
            await send({"type": "websocket.http.response.start", "status": 401, "headers": [
                (b"content-type", b"application/json"),
                (b"content-length", str(len(body)).encode())]})
            await send({"type": "websocket.http.response.body", "body": body})
        else:
            await send({"type": "websocket.close", "code": 1008, "reason": detail})
        return None


class BodyLimit:
    """Answer 413 to HTTP requests whose body is over ``max_bytes``; the app receives the
    body only once it is known to fit."""

    def __init__(self, app, max_bytes: int = MAX_BODY_BYTES):
        self.app = app
        self.max_bytes = int(max_bytes)

    async def __call__(self, scope, receive, send):
        if scope["type"] != "http":
            return await self.app(scope, receive, send)
        detail = f"request body over {self.max_bytes // (1024 * 1024)} MB"
        length = _header(scope, b"content-length")
        if length is not None:
            try:
                too_long = int(length) > self.max_bytes
            except ValueError:
                return await _send_json(send, 400, "bad Content-Length header")
            if too_long:
                return await _send_json(send, 413, detail)
        chunks = []
        size = 0
        while True:
            message = await receive()
            if message["type"] == "http.disconnect":
                return None
            chunk = message.get("body", b"")
            size += len(chunk)
            if size > self.max_bytes:
                return await _send_json(send, 413, detail)
            chunks.append(chunk)
            if not message.get("more_body", False):
                break
        body = b"".join(chunks)
        delivered = False

        async def replay():
            nonlocal delivered
            if not delivered:
                delivered = True
                return {"type": "http.request", "body": body, "more_body": False}
            return await receive()

        return await self.app(scope, replay, send)


class SecurityHeaders:
    """Add the security headers (module docstring) to every HTTP response."""

    def __init__(self, app):
        self.app = app

    async def __call__(self, scope, receive, send):
        if scope["type"] != "http":
            return await self.app(scope, receive, send)
        host = _header(scope, b"host") or ""
        ws = f" ws://{host} wss://{host}" if _HOST.match(host) else ""
        extra = [*_STATIC_HEADERS,
                 (b"content-security-policy",
                  CONTENT_SECURITY_POLICY.format(ws=ws).encode("latin-1"))]
        if scope["path"].startswith("/api/"):
            extra.append((b"cache-control", b"no-store"))

        async def send_with_headers(message):
            if message["type"] == "http.response.start":
                names = {k.lower() for k, _ in message.get("headers", ())}
                message = {**message, "headers": [
                    *message.get("headers", ()), *(h for h in extra if h[0] not in names)]}
            await send(message)

        return await self.app(scope, receive, send_with_headers)
