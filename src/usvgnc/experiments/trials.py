"""The field trials of the paper's Section 5, in simulation: scenarios, runs and metrics.

Two kinds of trial (paper Sec. 5; SPEC 2.10):

- **Straight line with direction inversion** (Tables I-III, Figs. 7-8): the vehicle
  follows a long straight line; each time it has been in steady state for a while the
  line's direction is inverted (instant ``E``) and it U-turns. One *group* per approach
  angle ``psi_a`` and speed-adaptation setting, as in the paper: without adaptation six
  experiments per angle (at 60 deg the first is the initial approach, whose U-turn values
  are not computed; at 30 and 90 deg all six are U-turns, since Table I gives U-turn
  values for tests 7 and 13), with adaptation seven U-turns at 60 and 30 deg and six at
  90 deg. Metrics per manoeuvre: :func:`usvgnc.metrics.maneuvers.maneuver_metrics` on the
  positions of :data:`TRIAL_BASIS` (see there).
- **Generic path** (Tables IV-V, Figs. 9-12): the bell-shaped path (``variant="paper"``,
  curvature peaks 0.045 / 0.047 1/m) driven alternately in opposite directions
  (``end = "reverse"``), approached at ``psi_a = 60`` deg, three runs with and three
  without adaptation from different initial conditions; and its sharper twin
  (``"sharp"``, 0.063 1/m). Metrics per leg: see :func:`generic_path_metrics`.

Both runners measure the true motion by default (:data:`TRIAL_BASIS`, which says why);
``basis="estimate"`` measures the navigation solution instead, as the logs at sea did.

The runs of one call are simulated concurrently on a thread pool (:func:`simulate_batch`:
the compiled closed loop of :func:`usvgnc.sim.simulate.simulate`, which releases the
GIL). ``navigation`` (``"ideal"`` or ``"ekf"``) is put into each scenario's
``[navigation] mode``; ``overrides`` (dotted scenario keys, e.g.
``{"control.yaw_rate_limit_deg_s": 6.5}``) change the vehicle or controllers, which is how
:mod:`usvgnc.experiments.calibrate` explores the parameter space.
"""

from __future__ import annotations

import math
import os
from collections.abc import Mapping, Sequence
from concurrent.futures import ThreadPoolExecutor
from dataclasses import dataclass, field

import numpy as np

from usvgnc.metrics.maneuvers import (
    E_MIN_DEFAULT_M,
    K_DEFAULT,
    MANEUVER_KEYS,
    inversion_directions,
    line_frame,
    maneuver_metrics,
    overshoot,
    path_following_metrics,
    segment_maneuvers,
    settling_index,
)
from usvgnc.sim.scenario import Scenario, build_path, parse_scenario
from usvgnc.sim.simulate import simulate

__all__ = [
    "BASES",
    "BELL_INITIAL_CONDITIONS",
    "CROSS_TOL_M",
    "GENERIC_KEYS",
    "LEG_KEYS",
    "LINE_HEADING_RAD",
    "LINE_ORIGIN",
    "LINE_POINTS",
    "NOISE_REPLICATES",
    "PAPER_LINE_GROUPS",
    "TRIAL_BASIS",
    "BellRun",
    "LineGroup",
    "LineTrial",
    "bell_scenario",
    "generic_path_metrics",
    "leg_metrics",
    "line_scenario",
    "line_trial_metrics",
    "measured_columns",
    "oscillates",
    "replicate_seed",
    "reported_manoeuvres",
    "run_bell_trials",
    "run_line_replicates",
    "run_line_trials",
    "simulate_batch",
]

# ----------------------------------------------------------------------------- settings

LINE_POINTS = ((0.0, -2000.0), (0.0, 2000.0))
"""The target line (NED, m): 4 km due east (so that plots, east to the right, are wide),
long enough that the manoeuvres, which stay within a few hundred metres of the middle,
never reach its ends."""

LINE_ORIGIN = LINE_POINTS[0]
LINE_HEADING_RAD = math.pi / 2.0
"""A point of the target line and its heading in the +1 direction (east)."""

