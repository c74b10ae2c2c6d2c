"""Fidelity calibration (issue 13): the lag and leeway of the sea trials, fitted on ALL of
Tables I-III under EKF navigation, with an identifiability analysis.

:mod:`usvgnc.experiments.calibrate` fitted three parameters of the practical model
(eqs. 5-6 as they are) on the Table III means and two overshoots, with ideal navigation.
This module fits the model with the physics the paper names for what that fit could not
reproduce ("the delay in copying the reference angular speed", "physical limitations on
the maximum yaw rate and unmodeled sway"), each a documented option of the simulator:

- ``control.delay_s``: transport delay controllers -> actuators (:mod:`usvgnc.sim.kernel`);
- ``vehicle.params.servo_tau_s``, ``delta_rate_max_deg_s``: rudder servo lag and rate
  limit;
- ``navigation.gps_latency_s``: age of a GPS fix on arrival, left uncompensated by the
  filter (``[navigation.filter] compensate_gps_latency = false``);
- ``vehicle.params.k_v``, ``tau_v``: the first-order leeway model (``[vehicle] sway =
  true``; the EKF models the steady leeway, ``[navigation.filter] leeway``);
- ``control.yaw_rate_limit_deg_s``, ``control.omega_r``, ``control.omega_u``: the
  practical yaw-rate limit and the bandwidths of the two PI loops;
- ``vehicle.params.m_u``: surge inertia (how fast the boat slows when adaptation asks);
- ``control.lateral_accel_limit_m_s2``: a lateral-acceleration limit of turns on top of
  the yaw-rate limit (:mod:`usvgnc.control.limits`: the turn radius goes as ``u^2 / a``
  where it binds, so a slower boat turns tighter than speed scaling alone gives);
- ``navigation.compass_tau_s``: the compass's first-order lag, not modelled by the
  filter (:func:`~usvgnc.navigation.sensors.compass_lag_step`);
- ``navigation.filter.surge_drag_scale``: the drag of the filter's surge predictor over
  the boat's (:func:`~usvgnc.vehicles.plant.scale_surge_drag`), the identification error
  of the paper's "virtual velocity sensor" (Sec. 5: the surge is estimated open loop by
  integrating eq. 5 online).

Targets (:func:`fidelity_targets`): everything Tables I-III give about the straight-line
trials, per group (psi_a, adaptation) and computed from the per-manoeuvre rows: the 22
targets of :func:`~usvgnc.experiments.calibrate.targets` (Table III means, overshoot means
at 30 and 60 deg) with the same residuals but for the overshoots, each scaled by the
standard error of the paper's mean (:func:`overshoot_scale`), plus the mean overshoot at
90 deg without adaptation (Table I), the mean steady-state A_ss of every group (Tables I-II, ``log``
residual: it keeps the straight-line steady state honest) and the fraction of manoeuvres
in a limit cycle (0 everywhere but at 90 deg with adaptation, where the paper reports
one and leaves the overshoot unmeasured; residual: the difference of the fractions).
The bell-path results are never used.

Runs: the straight-line campaign (:func:`~usvgnc.experiments.trials.run_line_trials`,
the paper's manoeuvres per group, :data:`UTURNS`) under EKF navigation with the default
sensor noise, and :data:`REPLICATES` seeds (common random numbers: every evaluation sees
the same noise, so the cost is a deterministic function of the parameters and the fit
reproducible).
Search: a Latin hypercube of :data:`LHS_POINTS` points over the box (seeded), with the
starting set, :data:`PREVIOUS_FIT` and :data:`PROBE_POINTS` as further candidates, then
Nelder-Mead from the best, never leaving the box (the delay rounded to whole steps).

Identifiability (:func:`identifiability`): (1) cost slices through the optimum along each
parameter; (2) a bootstrap over the manoeuvres of the tables, linearised about the fit:
each replicate resamples the rows of each group, recomputes the targets and moves the
parameters by the Gauss-Newton step ``-(J^T J + lambda I)^-1 J^T dr`` (``J`` the finite-
difference Jacobian of the residuals in normalised coordinates), clipped to the box; the
2.5-97.5 % range of the replicates is the interval. A parameter whose slice is flat and
whose interval spans most of its range is NOT pinned by the data.

One command: ``python scripts/calibrate_fidelity.py`` (writes
``src/usvgnc/data/charlie_fidelity.toml`` and ``docs/fidelity-fit.md``).
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass, field
from functools import cache
from pathlib import Path as FsPath

import numpy as np
from scipy.optimize import minimize
from scipy.stats import qmc

from usvgnc.experiments.calibrate import (
    MISSING_RESIDUAL,
    Parameter,
    Target,
    _f,
    _from_unit,
    _num,
    _to_unit,
    residual,
    residuals_toml,
    scenario_overrides,
    scenario_tables_toml,
    targets,
)
from usvgnc.experiments.reproduce import REFERENCE_FILES, load_reference
from usvgnc.experiments.trials import (
    DT,
    NOISE_REPLICATES,
    PAPER_LINE_GROUPS,
    LineGroup,
    run_line_replicates,
)
from usvgnc.metrics.maneuvers import E_MIN_DEFAULT_M, K_DEFAULT

__all__ = [
    "FIDELITY_FIXED",
    "FIDELITY_PARAMETERS",
    "FidelityFit",
    "fidelity_residual",
    "fidelity_targets",
    "fit_fidelity",
    "group_statistics",
    "identifiability",
    "load_fidelity",
    "old_cost",
    "overshoot_scale",
]

FIDELITY_PARAMETERS = (
    Parameter("control.yaw_rate_limit_deg_s", 4.0, 12.0, 6.20713, False, "deg/s",
              "practical yaw-rate limit (\\|r*\\| clamp)"),
    Parameter("control.omega_r", 0.2, 1.5, 0.2, True, "rad/s",
              "yaw-rate loop natural frequency"),
    Parameter("control.omega_u", 0.2, 1.5, 0.5, True, "rad/s",
              "surge loop natural frequency"),
    Parameter("vehicle.params.m_u", 3.0, 12.0, 7.062698, True, "normalised",
              "surge inertia (surge time constant at cruise 1.7-6.7 s)"),
    Parameter("control.delay_s", 0.0, 1.0, 0.0, False, "s",
              "transport delay controllers -> actuators (computation, radio links)"),
    Parameter("vehicle.params.servo_tau_s", 0.0, 1.0, 0.0, False, "s",
              "rudder servo time constant"),
    Parameter("vehicle.params.delta_rate_max_deg_s", 4.0, 60.0, 40.0, True, "deg/s",
              "rudder rate limit"),
    Parameter("navigation.gps_latency_s", 0.0, 2.0, 0.0, False, "s",
              "age of a GPS fix on arrival, not compensated by the filter"),
    Parameter("vehicle.params.k_v", 0.0, 2.0, 0.0, False, "s",
              "leeway gain: steady v_r = -k_v u_r r (drift angle k_v r)"),
    Parameter("vehicle.params.tau_v", 0.5, 4.0, 2.0, True, "s",
              "leeway (sway) time constant"),
    Parameter("control.lateral_accel_limit_m_s2", 0.05, 0.2, 0.2, True, "m/s^2",
              "lateral-acceleration limit of turns, \\|r*\\| <= a / u"),
    Parameter("navigation.compass_tau_s", 0.0, 3.0, 0.0, False, "s",
              "compass first-order lag, not modelled by the filter"),
    Parameter("navigation.filter.surge_drag_scale", 0.7, 1.5, 1.0, True, "",
              "drag of the filter's surge predictor over the boat's"),
)
"""The fitted parameters, their physically plausible ranges for a 2.4 m, 300 kg catamaran
and their values before this fit (the practical-model calibration, leeway off: ``k_v =
0`` is the sway model switched off). Ranges: a small radio-linked USV has 0.1-0.5 s of
computation and link latency, so an actuator-side delay up to 1 s; a GPS receiver of the
time delivered its 1 Hz fix 0.5-1.5 s after the measurement, more when the fix reached the
filter through a radio link, so a latency up to 2 s; rudder actuators 0.05-1 s (a linear
actuator on twin rudders is at the slow end) and 4-60 deg/s (a marine autopilot ram takes
its rudder hard over to hard over, 70 deg, in 10-15 s: 5-7 deg/s); drift angles in turns of a
few degrees at a few deg/s give ``k_v`` up to about 2 s; a sway time constant of a 300 kg
hull with its added mass of 0.5-4 s. The propeller lag ``prop_tau_s`` is NOT fitted: with
the hull's surge time constant of 4-7 s a sub-second propeller lag hardly shows in the
trials. The lateral-acceleration limit: a 2.4 m catamaran at 1 m/s on a 5-15 m turn radius
pulls 0.07-0.2 m/s^2; its start, 0.2 m/s^2, is a/u = 11.5 deg/s at 1 m/s, above the
practical yaw-rate limit at every speed of the trials (the option off in effect). The
compass lag: the damping of a magnetic compass or the output filter of a fluxgate,
0.2-3 s. The surge predictor's drag: eq. 5 identified from trials with a few tens of per
cent of error (the hull's load, trim and fouling change between identification and use),
0.7-1.5 of the boat's (1: the filter's model is the boat's)."""

PREVIOUS_FIT: dict[str, float] = {
    "control.yaw_rate_limit_deg_s": 5.592553, "control.omega_r": 0.320341,
    "control.omega_u": 0.326696, "vehicle.params.m_u": 7.982285, "control.delay_s": 0.3,
    "vehicle.params.servo_tau_s": 0.738312, "vehicle.params.delta_rate_max_deg_s": 39.486812,
    "navigation.gps_latency_s": 0.6, "vehicle.params.k_v": 0.388819,
    "vehicle.params.tau_v": 1.831239}
"""The fit before the lateral-acceleration limit and the compass lag (863 evaluations,
cost 3.55): a starting candidate of the search."""

PROBE_POINTS: tuple[dict[str, float], ...] = (
    {"control.yaw_rate_limit_deg_s": 10.0, "control.lateral_accel_limit_m_s2": 0.085,
     "navigation.compass_tau_s": 1.5, "control.delay_s": 0.0,
     "vehicle.params.servo_tau_s": 0.3},
    {"control.yaw_rate_limit_deg_s": 8.686405, "control.omega_r": 0.209726,
     "control.omega_u": 0.498489, "vehicle.params.m_u": 7.791718, "control.delay_s": 0.3,
     "vehicle.params.servo_tau_s": 0.323566, "vehicle.params.delta_rate_max_deg_s": 10.106503,
     "navigation.gps_latency_s": 0.9, "vehicle.params.k_v": 0.499514,
     "vehicle.params.tau_v": 3.097626, "control.lateral_accel_limit_m_s2": 0.10777,
     "navigation.compass_tau_s": 0.69213},
    {"control.yaw_rate_limit_deg_s": 7.876803, "control.omega_r": 0.205987,
     "control.omega_u": 0.559, "vehicle.params.m_u": 8.445869, "control.delay_s": 0.3,
     "vehicle.params.servo_tau_s": 0.318069, "vehicle.params.delta_rate_max_deg_s": 9.679468,
     "navigation.gps_latency_s": 1.0, "vehicle.params.k_v": 0.486533,
     "vehicle.params.tau_v": 2.777545, "control.lateral_accel_limit_m_s2": 0.106121,
     "navigation.compass_tau_s": 0.666624, "navigation.filter.surge_drag_scale": 1.25},
    {"control.yaw_rate_limit_deg_s": 8.594, "control.omega_r": 0.2174,
     "control.omega_u": 0.5199, "vehicle.params.m_u": 10.0, "control.delay_s": 0.2,
     "vehicle.params.servo_tau_s": 0.3242, "vehicle.params.delta_rate_max_deg_s": 9.707,
     "navigation.gps_latency_s": 0.9, "vehicle.params.k_v": 0.4974,
     "vehicle.params.tau_v": 3.004, "control.lateral_accel_limit_m_s2": 0.1073,
     "navigation.compass_tau_s": 0.6767, "navigation.filter.surge_drag_scale": 1.25},
)
"""Starting candidates joined to the Latin hypercube (the keys not given at
:data:`PREVIOUS_FIT`): a point found by hand probes on ``usvgnc reproduce``'s runs, and
the result of this fit when the rudder rate was bounded below at 10 deg/s (where it
stopped: docs/fidelity.md), and two hand probes with the surge predictor's drag 25 %
high: on the fit before that drag was a parameter, and on the fit with it (and the
overshoot's residual scale at 2 m), delay 0.2 s and surge inertia 10."""

FIDELITY_FIXED: dict[str, object] = {"vehicle.sway": True,
                                     "navigation.filter.compensate_gps_latency": False}
"""Set in every run of the fit: the leeway model on (``k_v = 0`` switches its effect off);
the GPS latency left uncompensated (the filter takes a fix as current, as a filter that is
not told the receiver's latency does; ``gps_latency_s = 0`` switches it off)."""

UTURNS: int | None = None
"""U-turns per group and replicate; None: the paper's (5 at 60 deg without adaptation
after the approach, 6, 6, then 7, 7, 6 with adaptation), as ``usvgnc reproduce`` runs
them."""

REPLICATES = NOISE_REPLICATES
"""Noise seeds per evaluation (common to every evaluation), the replicates of
``usvgnc reproduce`` (:data:`~usvgnc.experiments.trials.NOISE_REPLICATES`): with its
default seed its runs are the campaign's (replicate 0 its Tables I-II), so the fit does
not follow one noise realisation (with the surge predictor's error the group means of one
realisation move by up to 0.15 m in A_ss and 0.3 m in overshoot)."""

LHS_POINTS = 80
MAXITER = 240
SEED = 2009
ASS_SCALE = 1.0
"""Residual of a group's mean A_ss: ``ASS_SCALE * log(ours / paper)``."""
SLICE_DELTA = 1.0
"""Cost increase that bounds a slice interval (:class:`FidelityFit`)."""
CYCLE_SCALE = 1.0
"""Residual of a group's limit-cycle fraction: ``CYCLE_SCALE * (ours - paper)``."""
OVERSHOOT_FLOOR_M = K_DEFAULT * E_MIN_DEFAULT_M
"""Least scale of an overshoot residual (m), 0.6: ``k e_min`` of the settling rule, the
size of an excursion that the rule can still count as steady state when the noise of the
steady-state ``y1`` (about ``e_min`` at sea) sets its band; below it a measured overshoot is
as much the settling band as the boat."""


def _groups(uturns: int | None) -> list[LineGroup]:
    if uturns is None:
        return list(PAPER_LINE_GROUPS)
    return [LineGroup(g.psi_a_deg, g.adaptation, uturns) for g in PAPER_LINE_GROUPS]


def _rows_by_group(tables: Mapping[str, list[dict]] | None = None) -> dict:
    """The paper's per-manoeuvre rows ``{(psi_a, adaptation): [row, ...]}`` (numbers)."""
    out: dict = {}
    for name, adaptation in ((REFERENCE_FILES[0], False), (REFERENCE_FILES[1], True)):
        rows = load_reference(name) if tables is None else tables[name]
        for r in rows:
            key = (_num(r["psi_a_deg"]), adaptation)
            out.setdefault(key, []).append({k: _num(v) for k, v in r.items()})
    return out


def fidelity_targets(rows: Mapping | None = None) -> list[Target]:
    """Every target of the fit (module docstring), from the paper's rows (or ``rows``,
    ``{(psi_a, adaptation): [row dicts]}``, for the bootstrap)."""
    base = targets()
    if rows is None:
        rows = _rows_by_group()
    else:
        base = []  # rebuilt from the rows below
        for (psi, adapt), rr in sorted(rows.items()):
            uturns = [r for r in rr if math.isfinite(r["L_par_m"])]
            for metric in ("L_par_m", "L_perp_m", "A_uturn_m2"):
                base.append(Target(metric, psi, adapt,
                                   float(np.mean([r[metric] for r in uturns])), "resampled"))
            if psi in (30.0, 60.0):
                base.append(Target("overshoot_m", psi, adapt,
                                   float(np.mean([r["overshoot_m"] for r in uturns])),
                                   "resampled"))
    out = list(base)
    for (psi, adapt), rr in sorted(rows.items()):
        table = "Table II" if adapt else "Table I"
        uturns = [r for r in rr if math.isfinite(r["L_par_m"])]
        if psi == 90.0 and not adapt:
            out.append(Target("overshoot_m", psi, adapt,
                              float(np.mean([r["overshoot_m"] for r in uturns])),
                              f"{table}, mean of the U-turns"))
        out.append(Target("A_ss_m", psi, adapt, float(np.mean([r["A_ss_m"] for r in rr])),
                          f"{table}, mean of the manoeuvres"))
        cycle = float(np.mean([not math.isfinite(r["overshoot_m"]) for r in uturns]))
        out.append(Target("limit_cycle", psi, adapt, cycle,
                          f"{table}: overshoot not measured (limit cycle)" if cycle else
                          f"{table}: every overshoot measured"))
    return out


def fidelity_residual(t: Target, ours: float) -> float:
    """Residual of one target: :func:`~usvgnc.experiments.calibrate.residual` for the
    U-turn extents and areas, the difference over :func:`overshoot_scale` for the
    overshoots, ``log`` ratio for A_ss, difference for the limit-cycle fraction."""
    if t.metric == "limit_cycle":
        return CYCLE_SCALE * (ours - t.paper) if math.isfinite(ours) else MISSING_RESIDUAL
    if t.metric == "A_ss_m":
        if not math.isfinite(ours) or ours <= 0.0:
            return MISSING_RESIDUAL
        return ASS_SCALE * math.log(ours / t.paper)
    if t.metric == "overshoot_m":
        if not math.isfinite(ours):
            return MISSING_RESIDUAL
        return (ours - t.paper) / overshoot_scale(t.psi_a_deg, t.adaptation)
    return residual(t, ours)


def overshoot_scale(psi_a_deg: float, adaptation: bool) -> float:
    """Scale (m) of a group's overshoot residual: the standard error of the paper's mean
    overshoot over the group's U-turns, ``sd / sqrt(n)`` (sample standard deviation), at
    least :data:`OVERSHOOT_FLOOR_M`: 0.94 m at 90 deg without adaptation (the paper's
    spread, 2.30 m over 6 U-turns), the floor 0.6 m elsewhere (the standard errors are 0.60
    m at 60 deg without adaptation, 0.24 m with it, 0.15 and 0 m at 30 deg). Always the
    paper's rows, also when the targets are resampled."""
    return _overshoot_scales()[(float(psi_a_deg), bool(adaptation))]


@cache
def _overshoot_scales() -> dict[tuple[float, bool], float]:
    out = {}
    for key, rows in _rows_by_group().items():
        v = np.array([r["overshoot_m"] for r in rows
                      if math.isfinite(r["L_par_m"]) and math.isfinite(r["overshoot_m"])])
        se = float(np.std(v, ddof=1) / math.sqrt(v.size)) if v.size > 1 else 0.0
        out[key] = max(se, OVERSHOOT_FLOOR_M)
    return out


def group_statistics(overrides: Mapping[str, object], *, navigation: str = "ekf",
                     replicates: int = REPLICATES, uturns: int | None = UTURNS,
                     threads: int | None = None) -> dict:
    """Per group, over the U-turns of every replicate: the mean L_par, L_perp, A_U-turn,
    overshoot (U-turns not in a limit cycle), A_ss (every manoeuvre reported), the
    fraction of U-turns in a limit cycle; keyed ``(metric, psi_a_deg, adaptation)``.
    Replicate ``i`` runs with seeds ``1 + 10 i + g``
    (:func:`~usvgnc.experiments.trials.run_line_replicates`)."""
    pooled: dict = {}
    for tr in run_line_replicates(_groups(uturns), replicates=replicates, seed=1,
                                  navigation=navigation, overrides=overrides,
                                  threads=threads):
        key = (tr.group.psi_a_deg, tr.group.adaptation)
        pooled.setdefault(key, []).extend(m for m in tr.rows if m["uturn"])
    out = {}
    for (psi, adapt), rows in pooled.items():
        for metric in ("L_par_m", "L_perp_m", "A_uturn_m2", "overshoot_m", "A_ss_m"):
            v = [m[metric] for m in rows if math.isfinite(m[metric])]
            out[(metric, psi, adapt)] = float(np.mean(v)) if v else math.nan
        done = [m for m in rows if math.isfinite(m["L_par_m"])]
        out[("limit_cycle", psi, adapt)] = (float(np.mean([bool(m["oscillating"])
                                                          for m in done]))
                                            if done else math.nan)
    return out


def residuals_of(stats: Mapping, tgts: Sequence[Target]) -> np.ndarray:
    """Residual vector of ``stats`` (:func:`group_statistics`) against ``tgts``."""
    return np.array([fidelity_residual(t, stats.get((t.metric, t.psi_a_deg, t.adaptation),
                                                    math.nan)) for t in tgts])


def old_cost(stats: Mapping) -> float:
    """The cost on the residual definitions of :mod:`usvgnc.experiments.calibrate` (its 22
    targets and :func:`~usvgnc.experiments.calibrate.residual`, sum of squares), for a
    comparison with its fit (2.47)."""
    return float(np.sum(np.square([
        residual(t, stats.get((t.metric, t.psi_a_deg, t.adaptation), math.nan))
        for t in targets()])))


def _values(z: np.ndarray, params: Sequence[Parameter]) -> dict[str, float]:
    out = {}
    for p, zi in zip(params, z, strict=True):
        v = _from_unit(p, float(zi))
        if p.key in ("control.delay_s", "navigation.gps_latency_s"):
            v = round(v / DT) * DT  # whole steps
        out[p.key] = round(v, 6)
    return out


@dataclass(frozen=True)
class FidelityFit:
    """Result of :func:`fit_fidelity` (and :func:`identifiability`).

    Attributes
    ----------
    values : dict
        The fitted overrides (dotted keys, with :data:`FIDELITY_FIXED`).
    cost, start_cost : float
        Sum of squared residuals over :func:`fidelity_targets`: fit and starting set
        (``Parameter.default``, the practical-model calibration).
    old_cost, start_old_cost : float
        Cost on the 22 targets of :mod:`usvgnc.experiments.calibrate` (same runs).
    targets : list of Target
    stats, start_stats : dict
        :func:`group_statistics` of the fit and of the starting set.
    residuals : list of float
    evaluations : int
    seconds : float
    slices : dict
        ``key -> [(value, cost), ...]`` through the optimum.
    intervals : dict
        ``key -> (low, high)``: the 2.5-97.5 % bootstrap range.
    slice_intervals : dict
        ``key -> (low, high)``: the values of its slice whose cost is within
        :data:`SLICE_DELTA` of the fit's (at the slice's resolution); a parameter whose
        slice interval spans most of its range is not pinned by the data.
    replicates, lhs_points : int
        Noise replicates per evaluation and Latin-hypercube points of the search.
    """

    values: dict[str, object]
    cost: float
    start_cost: float
    old_cost: float
    start_old_cost: float
    targets: list[Target]
    stats: dict = field(repr=False)
    start_stats: dict = field(repr=False)
    residuals: list[float] = field(repr=False)
    evaluations: int = 0
    seconds: float = 0.0
    slices: dict = field(default_factory=dict)
    intervals: dict = field(default_factory=dict)
    slice_intervals: dict = field(default_factory=dict)
    replicates: int = REPLICATES
    lhs_points: int = LHS_POINTS


def fit_fidelity(*, params: Sequence[Parameter] = FIDELITY_PARAMETERS,
                 fixed: Mapping[str, object] = FIDELITY_FIXED, navigation: str = "ekf",
                 replicates: int = REPLICATES, uturns: int | None = UTURNS,
                 lhs_points: int = LHS_POINTS, maxiter: int = MAXITER, seed: int = SEED,
                 threads: int | None = None,
                 progress: Callable[[int, float], None] | None = None,
                 restarts: int = 2) -> tuple[FidelityFit, Callable]:
    """Fit ``params`` to :func:`fidelity_targets` (Latin hypercube, then Nelder-Mead).

    The cost is rugged (a limit cycle appears or not, a U-turn swings across the line or
    not), so Nelder-Mead stops short of the best point: after it, the slices of each
    parameter through its result are searched (6 points) and, while one
    is better, Nelder-Mead starts again from it (at most ``restarts`` times).

    Returns the fit and its cost function of normalised coordinates (for
    :func:`identifiability`, which reuses its cache).
    """
    start = time.perf_counter()
    tgts = fidelity_targets()
    cache: dict[tuple, tuple[float, dict]] = {}
    best = [math.inf]

    def stats_of(values: Mapping[str, float]) -> dict:
        key = tuple(values.values())
        if key not in cache:
            st = group_statistics({**fixed, **values}, navigation=navigation,
                                  replicates=replicates, uturns=uturns, threads=threads)
            cache[key] = (float(np.sum(np.square(residuals_of(st, tgts)))), st)
            best[0] = min(best[0], cache[key][0])
            if progress is not None:
                progress(len(cache), best[0])
        return cache[key][1]

    def cost_of(z: np.ndarray) -> float:
        values = _values(z, params)
        stats_of(values)
        outside = float(np.sum(np.square(np.clip(z, None, 0.0))
                               + np.square(np.clip(z - 1.0, 0.0, None))))
        return cache[tuple(values.values())][0] + 10.0 * outside

    z_start = np.array([_to_unit(p, p.default) for p in params])
    probes = [np.array([_to_unit(p, {**PREVIOUS_FIT, **probe}.get(p.key, p.default))
                        for p in params]) for probe in ({}, *PROBE_POINTS)]
    pts = [z_start, *probes,
           *qmc.LatinHypercube(d=len(params), seed=seed).random(lhs_points)]
    scored = [(cost_of(np.asarray(z)), np.asarray(z)) for z in pts]
    c0, z0 = min(scored, key=lambda s: s[0])
    simplex = [z0.copy()]
    for i in range(z0.size):
        z = z0.copy()
        z[i] = z[i] - 0.15 if z[i] + 0.15 > 1.0 else z[i] + 0.15
        simplex.append(z)
    res = minimize(cost_of, z0, method="Nelder-Mead",
                   options={"maxiter": maxiter, "xatol": 1e-3, "fatol": 1e-4,
                            "initial_simplex": np.array(simplex)})
    z = np.clip(res.x, 0.0, 1.0) if res.fun <= c0 else z0
    cz = cost_of(z)
    for _ in range(restarts):
        z_best, c_best = z, cz
        for i in range(z.size):
            for zi in np.linspace(0.0, 1.0, 6):
                zz = z.copy()
                zz[i] = zi
                c = cost_of(zz)
                if c < c_best:
                    z_best, c_best = zz, c
        if c_best >= cz:
            break
        simplex = [z_best.copy()]
        for i in range(z_best.size):
            zz = z_best.copy()
            zz[i] = zz[i] - 0.08 if zz[i] + 0.08 > 1.0 else zz[i] + 0.08
            simplex.append(zz)
        res = minimize(cost_of, z_best, method="Nelder-Mead",
                       options={"maxiter": maxiter // 2, "xatol": 1e-3, "fatol": 1e-4,
                                "initial_simplex": np.array(simplex)})
        z, cz = (np.clip(res.x, 0.0, 1.0), res.fun) if res.fun < c_best else (z_best, c_best)
    values = _values(z, params)
    st = stats_of(values)
    start_values = _values(z_start, params)
    st0 = stats_of(start_values)
    r = residuals_of(st, tgts)
    fit = FidelityFit({**fixed, **values}, float(np.sum(r * r)),
                      float(np.sum(np.square(residuals_of(st0, tgts)))), old_cost(st),
                      old_cost(st0), tgts, st, st0, r.tolist(), len(cache),
                      time.perf_counter() - start, replicates=replicates,
                      lhs_points=lhs_points)
    fit.__dict__["_z"] = z
    return fit, cost_of


def identifiability(fit: FidelityFit, cost_of: Callable, *,
                    params: Sequence[Parameter] = FIDELITY_PARAMETERS,
                    fixed: Mapping[str, object] = FIDELITY_FIXED, navigation: str = "ekf",
                    replicates: int = REPLICATES, uturns: int | None = UTURNS,
                    slice_levels: int = 6, boot: int = 400, seed: int = SEED,
                    threads: int | None = None) -> FidelityFit:
    """Cost slices and the linearised bootstrap over manoeuvres (module docstring)."""
    z = fit.__dict__["_z"]
    tgts = fit.targets
    slices = {}
    for i, p in enumerate(params):
        pts = []
        for zi in np.linspace(0.0, 1.0, slice_levels):
            zz = z.copy()
            zz[i] = zi
            pts.append((_values(zz, params)[p.key], cost_of(zz)))
        pts.append((fit.values[p.key], fit.cost))
        slices[p.key] = sorted(set(pts))
    # Jacobian of the residuals in normalised coordinates (central where the box allows)
    r0 = np.asarray(fit.residuals)
    J = np.empty((r0.size, len(params)))
    for i in range(len(params)):
        h = 0.08
        zp = z.copy()
        zm = z.copy()
        zp[i] = min(1.0, z[i] + h)
        zm[i] = max(0.0, z[i] - h)
        rp = residuals_of(group_statistics({**fixed, **_values(zp, params)},
                                           navigation=navigation, replicates=replicates,
                                           uturns=uturns, threads=threads), tgts)
        rm = residuals_of(group_statistics({**fixed, **_values(zm, params)},
                                           navigation=navigation, replicates=replicates,
                                           uturns=uturns, threads=threads), tgts)
        J[:, i] = (rp - rm) / max(zp[i] - zm[i], 1e-9)
    # bootstrap over the manoeuvres of the tables
    rows = _rows_by_group()
    centre = {(t.metric, t.psi_a_deg, t.adaptation): t.paper for t in fidelity_targets(rows)}
    rng = np.random.default_rng(seed)
    lam = 1e-3 * float(np.trace(J.T @ J)) / len(params)
    A = J.T @ J + lam * np.eye(len(params))
    draws = np.empty((boot, len(params)))
    for b in range(boot):
        sample = {}
        for key, rr in rows.items():
            uturns_rows = [r for r in rr if math.isfinite(r["L_par_m"])]
            others = [r for r in rr if not math.isfinite(r["L_par_m"])]
            pick = rng.integers(0, len(uturns_rows), len(uturns_rows))
            sample[key] = others + [uturns_rows[k] for k in pick]
        by = {(t.metric, t.psi_a_deg, t.adaptation): t.paper
              for t in fidelity_targets(sample)}
        # the resampling moves each target by (resampled mean - mean of the rows), about
        # the published value (Table III's L_par at 60 deg with adaptation, 7.60 m, is not
        # the mean of Table II's rows, 8.73 m)
        tb = [Target(t.metric, t.psi_a_deg, t.adaptation,
                     t.paper + by[(t.metric, t.psi_a_deg, t.adaptation)]
                     - centre[(t.metric, t.psi_a_deg, t.adaptation)], t.source)
              for t in tgts]
        rb = residuals_of(fit.stats, tb)
        dz = -np.linalg.solve(A, J.T @ rb) + np.linalg.solve(A, J.T @ r0)
        draws[b] = np.clip(z + dz, 0.0, 1.0)
    intervals = {}
    for i, p in enumerate(params):
        lo, hi = np.percentile(draws[:, i], [2.5, 97.5])
        intervals[p.key] = (round(float(_from_unit(p, float(lo))), 4),
                            round(float(_from_unit(p, float(hi))), 4))
    slice_intervals = {}
    for key, pts in slices.items():
        near = [v for v, c in pts if c <= fit.cost + SLICE_DELTA]
        slice_intervals[key] = (float(min(near)), float(max(near)))
    out = FidelityFit(**{**{f: getattr(fit, f) for f in fit.__dataclass_fields__},
                         "slices": slices, "intervals": intervals,
                         "slice_intervals": slice_intervals})
    out.__dict__["_z"] = z
    out.__dict__["_jacobian"] = J
    return out


def load_fidelity(text: str | None = None) -> dict[str, object]:
    """The adopted fidelity set (dotted overrides) from ``charlie_fidelity.toml`` (the copy
    shipped with the package unless ``text`` is given)."""
    return scenario_overrides("charlie_fidelity.toml", text)


def fidelity_toml(fit: FidelityFit) -> str:
    """The fitted set: ``[scenario...]`` a scenario fragment, ``[fit]``, ``[intervals]``,
    ``[[residuals]]``."""
    lines = [
        "# Charlie with lag and leeway, fitted to all of the paper's Tables I-III under EKF",
        "# navigation by usvgnc.experiments.fidelity (scripts/calibrate_fidelity.py).",
        "# The set usvgnc reproduce uses; see docs/fidelity.md and docs/fidelity-fit.md.",
        "",
        "[fit]",
        f"cost = {fit.cost!r}",
        f"start_cost = {fit.start_cost!r}",
        f"old_cost = {fit.old_cost!r}",
        f"start_old_cost = {fit.start_old_cost!r}",
        f"targets = {len(fit.targets)}",
        f"evaluations = {fit.evaluations}",
        f'method = "Latin hypercube ({fit.lhs_points}) then Nelder-Mead; EKF navigation, '
        f'{fit.replicates} noise replicates of the paper\'s manoeuvres"',
        "",
    ]
    lines += scenario_tables_toml(fit.values)
    for name, table in (("intervals", fit.intervals),
                        ("slice_intervals", fit.slice_intervals)):
        if table:
            lines.append(f"[{name}]")
            lines += [f'"{k}" = [{lo!r}, {hi!r}]' for k, (lo, hi) in table.items()]
            lines.append("")
    lines += residuals_toml(fit.targets, fit.residuals, fitted=fit.stats,
                            start=fit.start_stats)
    return "\n".join(lines)


def fidelity_markdown(fit: FidelityFit, params: Sequence[Parameter] = FIDELITY_PARAMETERS
                      ) -> str:
    """``docs/fidelity-fit.md``: parameters with intervals, slices, residuals."""
    lines = [
        "# Fidelity fit: generated tables",
        "",
        "Generated by `python scripts/calibrate_fidelity.py` "
        "(`usvgnc.experiments.fidelity`); read `docs/fidelity.md` for what it means.",
        "",
        f"Cost over the {len(fit.targets)} targets: {fit.cost:.3f} fitted, "
        f"{fit.start_cost:.3f} at the start (the practical-model calibration). On the 22 "
        f"targets and residuals of docs/calibration.md: {fit.old_cost:.3f} fitted, "
        f"{fit.start_old_cost:.3f} at the start (EKF navigation here; 2.47 there, ideal "
        f"navigation). {fit.evaluations} evaluations, {fit.seconds:.0f} s.",
        "",
        "## Parameters",
        "",
        "| parameter | start | fitted | 95 % bootstrap interval | slice interval (cost "
        f"+{SLICE_DELTA:g}) | plausible range | unit | meaning |",
        "|---|---|---|---|---|---|---|---|",
    ]
    for p in params:
        lo, hi = fit.intervals.get(p.key, (math.nan, math.nan))
        slo, shi = fit.slice_intervals.get(p.key, (math.nan, math.nan))
        lines.append(f"| `{p.key}` | {p.default:g} | {fit.values[p.key]:.4g} | "
                     f"[{lo:.3g}, {hi:.3g}] | [{slo:.3g}, {shi:.3g}] | "
                     f"[{p.lower:g}, {p.upper:g}] | {p.unit} | {p.meaning} |")
    lines += ["", "## Cost slices through the optimum", "",
              "Cost with one parameter moved across its range, the others at the fit.", ""]
    for p in params:
        pts = fit.slices.get(p.key, [])
        lines.append(f"- `{p.key}`: " + ", ".join(f"{v:.3g} -> {c:.2f}" for v, c in pts))
    lines += ["", "## Residuals", "",
              "| metric | psi_a (deg) | adaptation | paper | fitted | start | residual | "
              "source |", "|---|---|---|---|---|---|---|---|"]
    for t, r in zip(fit.targets, fit.residuals, strict=True):
        key = (t.metric, t.psi_a_deg, t.adaptation)
        lines.append(f"| {t.metric} | {t.psi_a_deg:g} | {'yes' if t.adaptation else 'no'} "
                     f"| {t.paper:.2f} | {_f(fit.stats.get(key, math.nan))} | "
                     f"{_f(fit.start_stats.get(key, math.nan))} | {r:+.3f} | {t.source} |")
    return "\n".join(lines) + "\n"


def write_fidelity(docs: str | FsPath, data_file: str | FsPath, *, threads: int | None = None,
                   progress: Callable[[int, float], None] | None = None,
                   **options) -> FidelityFit:
    """Fit, analyse, and write ``docs`` (Markdown) and ``data_file`` (TOML)."""
    fit, cost_of = fit_fidelity(threads=threads, progress=progress, **options)
    fit = identifiability(fit, cost_of, replicates=fit.replicates, threads=threads)
    text = fidelity_toml(fit)
    if load_fidelity(text) != dict(fit.values):
        raise RuntimeError("fidelity TOML does not round-trip")  # a bug, not input
    for path, body in ((FsPath(docs), fidelity_markdown(fit)), (FsPath(data_file), text)):
        path.parent.mkdir(parents=True, exist_ok=True)
        tmp = path.with_name(f".{path.name}.tmp")
        tmp.write_text(body, encoding="utf-8")
        tmp.replace(path)
    return fit
