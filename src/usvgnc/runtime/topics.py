"""The topics of a run's log and live stream: names, fields, JSON schemas.

One definition for every producer and consumer: ``usvgnc run`` (a boat), ``usvgnc sitl``,
``simulate --mcap`` (a simulated run), ``usvgnc replay`` and the web supervisor all write
or read these dicts. A message is a flat JSON object; every topic has ``t``, seconds since
the start of the run on the run's monotonic clock. SI units, local NED frame about the
run's geodetic origin, angles in radians (wrapped to (-pi, pi]).

Topics
------
``/meta``
    Once, first: what ran (version, law, plant, guidance rate, origin, the configuration
    as TOML text).
``/path``
    The sampled path being followed, at the start and whenever it is replaced: arc length
    ``s``, points ``x``, ``y``, tangent ``psi_f`` and curvature ``c_c`` as lists.
``/navigation``
    The navigation solution guidance used at each guidance step (autopilot telemetry, the
    NMEA-fed EKF, or the simulator's estimate).
``/guidance``
    The guidance output of that step: path point, errors of eq. 9's frame, references.
``/command``
    What was sent to the vehicle at that step, or why nothing was.
``/vehicle``
    The true state, for simulated runs only (a boat's log has none).
``/event``
    Link, mode, arming, failsafe, mission, path and operator events.
``/timing``
    Loop timing of that step: latency, period, deadline misses.
"""

from __future__ import annotations

from typing import Any

__all__ = ["EVENT_KINDS", "TOPICS", "check_message", "json_schema"]

_NUM = {"type": "number"}
_INT = {"type": "integer"}
_STR = {"type": "string"}
_BOOL = {"type": "boolean"}
_NUM_LIST = {"type": "array", "items": {"type": "number"}}
_NUM_OR_NULL = {"type": ["number", "null"]}

