"""The plant contract: what every vehicle model provides, and the compiled calls that pick it.

A plant is a room of its own: one module with a parameter record, a state record, a
manoeuvring model and kernels, registered with
:func:`register_plant`. The closed loop calls the dispatched functions below; each
resolves from the type of its first argument when the loop is compiled
(:mod:`usvgnc._dispatch`), so the loop built for a plant holds that plant's kernels and
no test of which plant it runs.

State records have at least the fields ``x, y, psi, u, v, r`` (NED, SI; ``u``, ``v``
relative to the water), then the plant's own actuator states.

Kernels (``vp``: plant parameters, ``veh``: its state); the plant's dynamic controllers
live one layer up, in :mod:`usvgnc.control.contract` (they are designed on its model):

- ``plant_actuate(vp, veh, cmd_a, cmd_b, dt) -> veh``: actuator limits and dynamics.
- ``plant_step(vp, veh, current_n, current_e, dt) -> veh``: the rigid body over ``dt``
  with the actuators held, in a constant current (m/s north, east).
- ``plant_disturb(vp, veh, a_u, a_r, dt) -> veh``: the state with the surge and yaw
  rate moved by the accelerations ``a_u`` (m/s^2) and ``a_r`` (rad/s^2) of an external
  disturbance over ``dt`` (wind, :mod:`usvgnc.sim.disturbance`): ``u + a_u dt``,
  ``r + a_r dt``.
- ``plant_inputs(vp, veh) -> (a, b)``: the actuator pair as the manoeuvring model takes
  it (the EKF's process model is driven by it).
- ``plant_columns(vp, veh) -> (n, delta, n_diff)``: the trajectory's actuator columns:
  mean propeller rate (normalised, 1 about cruise), rudder angle (rad, 0 without a
  rudder), half the starboard-minus-port propeller difference (normalised, 0 with one
  common rate).

A manoeuvring model (``vp.model``, the controller's and the EKF's ``model``) is the one
record of the surge and yaw dynamics that the plant, the controller design and the EKF
process model share:

- ``surge_acceleration(model, u, a, b)`` (m/s^2) and ``surge_acceleration_du(model, u)``;
- ``yaw_acceleration(model, r, a, b)`` (rad/s^2) and ``yaw_acceleration_dr(model, r)``.

:func:`scale_surge_drag` gives a copy of a manoeuvring model whose surge drag
coefficients (``PlantSpec.surge_drag_fields``) are scaled: the model an EKF was given when
its surge predictor was identified with more (or less) drag than the boat has.

Every registered plant passes :func:`usvgnc.vehicles.check.check_plant`.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

from usvgnc._dispatch import dispatched
from usvgnc.errors import ConfigError

__all__ = [
    "PLANTS",
    "PlantSpec",
    "plant_actuate",
    "plant_columns",
    "plant_disturb",
    "plant_inputs",
    "plant_step",
    "register_plant",
    "scale_surge_drag",
    "surge_acceleration",
    "surge_acceleration_du",
    "yaw_acceleration",
    "yaw_acceleration_dr",
]

plant_actuate = dispatched(
    "plant_actuate", ("vp", "veh", "cmd_a", "cmd_b", "dt"), "Actuator limits and dynamics.")
plant_step = dispatched(
    "plant_step", ("vp", "veh", "current_n", "current_e", "dt"),
    "Rigid-body state over ``dt`` with the actuators held.")
plant_disturb = dispatched(
    "plant_disturb", ("vp", "veh", "a_u", "a_r", "dt"),
    "The state with surge and yaw rate moved by external accelerations over ``dt``.")
plant_inputs = dispatched(
    "plant_inputs", ("vp", "veh"), "The actuator pair the manoeuvring model takes.")
plant_columns = dispatched(
    "plant_columns", ("vp", "veh"), "``(n, delta, n_diff)`` of the trajectory record.")
surge_acceleration = dispatched(
    "surge_acceleration", ("model", "u", "a", "b"), "Surge acceleration ``u'`` (m/s^2).")
surge_acceleration_du = dispatched(
    "surge_acceleration_du", ("model", "u"), "``d u' / d u`` (1/s).")
yaw_acceleration = dispatched(
    "yaw_acceleration", ("model", "r", "a", "b"), "Yaw acceleration ``r'`` (rad/s^2).")
yaw_acceleration_dr = dispatched(
    "yaw_acceleration_dr", ("model", "r"), "``d r' / d r`` (1/s).")


@dataclass(frozen=True)
class PlantSpec:
    """A registered plant.

    Attributes
    ----------
    name : str
        The scenario's ``[vehicle] model`` value.
    params_type, state_type, model_type : type
        Its records.
    defaults : NamedTuple
        Its default parameter record (published or calibrated values).
    overrides : type
        Pydantic model of ``[vehicle.params]`` for this plant (edge units); its
        ``apply(defaults, sway)`` returns the parameter record.
    initial_state : callable
        ``(vp, x, y, psi, u) -> state`` at rest in yaw, surge ``u`` (m/s), actuators at
        the steady value for that surge.
    cruise_u : float, m/s
        Its cruise speed (what ``u_bar`` defaults to in comparisons).
    summary, reference : str
        One line on the plant; the source of its equations and numbers.
    surge_drag_fields : tuple of str
        The fields of its model record that are surge drag coefficients (linear,
        quadratic), scaled by :func:`scale_surge_drag`; empty: not scalable.
    """

    name: str
    params_type: type
    state_type: type
    model_type: type
    defaults: Any
    overrides: type
    initial_state: Any
    cruise_u: float
    summary: str
    reference: str
    surge_drag_fields: tuple[str, ...] = ()


PLANTS: dict[str, PlantSpec] = {}
"""Registered plants by name, in registration order."""


def register_plant(spec: PlantSpec, *, step, actuate, inputs, columns, model,
                   disturb) -> PlantSpec:
    """Register ``spec`` with its kernels (see the module docstring).

    ``model`` is a tuple ``(surge_acceleration, surge_acceleration_du, yaw_acceleration,
    yaw_acceleration_dr)`` of kernels for ``spec.model_type``.
    """
    if spec.name in PLANTS and PLANTS[spec.name] != spec:
        raise ValueError(f"plant {spec.name!r} is already registered")
    PLANTS[spec.name] = spec
    plant_step.register(spec.params_type, step)
    plant_actuate.register(spec.params_type, actuate)
    plant_inputs.register(spec.params_type, inputs)
    plant_columns.register(spec.params_type, columns)
    plant_disturb.register(spec.params_type, disturb)
    for fn, impl in zip((surge_acceleration, surge_acceleration_du, yaw_acceleration,
                         yaw_acceleration_dr), model, strict=True):
        fn.register(spec.model_type, impl)
    return spec


def scale_surge_drag(model, factor: float):
    """``model`` with its surge drag coefficients (``PlantSpec.surge_drag_fields`` of the
    plant whose model record it is) multiplied by ``factor``; ``model`` itself when
    ``factor == 1``.

    For Charlie, eq. 5 becomes ``m_u u_r' = f (k_u u_r + k_uu u_r^2) + k_nndd n^2 delta^2
    + n^2``: a model that predicts a steady surge lower (``f > 1``) or higher than the
    boat's for the same propeller rate and rudder.
    """
    if factor == 1.0:
        return model
    if not (math.isfinite(factor) and factor > 0.0):
        raise ConfigError(f"surge drag scale must be a finite number > 0, got {factor!r}")
    spec = next((p for p in PLANTS.values() if isinstance(model, p.model_type)), None)
    if spec is None or not spec.surge_drag_fields:
        raise ConfigError(f"{type(model).__name__} has no surge drag coefficients to scale")
    return model._replace(**{f: getattr(model, f) * factor for f in spec.surge_drag_fields})