LINE_START = {"x": 30.0, "y": 0.0, "psi_deg": 90.0}
"""Initial state of a straight-line trial: 30 m to port (north) of the middle of the line,
heading along it (the paper's test 1 approaches "from a far point")."""

STEADY_S = 45.0
"""Steady state (s) before each inversion: 45 m of line at 1 m/s."""

STEADY_BAND_M = 2.5
STEADY_ANGLE_DEG = 45.0
"""Steady-state trigger of the inversions: ``|y1| <= 2.5 m`` and ``|beta - phi| <= 45 deg``
held for :data:`STEADY_S`. Wider than the mission defaults so that GPS-level noise on the
estimated state (``navigation = "ekf"``) does not keep resetting the timer, and so that a
boat in a limit cycle about the line (the paper's 90 deg trials with adaptation, Table II:
A_ss up to 1.76 m) is still inverted after its 45 s "in steady state", as the operators at
sea did (issue 13; 1 m and 10 deg at first, then 2.5 m and 25 deg, which a cycle of
+-0.7 m swings through +-30 deg at psi_a = 90 deg, where eq. 7's approach angle turns
by 90 k_phi = 27 deg per metre, never satisfied). The angle bound only has to reject a
boat that crosses the band heading away from the line: 45 s within 2.5 m already rules
out the approach and the U-turn."""

OSCILLATING_BAND_M = 1.0
"""A steady state whose cross-track error swings through more than this (peak to peak,
with at least two crossings of its mean) is a limit cycle, as the paper reports at
``psi_a = 90`` deg with adaptation (Sec. 5): its overshoot is not computed."""

SMOOTH_SAMPLES = 30
"""Moving-average window of :func:`oscillates` (samples: 3 s at :data:`DT`)."""

CROSS_TOL_M = {"ideal": 0.05, "ekf": 0.5}
"""``cross_tol`` of the segmentation (:func:`usvgnc.metrics.maneuvers.segment_maneuvers`)
per navigation mode: the distance from the line at which the approach counts as the
crossing ``T``. The tanh-shaped approach of eq. 7 is asymptotic: in a noise-free run a
few centimetres stand in for the crossing that sensor noise produces at sea. With the EKF
in the loop the measured cross-track error carries the navigation noise (the estimate's
jitter at each GPS fix; on the true positions, the slowly varying estimation error of
tens of centimetres with 1 m GPS noise, about which the vehicle settles), so the crossing
can come late or never and half a metre is used. The U-turn extents do not depend on it
(their maxima come long before ``T``); the area loses the thin tail of the approach (a few
m² out of hundreds)."""

BASES = ("estimate", "true")
"""What the trial metrics are measured on: ``"estimate"``, the navigation solution
guidance steered by (``x_hat``, ``y_hat``, ``y1_hat``; with ideal navigation that is the
true state), or ``"true"``, the simulated motion."""

TRIAL_BASIS = "true"
"""The basis of the runners' metrics, and so of the fit and the acceptance criteria of
docs/fidelity.md: the true motion. The paper's own numbers are, strictly, the estimate's:
at sea the boat's navigation system was the only record of its motion (the paper plots
the "estimated and desired paths", Fig. 10, and estimated navigation variables, Figs.
11-12). On the true positions, most of the simulated straight-line A_ss is the estimation
error itself (with 1 m GPS noise the true track wanders 0.1-0.2 m about the estimated one,
which the control holds within a few centimetres); on the estimate it is not there. The
fit measured on the estimate matches every straight-line A_ss of Tables I-II but misses
Table III (the U-turn area at 30 deg with adaptation by 38 %) and the 60 deg overshoot
comes out at the low end of its band (docs/fidelity.md), so the true basis stays, and
``usvgnc reproduce`` reports the straight-line steady state on the estimate as well."""


NOISE_REPLICATES = 3
"""Noise replicates of the straight-line campaign under the EKF, in the fit
(:mod:`usvgnc.experiments.fidelity`) and in ``usvgnc reproduce``: one noise realisation
moves a group's mean A_ss by up to 0.15 m and its mean overshoot by 0.3 m (about the
width of the acceptance bands), so the model's prediction of a table mean is the mean
over replicates. Replicate ``i`` of base seed ``b`` has seed :func:`replicate_seed`."""


