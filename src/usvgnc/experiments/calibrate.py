"""Calibration of a few Charlie parameters to the straight-line trials (Tables I-III).

The paper does not print the identified coefficients of eqs. 5-6, so the parameter set
was first chosen by hand (``Parameter.default``, ``docs/charlie-model.md``). This module
fits the handful of parameters that set the size
and shape of a U-turn to the paper's straight-line trials ONLY, never to the generic-path
results (which stay a prediction):

- ``control.yaw_rate_limit_deg_s``: the practical yaw-rate limit, which sets the turn
  radius ``U / r_max``;
- ``control.omega_r``: the bandwidth of the yaw-rate loop, which sets how late the yaw
  rate follows its reference (the paper's "delay in copying the reference angular
  speed");
- ``vehicle.params.m_u``: surge inertia, i.e. how fast the boat slows down when speed
  adaptation asks for U_min in the turn.

Targets (:func:`targets`): the U-turn means of Table III (L_par, L_perp, A_U-turn at 30,
60 and 90 deg, without and with adaptation) and the mean overshoot of the U-turns at 30
and 60 deg from Tables I-II (the paper leaves 90 deg out of the transient analysis).
Residuals: ``log(ours / paper)`` for lengths, half that weight for areas (an area goes as
a length squared), ``(ours - paper) / 2 m`` for overshoots.

Method: the straight-line campaign with two U-turns per group under ideal navigation
(deterministic: no seed enters; U-turns from the same steady state are identical), a
coarse 5-level grid over the box of :data:`PARAMETERS` in normalised coordinates, then
Nelder-Mead (:func:`scipy.optimize.minimize`) from the best grid point, with the
parameters clipped to their physically plausible bounds. Everything is reproducible: the
same code gives the same numbers.

The result is written to ``docs/calibration.md`` and a scenario fragment
``src/usvgnc/data/charlie_calibrated.toml``; the default parameter set is NOT changed.
"""

from __future__ import annotations

import itertools
import math
import time
import tomllib
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path as FsPath

import numpy as np
from scipy.optimize import minimize

from usvgnc.experiments.reproduce import REFERENCE_FILES, load_reference
from usvgnc.experiments.trials import PAPER_LINE_GROUPS, LineGroup, run_line_trials

__all__ = [
    "PARAMETERS",
    "Calibration",
    "Parameter",
    "Target",
    "calibrate",
    "calibration_markdown",
    "calibration_toml",
    "evaluate",
    "load_calibrated",
    "residuals_toml",
    "scenario_overrides",
    "scenario_tables_toml",
    "targets",
    "vehicle_from_overrides",
]


@dataclass(frozen=True)
class Parameter:
    """One fitted parameter: a dotted scenario key with plausible bounds.

    Attributes
    ----------
    key : str
        Dotted scenario key.
    lower, upper : float
        Physically plausible range (the fit never leaves it).
    default : float
        The hand-chosen value before calibration (the reference of the comparison).
    log : bool
        Search in log coordinates (scale-like parameters).
    unit : str
    meaning : str
    """

    key: str
    lower: float
    upper: float
    default: float
    log: bool
    unit: str
    meaning: str


PARAMETERS = (
    Parameter("control.yaw_rate_limit_deg_s", 4.0, 12.0, 7.5, False, "deg/s",
              "practical yaw-rate limit (\\|r*\\| clamp); turn radius U / r_max"),
    Parameter("control.omega_r", 0.2, 1.5, 1.0, True, "rad/s",
              "yaw-rate loop natural frequency (controller bandwidth)"),
    Parameter("vehicle.params.m_u", 3.0, 12.0, 9.0, True, "normalised",
              "surge inertia; surge time constant at cruise 1.7-6.7 s"),
)
"""The fitted parameters and their bounds. Fixed: everything else (k_u, k_uu so that the
boat cruises at 1 m/s at n = 1; I_r, k_r, k_rr, so the open-loop yaw dynamics; rudder
limits; the paper's guidance gains). The yaw inertia ``I_r`` is not fitted: the trials
constrain the lag of the closed yaw loop, which ``omega_r`` and ``I_r`` set together, and
with both free the fit runs to the edge of the box. The leeway gain ``k_v`` of the sway
model is not fitted either: an earlier fit with it (sway on) pushed it to its bound
(2 s) and gained on the U-turn lengths, but the leeway is not in the EKF's process model,
so with the filter in the loop the straight-line A_ss tripled (0.60 m against the
trials' 0.08-0.34 m). Plausible physics over a perfect fit: the sway model stays an
option (``[vehicle] sway``) and out of the default set."""

