"""Single-vehicle simulator: a validated scenario in, a trajectory out.

This is a thin shell over the compiled :func:`usvgnc.sim.kernel.run_closed_loop`; it
turns the edge configuration (degrees, names) into SI parameter records and back into
named columns.

:func:`check_run` is the run-time guard of a recorded run: a non-finite value anywhere in
the record, or a speed beyond the physical bounds of :data:`RUN_BOUNDS`, is a
:class:`~usvgnc.errors.RunFault` (exit 3 on the command line) rather than a trajectory of
NaN or of absurd numbers. It checks the record after the run, in Python (a few
vectorised passes over the record: under a millisecond for 6,000 rows, about 0.2 s for
a million), so the compiled loops, their compile time and the batch's throughput are
untouched.
"""

from __future__ import annotations

import functools
import math
from collections.abc import Mapping
from dataclasses import dataclass, field
from pathlib import Path as FsPath

import numpy as np

from usvgnc.control import CONTROLLERS
from usvgnc.errors import RunFault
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
from usvgnc.sim.disturbance import DisturbanceParams, initial_current, initial_gusts
from usvgnc.sim.kernel import (
    COLUMNS,
    DEGRADED_HOLD,
    DEGRADED_STOP,
    NAV_EKF,
    NAV_IDEAL,
    NO_COMMANDS,
    SimParams,
    SimState,
    allocate_record,
    empty_errors,
    run_closed_loop,
)
from usvgnc.sim.scenario import NavigationSection, Scenario, build_path
from usvgnc.vehicles import PLANTS

__all__ = [
    "RUN_BOUNDS",
    "RunBounds",
    "SimResult",
    "build_sim",
    "check_run",
    "filter_options",
    "initial_vehicle_state",
    "mission_params",
    "n_rows",
    "navigation_setup",
    "path_arrays_for",
    "run_fault",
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
        gyro_sigma_rad_s=math.radians(nv.gyro_sigma_deg_s), compass_tau_s=nv.compass_tau_s)


def filter_options(nv: NavigationSection) -> dict:
    """The keyword options of :func:`~usvgnc.navigation.ekf.ekf_params_from_vehicle` that a
    ``[navigation.filter]`` table sets (the simulated filter's and a real run's alike):
    its tuning, and ``gps_latency_s = 0`` when ``compensate_gps_latency`` is false (the
    fix taken as current)."""
    options = nv.filter.model_dump()
    if not options.pop("compensate_gps_latency"):
        options["gps_latency_s"] = 0.0
    return options


def _navigation_setup(nv: NavigationSection, dt: float, vp, steps: int,
                      seed: int):
    sensors = sensor_params(nv)
    options = filter_options(nv)
    nav_params = make_nav_params(dt, vehicle=vp, sensors=sensors, **options)
    rng = np.random.default_rng(np.random.SeedSequence(seed))
    noise = draw_sensor_noise(nav_params.sensors, steps, dt, rng,
                              [(o.start, o.end) for o in nv.gps_outage])
    return nav_params, noise


def disturbance_params(e, c=None) -> DisturbanceParams:
    """The SI record of an ``[environment]`` table (wind and gusts) and of the varying part
    of a ``[current]`` table (``c``; none: a constant current)."""
    on = any(v != 0.0 for v in (e.wind_surge_m_s2, e.wind_yaw_deg_s2, e.gust_surge_sigma_m_s2,
                                e.gust_yaw_sigma_deg_s2))
    return DisturbanceParams(on, e.wind_surge_m_s2, math.radians(e.wind_yaw_deg_s2),
                             e.gust_surge_sigma_m_s2, math.radians(e.gust_yaw_sigma_deg_s2),
                             e.gust_tau_s, 0.0 if c is None else c.sigma_m_s,
                             300.0 if c is None else c.tau_s)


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
        path = build_path(sc.path, base_dir, source, mission=sc.mission)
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
                   nv.degraded_speed, round(sc.control.delay_s / dt),
                   disturbance_params(sc.environment, sc.current))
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
    dp = disturbance_params(sc.environment, sc.current)
    g_u, g_r, rng = initial_gusts(dp, sc.simulation.seed)
    c_n, c_e = initial_current(dp, sc.simulation.seed)
    return SimState(veh, gui, 0.0, 0.0, ini.u, 0.0, empty_errors(), 0, nav, False, psi,
                    NO_COMMANDS, NO_COMMANDS, g_u, g_r, rng, c_n, c_e)


