"""The runtime bounds the yaw-rate target it sends as the simulator's controllers do:
``|r*| <= min(r_max, a_lat / max(u, 0.2 m/s))`` (``[control] lateral_accel_limit_m_s2``)."""

import math

import pytest

from usvgnc.guidance.types import NavSolution
from usvgnc.paths.builders import line
from usvgnc.runtime.config import parse_run_config
from usvgnc.runtime.core import GuidanceRunner


def _runner(control: dict) -> GuidanceRunner:
    cfg = parse_run_config({"link": {"mavlink": "udpin:127.0.0.1:14550"},
                            "mission": {"file": "unused.waypoints"},
                            "control": control}, "test.toml")
    return GuidanceRunner(cfg, line((0.0, 0.0), (500.0, 0.0)))


@pytest.mark.parametrize(("u", "a_lat", "expected"), [
    (1.0, 0.0, math.radians(10.0)),  # off: the constant limit
    (1.0, 0.1, 0.1),  # a / u = 0.1 rad/s, tighter than 10 deg/s
    (0.6, 0.1, 0.1 / 0.6),  # a slower boat may turn faster
    (0.5, 0.1, math.radians(10.0)),  # a / u = 0.2 rad/s > 10 deg/s: the constant limit
])
def test_the_target_sent_obeys_the_lateral_acceleration_limit(u, a_lat, expected):
    g = _runner({"yaw_rate_limit_deg_s": 10.0, "lateral_accel_limit_m_s2": a_lat})
    # heading away from the line, 20 m off it: the law asks for far more than any limit
    nav = NavSolution(-20.0, 50.0, math.pi, u, 0.0, -u, 0.0, 0.0, 0.0)
    out = g.step(nav, 0.1)
    assert abs(out.r_ref) == pytest.approx(expected, rel=1e-12)