HAND_CHOSEN = {p.key: p.default for p in PARAMETERS}
"""The hand-chosen set before calibration, as overrides."""

FIXED: dict[str, object] = {}
"""Set in every calibration run (nothing: the plant is the paper's practical model)."""

OVERSHOOT_SCALE_M = 2.0
AREA_WEIGHT = 0.5
MISSING_RESIDUAL = 2.0
"""Residual of a target the simulation cannot measure (e.g. a U-turn that never
crosses the line)."""

CALIBRATION_UTURNS = 2
STEADY_S = 45.0


@dataclass(frozen=True)
class Target:
    """A table entry to fit: ``metric`` (L_par_m, L_perp_m, A_uturn_m2, overshoot_m) of the
    U-turns at ``psi_a_deg`` with or without adaptation; ``paper`` its value; ``source``
    where it comes from."""

    metric: str
    psi_a_deg: float
    adaptation: bool
    paper: float
    source: str


def _num(text: str) -> float:
    text = (text or "").strip().replace(",", ".")
    return float(text) if text else math.nan


def targets() -> list[Target]:
    """The fitted table entries, from the paper's tables shipped with the package."""
    out = []
    for r in load_reference(REFERENCE_FILES[2]):
        if r["metric"] == "overshoot_mean_m":
            continue  # taken from Tables I-II below, where 30 deg is given too
        for adaptation, col in ((False, "no_adaptation"), (True, "with_adaptation")):
            out.append(Target(r["metric"], _num(r["psi_a_deg"]), adaptation,
                              _num(r[col]), "Table III"))
    for name, adaptation, table in ((REFERENCE_FILES[0], False, "Table I"),
                                    (REFERENCE_FILES[1], True, "Table II")):
        rows = load_reference(name)
        for psi in (60.0, 30.0):
            # Means over the U-turns (rows with U-turn values), as the paper's 2.39 / 0.73.
            v = [_num(r["overshoot_m"]) for r in rows if _num(r["psi_a_deg"]) == psi
                 and math.isfinite(_num(r["L_par_m"]))]
            out.append(Target("overshoot_m", psi, adaptation, float(np.mean(v)),
                              f"{table}, mean of the U-turns"))
    return out


def simulate_means(overrides: Mapping[str, object], navigation: str = "ideal",
                   threads: int | None = None, uturns: int = CALIBRATION_UTURNS
                   ) -> dict[tuple[str, float, bool], float]:
    """Means over the U-turns of each straight-line group, keyed like :class:`Target`."""
    groups = [LineGroup(g.psi_a_deg, g.adaptation, uturns) for g in PAPER_LINE_GROUPS]
    trials = run_line_trials(groups, navigation=navigation, overrides=overrides,
                             steady_s=STEADY_S, threads=threads)
    out = {}
    for tr in trials:
        rows = [m for m in tr.rows if m["uturn"]]
        for metric in ("L_par_m", "L_perp_m", "A_uturn_m2", "overshoot_m"):
            v = [m[metric] for m in rows if math.isfinite(m[metric])]
            out[(metric, tr.group.psi_a_deg, tr.group.adaptation)] = (
                float(np.mean(v)) if v else math.nan)
    return out


def residual(t: Target, ours: float) -> float:
    """Weighted residual of one target (see the module docstring)."""
    if not math.isfinite(ours) or (t.metric != "overshoot_m" and ours <= 0.0):
        return MISSING_RESIDUAL
    if t.metric == "overshoot_m":
        return (ours - t.paper) / OVERSHOOT_SCALE_M
    r = math.log(ours / t.paper)
    return AREA_WEIGHT * r if t.metric == "A_uturn_m2" else r


