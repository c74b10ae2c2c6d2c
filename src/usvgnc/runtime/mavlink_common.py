"""MAVLink facts shared by the runtime (``usvgnc run``) and the simulated boat
(``usvgnc sitl``): ArduPilot Rover's mode numbers and the GUIDED velocity setpoint.

The setpoint is ``SET_POSITION_TARGET_LOCAL_NED`` in ``MAV_FRAME_BODY_NED`` with
``type_mask = 1479``: position, vz, accelerations and yaw ignored, so the vehicle reads
``vx`` (surge speed, m/s), ``vy`` (0) and ``yaw_rate`` (rad/s). ArduPilot Rover stops when
no target has arrived for 3 s.
"""

from __future__ import annotations

import os

__all__ = [
    "GUIDED_TIMEOUT_S",
    "MODE_AUTO",
    "MODE_GUIDED",
    "MODE_HOLD",
    "MODE_MANUAL",
    "MODE_NAMES",
    "TYPE_MASK_VELOCITY_YAW_RATE",
    "connect",
    "mode_name",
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
