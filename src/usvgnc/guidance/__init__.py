"""Guidance (kinematic controllers): the virtual-target Lyapunov law and speed adaptation."""

from usvgnc.guidance.lapierre import LapierreGains, lapierre_law
from usvgnc.guidance.mission import (
    END_CIRCLE,
    END_LOOP,
    END_REVERSE,
    END_STOP,
    GuidanceState,
    MissionParams,
    guidance_step,
    initial_guidance_state,
)
from usvgnc.guidance.speed import SpeedParams, adapted_speed
from usvgnc.guidance.types import GuidanceErrors, NavSolution

__all__ = [
    "END_CIRCLE",
    "END_LOOP",
    "END_REVERSE",
    "END_STOP",
    "GuidanceErrors",
    "GuidanceState",
    "LapierreGains",
    "MissionParams",
    "NavSolution",
    "SpeedParams",
    "adapted_speed",
    "guidance_step",
    "initial_guidance_state",
    "lapierre_law",
]