def evaluate(values: Sequence[float], tgts: Sequence[Target] | None = None,
             threads: int | None = None) -> tuple[float, list[float], dict]:
    """Cost (sum of squared residuals), residuals and simulated means of a parameter
    vector (in the order of :data:`PARAMETERS`)."""
    tgts = targets() if tgts is None else tgts
    overrides = {**FIXED, **{p.key: float(v) for p, v in zip(PARAMETERS, values,
                                                                strict=True)}}
    means = simulate_means(overrides, threads=threads)
    res = [residual(t, means[(t.metric, t.psi_a_deg, t.adaptation)]) for t in tgts]
    return float(np.sum(np.square(res))), res, means


def _to_unit(p: Parameter, v: float) -> float:
    if p.log:
        return (math.log(v) - math.log(p.lower)) / (math.log(p.upper) - math.log(p.lower))
    return (v - p.lower) / (p.upper - p.lower)


def _from_unit(p: Parameter, z: float) -> float:
    z = min(max(z, 0.0), 1.0)
    if p.log:
        return math.exp(math.log(p.lower) + z * (math.log(p.upper) - math.log(p.lower)))
    return p.lower + z * (p.upper - p.lower)


@dataclass(frozen=True)
class Calibration:
    """Result of :func:`calibrate`.

    Attributes
    ----------
    values : dict
        Fitted value per dotted key (:data:`PARAMETERS`), plus :data:`FIXED`.
    cost, default_cost : float
        Sum of squared residuals of the fit and of the hand-chosen set (same targets).
    targets : list of Target
    fitted, default : dict
        Simulated means (keyed ``(metric, psi_a_deg, adaptation)``) of the fit and of the
        hand-chosen set.
    residuals : list of float
        Per target, for the fit.
    evaluations : int
    seconds : float
    grid_best : dict
        Best point of the coarse grid.
    """

    values: dict[str, object]
    cost: float
    default_cost: float
    targets: list[Target]
    fitted: dict = field(repr=False)
    default: dict = field(repr=False)
    residuals: list[float] = field(repr=False)
    evaluations: int = 0
    seconds: float = 0.0
    grid_best: dict = field(default_factory=dict)


def calibrate(levels: int = 5, maxiter: int = 150, threads: int | None = None,
              progress: Callable[[int, float], None] | None = None) -> Calibration:
    """Fit :data:`PARAMETERS` to :func:`targets` (coarse grid, then Nelder-Mead).

    ``progress(evaluations, best_cost)`` is called after every evaluation.
    """
    start = time.perf_counter()
    tgts = targets()
    cache: dict[tuple, float] = {}
    best = [math.inf]

    def cost_of(z: np.ndarray) -> float:
        vals = tuple(round(_from_unit(p, float(zi)), 6) for p, zi in zip(PARAMETERS, z,
                                                                          strict=True))
        if vals not in cache:
            cache[vals] = evaluate(vals, tgts, threads)[0]
            best[0] = min(best[0], cache[vals])
            if progress is not None:
                progress(len(cache), best[0])
        # Leaving the box costs: the clipped point plus a penalty on the distance.
        outside = float(np.sum(np.square(np.clip(z, None, 0.0))
                               + np.square(np.clip(z - 1.0, 0.0, None))))
        return cache[vals] + 10.0 * outside

    grid = np.linspace(0.0, 1.0, levels)
    scored = [(cost_of(np.array(z)), z) for z in itertools.product(grid, repeat=len(PARAMETERS))]
    c0, z0 = min(scored, key=lambda s: s[0])
    grid_best = {p.key: _from_unit(p, z) for p, z in zip(PARAMETERS, z0, strict=True)}
    res = minimize(cost_of, np.array(z0), method="Nelder-Mead",
                   options={"maxiter": maxiter, "xatol": 1e-3, "fatol": 1e-4,
                            "initial_simplex": _simplex(np.array(z0), 0.5 / (levels - 1))})
    z = res.x if res.fun <= c0 else np.array(z0)
    values = [round(_from_unit(p, float(zi)), 6) for p, zi in zip(PARAMETERS, z, strict=True)]
    cost, residuals, fitted = evaluate(values, tgts, threads)
    default_means = simulate_means(HAND_CHOSEN, threads=threads)
    default_cost = float(np.sum(np.square(
        [residual(t, default_means[(t.metric, t.psi_a_deg, t.adaptation)]) for t in tgts])))
    return Calibration(
        {**FIXED, **{p.key: v for p, v in zip(PARAMETERS, values, strict=True)}},
        cost, default_cost, tgts, fitted, default_means, residuals, len(cache),
        time.perf_counter() - start, grid_best)