def replicate_seed(seed: int, replicate: int) -> int:
    """Base seed of noise replicate ``replicate`` (from 0) of a campaign with base seed
    ``seed``: ``seed + 10 replicate``, so that the groups of one replicate (seeds
    ``base + g``, six of them) never share a seed with another's."""
    return seed + 10 * replicate


DT = 0.1
"""Integration step (s)."""

CURVED_C = 1e-4
"""|c_c| (1/m) above which the virtual target is in a curve (radius below 10 km)."""


@dataclass(frozen=True)
class LineGroup:
    """One group of straight-line experiments (rows of Table I or II).

    Attributes
    ----------
    psi_a_deg : float, deg
        Approach angle of eq. 7.
    adaptation : bool
        Heuristic speed adaptation (eqs. 10-11) on or off.
    uturns : int
        U-turns (line inversions) reported.
    report_approach : bool
        Report the initial approach as the group's first row (U-turn values empty), as
        the paper's test 1.
    """

    psi_a_deg: float
    adaptation: bool
    uturns: int
    report_approach: bool = False

    @property
    def rows(self) -> int:
        """Rows of the group in its table."""
        return self.uturns + int(self.report_approach)


PAPER_LINE_GROUPS = (
    LineGroup(60.0, False, 5, report_approach=True),
    LineGroup(30.0, False, 6),
    LineGroup(90.0, False, 6),
    LineGroup(60.0, True, 7),
    LineGroup(30.0, True, 7),
    LineGroup(90.0, True, 6),
)
"""The paper's straight-line campaign, in the order of Tables I and II (Sec. 5: "six
experiments ... for each angle of approach" without adaptation, "seven U-turn maneuvers
for psi_a = 60 and 30 deg and six for psi_a = 90 deg" with adaptation)."""

BELL_INITIAL_CONDITIONS = (
    {"x": 10.0, "y": -25.0, "psi_deg": 60.0},
    {"x": 0.0, "y": -30.0, "psi_deg": 45.0},
    {"x": 20.0, "y": -20.0, "psi_deg": 90.0},
)
"""Initial states of the three generic-path runs per adaptation setting: 20-30 m to port
of the straight lead-in of the bell path (which leaves the origin due north), headings
45-90 deg, so that each run approaches the path from a different place and angle."""

BELL_LEGS = 3
"""Traversals of the bell path per run: out, back and out again (two end-of-path
U-turns)."""


# ----------------------------------------------------------------------------- scenarios


def _set_dotted(data: dict, key: str, value) -> None:
    parts = key.split(".")
    node = data
    for part in parts[:-1]:
        node = node.setdefault(part, {})
        if not isinstance(node, dict):
            raise ValueError(f"override {key!r}: {part!r} is not a table")
    node[parts[-1]] = value


def _with_overrides(data: dict, overrides: Mapping[str, object] | None,
                    source: str) -> Scenario:
    for key, value in (overrides or {}).items():
        _set_dotted(data, key, value)
    return parse_scenario(data, source)


def line_scenario(psi_a_deg: float, adaptation: bool, uturns: int, *,
                  navigation: str = "ideal", seed: int = 1, steady_s: float = STEADY_S,
                  duration: float | None = None,
                  overrides: Mapping[str, object] | None = None) -> Scenario:
    """Scenario of one straight-line trial: the approach, then ``uturns`` inversions.

    The mission (``[mission] kind = "line_inversion"``) inverts the line after each
    :data:`STEADY_S` seconds of steady state and stops after the last one (``final =
    "stop"``). ``duration`` defaults to a generous bound for the slowest group.
    """
    if duration is None:
        duration = line_duration(uturns, steady_s)
    data = {
        "initial": {**LINE_START, "u": 1.0},
        "path": {"kind": "line", "points": [list(p) for p in LINE_POINTS]},
        "guidance": {"psi_a_deg": float(psi_a_deg)},
        "speed": {"adaptation": bool(adaptation)},
        "navigation": {"mode": navigation},
        "mission": {"kind": "line_inversion", "maneuvers": int(uturns),
                    "steady_s": float(steady_s), "steady_band_m": STEADY_BAND_M,
                    "steady_angle_deg": STEADY_ANGLE_DEG, "final": "stop"},
        "simulation": {"duration": float(duration), "dt": DT, "seed": int(seed)},
    }
    return _with_overrides(data, overrides, f"<line trial psi_a={psi_a_deg:g}>")


