"""Single-vehicle simulator: a validated scenario in, a trajectory out.

This is a thin shell over the compiled :func:`usvgnc.sim.kernel.run_closed_loop`; it
turns the edge configuration (degrees, names) into SI parameter records and back into
named columns.
"""

from __future__ import annotations

import functools
import math
from dataclasses import dataclass, field
from pathlib import Path as FsPath

import numpy as np

from usvgnc.control import CONTROLLERS
from usvgnc.geo.angles import wrap_angle
from usvgnc.guidance.mission import (
    END_CIRCLE,
    END_LOOP,
    END_REVERSE,
    END_STOP,
    MissionParams,
    initial_guidance_state,
)
from usvgnc.guidance.speed import SpeedParams
from usvgnc.navigation.sensors import SensorParams, draw_sensor_noise
from usvgnc.navigation.step import initial_nav_state, make_nav_params
from usvgnc.paths.core import Path
from usvgnc.sim.kernel import (
    COLUMNS,
    DEGRADED_HOLD,
    DEGRADED_STOP,
    NAV_EKF,
    NAV_IDEAL,
    SimParams,
    SimState,
    allocate_record,
    empty_errors,
    run_closed_loop,
)
from usvgnc.sim.scenario import NavigationSection, Scenario, build_path
from usvgnc.vehicles import PLANTS

__all__ = [
    "SimResult",
    "build_sim",
    "initial_vehicle_state",
    "mission_params",
    "n_rows",
    "navigation_setup",
    "path_arrays_for",
    "sensor_params",
    "simulate",
    "speed_params",
]

_END_CODES = {"stop": END_STOP, "circle": END_CIRCLE, "reverse": END_REVERSE, "loop": END_LOOP}


@dataclass(frozen=True)
class SimResult:
    """A simulated run: named trajectory columns (SI, NED), the path and the scenario."""

    columns: dict[str, np.ndarray]
    path: Path
    scenario: Scenario
    params: SimParams = field(repr=False)

    def __getitem__(self, name: str) -> np.ndarray:
        return self.columns[name]

    @property
    def t(self) -> np.ndarray:
        """Time (s)."""
        return self.columns["t"]

    @property
    def dt(self) -> float:
        """Integration step (s)."""
        return self.params.dt

    def __len__(self) -> int:
        return int(self.columns["t"].size)


def vehicle_params(sc: Scenario):
    """The plant's parameters: its defaults with the scenario's ``[vehicle.params]``."""
    return sc.vehicle.plant_params()


def controller_params(sc: Scenario, vp):
    """The plant's dynamic controllers, designed on its own model (the identified model)."""
    spec = CONTROLLERS[sc.vehicle.model]
    return spec.build(vp, sc.control.design(spec.design))


def path_arrays_for(sc: Scenario, path: Path):
    """The kernel arrays of ``path`` for this scenario: with the preview tables of its
    horizon when speed adaptation is on (O(1) preview per step), plain otherwise."""
    return path.with_preview(sc.speed.horizon) if sc.speed.adaptation else path.arrays


def n_rows(sc: Scenario) -> int:
    """Rows of a run: ``t = 0, dt, ..., duration``."""
    return round(sc.simulation.duration / sc.simulation.dt) + 1


def navigation_setup(sc: Scenario, vp):
    """``(NavParams, SensorNoise)`` of a scenario; the noise is drawn from ``simulation.seed``.

    With ideal navigation the noise arrays are empty (nothing is sensed) and the seed plays
    no part: the pair is then shared between scenarios with equal navigation settings,
    step and vehicle (a campaign builds thousands of them).
    """
    dt = sc.simulation.dt
    if sc.navigation.mode == "ekf":
        return _navigation_setup(sc.navigation, dt, vp, n_rows(sc), sc.simulation.seed)
    return _ideal_navigation_setup(sc.navigation, dt, vp)


@functools.lru_cache(maxsize=64)
def _ideal_navigation_setup(nv: NavigationSection, dt: float, vp):
    return _navigation_setup(nv, dt, vp, 0, 0)


def sensor_params(nv: NavigationSection) -> SensorParams:
    """The SI sensor record of a ``[navigation]`` table (the simulated sensors, and the
    noise levels the filter assumes)."""
    return SensorParams(
        gps_rate_hz=nv.gps_rate_hz, gps_sigma_m=nv.gps_sigma_m,
        gps_latency_s=nv.gps_latency_s, gps_outlier_prob=nv.gps_outlier_prob,
        gps_outlier_m=nv.gps_outlier_m, compass_rate_hz=nv.compass_rate_hz,
        compass_sigma_rad=math.radians(nv.compass_sigma_deg),
        compass_bias_rad=math.radians(nv.compass_bias_deg), gyro_rate_hz=nv.gyro_rate_hz,
        gyro_sigma_rad_s=math.radians(nv.gyro_sigma_deg_s))