def _simplex(z0: np.ndarray, step: float) -> np.ndarray:
    """Initial simplex about ``z0``, each vertex a step inwards along one axis."""
    pts = [z0.copy()]
    for i in range(z0.size):
        z = z0.copy()
        z[i] = z[i] - step if z[i] + step > 1.0 else z[i] + step
        pts.append(z)
    return np.array(pts)


# ----------------------------------------------------------------------------- output


def vehicle_from_overrides(overrides: Mapping[str, object]):
    """``(CharlieParams, yaw_rate_limit_rad_s)`` of a set of overrides."""
    from usvgnc.sim.scenario import parse_scenario
    from usvgnc.sim.simulate import controller_params, vehicle_params

    data: dict = {"path": {"kind": "line", "points": [[0.0, 0.0], [100.0, 0.0]]}}
    for key, value in overrides.items():
        node = data
        parts = key.split(".")
        for part in parts[:-1]:
            node = node.setdefault(part, {})
        node[parts[-1]] = value
    sc = parse_scenario(data, "<calibration>")
    return vehicle_params(sc), controller_params(sc, vehicle_params(sc)).r_ref_max


def _characteristics(overrides: Mapping[str, object]) -> dict:
    from usvgnc.vehicles.characteristics import characteristics

    vp, r_max = vehicle_from_overrides(overrides)
    return characteristics(vp, r_max)


def _toml_value(v) -> str:
    if isinstance(v, bool):
        return "true" if v else "false"
    if isinstance(v, int | float):
        return repr(float(v)) if isinstance(v, float) else str(v)
    return f'"{v}"'


def scenario_tables_toml(values: Mapping[str, object]) -> list[str]:
    """``[scenario.<section>]`` tables of dotted overrides (``{"control.omega_r": 0.2}``),
    as TOML lines, sections sorted."""
    tables: dict[str, dict[str, object]] = {}
    for key, value in values.items():
        section, _, name = key.rpartition(".")
        tables.setdefault(section, {})[name] = value
    lines = []
    for section in sorted(tables):
        lines.append(f"[scenario.{section}]")
        lines += [f"{k} = {_toml_value(v)}" for k, v in tables[section].items()]
        lines.append("")
    return lines


def residuals_toml(targets: Sequence[Target], residuals: Sequence[float],
                   **columns: Mapping[tuple, float]) -> list[str]:
    """One ``[[residuals]]`` table per target, as TOML lines: the target, then each of
    ``columns`` (name -> its value by ``(metric, psi_a_deg, adaptation)``, NaN where
    missing), then the residual and the source."""
    lines = []
    for t, r in zip(targets, residuals, strict=True):
        key = (t.metric, t.psi_a_deg, t.adaptation)
        lines += ["[[residuals]]", f'metric = "{t.metric}"', f"psi_a_deg = {t.psi_a_deg!r}",
                  f"adaptation = {_toml_value(t.adaptation)}", f"paper = {t.paper!r}",
                  *(f"{name} = {_nan_safe(by_key.get(key, math.nan))}"
                    for name, by_key in columns.items()),
                  f"residual = {r!r}", f'source = "{t.source}"', ""]
    return lines