@functools.lru_cache(maxsize=64)
def _idle_nav_state(nav_params):
    return initial_nav_state(nav_params, 0.0, 0.0, 0.0, 0.0)


def simulate(sc: Scenario, base_dir: FsPath | None = None,
             source: str = "<scenario>") -> SimResult:
    """Run one scenario; rows at ``t = 0, dt, ..., duration``.

    The record is returned as computed, a diverged run included (a comparison measures
    a run up to its divergence); :func:`check_run` tells whether it stayed within
    physics (``usvgnc simulate`` and :func:`usvgnc.simulate` call it).
    """
    sp, path, st, noise = build_sim(sc, base_dir, source)
    out = allocate_record(n_rows(sc))
    run_closed_loop(sp, path_arrays_for(sc, path), noise, st, out)
    columns = {name: out[:, j].copy() for j, name in enumerate(COLUMNS)}
    return SimResult(columns, path, sc, sp)


# ------------------------------------------------------------------ run-time guard
@dataclass(frozen=True)
class RunBounds:
    """Physical bounds of a run (SI); see :data:`RUN_BOUNDS`.

    Attributes
    ----------
    ground_speed_m_s : float
        Largest speed over ground ``U = |(x', y')|`` (eq. 1: water-relative velocity plus
        the current), m/s.
    target_speed_m_s : float
        Largest speed ``|s'|`` of the path point (the virtual target, eq. 9, or the point a
        law tracks) along the path while following it, m/s, beyond what closing its gap
        to the vehicle explains: the bound at a step is ``target_speed_m_s + |s1| / dt``.
        The virtual target of eq. 9 moves at ``s' = U cos(beta) + k2 s1``, and a scenario
        is refused unless ``k2`` times the guidance period is at most 1 (so
        ``k2 |s1| <= |s1| / dt``): a target that catches up from far away is fast but
        legitimate, one faster than that has left the law's stable range. Steps in which
        the target is held at the path start (``s = 0`` while the law asks ``s' < 0``) do
        not count: it does not move.
    """

    ground_speed_m_s: float = 20.0
    target_speed_m_s: float = 50.0


RUN_BOUNDS = RunBounds()
"""The bounds :func:`check_run` holds every run to: 20 m/s (about 39 knots) over ground
and 50 m/s, plus its gap closing (``|s1| / dt``), for the path point along the path.

The vehicles modelled are small survey USVs: Charlie (paper Sec. 2, about 1 m/s at full
propeller speed) and the Otter (about 3 m/s); currents of harbours and coasts are below
3 m/s. A vehicle beyond 20 m/s is a numerical or configuration failure, never a
manoeuvre. The path point may legitimately run much faster than the vehicle while it
closes a gap (the paper's law from a start 30 m off its target reaches about 20 m/s in
its first second), hence the ``|s1| / dt`` term; a point faster than that, or than
50 m/s on a law that tracks the closest point (whose ``s1`` is zero), has left the law's
stable range (a gain of 1e6, a target restarted behind a vehicle far ahead of it): its
"distance along the path" and its errors would mean nothing."""

_GROUPS = (
    (("t",), "the time"),
    (("x", "y", "psi", "u", "v", "r", "U", "chi"), "the vehicle state"),
    (("u_ref", "r_ref", "r_cmd"), "the speed and yaw-rate references"),
    (("n", "delta", "n_diff"), "the actuators"),
    (("x_hat", "y_hat", "psi_hat", "u_hat", "r_hat", "current_n_hat", "current_e_hat",
      "gps_age_s", "nav_degraded"), "the navigation estimate"),
)
_WHAT = {name: what for names, what in _GROUPS for name in names}
"""The part of the loop each column belongs to, for the message; the rest is guidance."""


def _first(mask: np.ndarray) -> int:
    """Index of the first True of ``mask``, or its length when there is none."""
    k = int(np.argmax(mask)) if mask.size else 0
    return k if mask.size and mask[k] else mask.size


def _time(t: float) -> str:
    return f"{t:.10g}" if math.isfinite(t) else repr(float(t))


