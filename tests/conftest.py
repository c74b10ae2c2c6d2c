"""Shared fixtures and helpers for the test suite."""

import math

import pytest

from usvgnc.sim.scenario import parse_scenario
from usvgnc.sim.simulate import simulate


def run(**sections):
    """Simulate a scenario given as keyword sections (dicts), e.g. ``path={...}``."""
    return simulate(parse_scenario(sections))


@pytest.fixture
def line_path():
    return {"kind": "line", "points": [[0.0, 0.0], [2000.0, 0.0]]}


def deg(x):
    return math.degrees(x)