def calibration_toml(cal: Calibration) -> str:
    """The fitted set as TOML: ``[scenario...]`` is a scenario fragment (dotted keys of
    :data:`PARAMETERS`), ``[fit]`` the cost and method, ``[[residuals]]`` one per target."""
    lines = [
        "# Charlie parameters fitted to the paper's straight-line trials (Tables I-III)",
        "# by usvgnc.experiments.calibrate (scripts/calibrate.py). Adopted as the default",
        "# set (CHARLIE_DEFAULT and the [control] defaults). See docs/calibration.md.",
        "",
        "[fit]",
        f"cost = {cal.cost!r}",
        f"default_cost = {cal.default_cost!r}",
        f"targets = {len(cal.targets)}",
        f"evaluations = {cal.evaluations}",
        'method = "5-level grid over the bounded box, then Nelder-Mead; ideal navigation"',
        "",
        *scenario_tables_toml(cal.values),
        *residuals_toml(cal.targets, cal.residuals, fitted=cal.fitted, default=cal.default),
    ]
    return "\n".join(lines)


def _nan_safe(v: float) -> str:
    return "nan" if not math.isfinite(v) else repr(round(float(v), 6))


def load_calibrated(text: str | None = None) -> dict[str, object]:
    """The fitted overrides (dotted keys) from ``charlie_calibrated.toml`` (the copy
    shipped with the package unless ``text`` is given)."""
    return scenario_overrides("charlie_calibrated.toml", text)


def scenario_overrides(data_file: str, text: str | None = None) -> dict[str, object]:
    """The ``[scenario]`` table of a parameter-set file as dotted overrides
    (``{"control.omega_r": 0.2, ...}``): of ``text``, or of the package's own
    ``usvgnc/data/<data_file>``."""
    if text is None:
        from importlib import resources

        text = resources.files("usvgnc").joinpath("data", data_file) \
            .read_text(encoding="utf-8")
    data = tomllib.loads(text)["scenario"]
    out: dict[str, object] = {}

    def walk(node: Mapping, prefix: str) -> None:
        for k, v in node.items():
            if isinstance(v, Mapping):
                walk(v, f"{prefix}{k}.")
            else:
                out[f"{prefix}{k}"] = v

    walk(data, "")
    return out


def _f(v: float, d: int = 2) -> str:
    return "–" if not math.isfinite(v) else f"{v:.{d}f}"