def run_fault(columns: Mapping[str, np.ndarray], source: str = "<scenario>",
              bounds: RunBounds = RUN_BOUNDS, *,
              record: np.ndarray | None = None) -> RunFault | None:
    """The first fault of a recorded run, or None when it stayed within physics.

    A fault is the earliest record (row) with a non-finite value in any column, a ground
    speed ``U > bounds.ground_speed_m_s``, or, while following the path (``mode = 0``), a
    path point speed ``|s'| > bounds.target_speed_m_s + |s1| / dt`` (not counted while the
    point is held at the path start). At one instant a non-finite value comes first, then the
    target speed, then the ground speed; among non-finite columns, the first in
    :data:`~usvgnc.sim.kernel.COLUMNS` order (the state before what it feeds).

    Parameters
    ----------
    columns : mapping of str to numpy.ndarray
        The run's columns (at least ``t``, ``U``, ``s``, ``s1``, ``s_dot`` and ``mode``; every
        column given is checked for finiteness).
    source : str
        The scenario's name, first in the message.
    bounds : RunBounds
        The bounds (default :data:`RUN_BOUNDS`).
    record : numpy.ndarray, optional
        The record the columns are views of, shape ``(rows, len(COLUMNS))`` in
        :data:`~usvgnc.sim.kernel.COLUMNS` order: its finiteness is checked in one pass
        over its rows (columns of a row-major record are strided: checking them one by
        one reads the whole record once per column, 40x the memory traffic).

    Returns
    -------
    usvgnc.errors.RunFault or None
        The fault, not raised (a batch flags it in its row; :func:`check_run` raises it).
    """
    t = np.asarray(columns["t"], dtype=float)
    n = t.size
    best = (n, 3, "", math.nan)  # (row, rank, column, value): the earliest, then by rank
    if record is not None:
        finite = np.isfinite(record)
        k = n if finite.all() else _first(~finite.all(axis=1))
        if k < n:
            j = _first(~np.isfinite(record[k]))
            best = (k, 0, COLUMNS[j], float(record[k, j]))
    else:
        for name, col in columns.items():
            col = np.asarray(col)
            if col.dtype.kind not in "fc":
                continue
            k = _first(~np.isfinite(col))
            if k < best[0]:
                best = (k, 0, name, float(col[k]))
    s = np.asarray(columns["s"], dtype=float)
    s_dot = np.asarray(columns["s_dot"], dtype=float)
    moving = (np.asarray(columns["mode"]) == 0) & ~((s <= 0.0) & (s_dot < 0.0))
    dt = float(t[1] - t[0]) if n > 1 and t[1] > t[0] else math.inf
    closing = np.abs(np.asarray(columns["s1"], dtype=float)) / dt
    k = _first(moving & (np.abs(s_dot) > bounds.target_speed_m_s + closing))
    if k < n and (k, 1) < best[:2]:
        best = (k, 1, "s_dot", float(s_dot[k]))
    ground = np.asarray(columns["U"], dtype=float)
    k = _first(ground > bounds.ground_speed_m_s)
    if k < n and (k, 2) < best[:2]:
        best = (k, 2, "U", float(ground[k]))
    k, rank, name, value = best
    if k >= n:
        return None
    when = f"{source}: at t = {_time(float(t[k]))} s"
    if rank == 0:
        what = _WHAT.get(name, "the guidance")
        message = f"{when} {what} became non-finite ({name} = {value!r})"
    elif rank == 1:
        message = (f"{when} the virtual target moved along the path at {abs(value):.4g} m/s "
                   f"(bound {bounds.target_speed_m_s:g} m/s plus |s1| / dt = "
                   f"{closing[k]:.4g} m/s): the guidance diverged "
                   "(check its gains and the mission's path-end action)")
    else:
        message = (f"{when} the vehicle's speed over ground reached {value:.4g} m/s (bound "
                   f"{bounds.ground_speed_m_s:g} m/s): the simulation diverged (check the "
                   "vehicle and controller parameters and the current)")
    return RunFault(message, t_s=float(t[k]), quantity=name, value=value)


def check_run(columns: Mapping[str, np.ndarray], source: str = "<scenario>",
              bounds: RunBounds = RUN_BOUNDS, *, record: np.ndarray | None = None) -> None:
    """Raise the :func:`run_fault` of a recorded run, if it has one (parameters as
    there).

    Raises
    ------
    usvgnc.errors.RunFault
        One line: ``<source>: at t = <t> s <what happened>``.
    """
    fault = run_fault(columns, source, bounds, record=record)
    if fault is not None:
        raise fault