def line_duration(uturns: int, steady_s: float = STEADY_S) -> float:
    """A duration (s) that holds the approach and ``uturns`` manoeuvres of any group.

    Each manoeuvre is a U-turn and transient (up to about 80 s at ``psi_a = 30`` deg) plus
    ``steady_s``; the bound doubles the transient allowance.
    """
    return math.ceil((uturns + 1) * (160.0 + steady_s) / 10.0) * 10.0


def bell_scenario(variant: str, adaptation: bool, *, initial: Mapping[str, float] | None = None,
                  legs: int = BELL_LEGS, navigation: str = "ideal", seed: int = 1,
                  duration: float | None = None,
                  overrides: Mapping[str, object] | None = None) -> Scenario:
    """Scenario of one generic-path run: the bell path driven ``legs`` times, alternately
    in opposite directions (``end = "reverse"``), approached at ``psi_a = 60`` deg."""
    ini = dict(BELL_INITIAL_CONDITIONS[0] if initial is None else initial)
    if duration is None:
        duration = bell_duration(variant, legs)
    data = {
        "initial": {**ini, "u": 1.0},
        "path": {"kind": "bell", "variant": variant},
        "guidance": {"psi_a_deg": 60.0},
        "speed": {"adaptation": bool(adaptation)},
        "navigation": {"mode": navigation},
        "mission": {"end": "reverse", "legs": int(legs), "final": "stop"},
        "simulation": {"duration": float(duration), "dt": DT, "seed": int(seed)},
    }
    return _with_overrides(data, overrides, f"<bell trial {variant}>")


def bell_duration(variant: str, legs: int) -> float:
    """A duration (s) that holds ``legs`` traversals at the minimum speed plus U-turns."""
    length = 273.0 if variant == "paper" else 224.0
    return math.ceil((legs * (length / 0.6 + 60.0) + 60.0) / 10.0) * 10.0


# ----------------------------------------------------------------------------- running


def simulate_batch(scenarios: Sequence[Scenario],
                   threads: int | None = None) -> list[dict[str, np.ndarray]]:
    """Simulate scenarios concurrently; their trajectories as column dicts, in order.

    Each run is :func:`usvgnc.sim.simulate.simulate` (the compiled closed loop, which
    releases the GIL), on a pool of ``threads`` threads (default: all cores). For a
    campaign of a few dozen runs this beats :func:`usvgnc.experiments.batch.record_batch`,
    whose typed containers are compiled afresh in every process, and lets every run have
    its own duration. Every trajectory is cut at the end of path following (the first
    sample of the final action, ``mode != 0``): after it the vehicle is stopped and
    nothing is measured.
    """
    if not scenarios:
        return []
    workers = max(1, min(threads or os.cpu_count() or 1, len(scenarios)))
    with ThreadPoolExecutor(max_workers=workers) as pool:
        results = list(pool.map(simulate, scenarios))
    runs = []
    for res in results:
        cols = res.columns
        stop = np.flatnonzero(cols["mode"] != 0.0)
        n = int(stop[0]) if stop.size else cols["t"].size
        runs.append({c: v[:n] for c, v in cols.items()})
    return runs


# ----------------------------------------------------------------------------- straight line


def oscillates(y1: np.ndarray, band_m: float = OSCILLATING_BAND_M,
               smooth: int = SMOOTH_SAMPLES) -> bool:
    """True when ``y1`` is a limit cycle rather than a settled steady state.

    ``y1`` is first smoothed by a moving average of ``smooth`` samples (so that sensor-
    level noise on the estimated state is not taken for an oscillation); it oscillates
    when the smoothed signal spans more than ``band_m`` between its 2nd and 98th
    percentiles and crosses its mean at least twice.
    """
    y1 = np.asarray(y1, dtype=float)
    if smooth > 1 and y1.size > smooth:
        y1 = np.convolve(y1, np.full(smooth, 1.0 / smooth), mode="valid")
    if y1.size < 3:
        return False
    z = y1 - float(np.mean(y1))
    crossings = int(np.count_nonzero(np.diff(np.signbit(z))))
    lo, hi = np.percentile(y1, [2.0, 98.0])
    return bool(hi - lo > band_m and crossings >= 2)


