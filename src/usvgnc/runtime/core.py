"""The guidance of a real-time run: the simulator's compiled guidance step, one call per
period.

:class:`GuidanceRunner` holds what :func:`usvgnc.guidance.mission.guidance_step` needs
(the law's, the speed policy's and the mission's SI records, the path arrays and the
guidance state) and calls it through one compiled function, so a boat runs exactly the
equations that were tuned in simulation (the law, eqs. 10-11, the path-end logic) for any
registered law. The references it returns are bounded as the vehicle will be asked for
them: surge in ``[0, u_max]``, yaw rate within the plant's ``|r*|`` limit.
"""

from __future__ import annotations

from pathlib import Path as FsPath
from typing import NamedTuple

import numpy as np

from usvgnc._jit import standalone_kernel
from usvgnc.control import CONTROLLERS
from usvgnc.control.limits import yaw_rate_limit
from usvgnc.errors import ConfigError
from usvgnc.geo.geodesy import geodetic_to_ned
from usvgnc.guidance.mission import MODE_FOLLOW, guidance_step, initial_guidance_state
from usvgnc.guidance.types import GuidanceErrors, NavSolution
from usvgnc.paths import builders
from usvgnc.paths.core import Path
from usvgnc.paths.io import load_path_file
from usvgnc.sim.scenario import open_loop_problem
from usvgnc.sim.simulate import mission_params, speed_params

__all__ = ["GuidanceOutput", "GuidanceRunner", "mission_path"]


class GuidanceOutput(NamedTuple):
    """One guidance period's result: bounded references, errors and the mission's state."""

    u_ref: float
    r_ref: float
    errors: GuidanceErrors
    mode: int
    leg: int
    direction: int


@standalone_kernel
def _guidance_once(law, speed, mission, state, nav, path, dt):
    return guidance_step(law, speed, mission, state, nav, path, dt)


class GuidanceRunner:
    """Guidance of a run: ``step(nav, dt)`` once per period.

    Parameters
    ----------
    cfg : RunConfig
        Its ``[guidance]``, ``[speed]``, ``[mission]``, ``[control]`` and ``[vehicle]``.
    path : Path
        The path to follow (local NED about the run's origin).
    """

    def __init__(self, cfg, path: Path) -> None:
        self.law = cfg.guidance.law_params()
        self.speed = speed_params(cfg.speed)
        self.mission = mission_params(cfg.mission)
        self._horizon_m = cfg.speed.horizon
        self._adaptation = cfg.speed.adaptation
        design = cfg.control.design(CONTROLLERS[cfg.vehicle.model].design)
        self.r_ref_max = float(design.r_ref_max)
        self.a_lat_max = float(design.a_lat_max)
        self.u_max = max(cfg.speed.u_max, cfg.speed.u_bar, cfg.mission.circle_speed)
        self.replace_path(path)

    def replace_path(self, path: Path) -> None:
        """Follow ``path`` from its start (the law's state restarts)."""
        self.path = path
        self._arrays = path.with_preview(self._horizon_m) if self._adaptation else path.arrays
        self.state = initial_guidance_state(self.law, 0.0)

    def step(self, nav: NavSolution, dt: float) -> GuidanceOutput:
        """One guidance period of ``dt`` (s) from the navigation solution ``nav``."""
        if not dt > 0.0:
            raise ValueError(f"guidance period must be > 0 s, got {dt}")
        self.state, u_ref, r_ref, err = _guidance_once(self.law, self.speed, self.mission,
                                                       self.state, nav, self._arrays, dt)
        u_ref = min(max(float(u_ref), 0.0), self.u_max)
        r_lim = float(yaw_rate_limit(self.r_ref_max, self.a_lat_max, float(nav.u)))
        r_ref = min(max(float(r_ref), -r_lim), r_lim)
        return GuidanceOutput(u_ref, r_ref, err, int(self.state.mode), int(self.state.leg),
                              int(self.state.direction))

    @property
    def finished(self) -> bool:
        """The path end was reached and the end action (stop or circle) taken."""
        return int(self.state.mode) != MODE_FOLLOW

    def warm_up(self) -> None:
        """Compile (or load) the guidance kernel now, not in the first real period."""
        start = self.path.at(0.0)
        nav = NavSolution(start.x, start.y, start.psi_f, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0)
        saved = self.state
        self.step(nav, 0.1)
        self.state = saved


def mission_path(cfg, base_dir: FsPath | None, source: str,
                 waypoints_latlon: list[tuple[float, float]] | None = None) -> Path:
    """The path of a run: the ``[mission] file`` or the vehicle's downloaded waypoints.

    Geodetic points are placed about ``[geo] origin``, or about their first point; the
    path's ``geodetic_origin`` says which. ``end = "loop"`` on an open path is refused as
    in a scenario (:func:`~usvgnc.sim.scenario.open_loop_problem`).
    """
    path = _mission_path(cfg, base_dir, source, waypoints_latlon)
    problem = open_loop_problem(cfg.mission, path.closed)
    if problem is not None:
        raise ConfigError(f"{source}: mission.end: {problem}")
    return path


def _mission_path(cfg, base_dir: FsPath | None, source: str,
                  waypoints_latlon: list[tuple[float, float]] | None) -> Path:
    m = cfg.mission
    origin = cfg.geo.origin
    if m.resolved_source == "file":
        file = FsPath(m.file)
        if not file.is_absolute() and base_dir is not None:
            file = base_dir / file
        try:
            return load_path_file(file, origin=origin, turn_radius_m=m.turn_radius_m,
                                  as_waypoints=m.as_waypoints)
        except ValueError as exc:
            raise ConfigError(f"{source}: mission.file: {exc}") from None
    if not waypoints_latlon or len(waypoints_latlon) < 2:
        n = len(waypoints_latlon or ())
        raise ConfigError(f"{source}: mission.source: the vehicle holds {n} waypoint(s), "
                          "a path needs at least 2")
    lat = np.array([p[0] for p in waypoints_latlon])
    lon = np.array([p[1] for p in waypoints_latlon])
    if origin is None:
        origin = (float(lat[0]), float(lon[0]))
    north, east = geodetic_to_ned(lat, lon, origin[0], origin[1])
    try:
        path = builders.polyline(np.column_stack([north, east]), m.turn_radius_m)
    except ValueError as exc:
        raise ConfigError(f"{source}: mission.source: the vehicle's mission: {exc}") from None
    path.geodetic_origin = (float(origin[0]), float(origin[1]))
    return path
