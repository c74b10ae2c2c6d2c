"""Simulation: scenarios, the compiled closed-loop step and the single-vehicle simulator."""

from usvgnc.sim.scenario import Scenario, load_scenario, parse_scenario
from usvgnc.sim.simulate import SimResult, simulate

__all__ = ["Scenario", "SimResult", "load_scenario", "parse_scenario", "simulate"]