def measured_columns(columns: Mapping[str, np.ndarray], basis: str = "true"
                     ) -> Mapping[str, np.ndarray]:
    """``columns`` with ``x``, ``y`` and ``y1`` taken from ``basis`` (:data:`BASES`).

    ``"estimate"`` puts ``x_hat``, ``y_hat`` and ``y1_hat`` in their place. With ideal
    navigation those columns are the true state (what guidance saw), so both bases give
    the same metrics. Raises ValueError for an unknown basis, or for ``"estimate"`` on
    columns without the estimate.
    """
    if basis not in BASES:
        raise ValueError(f"basis must be one of {', '.join(BASES)} (got {basis!r})")
    if basis == "true":
        return columns
    missing = [k for k in ("x_hat", "y_hat", "y1_hat") if k not in columns]
    if missing:
        raise ValueError(f"basis 'estimate' needs the columns {', '.join(missing)}")
    out = dict(columns)
    out["x"], out["y"], out["y1"] = columns["x_hat"], columns["y_hat"], columns["y1_hat"]
    return out


def line_trial_metrics(columns: Mapping[str, np.ndarray],
                       cross_tol: float = CROSS_TOL_M["ideal"], basis: str = "true"
                       ) -> list[dict]:
    """Per-manoeuvre metrics of a simulated line-inversion run, on the positions of
    ``basis`` (:func:`measured_columns`).

    The inversions are the samples at which the mission's inversion counter steps,
    ``np.flatnonzero(np.diff(inversions)) + 1``; the first manoeuvre is the initial
    approach. Each dict has the keys :data:`~usvgnc.metrics.maneuvers.MANEUVER_KEYS` plus
    ``uturn`` (False for the approach) and ``oscillating`` (the window after the crossing
    is a limit cycle, see :func:`oscillates`: its overshoot is then NaN, "not measured").
    ``cross_tol`` (m): see :data:`CROSS_TOL_M`.
    """
    columns = measured_columns(columns, basis)
    t = columns["t"]
    inv = np.flatnonzero(np.diff(columns["inversions"])) + 1
    rows = maneuver_metrics(t, columns["x"], columns["y"], LINE_ORIGIN, LINE_HEADING_RAD,
                            inv, cross_tol=cross_tol)
    ends = [*inv.tolist(), t.size]
    _, cross = line_frame(columns["x"], columns["y"], LINE_ORIGIN, LINE_HEADING_RAD,
                          inversion_directions(t.size, inv))
    out = []
    for k, row in enumerate(rows):
        row = dict(row)
        row["uturn"] = k > 0
        # Limit cycle: judged on the second half of the window after the crossing, where
        # the transient of a settled run is over.
        osc = False
        if math.isfinite(row["t_T"]):
            iT = int(np.searchsorted(t, row["t_T"]))
            i0 = iT + (ends[k] - iT) // 2
            osc = oscillates(cross[i0:ends[k]])
        row["oscillating"] = osc
        if osc:
            row["overshoot_m"] = math.nan
        out.append(row)
    return out


@dataclass(frozen=True)
class LineTrial:
    """The simulated runs of one :class:`LineGroup`.

    Attributes
    ----------
    group : LineGroup
    rows : list of dict
        One per reported manoeuvre (``group.rows`` of them; missing ones, when the run
        never reached the steady state the inversion waits for, are all-NaN).
    maneuvers : list of dict
        Every manoeuvre of the run, the approach included (:func:`line_trial_metrics`).
    columns : dict of numpy.ndarray
        The trajectory.
    complete : bool
        All the requested inversions happened.
    """

    group: LineGroup
    rows: list[dict]
    maneuvers: list[dict]
    columns: dict[str, np.ndarray] = field(repr=False)
    complete: bool


