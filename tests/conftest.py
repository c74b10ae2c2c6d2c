"""Shared fixtures and helpers for the test suite."""

import math
import signal

import pytest

from usvgnc.sim.scenario import parse_scenario
from usvgnc.sim.simulate import simulate

# A suite started as a background job (``cmd &`` in a non-interactive shell) inherits SIGINT
# ignored, and so do the processes it starts; the interrupt tests need Python's own handler,
# as in a terminal or a CI runner.
if signal.getsignal(signal.SIGINT) is signal.SIG_IGN:
    signal.signal(signal.SIGINT, signal.default_int_handler)

LINE_APPROACH_TOML = """
[path]
kind = "line"
points = [[0.0, 0.0], [400.0, 0.0]]

[initial]
x = 0.0
y = -30.0
psi_deg = 90.0

[simulation]
duration = 60.0
"""
"""A 60 s approach to a 400 m line from 30 m off, heading across it (a scenario file)."""


def run(**sections):
    """Simulate a scenario given as keyword sections (dicts), e.g. ``path={...}``."""
    return simulate(parse_scenario(sections))


@pytest.fixture
def line_path():
    return {"kind": "line", "points": [[0.0, 0.0], [2000.0, 0.0]]}


def deg(x):
    return math.degrees(x)