def calibration_markdown(cal: Calibration, check: Mapping | None = None) -> str:
    """``docs/calibration.md``: parameters, residuals per table entry, implied physical
    quantities, and (``check``) the EKF campaign with the fitted set."""
    default_over = {p.key: p.default for p in PARAMETERS}
    ch_fit = _characteristics(cal.values)
    ch_def = _characteristics(HAND_CHOSEN)
    lines = [
        "# Calibration of the Charlie model to the straight-line trials",
        "",
        "Generated by `python scripts/calibrate.py` (`usvgnc.experiments.calibrate`). "
        "The fitted set, in `src/usvgnc/data/charlie_calibrated.toml`, is adopted as the "
        "default (`CHARLIE_DEFAULT` and the `[control]` defaults, docs/charlie-model.md); "
        "the column 'hand-chosen' is the set chosen before calibration.",
        "",
        "## What is fitted, to what",
        "",
        "Only the straight-line trials with direction inversion are used: the U-turn "
        "means of Table III (L_par, L_perp, A_U-turn at psi_a = 30/60/90 deg, without "
        "and with speed adaptation) and the mean overshoot of the U-turns at 30 and 60 "
        "deg from Tables I-II (18 + 4 = 22 numbers). The generic-path results (Tables "
        "IV-V, Figs. 9-12) are never used: they stay a prediction. Residuals are "
        "log(ours/paper) for lengths, half that for areas, (ours - paper)/2 m for "
        "overshoots; the cost is their sum of squares. Runs: two U-turns per group, "
        "ideal navigation (deterministic, so the fit is exactly reproducible), the "
        "campaign of `usvgnc reproduce` otherwise. Search: a 5-level grid over the box "
        f"below (5^{len(PARAMETERS)} points) in normalised (log for scale parameters) "
        "coordinates, then Nelder-Mead from the best grid point, never leaving the box. "
        f"{cal.evaluations} evaluations, {cal.seconds:.0f} s.",
        "",
        "## Parameters",
        "",
        "| parameter | hand-chosen | fitted | bounds | unit | meaning |",
        "|---|---|---|---|---|---|",
    ]
    for p in PARAMETERS:
        lines.append(f"| `{p.key}` | {default_over[p.key]:g} | {cal.values[p.key]:.3f} | "
                     f"[{p.lower:g}, {p.upper:g}] | {p.unit} | {p.meaning} |")
    lines += [
        "",
        f"Cost: {cal.cost:.3f} fitted, {cal.default_cost:.3f} with the hand-chosen set "
        f"(best grid point: " + ", ".join(f"{k.rsplit('.', 1)[-1]} = {v:.3g}"
                                          for k, v in cal.grid_best.items()) + ").",
        "",
        "## Residuals per table entry",
        "",
        "| metric | psi_a (deg) | adaptation | paper | fitted | default | residual | source |",
        "|---|---|---|---|---|---|---|---|",
    ]
    for t, r in zip(cal.targets, cal.residuals, strict=True):
        key = (t.metric, t.psi_a_deg, t.adaptation)
        lines.append(f"| {t.metric} | {t.psi_a_deg:.0f} | {'yes' if t.adaptation else 'no'} "
                     f"| {_f(t.paper)} | {_f(cal.fitted[key])} | {_f(cal.default[key])} | "
                     f"{r:+.3f} | {t.source} |")
    lines += [
        "",
        "## Implied physical quantities (usvgnc.vehicles.characteristics)",
        "",
        "| quantity | default | fitted |",
        "|---|---|---|",
    ]
    for k in ch_def:
        lines.append(f"| {k} | {_f(ch_def[k])} | {_f(ch_fit[k])} |")
    vp, _ = vehicle_from_overrides(cal.values)
    vd, _ = vehicle_from_overrides({})
    lines += [
        f"| yaw time constant I_r / abs(k_r) (s) | {vd.model.I_r / abs(vd.model.k_r):.2f} | "
        f"{vp.model.I_r / abs(vp.model.k_r):.2f} |",
        "",
    ]
    if check:
        lines += ["## The fitted set in the full campaign (EKF navigation)", "",
                  "`usvgnc.experiments.reproduce.run_reproduction(navigation=\"ekf\", "
                  "overrides=<fitted>, replicates=1)` against the hand-chosen set, Table III "
                  "means and the generic-path predictions (not fitted):", "",
                  "| quantity | paper | hand-chosen | fitted |", "|---|---|---|---|"]
        for label, paper, d, f in check["rows"]:
            lines.append(f"| {label} | {paper} | {_f(d)} | {_f(f)} |")
        for note in check.get("notes", ()):
            lines += ["", note]
        lines.append("")
    lines += ["## Reading the fit", "", *_reading(cal), ""]
    return "\n".join(lines)


