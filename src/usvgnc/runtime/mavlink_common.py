"""MAVLink facts shared by the runtime (``usvgnc run``) and the simulated boat
(``usvgnc sitl``): ArduPilot Rover's mode numbers and the GUIDED velocity setpoint.

The setpoint is ``SET_POSITION_TARGET_LOCAL_NED`` in ``MAV_FRAME_BODY_NED`` with
``type_mask = 1479``: position, vz, accelerations and yaw ignored, so the vehicle reads
``vx`` (surge speed, m/s), ``vy`` (0) and ``yaw_rate`` (rad/s). ArduPilot Rover stops when
no target has arrived for 3 s.
"""

from __future__ import annotations

import os
import socket

from usvgnc.errors import ConfigError

__all__ = [
    "GUIDED_TIMEOUT_S",
    "MODE_AUTO",
    "MODE_GUIDED",
    "MODE_HOLD",
    "MODE_MANUAL",
    "MODE_NAMES",
    "TYPE_MASK_VELOCITY_YAW_RATE",
    "check_url",
    "connect",
    "mode_name",
    "open_link",
]

MODE_MANUAL = 0
MODE_HOLD = 4
MODE_AUTO = 10
MODE_GUIDED = 15
MODE_NAMES = {MODE_MANUAL: "MANUAL", 1: "ACRO", 3: "STEERING", MODE_HOLD: "HOLD",
              5: "LOITER", 6: "FOLLOW", 7: "SIMPLE", MODE_AUTO: "AUTO", 11: "RTL",
              12: "SMART_RTL", MODE_GUIDED: "GUIDED", 16: "INITIALISING"}
"""ArduPilot Rover ``custom_mode`` numbers."""

TYPE_MASK_VELOCITY_YAW_RATE = 1479
"""Ignore x, y, z (1+2+4), vz (32), ax, ay, az (64+128+256) and yaw (1024): 1479."""

GUIDED_TIMEOUT_S = 3.0
"""ArduPilot Rover holds station when GUIDED targets stop for this long."""


def mode_name(custom_mode: int) -> str:
    """Rover mode name of a ``custom_mode`` number (``MODE_<n>`` when unknown)."""
    return MODE_NAMES.get(int(custom_mode), f"MODE_{int(custom_mode)}")


def connect(url: str, *, source_system: int, source_component: int = 0):
    """Open a pymavlink connection (``udpin:``, ``udpout:``, ``tcp:``, ``tcpin:``, a serial
    device) speaking MAVLink 2."""
    os.environ.setdefault("MAVLINK20", "1")
    from pymavlink import mavutil

    return mavutil.mavlink_connection(url, source_system=source_system,
                                      source_component=source_component, autoreconnect=True)


_HOST_PORT_SCHEMES = ("udpin", "udpout", "udp", "udpbcast", "tcp", "tcpin")
_BINDING_SCHEMES = ("udpin", "udp", "tcpin")


def check_url(url: str, what: str = "--mavlink") -> None:
    """Refuse a URL pymavlink would fail on, before it opens a socket (it leaks the socket
    when its own checks fail): ``scheme:host:port`` with a port in 1..65535, a host that
    resolves and, for a listening link, an address that can be bound; otherwise a device
    path that exists."""
    scheme, sep, rest = url.partition(":")
    if not sep or scheme not in _HOST_PORT_SCHEMES:
        if not os.path.exists(url):
            raise ConfigError(f"{what} {url}: not a connection URL (udpin:HOST:PORT, "
                              "udpout:HOST:PORT, tcpin:HOST:PORT, tcp:HOST:PORT) nor an "
                              "existing serial device")
        return
    host, sep, port_text = rest.rpartition(":")
    if not sep or not host:
        raise ConfigError(f"{what} {url}: expected {scheme}:HOST:PORT")
    try:
        port = int(port_text)
    except ValueError:
        port = -1
    if not 1 <= port <= 65535:
        raise ConfigError(f"{what} {url}: port must be an integer in 1..65535 "
                          f"(got {port_text!r})")
    kind = socket.SOCK_STREAM if scheme.startswith("tcp") else socket.SOCK_DGRAM
    try:
        socket.getaddrinfo(host, port, socket.AF_INET, kind)
    except OSError as exc:
        raise ConfigError(f"{what} {url}: unknown host {host!r} ({exc})") from None
    if scheme in _BINDING_SCHEMES:
        with socket.socket(socket.AF_INET, kind) as probe:
            probe.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)
            try:
                probe.bind((host, port))
            except OSError as exc:
                raise ConfigError(f"{what} {url}: cannot listen on {host}:{port} "
                                  f"({exc.strerror or exc})") from None


def open_link(url: str, what: str = "--mavlink", *, source_system: int,
              source_component: int = 0):
    """:func:`connect` after :func:`check_url`; every failure is one ConfigError line
    starting with ``what`` (the option or key that gave the URL)."""
    if not isinstance(url, str) or not url.strip():
        raise ConfigError(f"{what}: empty connection URL")
    check_url(url, what)
    try:
        return connect(url, source_system=source_system, source_component=source_component)
    except (OSError, ValueError, IndexError) as exc:
        raise ConfigError(f"{what} {url}: cannot open the connection ({exc})") from None
    except Exception as exc:  # pyserial's SerialException and the like: still bad input
        raise ConfigError(f"{what} {url}: cannot open the connection "
                          f"({type(exc).__name__}: {exc})") from None
