"""The simulated vehicle's autopilot: its inner loops fed with held references, and its
mission mode, as compiled kernels for a real-time host (``usvgnc sitl``).

A real boat's autopilot (ArduPilot Rover) closes the dynamic loops itself: a ground station
or ``usvgnc run`` sends a surge speed and a yaw rate (GUIDED), and the autopilot turns them
into actuator commands. Here the plant's own dynamic controllers
(:func:`~usvgnc.control.contract.plant_control`) do that, the plant's actuators and rigid
body (:func:`~usvgnc.vehicles.plant.plant_actuate`, :func:`~usvgnc.vehicles.plant.plant_step`)
follow: the same three kernels, in the same order, as the closed loop of
:func:`usvgnc.sim.kernel.after_navigation` (steps 3-5 of Fig. 2, paper Sec. 3.1), fed back
with the true surge and yaw rate.

- :func:`inner_loop_steps`: ``n`` steps of ``dt`` with ``(u_ref, r_ref)`` held (GUIDED,
  and zero references for HOLD, MANUAL or disarmed). One compiled call advances the host's
  whole real-time tick.
- :func:`mission_steps`: ``n`` steps of the whole closed loop (guidance on a path, ideal
  navigation, then the same inner loops) for the AUTO mode, on a path through the
  mission's waypoints (:meth:`Autopilot.mission_follower`).

:class:`Autopilot` builds the records of both from a scenario (:func:`load_autopilot`).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from pathlib import Path as FsPath
from typing import Any, NamedTuple

import numpy as np

from usvgnc._jit import borrowing_kernel, standalone_kernel
from usvgnc.control.contract import plant_control
from usvgnc.errors import PathError
from usvgnc.guidance.mission import MODE_STOP, initial_guidance_state
from usvgnc.paths import builders
from usvgnc.paths.core import Path
from usvgnc.sim.kernel import SimState, after_navigation, ideal_navigation, sea_current
from usvgnc.sim.scenario import (
    MissionSection,
    Scenario,
    build_path,
    parse_scenario,
    read_toml,
)
from usvgnc.sim.simulate import (
    build_sim,
    controller_params,
    initial_vehicle_state,
    path_arrays_for,
    vehicle_params,
)
from usvgnc.vehicles.plant import plant_actuate, plant_columns, plant_step

__all__ = [
    "DEFAULT_ORIGIN",
    "DEFAULT_SCENARIO",
    "Autopilot",
    "InnerLoopState",
    "MissionFollower",
    "inner_loop_steps",
    "load_autopilot",
    "mission_steps",
]

DEFAULT_ORIGIN = (44.40, 8.93)
"""Geodetic origin (lat, lon deg) of a scenario without ``[geo] origin``: the harbour of
Genoa (SPEC 3.5)."""

DEFAULT_SCENARIO: dict[str, Any] = {
    "vehicle": {"model": "charlie"},
    "path": {"kind": "line", "points": [[0.0, 0.0], [100.0, 0.0]]},
    "initial": {"x": 0.0, "y": 0.0, "psi_deg": 0.0, "u": 0.0},
    "geo": {"origin": list(DEFAULT_ORIGIN)},
    "simulation": {"dt": 0.02, "seed": 1},
}
"""The simulated vehicle without a scenario file: Charlie at rest at the origin (44.40 N,
8.93 E), heading north, physics at 50 Hz (``dt = 0.02`` s)."""
DEFAULT_SOURCE = "built-in SITL scenario"

_MIN_LEG_M = 1.0
"""A waypoint closer than this to the boat (m) is taken as reached when AUTO starts."""


class InnerLoopState(NamedTuple):
    """What the inner loops carry from one step to the next: the plant state and the
    surge and yaw-rate PI integrators."""

    veh: Any
    integral_u: float
    integral_r: float


@borrowing_kernel
def inner_loop_steps(vp, cp, veh, integral_u, integral_r, u_ref, r_ref, current_n,
                     current_e, dt, n_steps):
    """Advance the plant ``n_steps`` steps of ``dt`` (s) with the references held.

    Per step, as :func:`usvgnc.sim.kernel.after_navigation` does after guidance: the
    plant's dynamic controllers (surge PI -> propellers, yaw-rate PI -> rudder or
    differential thrust) on the true surge and yaw rate, its actuator limits and dynamics,
    then its rigid body over ``dt`` in the constant current ``(current_n, current_e)``
    (m/s). ``u_ref`` (m/s) ``<= 0`` stops the propellers; ``r_ref`` (rad/s, clockwise
    positive) is limited by the controller.

    Returns ``(veh, integral_u, integral_r)``.
    """
    for _ in range(n_steps):
        cmd_a, cmd_b, integral_u, integral_r, _r_cmd = plant_control(
            cp, u_ref, r_ref, veh.u, veh.r, veh, integral_u, integral_r, dt)
        veh = plant_actuate(vp, veh, cmd_a, cmd_b, dt)
        veh = plant_step(vp, veh, current_n, current_e, dt)
    return veh, integral_u, integral_r


@standalone_kernel
def mission_steps(sp, path, st, n_steps):
    """Advance the closed loop of :mod:`usvgnc.sim.kernel` ``n_steps`` steps on ``path``
    with ideal navigation (the true state), as the single-vehicle simulator's loop does;
    returns the new :class:`~usvgnc.sim.kernel.SimState`."""
    for _ in range(n_steps):
        c_n, c_e = sea_current(sp, st)
        truth = ideal_navigation(st.veh, c_n, c_e)
        st, _record = after_navigation(sp, path, st, st.nav, truth, truth)
    return st


@dataclass(frozen=True, eq=False)
class Autopilot:
    """The simulated boat of a scenario: plant and controller records, step, current,
    initial state and geodetic origin.

    Attributes
    ----------
    scenario : Scenario
        The validated scenario.
    source : str
        Its name in messages (the file, or the built-in scenario's name).
    base_dir : pathlib.Path or None
        Directory of the scenario file (path files are relative to it).
    model : str
        The plant (``[vehicle] model``).
    vp, cp : NamedTuple
        The plant's parameter and controller records.
    dt : float, s
        Physics step (``simulation.dt``).
    current_n, current_e : float, m/s
        Constant sea current.
    origin : (float, float), deg
        Geodetic origin of the local NED frame: ``[geo] origin`` (or a path file's), else
        :data:`DEFAULT_ORIGIN`.
    initial : InnerLoopState
        The initial state: the scenario's ``[initial]`` position and heading (default:
        path start and tangent), surge ``initial.u`` (default 0: at rest), integrators 0.
    turn_radius_m : float, m
        Corner radius of the AUTO path through the mission's waypoints: the scenario
        path's ``turn_radius`` where it has one, else 10 m.
    """

    scenario: Scenario
    source: str
    base_dir: FsPath | None
    model: str
    vp: Any
    cp: Any
    dt: float
    current_n: float
    current_e: float
    origin: tuple[float, float]
    initial: InnerLoopState
    turn_radius_m: float

    def inner_loops(self, state: InnerLoopState, u_ref: float, r_ref: float,
                    n_steps: int) -> InnerLoopState:
        """``state`` after ``n_steps`` steps of :attr:`dt` with the references held
        (:func:`inner_loop_steps`)."""
        veh, iu, ir = inner_loop_steps(self.vp, self.cp, state.veh, state.integral_u,
                                       state.integral_r, float(u_ref), float(r_ref),
                                       self.current_n, self.current_e, self.dt, int(n_steps))
        return InnerLoopState(veh, iu, ir)

    def warm_up(self) -> None:
        """Compile (or load from numba's cache) both kernels for this plant and law, so
        that a real-time host does not stall on its first GUIDED or AUTO tick."""
        state = self.inner_loops(self.initial, 0.0, 0.0, 0)
        veh = state.veh
        ahead = (veh.x + 10.0 * math.cos(veh.psi), veh.y + 10.0 * math.sin(veh.psi))
        self.mission_follower([ahead], state).advance(0)

    def ground_velocity(self, veh) -> tuple[float, float]:
        """Ground velocity ``(north, east)`` (m/s) of the plant state (eq. 1)."""
        c, s = math.cos(veh.psi), math.sin(veh.psi)
        return (veh.u * c - veh.v * s + self.current_n, veh.u * s + veh.v * c + self.current_e)

    def throttle(self, veh) -> float:
        """Mean propeller rate as a fraction of the plant's maximum (0..1, astern < 0)."""
        n_col, _delta, _diff = plant_columns(self.vp, veh)
        n_max_col = self.vp.n_max / getattr(self.vp, "n_ref", 1.0)
        return float(n_col / n_max_col) if n_max_col > 0 else 0.0

    def mission_follower(self, waypoints_ned, state: InnerLoopState) -> MissionFollower:
        """The AUTO mode from ``state`` through ``waypoints_ned`` ((M, 2) m, NED, in order).

        The path runs from the boat's position through the waypoints, corners rounded at
        :attr:`turn_radius_m`, halved until the arcs fit the legs (a straight line when
        there is one waypoint); the scenario's
        guidance law, speed policy and guidance rate follow it and stop at its end
        (``[mission] end = "stop"``: propellers off, the boat coasts to rest). Waypoints
        within 1 m of the boat are taken as reached. Raises :class:`PathError` when no
        waypoint is left.
        """
        wp = np.asarray(waypoints_ned, dtype=float).reshape(-1, 2)
        veh = state.veh
        here = np.array([veh.x, veh.y])
        first = 0
        while first < len(wp) and math.hypot(*(wp[first] - here)) < _MIN_LEG_M:
            first += 1
        if first == len(wp):
            raise PathError("path: no mission waypoint farther than 1 m from the boat")
        points = np.vstack([here, wp[first:]])
        path = (builders.line(points[0], points[1]) if len(points) == 2
                else _rounded_polyline(points, self.turn_radius_m))
        sc = self.scenario.model_copy(update={
            "navigation": self.scenario.navigation.model_copy(update={"mode": "ideal"}),
            "mission": MissionSection(end="stop", final="stop"),
            "initial": self.scenario.initial.model_copy(
                update={"x": float(veh.x), "y": float(veh.y)}),
        })
        sp, path, st0, _noise = build_sim(sc, self.base_dir, self.source, path=path)
        gui = initial_guidance_state(sp.law, path.project(veh.x, veh.y))
        st = st0._replace(veh=veh, gui=gui, integral_u=state.integral_u,
                          integral_r=state.integral_r, u_ref=0.0, r_ref=0.0,
                          psi_hold=veh.psi)
        waypoint_s = np.array([path.project(x, y) for x, y in wp[first:]])
        return MissionFollower(sp, path, path_arrays_for(sc, path), st, first, waypoint_s)


def _rounded_polyline(points, radius_m: float) -> Path:
    """Polyline through ``points`` with corners rounded at ``radius_m``, or at the first
    halving of it whose arcs fit the legs (down to 0.25 m)."""
    while True:
        try:
            return builders.polyline(points, radius_m)
        except PathError:
            if radius_m < 0.5:
                raise
            radius_m /= 2.0


class MissionFollower:
    """The AUTO mode's closed loop on a path through the mission (see
    :meth:`Autopilot.mission_follower`).

    Attributes
    ----------
    path : Path
        The path followed.
    state : SimState
        The closed loop's state (``state.veh`` the plant, ``state.u_ref``, ``state.r_ref``
        the references of the last step).
    first_index : int
        Index (in the waypoints given) of the first waypoint the path goes to.
    waypoint_s : ndarray, m
        Arc length of each waypoint from :attr:`first_index` on, along the path.
    """

    def __init__(self, sp, path: Path, arrays, state: SimState, first_index: int,
                 waypoint_s: np.ndarray):
        self.sp = sp
        self.path = path
        self._arrays = arrays
        self.state = state
        self.first_index = first_index
        self.waypoint_s = waypoint_s

    def advance(self, n_steps: int) -> InnerLoopState:
        """Run ``n_steps`` steps (:func:`mission_steps`); the new inner-loop state."""
        self.state = mission_steps(self.sp, self._arrays, self.state, int(n_steps))
        st = self.state
        return InnerLoopState(st.veh, st.integral_u, st.integral_r)

    @property
    def target_s(self) -> float:
        """Arc length (m) of the path point the guidance steers to."""
        return float(self.state.err.s)

    @property
    def done(self) -> bool:
        """The path's end has been reached (the guidance stopped the propellers)."""
        return int(self.state.gui.mode) == MODE_STOP

    def reached(self) -> int:
        """How many of the path's waypoints the path point has passed (all when done)."""
        if self.done:
            return len(self.waypoint_s)
        return int(np.count_nonzero(self.waypoint_s <= self.target_s + 1e-6))

    def references(self) -> tuple[float, float]:
        """``(u_ref, r_ref)`` of the last guidance step (m/s, rad/s)."""
        return float(self.state.u_ref), float(self.state.r_ref)


def load_autopilot(scenario: str | FsPath | dict | None = None) -> Autopilot:
    """The :class:`Autopilot` of a scenario file, a scenario mapping (the TOML keys) or,
    with None, of :data:`DEFAULT_SCENARIO`.

    ``[initial] u`` defaults to 0 here (the boat starts at rest), unlike a simulation's
    1 m/s. Raises :class:`~usvgnc.errors.ConfigError` (one line) on bad input.
    """
    base_dir: FsPath | None = None
    if scenario is None:
        data, source = DEFAULT_SCENARIO, DEFAULT_SOURCE
    elif isinstance(scenario, dict):
        data, source = scenario, "<scenario>"
    else:
        file = FsPath(scenario)
        data, source, base_dir = read_toml(file, "scenario"), str(file), file.parent
    data = dict(data)
    initial = data.get("initial")
    if initial is None or isinstance(initial, dict):
        data["initial"] = {"u": 0.0, **(initial or {})}
    sc = parse_scenario(data, source)
    path = build_path(sc.path, base_dir, source)
    vp = vehicle_params(sc)
    cp = controller_params(sc, vp)
    veh = initial_vehicle_state(sc, path, vp)
    origin = sc.geodetic_origin or DEFAULT_ORIGIN
    radius = getattr(sc.path, "turn_radius", 10.0)
    return Autopilot(sc, source, base_dir, sc.vehicle.model, vp, cp, sc.simulation.dt,
                     sc.current.north, sc.current.east, (float(origin[0]), float(origin[1])),
                     InnerLoopState(veh, 0.0, 0.0), float(radius))