def _reading(cal: Calibration) -> list[str]:
    worst = sorted(zip(cal.targets, cal.residuals, strict=True), key=lambda tr: -abs(tr[1]))
    w = ", ".join(f"{t.metric} at {t.psi_a_deg:.0f} deg {'with' if t.adaptation else 'no'} "
                  f"adaptation ({_f(cal.fitted[(t.metric, t.psi_a_deg, t.adaptation)])} vs "
                  f"{_f(t.paper)})" for t, _ in worst[:4])
    at_bound = [p for p in PARAMETERS
                if min(abs(cal.values[p.key] - p.lower), abs(cal.values[p.key] - p.upper))
                <= 1e-3 * (p.upper - p.lower)]
    vp, _ = vehicle_from_overrides(cal.values)
    omega = float(cal.values["control.omega_r"])
    kp_zero = 2.0 * 0.9 * omega * vp.model.I_r < abs(vp.model.k_r)
    out = [
        f"The fit lowers the cost from {cal.default_cost:.2f} to {cal.cost:.2f}. The "
        f"largest remaining residuals: {w}.",
        "",
    ]
    if at_bound:
        out += [
            "Parameters at a bound of their plausible range: "
            + ", ".join(f"`{p.key}` = {cal.values[p.key]:.3g}" for p in at_bound)
            + ". The trials ask for more than the model gives inside that range; the "
            "bound was kept, not widened to chase the fit.",
            "",
        ]
    if kp_zero:
        out += [
            f"With omega_r = {omega:.2f} rad/s the proportional gain of the yaw-rate "
            "controller designed on the model, 2 zeta_r omega_r I_r + dg/dr, is negative "
            "and clamped to zero: the loop is the model feedforward of eq. 6 plus a slow "
            "integral, so the yaw rate follows its reference with the open-loop yaw time "
            "constant and no feedback to speed it up. That is the lag the U-turn run-on "
            "(L_par) asks for.",
            "",
        ]
    out += [
        "Plausible physics was preferred over a perfect fit: every parameter stays in a "
        "range that a 2.4 m, 300 kg catamaran with two 300 W motors can have, the "
        "structure of eqs. 5-6 is untouched, and the paper's guidance gains are fixed. "
        "Some of the sea-trial numbers cannot be matched by any parameter set of this "
        "model: with U_min = 0.6 m/s the simulated U-turn can shrink by at most about "
        "1/0.6 with adaptation (the paper's shrinks by about 2), the U-turns at sea vary "
        "by metres from one to the next (wind, GPS noise, an operator), and at 90 deg "
        "the direction of the turn (and so L_par against L_perp) depends on details as "
        "small as the heading error at the inversion. Treat the fitted set as the "
        "plausible Charlie that best reproduces the manoeuvring space of the trials, not "
        "as an identification.",
    ]
    return out


