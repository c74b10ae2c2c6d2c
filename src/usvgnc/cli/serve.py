"""``usvgnc serve``: the web GUI (SPEC 3.6) on 127.0.0.1 unless told otherwise.

The session token (``--token``, or a new random one) is printed with the page's URL; every
``/api`` and ``/ws`` route but the health check needs it. Binding an address other than the
loopback prints a warning naming the exposure: whoever reaches the address and has the
token can command a vehicle connected through ``usvgnc run``.
"""

from __future__ import annotations

import ipaddress
import re
import secrets
import socket
from typing import Annotated

import typer

from usvgnc.cli._common import console, err_console, fail

__all__ = [
    "MIN_TOKEN_CHARS",
    "UVICORN_WS",
    "exposure_warning",
    "is_loopback",
    "new_token",
    "page_url",
    "register",
    "token_problem",
]

MIN_TOKEN_CHARS = 16
"""Shortest token ``--token`` accepts."""
UVICORN_WS = "websockets-sansio"
"""uvicorn's WebSocket implementation (the one on the current websockets API)."""
_TOKEN = re.compile(r"^[A-Za-z0-9._~-]+$")


def is_loopback(host: str) -> bool:
    """Whether ``host`` is this machine only: ``localhost`` or a loopback address
    (127.0.0.0/8, ::1)."""
    name = host.strip().strip("[]").lower()
    if name == "localhost":
        return True
    try:
        return ipaddress.ip_address(name).is_loopback
    except ValueError:
        return False


def exposure_warning(host: str, port: int) -> str | None:
    """The one-line warning for binding ``host``, or None for a loopback address."""
    if is_loopback(host):
        return None
    where = f"{host} (every network interface of this machine)" if host.strip("[]") in \
        ("0.0.0.0", "::", "") else host
    return (f"warning: serving on {where}, port {port}: anyone who can reach it and has the "
            "token can command a connected vehicle (stop it, send it a path); bind "
            "127.0.0.1 unless the network is yours")


def token_problem(token: str) -> str | None:
    """Why ``token`` cannot be a session token (URL-safe characters, at least
    :data:`MIN_TOKEN_CHARS`), or None when it can."""
    if len(token) < MIN_TOKEN_CHARS or not _TOKEN.match(token):
        return (f"must be at least {MIN_TOKEN_CHARS} characters among A-Z a-z 0-9 . _ ~ - "
                f"(got {len(token)} characters)")
    return None


def new_token() -> str:
    """A new random session token (128 bits, URL-safe)."""
    return secrets.token_urlsafe(16)


def page_url(host: str, port: int, token: str) -> str:
    """``http://HOST:PORT/?token=T`` (IPv6 addresses in brackets)."""
    name = host.strip("[]")
    shown = f"[{name}]" if ":" in name else name
    return f"http://{shown}:{port}/?token={token}"


def _check_bindable(host: str, port: int) -> None:
    """Exit 2 with one line when ``host:port`` cannot be bound (in use, no such address)."""
    try:
        infos = socket.getaddrinfo(host.strip("[]"), port, type=socket.SOCK_STREAM,
                                   flags=socket.AI_PASSIVE)
    except socket.gaierror as exc:
        fail(f"--host {host}: cannot resolve ({exc.strerror or exc})")
    family, kind, proto, _, address = infos[0]
    with socket.socket(family, kind, proto) as sock:
        sock.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)
        try:
            sock.bind(address)
        except OSError as exc:
            fail(f"--port {port}: cannot listen on {host}:{port} ({exc.strerror or exc})")


def register(app: typer.Typer) -> None:
    """Add ``serve`` to the command line."""

    @app.command()
    def serve(
        host: Annotated[str, typer.Option(
            help="Address to bind; 127.0.0.1 keeps the GUI on this machine. Anything else "
                 "lets whoever reaches it and has the token command a connected vehicle.")
        ] = "127.0.0.1",
        port: Annotated[int, typer.Option(help="TCP port.", min=1, max=65535)] = 8000,
        token: Annotated[str | None, typer.Option(
            help=f"Session token (at least {MIN_TOKEN_CHARS} URL-safe characters); default: "
                 "a new random one, printed.")] = None,
    ) -> None:
        """The web GUI: draw paths, simulate, supervise a live usvgnc run. Prints the URL
        with the session token; Ctrl-C stops it."""
        import logging

        import uvicorn

        from usvgnc.web.server import create_app

        problem = None if token is None else token_problem(token)
        if problem is not None:
            fail(f"--token: {problem}")
        session_token = token or new_token()
        warning = exposure_warning(host, port)
        _check_bindable(host, port)
        app_ = create_app(session_token)
        if warning:
            err_console.print(warning, markup=False, highlight=False, soft_wrap=True)
        console.print(f"usvgnc web GUI: {page_url(host, port, session_token)}",
                      markup=False, highlight=False, soft_wrap=True)
        ws_host = page_url(host, port, session_token).split("/")[2]
        console.print(f'live supervision: [supervise] url = "ws://{ws_host}/ws/runtime", '
                      f'token = "{session_token}"', markup=False, highlight=False,
                      soft_wrap=True)
        # the relay's lines (runtime connected, operator commands sent) on the console
        log = logging.getLogger("usvgnc.web")
        if not log.handlers:
            handler = logging.StreamHandler()
            handler.setFormatter(logging.Formatter("%(asctime)s %(levelname)s %(message)s"))
            log.addHandler(handler)
            log.setLevel(logging.INFO)
        uvicorn.run(app_, host=host.strip("[]"), port=port, log_level="info",
                    access_log=False, server_header=False, ws=UVICORN_WS)