def _nan_row(uturn: bool) -> dict:
    row = dict.fromkeys(MANEUVER_KEYS, math.nan)
    row["uturn"] = uturn
    row["oscillating"] = False
    return row


def reported_manoeuvres(group: LineGroup, maneuvers: Sequence[dict]) -> list[dict]:
    """The manoeuvres of a run (:func:`line_trial_metrics`) that ``group`` reports: the
    U-turns, the initial approach first where ``group.report_approach``, at most
    ``group.rows`` of them."""
    picked = maneuvers if group.report_approach else maneuvers[1:]
    return list(picked[:group.rows])


def run_line_trials(groups: Sequence[LineGroup] = PAPER_LINE_GROUPS, *,
                    navigation: str = "ideal", seed: int = 1,
                    overrides: Mapping[str, object] | None = None,
                    steady_s: float = STEADY_S, threads: int | None = None,
                    basis: str = TRIAL_BASIS) -> list[LineTrial]:
    """Simulate every group (one run each, concurrently) and measure its manoeuvres on
    ``basis`` (:data:`BASES`).

    Group ``g`` runs with seed ``seed + g`` (which matters with ``navigation = "ekf"``).
    """
    duration = line_duration(max(g.uturns for g in groups), steady_s)
    scenarios = [line_scenario(g.psi_a_deg, g.adaptation, g.uturns, navigation=navigation,
                               seed=seed + i, steady_s=steady_s, duration=duration,
                               overrides=overrides)
                 for i, g in enumerate(groups)]
    trials = []
    for g, cols in zip(groups, simulate_batch(scenarios, threads), strict=True):
        mans = line_trial_metrics(cols, CROSS_TOL_M[navigation], basis)
        done = len(mans) - 1
        picked = reported_manoeuvres(g, mans)
        rows = [*picked, *(_nan_row(True) for _ in range(g.rows - len(picked)))]
        trials.append(LineTrial(g, rows, mans, cols, done >= g.uturns))
    return trials


def run_line_replicates(groups: Sequence[LineGroup] = PAPER_LINE_GROUPS, *,
                        replicates: int = NOISE_REPLICATES, seed: int = 1,
                        **options) -> list[LineTrial]:
    """:func:`run_line_trials` for each of ``replicates`` noise replicates, replicate ``i``
    with base seed :func:`replicate_seed` ``(seed, i)``; the trials of every replicate in
    one list, replicate 0's first (``options``: the other arguments of
    :func:`run_line_trials`)."""
    if replicates < 1:
        raise ValueError(f"replicates must be at least 1, got {replicates}")
    return [tr for i in range(replicates)
            for tr in run_line_trials(groups, seed=replicate_seed(seed, i), **options)]


# ----------------------------------------------------------------------------- generic path

LEG_KEYS = (
    "leg", "t_E", "t_T", "t_S", "t_end", "uturn_diameter_m", "overshoot_m", "A_ss_m",
    "max_abs_y1_m", "max_abs_y1_curves_m", "max_abs_y1_straight_m", "rms_y1_m",
    "path_length_m",
)
"""Keys of each dict of :func:`leg_metrics`."""

GENERIC_KEYS = (
    "A_ss_m", "max_abs_y1_m", "max_abs_y1_curves_m", "max_abs_y1_straight_m", "rms_y1_m",
    "path_length_m", "uturn_diameter_m", "overshoot_m", "min_surge_m_s",
)
"""Keys of the dict of :func:`generic_path_metrics`."""