def campaign_check(cal: Calibration, navigation: str = "ekf") -> dict:
    """Table III means and generic-path predictions with the default and the fitted set."""
    from usvgnc.experiments.reproduce import run_reproduction

    # One noise replicate, the campaign docs/calibration.md was written from.
    reps = {name: run_reproduction(navigation=navigation, overrides=over, replicates=1)
            for name, over in (("default", HAND_CHOSEN), ("fitted", cal.values))}
    p3 = {(r["metric"], _num(r["psi_a_deg"])): r
          for r in load_reference(REFERENCE_FILES[2])}
    rows = []
    for (metric, psi), ref in p3.items():
        for adaptation, col in ((False, "no_adaptation"), (True, "with_adaptation")):
            vals = []
            for name in ("default", "fitted"):
                t3 = {(r["metric"], r["psi_a_deg"]): r
                      for r in reps[name].tables["table3_uturn_means.csv"]}
                vals.append(t3[(metric, psi)][col])
            rows.append((f"E{{{metric}}} psi_a {psi:.0f} {'with' if adaptation else 'no'} "
                         "adaptation", ref[col] or "–", *vals))
    ss_paper = [_num(r["A_ss_m"]) for name in REFERENCE_FILES[:2]
                for r in load_reference(name) if _num(r["psi_a_deg"]) in (30.0, 60.0)]
    for adaptation in (False, True):
        vals = [next(r[("no_adaptation", "with_adaptation")[adaptation]]
                     for r in reps[name].tables["table5_steady_state_means.csv"]
                     if r["case"] == "straight_line") for name in ("default", "fitted")]
        rows.append((f"straight line E{{A_ss}} at 30/60 deg (m), "
                     f"{'with' if adaptation else 'no'} adaptation",
                     f"{min(ss_paper):.2f}-{max(ss_paper):.2f} per manoeuvre (Tables I-II)",
                     *vals))
    for key, label in (("A_ss_m", "bell path A_ss (m)"),
                       ("max_abs_y1_curves_m", "bell path max abs y1 in curves (m)")):
        for adaptation in (False, True):
            vals = [float(np.mean([r.metrics[key] for r in reps[name].bell
                                   if r.adaptation == adaptation]))
                    for name in ("default", "fitted")]
            rows.append((f"{label}, {'with' if adaptation else 'no'} adaptation",
                         "held out", *vals))
    for adaptation in (False, True):
        vals = [next(r.metrics["max_abs_y1_curves_m"] for r in reps[name].sharp
                     if r.adaptation == adaptation) for name in ("default", "fitted")]
        rows.append((f"sharp path max abs y1 in curves (m), "
                     f"{'with' if adaptation else 'no'} adaptation", "held out", *vals))

    def curves(name: str, adaptation: bool) -> float:
        return float(np.mean([r.metrics["max_abs_y1_curves_m"] for r in reps[name].bell
                              if r.adaptation == adaptation]))

    def straight(name: str, adaptation: bool) -> float:
        return float(np.mean([r.metrics["max_abs_y1_straight_m"] for r in reps[name].bell
                              if r.adaptation == adaptation]))

    c_def, s_def = curves("default", False), straight("default", False)
    c_fit, s_fit = curves("fitted", False), straight("fitted", False)
    c_fit_a = curves("fitted", True)
    notes = [
        "On the generic path, which the fit never saw, max |y1| in the curves of the bell "
        f"path without adaptation is {_f(c_def)} m with the hand-chosen set "
        f"({_f(s_def)} m on the straight lead-in) and {_f(c_fit)} m with the fitted set "
        f"({_f(s_fit)} m on the lead-in); speed adaptation takes the latter to "
        f"{_f(c_fit_a)} m ({_pct(c_fit_a, c_fit)})."
        + (" The leeway and the slower yaw loop fitted to the U-turns make the boat slide "
           "out of the curves, and speed adaptation pay off there, as the paper "
           "describes (its numbers are held out of our copy, so this is a qualitative "
           "check only)." if c_fit > 1.5 * s_fit and c_fit_a < c_fit else
           " The deviation is as large on the straight lead-in as in the curves: it is "
           "line keeping, not curve following, that the fitted set degrades."),
    ]
    line_ss = {name: next(r["no_adaptation"]
                          for r in reps[name].tables["table5_steady_state_means.csv"]
                          if r["case"] == "straight_line") for name in ("default", "fitted")}
    if line_ss["fitted"] > 1.5 * line_ss["default"]:
        notes.append(
            f"Under the EKF the fitted set keeps a straight line less well (E{{A_ss}} "
            f"{_f(line_ss['fitted'])} m against {_f(line_ss['default'])} m with the "
            f"hand-chosen set; at sea {min(ss_paper):.2f}-{max(ss_paper):.2f} m per manoeuvre). "
            "The fit, made with ideal navigation, cannot see this: the leeway it asks "
            "for (k_v) is not in the EKF's process model, whose prediction between GPS "
            "fixes then drifts sideways, and the course-based law follows the drifting "
            "estimate. Adopting the fitted set would call for sway in the EKF model, or "
            "for a smaller k_v (line keeping improves as k_v decreases, at the cost of "
            "smaller U-turns).")
    return {"rows": rows, "notes": notes}


def _pct(a: float, b: float) -> str:
    return "–" if not (math.isfinite(a) and math.isfinite(b) and b) else \
        f"{100.0 * (a / b - 1.0):+.0f} %"


def write_calibration(docs: str | FsPath, data_file: str | FsPath, *, check: bool = True,
                      progress: Callable[[int, float], None] | None = None) -> Calibration:
    """Run :func:`calibrate` and write ``docs`` (Markdown) and ``data_file`` (TOML)."""
    cal = calibrate(progress=progress)
    md = calibration_markdown(cal, campaign_check(cal) if check else None)
    toml_text = calibration_toml(cal)
    if load_calibrated(toml_text) != {k: v for k, v in cal.values.items()}:
        raise RuntimeError("calibration TOML does not round-trip")  # a bug, not input
    for path, text in ((FsPath(docs), md), (FsPath(data_file), toml_text)):
        path.parent.mkdir(parents=True, exist_ok=True)
        tmp = path.with_name(f".{path.name}.tmp")
        tmp.write_text(text, encoding="utf-8")
        tmp.replace(path)
    return cal
