"""The dynamic-controller contract: each plant's inner loops, and the compiled call.

The dual-loop architecture (paper Sec. 3.1, Fig. 2) closes a surge loop and a yaw-rate
loop under the guidance. Every plant of :mod:`usvgnc.vehicles.plant` has its controllers
here, designed on its manoeuvring model, registered with :func:`register_controller`.
The closed loop calls

    plant_control(cp, u_ref, r_ref, u, r, veh, integral_u, integral_r, dt)
        -> (cmd_a, cmd_b, integral_u, integral_r, r_cmd)

with ``cp`` the controller record, ``u_ref`` (m/s) and ``r_ref`` (rad/s) the guidance
references, ``u``, ``r`` the navigation solution's surge and yaw rate, ``veh`` the plant
state (its actuators), ``integral_u``, ``integral_r`` the PI integrator states and ``dt``
(s) the step. It returns the plant's two actuator commands (for
:func:`~usvgnc.vehicles.plant.plant_actuate`), the new integrators and ``r_cmd``, the
yaw-rate reference after the plant's limit. ``u_ref <= 0`` stops the propellers. The call
resolves from ``type(cp)`` when the loop is compiled (:mod:`usvgnc._dispatch`).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any, NamedTuple

from usvgnc._dispatch import dispatched

__all__ = ["CONTROLLERS", "ControlDesign", "ControllerSpec", "plant_control",
           "register_controller"]

plant_control = dispatched(
    "plant_control",
    ("cp", "u_ref", "r_ref", "u", "r", "veh", "integral_u", "integral_r", "dt"),
    "Dynamic controllers of the plant whose controller record ``cp`` is (module doc).")


class ControlDesign(NamedTuple):
    """Closed-loop design of the dynamic controllers, common to every plant (SI).

    ``omega_u``, ``omega_r`` (rad/s) natural frequencies and ``zeta_u``, ``zeta_r`` damping
    ratios of the surge and yaw-rate loops; ``r_ref_max`` (rad/s) the yaw-rate reference
    limit (the plant's practical maximum turn rate); ``a_lat_max`` (m/s^2) a lateral
    acceleration limit on top of it, ``|r*| <= a_lat_max / max(u, 0.2 m/s)`` (0: off;
    :mod:`usvgnc.control.limits`).
    """

    omega_u: float
    zeta_u: float
    omega_r: float
    zeta_r: float
    r_ref_max: float
    a_lat_max: float = 0.0


@dataclass(frozen=True)
class ControllerSpec:
    """The controllers of plant ``plant``: ``build(vp, design) -> record`` of type
    ``controller_type``, whose kernel is :func:`plant_control`'s implementation;
    ``design`` the plant's default :class:`ControlDesign` (what a scenario's ``[control]``
    keys override)."""

    plant: str
    controller_type: type
    build: Any
    design: ControlDesign


CONTROLLERS: dict[str, ControllerSpec] = {}
"""Registered controllers by plant name."""


def register_controller(spec: ControllerSpec, kernel) -> ControllerSpec:
    """Register the controllers of ``spec.plant`` with their kernel."""
    CONTROLLERS[spec.plant] = spec
    plant_control.register(spec.controller_type, kernel)
    return spec