def leg_metrics(columns: Mapping[str, np.ndarray],
                cross_tol: float = CROSS_TOL_M["ideal"], basis: str = "true") -> list[dict]:
    """Per-leg metrics of a run on a generic path driven in alternate directions, with
    ``y1`` of ``basis`` (:func:`measured_columns`).

    Each leg (the simulator's ``leg`` column) starts at ``E``: the start of the run for
    leg 1 (the approach), the instant the target restarts at the far end for the others
    (the end-of-path U-turn). In the path's Serret-Frenet frame (the ``y1`` column):

    - ``T``: the end of the approach or U-turn, the first crossing of the path moving
      in the traversal direction (:func:`~usvgnc.metrics.maneuvers.segment_maneuvers`
      with ``along = s``, the target abscissa, and ``cross_tol`` (m), see
      :data:`CROSS_TOL_M`);
    - ``S``: the settling instant, the paper's rule
      (:func:`~usvgnc.metrics.maneuvers.settling_index`) applied on the straight stretch
      between ``T`` and the first curve, where it is defined (the rule is the paper's for
      straight lines; on the whole leg it would take the deviations in the curves, which
      are what is measured, for an unsettled transient). ``S = T`` if ``T`` is already in
      a curve;
    - steady state ``[S, end of leg)``: ``A_ss_m``, ``max_abs_y1_m``, ``rms_y1_m`` and
      ``path_length_m`` (:func:`~usvgnc.metrics.maneuvers.path_following_metrics`), and
      ``max_abs_y1_curves_m``, the max |y1| from the first to the last sample with the
      target in a curve (``|c_c| > 1e-4`` 1/m), and ``max_abs_y1_straight_m`` over the
      steady state on the straight lead-in before the first curve (what line keeping
      alone gives: navigation noise and residual transient);
    - ``uturn_diameter_m``: max |y1| over ``[E, T]``, the "approximate diameter of the
      U-turn" (paper, Figs. 10-12), NaN for leg 1;
    - ``overshoot_m``: :func:`~usvgnc.metrics.maneuvers.overshoot` over ``[T, S)``,
      "when retracking the desired path in the opposite direction"; NaN for leg 1.
    """
    columns = measured_columns(columns, basis)
    t = columns["t"]
    y1 = columns["y1"]
    s = columns["s"]
    leg = columns["leg"]
    n = t.size
    if n == 0:
        return []
    starts = (np.flatnonzero(np.diff(leg)) + 1).tolist()
    mans = segment_maneuvers(t, y1, starts, K_DEFAULT, E_MIN_DEFAULT_M, along=s,
                             cross_tol=cross_tol)
    curved = np.abs(columns["c_c"]) > CURVED_C
    out = []
    for m in mans:
        row = dict.fromkeys(LEG_KEYS, math.nan)
        row["leg"] = int(leg[m.E])
        row["t_E"] = float(t[m.E])
        row["t_end"] = float(t[m.end - 1])
        S = None
        if m.T is not None:
            row["t_T"] = float(t[m.T])
            later = np.flatnonzero(curved[m.T:m.end])
            first_curve = m.T + int(later[0]) if later.size else m.end
            S = m.T
            if first_curve - m.T > 2:
                S = settling_index(t, y1, m.T, first_curve) or m.T
            row["t_S"] = float(t[S])
            if m.uturn:
                row["uturn_diameter_m"] = float(np.max(np.abs(y1[m.E:m.T + 1])))
                row["overshoot_m"] = overshoot(y1, m.T, S, m.side or None)
        if S is not None:
            pf = path_following_metrics(t[S:m.end], s[S:m.end], y1[S:m.end], -math.inf)
            row.update({k: pf[k] for k in ("A_ss_m", "max_abs_y1_m", "rms_y1_m",
                                           "path_length_m")})
            bent = np.flatnonzero(curved[S:m.end])
            if bent.size:
                row["max_abs_y1_curves_m"] = float(
                    np.max(np.abs(y1[S + bent[0]:S + bent[-1] + 1])))
            lead_in = y1[S:S + bent[0]] if bent.size else y1[S:m.end]
            if lead_in.size:
                row["max_abs_y1_straight_m"] = float(np.max(np.abs(lead_in)))
        out.append(row)
    return out


def _nanmax(values) -> float:
    a = np.asarray([v for v in values if math.isfinite(v)], dtype=float)
    return float(np.max(a)) if a.size else math.nan


def _nanmean(values) -> float:
    a = np.asarray([v for v in values if math.isfinite(v)], dtype=float)
    return float(np.mean(a)) if a.size else math.nan