def _navigation_setup(nv: NavigationSection, dt: float, vp, steps: int,
                      seed: int):
    sensors = sensor_params(nv)
    nav_params = make_nav_params(dt, vehicle=vp, sensors=sensors,
                                 **nv.filter.model_dump())
    rng = np.random.default_rng(np.random.SeedSequence(seed))
    noise = draw_sensor_noise(nav_params.sensors, steps, dt, rng,
                              [(o.start, o.end) for o in nv.gps_outage])
    return nav_params, noise


def speed_params(s) -> SpeedParams:
    """The SI record of a ``[speed]`` table (eqs. 10-11)."""
    return SpeedParams(s.u_bar, s.u_min, s.u_max, math.radians(s.r_sat_deg_s), s.k_u,
                       s.horizon, s.adaptation)


def mission_params(m, inversions: int = 0) -> MissionParams:
    """The SI record of a ``[mission]`` table's path-end keys; ``inversions``: the line
    inversions of a line-inversion trial (0: an ordinary mission, whose steady-state keys
    are then unused)."""
    return MissionParams(
        _END_CODES[m.end], m.legs, _END_CODES[m.final], math.radians(m.circle_yaw_rate_deg_s),
        m.circle_speed, inversions, getattr(m, "steady_s", 0.0),
        getattr(m, "steady_band_m", 0.0), math.radians(getattr(m, "steady_angle_deg", 0.0)))


def build_sim(sc: Scenario, base_dir: FsPath | None = None, source: str = "<scenario>",
              path: Path | None = None):
    """Build ``(SimParams, Path, SimState, SensorNoise)`` from a validated scenario.

    ``path``: the scenario's path when the caller has already built it (a batch shares one
    path between the runs that have the same ``[path]`` section).
    """
    if path is None:
        path = build_path(sc.path, base_dir, source)
    vp = vehicle_params(sc)
    g = sc.guidance
    law = g.law_params()
    speed = speed_params(sc.speed)
    m = sc.mission
    mission = mission_params(m, m.maneuvers if m.kind == "line_inversion" else 0)
    dt = sc.simulation.dt
    every = round(1.0 / (g.rate_hz * dt))
    nav_params, noise = navigation_setup(sc, vp)
    nv = sc.navigation
    sp = SimParams(vp, controller_params(sc, vp), law, speed, mission,
                   sc.current.north, sc.current.east, dt, every, nav_params,
                   NAV_EKF if nv.mode == "ekf" else NAV_IDEAL, nv.gps_timeout_s,
                   DEGRADED_STOP if nv.degraded_action == "stop" else DEGRADED_HOLD,
                   nv.degraded_speed)
    return sp, path, initial_state(sc, path, vp, law, nav_params), noise


def initial_vehicle_state(sc: Scenario, path: Path, vp):
    """The plant's state at t = 0: the scenario's ``[initial]`` pose and surge, the pose
    defaulting to the path start and its tangent."""
    start = path.at(0.0)
    ini = sc.initial
    x = start.x if ini.x is None else ini.x
    y = start.y if ini.y is None else ini.y
    psi = start.psi_f if ini.psi_deg is None else wrap_angle(math.radians(ini.psi_deg))
    return PLANTS[sc.vehicle.model].initial_state(vp, x, y, psi, ini.u)


def initial_state(sc: Scenario, path: Path, vp, law, nav_params) -> SimState:
    """Initial state: scenario values, defaulting to the path start and its tangent.

    The virtual target starts at the projection of the initial position on the path. With
    ideal navigation the filter never runs and never reads its state: every such run
    carries the same unused filter prior (at the origin).
    """
    veh = initial_vehicle_state(sc, path, vp)
    x, y, psi, ini = veh.x, veh.y, veh.psi, sc.initial
    gui = initial_guidance_state(law, path.project(x, y))
    nav = initial_nav_state(nav_params, x, y, psi, ini.u) if sc.navigation.mode == "ekf" \
        else _idle_nav_state(nav_params)
    return SimState(veh, gui, 0.0, 0.0, ini.u, 0.0, empty_errors(), 0, nav, False, psi)


@functools.lru_cache(maxsize=64)
def _idle_nav_state(nav_params):
    return initial_nav_state(nav_params, 0.0, 0.0, 0.0, 0.0)


def simulate(sc: Scenario, base_dir: FsPath | None = None,
             source: str = "<scenario>") -> SimResult:
    """Run one scenario; rows at ``t = 0, dt, ..., duration``."""
    sp, path, st, noise = build_sim(sc, base_dir, source)
    out = allocate_record(n_rows(sc))
    run_closed_loop(sp, path_arrays_for(sc, path), noise, st, out)
    columns = {name: out[:, j].copy() for j, name in enumerate(COLUMNS)}
    return SimResult(columns, path, sc, sp)