TOPICS: dict[str, dict[str, tuple[dict, str]]] = {
    "/meta": {
        "t": (_NUM, "s"),
        "version": (_STR, "usvgnc version"),
        "source": (_STR, "what produced the log: run, sitl, simulate"),
        "law": (_STR, "guidance law"),
        "plant": (_STR, "vehicle model (simulated runs) or the model used by the EKF"),
        "rate_hz": (_NUM, "guidance rate"),
        "origin_lat_deg": (_NUM_OR_NULL, "geodetic origin of the local NED frame"),
        "origin_lon_deg": (_NUM_OR_NULL, "geodetic origin of the local NED frame"),
        "start_unix_s": (_NUM, "wall-clock time of t = 0 (s since the Unix epoch)"),
        "config": (_STR, "the configuration or scenario, TOML text"),
    },
    "/path": {
        "t": (_NUM, "s"),
        "s": (_NUM_LIST, "arc length of each sample (m)"),
        "x": (_NUM_LIST, "north of each sample (m)"),
        "y": (_NUM_LIST, "east of each sample (m)"),
        "psi_f": (_NUM_LIST, "tangent of each sample (rad)"),
        "c_c": (_NUM_LIST, "curvature of each sample (1/m)"),
        "closed": (_BOOL, "closed path"),
        "length_m": (_NUM, "path length (m)"),
    },
    "/navigation": {
        "t": (_NUM, "s"),
        "x": (_NUM, "north (m)"),
        "y": (_NUM, "east (m)"),
        "psi": (_NUM, "heading (rad)"),
        "u": (_NUM, "surge (m/s)"),
        "r": (_NUM, "yaw rate (rad/s)"),
        "vx": (_NUM, "ground velocity north (m/s)"),
        "vy": (_NUM, "ground velocity east (m/s)"),
        "current_n": (_NUM, "current north, known or estimated (m/s)"),
        "current_e": (_NUM, "current east, known or estimated (m/s)"),
        "lat_deg": (_NUM_OR_NULL, "latitude (deg)"),
        "lon_deg": (_NUM_OR_NULL, "longitude (deg)"),
        "fix_age_s": (_NUM, "age of the newest position fix (s)"),
        "source": (_STR, "mavlink, nmea or sim"),
    },
    "/guidance": {
        "t": (_NUM, "s"),
        "s": (_NUM, "traversal abscissa of the path point P (m)"),
        "s_dot": (_NUM, "its rate, eq. 9 (m/s)"),
        "s1": (_NUM, "along-track error (m)"),
        "y1": (_NUM, "cross-track error, > 0 to starboard of the path (m)"),
        "beta": (_NUM, "course minus path tangent (rad)"),
        "phi": (_NUM, "desired approach angle, eq. 7 (rad)"),
        "c_c": (_NUM, "curvature at P (1/m)"),
        "psi_f": (_NUM, "path tangent at P (rad)"),
        "x_p": (_NUM, "P north (m)"),
        "y_p": (_NUM, "P east (m)"),
        "u_ref": (_NUM, "surge reference, eqs. 10-11 (m/s)"),
        "r_ref": (_NUM, "yaw-rate reference (rad/s)"),
        "mode": (_INT, "0 follow, 1 circle, 2 stop"),
        "leg": (_INT, "path traversal"),
        "direction": (_INT, "+1 forward, -1 backward"),
    },
    "/command": {
        "t": (_NUM, "s"),
        "vx": (_NUM, "surge speed sent (m/s)"),
        "yaw_rate": (_NUM, "yaw rate sent (rad/s)"),
        "sent": (_BOOL, "whether a setpoint went to the vehicle"),
        "reason": (_STR, "guided, or why nothing was sent"),
    },
    "/vehicle": {
        "t": (_NUM, "s"),
        "x": (_NUM, "north (m)"),
        "y": (_NUM, "east (m)"),
        "psi": (_NUM, "heading (rad)"),
        "u": (_NUM, "surge (m/s)"),
        "v": (_NUM, "sway (m/s)"),
        "r": (_NUM, "yaw rate (rad/s)"),
        "n": (_NUM, "propeller rate (plant's unit)"),
        "delta": (_NUM, "rudder angle or differential thrust (plant's unit)"),
    },
    "/event": {
        "t": (_NUM, "s"),
        "kind": (_STR, "one of EVENT_KINDS"),
        "detail": (_STR, "what happened"),
    },
    "/timing": {
        "t": (_NUM, "s"),
        "latency_s": (_NUM, "time from the step's deadline to the end of its work (s)"),
        "period_s": (_NUM, "time since the previous step started (s)"),
        "missed": (_INT, "deadlines missed so far"),
        "p50_s": (_NUM, "median latency so far (s)"),
        "p99_s": (_NUM, "99th-percentile latency so far (s)"),
    },
}
"""Fields of each topic: ``name -> (JSON schema of the value, unit and meaning)``."""

EVENT_KINDS = ("link", "mode", "armed", "failsafe", "mission", "path", "end", "operator",
               "nmea", "stop")
"""Values of ``/event`` ``kind``."""


def json_schema(topic: str) -> dict[str, Any]:
    """The JSON schema (draft 2020-12) of a topic's messages, as MCAP channels carry it."""
    fields = TOPICS[topic]
    return {
        "$schema": "https://json-schema.org/draft/2020-12/schema",
        "title": "usvgnc" + topic.replace("/", "."),
        "type": "object",
        "properties": {name: dict(schema, description=meaning)
                       for name, (schema, meaning) in fields.items()},
        "required": list(fields),
        "additionalProperties": False,
    }


def check_message(topic: str, data: dict[str, Any]) -> None:
    """Raise ``ValueError`` unless ``data`` has exactly the fields of ``topic``."""
    if topic not in TOPICS:
        raise ValueError(f"unknown topic {topic!r}")
    expected = set(TOPICS[topic])
    got = set(data)
    if got != expected:
        missing = sorted(expected - got)
        extra = sorted(got - expected)
        raise ValueError(f"{topic}: missing {missing}, unexpected {extra}")