def generic_path_metrics(legs: Sequence[Mapping[str, float]],
                         columns: Mapping[str, np.ndarray] | None = None) -> dict:
    """One run's metrics from its :func:`leg_metrics`: steady states pooled over legs.

    ``A_ss_m`` is the pooled ratio ``sum(A_ss_i L_i) / sum(L_i)`` (the area over the
    path length of all the steady states); maxima are over legs; ``uturn_diameter_m`` and
    ``overshoot_m`` are means over the end-of-path U-turns; ``min_surge_m_s`` the least
    surge of the run (needs ``columns``).
    """
    lengths = np.array([leg["path_length_m"] for leg in legs], dtype=float)
    areas = np.array([leg["A_ss_m"] for leg in legs], dtype=float)
    ok = np.isfinite(lengths) & np.isfinite(areas) & (lengths > 0.0)
    total = float(np.sum(lengths[ok]))
    rms_sq = [leg["rms_y1_m"] ** 2 * leg["path_length_m"] for leg in legs
              if math.isfinite(leg["rms_y1_m"]) and math.isfinite(leg["path_length_m"])]
    return {
        "A_ss_m": float(np.sum(areas[ok] * lengths[ok]) / total) if total > 0 else math.nan,
        "max_abs_y1_m": _nanmax(leg["max_abs_y1_m"] for leg in legs),
        "max_abs_y1_curves_m": _nanmax(leg["max_abs_y1_curves_m"] for leg in legs),
        "max_abs_y1_straight_m": _nanmax(leg["max_abs_y1_straight_m"] for leg in legs),
        "rms_y1_m": math.sqrt(sum(rms_sq) / total) if total > 0 and rms_sq else math.nan,
        "path_length_m": total,
        "uturn_diameter_m": _nanmean(leg["uturn_diameter_m"] for leg in legs),
        "overshoot_m": _nanmean(leg["overshoot_m"] for leg in legs),
        "min_surge_m_s": (float(np.min(columns["u"])) if columns is not None
                          and columns["u"].size else math.nan),
    }


@dataclass(frozen=True)
class BellRun:
    """One simulated generic-path run.

    Attributes
    ----------
    variant : {"paper", "sharp"}
    adaptation : bool
    index : int
        Run number within its (variant, adaptation) set, from 1.
    metrics : dict
        :func:`generic_path_metrics` (keys :data:`GENERIC_KEYS`).
    legs : list of dict
        :func:`leg_metrics`.
    columns : dict of numpy.ndarray
        The trajectory.
    path : usvgnc.paths.core.Path
    complete : bool
        Every leg was driven to its end.
    """

    variant: str
    adaptation: bool
    index: int
    metrics: dict
    legs: list[dict]
    columns: dict[str, np.ndarray] = field(repr=False)
    path: object = field(repr=False)
    complete: bool = True


def run_bell_trials(specs: Sequence[tuple[str, bool, int]], *, navigation: str = "ideal",
                    seed: int = 101, legs: int = BELL_LEGS,
                    overrides: Mapping[str, object] | None = None,
                    threads: int | None = None, basis: str = TRIAL_BASIS
                    ) -> list[BellRun]:
    """Simulate generic-path runs ``(variant, adaptation, index)`` concurrently, measured
    on ``basis`` (:data:`BASES`).

    Run ``index`` (from 1) starts from ``BELL_INITIAL_CONDITIONS[(index - 1) % 3]``; run
    ``k`` of the list has seed ``seed + k``.
    """
    duration = max(bell_duration(v, legs) for v, _, _ in specs) if specs else 0.0
    scenarios = [
        bell_scenario(v, a, initial=BELL_INITIAL_CONDITIONS[(i - 1)
                                                            % len(BELL_INITIAL_CONDITIONS)],
                      legs=legs, navigation=navigation, seed=seed + k, duration=duration,
                      overrides=overrides)
        for k, (v, a, i) in enumerate(specs)]
    runs = []
    for (v, a, i), sc, cols in zip(specs, scenarios, simulate_batch(scenarios, threads),
                                   strict=True):
        per_leg = leg_metrics(cols, CROSS_TOL_M[navigation], basis)
        done = cols["leg"].size > 0 and int(cols["leg"][-1]) >= legs and \
            cols["t"][-1] < sc.simulation.duration - 1.0
        runs.append(BellRun(v, a, i, generic_path_metrics(per_leg, cols), per_leg, cols,
                            build_path(sc.path), bool(done)))
    return runs
