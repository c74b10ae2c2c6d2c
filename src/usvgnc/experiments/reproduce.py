"""The paper's Section 5 campaign in simulation (``usvgnc reproduce``).

:func:`run_reproduction` simulates the straight-line trials with direction inversion
(Tables I-III), the bell-shaped generic path driven alternately in opposite directions
(Tables IV-V) and its sharper twin (Figs. 10-12), all with the compiled batch simulator
(:mod:`usvgnc.experiments.trials`). :func:`render_files` turns the result into

- ``report.md``: every table in the paper's layout, the simulated value next to the
  paper's in Tables I-III, and a discussion of the differences computed from the numbers;
  its text is the template :data:`REPORT_TEMPLATE` and the phrases of
  :data:`PHRASES_TEMPLATE` (``usvgnc/data/templates``): the code computes the numbers and
  picks the phrases, the templates say things;
- ``tables/table1_line_no_adaptation.csv``, ``table2_line_with_adaptation.csv``,
  ``table3_uturn_means.csv`` (the columns of the paper's reference tables),
  ``table4_path_following.csv``, ``table5_steady_state_means.csv``, and
  ``sharp_path.csv``, ``generic_path_runs.csv`` (extra detail);
- ``figures/fig07_approach_uturn.png`` ... ``fig12_time_series_adaptation.png``.

:func:`reproduce` runs, renders and writes: everything is computed in memory first, then
written all or nothing (:func:`usvgnc.experiments.single.publish_dir`: staged, then
renamed into place, with the marker ``.usvgnc`` listing the files), so a failure (no
space, no permission, Ctrl-C) never leaves half a result, and a rerun into the same
directory removes the files of the earlier one that it does not write again. The paper's
Tables I-III are read from the package data (``usvgnc/data/reference``), never from the
source tree.

Table conventions (the paper's; Sec. 5):

- Table I rows: at 60 deg the initial approach (test 1, U-turn values not computed) and
  five U-turns; six U-turns at 30 and 90 deg. Table II: seven U-turns at 60 and 30 deg,
  six at 90 deg. Rows carry the paper's test numbers ``n``, so that the simulated row
  ``n`` sits next to the paper's. Under the EKF they are the first of
  :data:`~usvgnc.experiments.trials.NOISE_REPLICATES` noise replicates of the campaign;
  every mean (Tables III and V, the discussion, :func:`fidelity_checks`) pools the
  manoeuvres of all of them.
- Table III: means over the U-turns of each group; the overshoot mean at 60 deg, as the
  paper ("the analysis is limited to the case of psi_a = 60 deg").
- Overshoot is left empty where the steady state is a limit cycle (the paper's 90 deg
  with adaptation), see :func:`usvgnc.experiments.trials.oscillates`.
- Table IV: ``A_ss`` per generic-path run, steady states pooled over the legs of the run
  (:func:`usvgnc.experiments.trials.leg_metrics`).
- Table V: the mean ``A_ss`` of the straight-line manoeuvres at 30 and 60 deg (the paper
  leaves 90 deg out of the steady-state analysis) and of the generic-path runs.
"""

from __future__ import annotations

import csv
import io
import math
import os
import re
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass, field
from importlib import resources
from pathlib import Path as FsPath

import numpy as np

from usvgnc.experiments.single import publish_dir
from usvgnc.experiments.templates import fill, read_template
from usvgnc.experiments.trials import (
    CROSS_TOL_M,
    LINE_POINTS,
    NOISE_REPLICATES,
    PAPER_LINE_GROUPS,
    BellRun,
    LineGroup,
    LineTrial,
    line_trial_metrics,
    replicate_seed,
    reported_manoeuvres,
    run_bell_trials,
    run_line_replicates,
)

__all__ = [
    "NAVIGATION_MODES",
    "PHRASES_TEMPLATE",
    "REFERENCE_FILES",
    "REPORT_TEMPLATE",
    "TABLE_COLUMNS",
    "Reproduction",
    "build_tables",
    "estimated_line_steady_state",
    "load_reference",
    "render_files",
    "render_report",
    "reproduce",
    "run_reproduction",
    "table_csv",
    "yaw_rate_lag",
]

NAVIGATION_MODES = ("ideal", "ekf")

REFERENCE_FILES = (
    "table1_line_no_adaptation.csv",
    "table2_line_with_adaptation.csv",
    "table3_uturn_means.csv",
)
"""The paper's Tables I-III, shipped in ``usvgnc/data/reference``."""

REPORT_TEMPLATE = "reproduce_report.md"
"""The report's text, with ``$placeholders``, in ``usvgnc/data/templates``."""
PHRASES_TEMPLATE = "reproduce_phrases.md"
"""The phrases the report picks from by the numbers (``## name`` sections), same folder."""

_LINE_COLUMNS = ("n", "psi_a_deg", "L_par_m", "L_perp_m", "A_uturn_m2", "overshoot_m",
                 "A_ss_m")
_LINE_METRICS = _LINE_COLUMNS[2:]

TABLE_COLUMNS = {
    "table1_line_no_adaptation.csv": _LINE_COLUMNS,
    "table2_line_with_adaptation.csv": _LINE_COLUMNS,
    "table3_uturn_means.csv": ("metric", "psi_a_deg", "no_adaptation", "with_adaptation"),
    "table4_path_following.csv": ("n", "no_adaptation_A_ss_m", "with_adaptation_A_ss_m"),
    "table5_steady_state_means.csv": ("case", "no_adaptation", "with_adaptation"),
    "sharp_path.csv": ("metric", "no_adaptation", "with_adaptation"),
    "generic_path_runs.csv": ("variant", "adaptation", "n", "A_ss_m", "max_abs_y1_m",
                              "max_abs_y1_curves_m", "max_abs_y1_straight_m", "rms_y1_m",
                              "uturn_diameter_m", "overshoot_m", "min_surge_m_s",
                              "path_length_m"),
}
"""Columns of every CSV written to ``DIR/tables``, in order."""

_TABLE3_METRIC_KEY = {"L_par_m": "L_par_m", "L_perp_m": "L_perp_m",
                      "A_uturn_m2": "A_uturn_m2", "overshoot_mean_m": "overshoot_m"}

_SHARP_METRICS = (
    ("max_abs_y1_curves_m", "max \\|y1\\| in the curves (m)"),
    ("max_abs_y1_straight_m", "max \\|y1\\| on the straight lead-in, steady state (m)"),
    ("overshoot_m", "overshoot retracking after the end-of-path U-turn (m)"),
    ("uturn_diameter_m", "approximate U-turn diameter: max \\|y1\\| during it (m)"),
    ("A_ss_m", "steady-state A_ss (m)"),
    ("min_surge_m_s", "minimum surge (m/s)"),
)

Progress = Callable[[str, int, int], None]
"""``progress(stage, done, total)``: called as the campaign advances."""

_STAGES = ("straight-line trials", "generic path", "sharp path", "tables and report",
           "figures")


# ----------------------------------------------------------------------------- reference


def load_reference(name: str) -> list[dict[str, str]]:
    """Rows of one of the paper's tables shipped with the package (values as strings;
    an empty string is "not measured")."""
    if name not in REFERENCE_FILES:
        raise ValueError(f"unknown reference table {name!r}; one of {REFERENCE_FILES}")
    text = resources.files("usvgnc").joinpath("data", "reference", name).read_text(
        encoding="utf-8")
    return list(csv.DictReader(io.StringIO(text)))


def _num(text: str) -> float:
    text = (text or "").strip().replace(",", ".")
    return float(text) if text else math.nan


# ----------------------------------------------------------------------------- campaign


@dataclass(frozen=True)
class Reproduction:
    """Everything :func:`run_reproduction` simulated, and the tables built from it.

    Attributes
    ----------
    quick : bool
    navigation : {"ideal", "ekf"}
    line : list of LineTrial
        The straight-line groups of the first noise replicate, in the order of Tables I
        and II (the rows those tables list).
    bell : list of BellRun
        Generic-path runs on the paper's bell path, without adaptation first.
    sharp : list of BellRun
        The sharp bell path, without and with adaptation.
    tables : dict
        File name -> list of row dicts (floats, NaN = not measured; see
        :data:`TABLE_COLUMNS`).
    reference : dict
        The paper's Tables I-III (:func:`load_reference`).
    overrides : dict
        Dotted scenario keys applied to every run (empty: the defaults).
    pooled : list of LineTrial
        The straight-line groups of every noise replicate, the first replicate's first
        (``line`` itself when there is one): what the means pool (Tables III and V, the
        discussion and the criteria).
    seed : int
        Base seed of the campaign.
    """

    quick: bool
    navigation: str
    line: list[LineTrial] = field(repr=False)
    bell: list[BellRun] = field(repr=False)
    sharp: list[BellRun] = field(repr=False)
    tables: dict[str, list[dict]] = field(repr=False)
    reference: dict[str, list[dict]] = field(repr=False)
    overrides: dict[str, object] = field(default_factory=dict)
    pooled: list[LineTrial] = field(default_factory=list, repr=False)
    seed: int = 1

    def __post_init__(self) -> None:
        if not self.pooled:
            object.__setattr__(self, "pooled", list(self.line))

    @property
    def replicates(self) -> int:
        """Noise replicates of the straight-line campaign."""
        return max(1, len(self.pooled) // max(1, len(self.line)))


def _line_groups(quick: bool) -> tuple[LineGroup, ...]:
    if not quick:
        return PAPER_LINE_GROUPS
    # Two rows per group: at 60 deg without adaptation the approach and one U-turn.
    return tuple(LineGroup(g.psi_a_deg, g.adaptation, 1 if g.report_approach else 2,
                           g.report_approach) for g in PAPER_LINE_GROUPS)


def run_reproduction(*, quick: bool = False, navigation: str = "ideal", seed: int = 1,
                     overrides: Mapping[str, object] | None = None,
                     progress: Progress | None = None,
                     threads: int | None = None,
                     replicates: int | None = None) -> Reproduction:
    """Simulate the Section 5 campaign and build its tables.

    Parameters
    ----------
    quick : bool
        Fewer manoeuvres (two rows per straight-line group) and one generic-path run per
        setting instead of three; every table is still produced.
    navigation : {"ideal", "ekf"}
        What guidance and control see (``[navigation] mode`` of every scenario). The
        metrics are computed from the TRUE trajectory
        (:data:`~usvgnc.experiments.trials.TRIAL_BASIS`).
    seed : int
        Base seed (straight-line group ``g`` of noise replicate ``i`` uses
        ``replicate_seed(seed, i) + g`` = ``seed + 10 i + g``, the generic-path runs
        ``seed + 100 + k``).
    replicates : int, optional
        Noise replicates of the straight-line campaign (>= 1): default
        :data:`~usvgnc.experiments.trials.NOISE_REPLICATES` under the EKF, one in a quick
        or noise-free (ideal) run, whose replicates would be identical.
    overrides : mapping, optional
        Dotted scenario keys applied to every run (e.g. a calibrated parameter set).
    progress : callable, optional
        ``progress(stage, done, total)``.
    threads : int, optional
        Thread pool of the batch simulator (default: all cores).
    """
    if navigation not in NAVIGATION_MODES:
        raise ValueError(f"navigation must be one of {NAVIGATION_MODES}, got {navigation!r}")
    total = len(_STAGES)

    def step(k: int) -> None:
        if progress is not None:
            progress(_STAGES[min(k, total - 1)], k, total)

    if replicates is None:
        replicates = NOISE_REPLICATES if navigation == "ekf" and not quick else 1
    step(0)
    groups = _line_groups(quick)
    pooled = run_line_replicates(groups, replicates=replicates, seed=seed,
                                 navigation=navigation, overrides=overrides, threads=threads)
    line = pooled[:len(groups)]
    step(1)
    n_runs = 1 if quick else 3
    specs = [("paper", a, i) for a in (False, True) for i in range(1, n_runs + 1)]
    bell = run_bell_trials(specs, navigation=navigation, seed=seed + 100,
                           overrides=overrides, threads=threads)
    step(2)
    sharp = run_bell_trials([("sharp", False, 1), ("sharp", True, 1)],
                            navigation=navigation, seed=seed + 200, overrides=overrides,
                            threads=threads)
    step(3)
    reference = {name: load_reference(name) for name in REFERENCE_FILES}
    tables = build_tables(line, bell, sharp, reference, pooled)
    return Reproduction(quick, navigation, line, bell, sharp, tables, reference,
                        dict(overrides or {}), pooled, seed)


# ----------------------------------------------------------------------------- tables


def _paper_numbers(reference: Sequence[Mapping[str, str]], psi_a_deg: float) -> list[int]:
    return [int(r["n"]) for r in reference if _num(r["psi_a_deg"]) == psi_a_deg]


def _line_table(trials: Sequence[LineTrial], reference) -> list[dict]:
    rows = []
    last_n = 0
    for tr in trials:
        numbers = _paper_numbers(reference, tr.group.psi_a_deg)
        for k, m in enumerate(tr.rows):
            n = numbers[k] if k < len(numbers) else last_n + 1
            last_n = max(last_n, n)
            row = {"n": n, "psi_a_deg": tr.group.psi_a_deg}
            row.update({key: float(m[key]) for key in _LINE_METRICS})
            if not m["uturn"]:
                for key in ("L_par_m", "L_perp_m", "A_uturn_m2"):
                    row[key] = math.nan
            rows.append(row)
    return rows


def _mean(values) -> float:
    a = np.asarray([v for v in values if math.isfinite(v)], dtype=float)
    return float(np.mean(a)) if a.size else math.nan


def _uturn_mean(trials: Sequence[LineTrial], psi_a: float, adaptation: bool, key: str) -> float:
    """Mean of ``key`` over the U-turns of every trial of the group (all replicates)."""
    return _mean(m[key] for tr in trials
                 if tr.group.psi_a_deg == psi_a and tr.group.adaptation == adaptation
                 for m in tr.rows if m["uturn"])


def build_tables(line: Sequence[LineTrial], bell: Sequence[BellRun],
                 sharp: Sequence[BellRun], reference: Mapping[str, list],
                 pooled: Sequence[LineTrial] | None = None) -> dict:
    """All the tables of the campaign (file name -> rows), see the module docstring:
    Tables I-II list ``line``, the means pool ``pooled`` (every noise replicate; default
    ``line``)."""
    pooled = line if pooled is None else pooled
    no = [tr for tr in line if not tr.group.adaptation]
    yes = [tr for tr in line if tr.group.adaptation]
    tables: dict[str, list[dict]] = {
        "table1_line_no_adaptation.csv": _line_table(no, reference[REFERENCE_FILES[0]]),
        "table2_line_with_adaptation.csv": _line_table(yes, reference[REFERENCE_FILES[1]]),
    }
    t3 = []
    for ref in reference[REFERENCE_FILES[2]]:
        psi = _num(ref["psi_a_deg"])
        key = _TABLE3_METRIC_KEY[ref["metric"]]
        t3.append({"metric": ref["metric"], "psi_a_deg": psi,
                   "no_adaptation": _uturn_mean(pooled, psi, False, key),
                   "with_adaptation": _uturn_mean(pooled, psi, True, key)})
    tables["table3_uturn_means.csv"] = t3

    runs = {a: [r for r in bell if r.adaptation == a] for a in (False, True)}
    n_rows = max(len(runs[False]), len(runs[True]))
    tables["table4_path_following.csv"] = [
        {"n": k + 1,
         "no_adaptation_A_ss_m": (runs[False][k].metrics["A_ss_m"]
                                  if k < len(runs[False]) else math.nan),
         "with_adaptation_A_ss_m": (runs[True][k].metrics["A_ss_m"]
                                    if k < len(runs[True]) else math.nan)}
        for k in range(n_rows)]

    def line_ss(adaptation: bool) -> float:
        return _mean(m["A_ss_m"] for tr in pooled if tr.group.adaptation == adaptation
                     and tr.group.psi_a_deg in (30.0, 60.0) for m in tr.rows)

    tables["table5_steady_state_means.csv"] = [
        {"case": "straight_line", "no_adaptation": line_ss(False),
         "with_adaptation": line_ss(True)},
        {"case": "generic_path",
         "no_adaptation": _mean(r.metrics["A_ss_m"] for r in runs[False]),
         "with_adaptation": _mean(r.metrics["A_ss_m"] for r in runs[True])},
    ]
    by = {r.adaptation: r for r in sharp}
    tables["sharp_path.csv"] = [
        {"metric": key,
         "no_adaptation": by[False].metrics[key] if False in by else math.nan,
         "with_adaptation": by[True].metrics[key] if True in by else math.nan}
        for key, _ in _SHARP_METRICS]
    tables["generic_path_runs.csv"] = [
        {"variant": r.variant, "adaptation": "yes" if r.adaptation else "no", "n": r.index,
         **{k: r.metrics[k] for k in TABLE_COLUMNS["generic_path_runs.csv"][3:]}}
        for r in (*bell, *sharp)]
    return tables


def _cell(value, column: str, digits: int = 3) -> str:
    if isinstance(value, str):
        return value
    if column == "n":
        return str(int(value))
    v = float(value)
    if not math.isfinite(v):
        return ""
    if column == "psi_a_deg":
        return f"{v:.0f}"
    return f"{v:.{digits}f}"


def table_csv(name: str, rows: Sequence[Mapping]) -> str:
    """CSV text of a table, columns :data:`TABLE_COLUMNS`; empty cell = not measured.

    Numbers have three decimals (the paper prints two; the third keeps the centimetre-
    level steady-state areas of noise-free runs); ``psi_a_deg`` is written like the
    paper's own files (``60.00`` in Tables I-II, ``60`` in Table III).
    """
    cols = TABLE_COLUMNS[name]
    buf = io.StringIO()
    w = csv.writer(buf, lineterminator="\n")
    w.writerow(cols)
    for row in rows:
        cells = []
        for c in cols:
            cell = _cell(row[c], c)
            if c == "psi_a_deg" and cell and name.startswith(("table1", "table2")):
                cell = f"{float(row[c]):.2f}"
            cells.append(cell)
        w.writerow(cells)
    return buf.getvalue()


# ----------------------------------------------------------------------------- report


def _f(v: float, digits: int = 2) -> str:
    return "–" if not math.isfinite(v) else f"{v:.{digits}f}"


def _pair(ours: float, paper: float, digits: int = 2) -> str:
    return f"{_f(ours, digits)} ({_f(paper, 2)})"


def _md_line_table(rows: Sequence[Mapping], reference: Sequence[Mapping[str, str]]) -> str:
    ref = {int(r["n"]): r for r in reference}
    head = ("| n | psi_a (deg) | L_par (m) | L_perp (m) | A_U-turn (m²) | overshoot (m) | "
            "A_ss (m) |\n|---|---|---|---|---|---|---|\n")
    lines = []
    for row in rows:
        paper = ref.get(int(row["n"]))
        cells = [str(int(row["n"])), f"{row['psi_a_deg']:.0f}"]
        for key in _LINE_METRICS:
            cells.append(_pair(row[key], _num(paper[key]) if paper else math.nan,
                               3 if key == "A_ss_m" else 2))
        lines.append("| " + " | ".join(cells) + " |")
    return head + "\n".join(lines) + "\n"


def _ref_table3(reference) -> dict[tuple[str, float], tuple[float, float]]:
    return {(r["metric"], _num(r["psi_a_deg"])): (_num(r["no_adaptation"]),
                                                  _num(r["with_adaptation"]))
            for r in reference}


def _ratio(a: float, b: float) -> float:
    return a / b if math.isfinite(a) and math.isfinite(b) and b != 0.0 else math.nan


def _pct(ours: float, paper: float) -> str:
    r = _ratio(ours, paper)
    return "–" if not math.isfinite(r) else f"{100.0 * (r - 1.0):+.0f} %"


def _spread(trials: Sequence[LineTrial], key: str) -> float:
    """Mean over groups of the std of ``key`` across the group's U-turns."""
    stds = []
    for tr in trials:
        v = np.asarray([m[key] for m in tr.rows if m["uturn"] and math.isfinite(m[key])])
        if v.size > 1:
            stds.append(float(np.std(v)))
    return float(np.mean(stds)) if stds else math.nan


def _paper_spread(reference: Sequence[Mapping[str, str]], key: str) -> float:
    groups: dict[float, list[float]] = {}
    for r in reference:
        v = _num(r[key])
        if math.isfinite(v) and math.isfinite(_num(r["L_par_m"])):  # U-turns only
            groups.setdefault(_num(r["psi_a_deg"]), []).append(v)
    stds = [float(np.std(v)) for v in groups.values() if len(v) > 1]
    return float(np.mean(stds)) if stds else math.nan


def yaw_rate_lag(columns: Mapping[str, np.ndarray], max_lag_s: float = 10.0) -> float:
    """Lag (s) of the yaw rate behind its (limited) reference: the shift that maximises
    their cross-correlation, over the part of the run spent following the path."""
    ref = np.asarray(columns.get("r_cmd", columns["r_ref"]), dtype=float)
    r = np.asarray(columns["r"], dtype=float)
    t = np.asarray(columns["t"], dtype=float)
    if t.size < 3:
        return math.nan
    dt = float(t[1] - t[0])
    ref = ref - ref.mean()
    r = r - r.mean()
    best, best_k = -math.inf, 0
    for k in range(int(max_lag_s / dt) + 1):
        c = float(np.dot(ref[:ref.size - k], r[k:]))
        if c > best:
            best, best_k = c, k
    return best_k * dt


def _phrases() -> dict[str, str]:
    """The named phrases of :data:`PHRASES_TEMPLATE`: the text under each ``## name``
    heading, its lines joined by single spaces."""
    phrases: dict[str, str] = {}
    name, words = None, []
    for line in (*read_template(PHRASES_TEMPLATE).splitlines(), "## "):
        if line.startswith("## "):
            if name:
                phrases[name] = " ".join(words)
            name, words = line[3:].strip(), []
        elif name and line.strip():
            words.append(line.strip())
    return phrases


def _then(sentence: str) -> str:
    """A sentence that goes on the one before it: a space in front, unless it is empty."""
    return " " + sentence if sentence else ""


def _ninety(ph: Mapping[str, str], t3, p3) -> str:
    par = t3.get(("L_par_m", 90.0), (math.nan,))[0]
    perp = t3.get(("L_perp_m", 90.0), (math.nan,))[0]
    par_p = p3.get(("L_par_m", 90.0), (math.nan,))[0]
    perp_p = p3.get(("L_perp_m", 90.0), (math.nan,))[0]
    if not (math.isfinite(par) and math.isfinite(perp)):
        return ""
    same = (par > perp) == (par_p > perp_p)
    return fill(ph["ninety_same" if same else "ninety_differs"], par=_f(par), perp=_f(perp),
                par_sea=_f(par_p), perp_sea=_f(perp_p))


def _uturn_rows(t3, p3) -> str:
    nan2 = (math.nan, math.nan)
    lines = ["| metric | psi_a (deg) | no adaptation | with adaptation | ratio with/without |",
             "|---|---|---|---|---|"]
    for metric, label in (("L_par_m", "L_par"), ("L_perp_m", "L_perp"),
                          ("A_uturn_m2", "A_U-turn")):
        for psi in (60.0, 30.0, 90.0):
            ours = t3.get((metric, psi), nan2)
            paper = p3.get((metric, psi), nan2)
            lines.append(
                f"| {label} | {psi:.0f} | {_f(ours[0])} vs {_f(paper[0])} "
                f"({_pct(ours[0], paper[0])}) | {_f(ours[1])} vs {_f(paper[1])} "
                f"({_pct(ours[1], paper[1])}) | {_f(_ratio(ours[1], ours[0]))} vs "
                f"{_f(_ratio(paper[1], paper[0]))} |")
    return "\n".join(lines)


def _line_values(rep: Reproduction, ph: Mapping[str, str]) -> dict[str, str]:
    """Placeholders of the straight-line part of the discussion (Tables I-III, V)."""
    t3 = {(r["metric"], r["psi_a_deg"]): (r["no_adaptation"], r["with_adaptation"])
          for r in rep.tables["table3_uturn_means.csv"]}
    p3 = _ref_table3(rep.reference[REFERENCE_FILES[2]])
    nan2 = (math.nan, math.nan)

    def factor(table) -> float:
        return 1.0 / _mean(_ratio(table.get(("L_perp_m", p), nan2)[1],
                                  table.get(("L_perp_m", p), nan2)[0]) for p in (60.0, 30.0))

    lp = {p: t3.get(("L_perp_m", p), nan2)[0] for p in (30.0, 60.0)}
    lp_p = {p: p3.get(("L_perp_m", p), nan2)[0] for p in (30.0, 60.0)}
    ar = {p: t3.get(("A_uturn_m2", p), nan2)[0] for p in (30.0, 60.0)}
    ar_p = {p: p3.get(("A_uturn_m2", p), nan2)[0] for p in (30.0, 60.0)}
    change = _ratio(lp[30.0], lp[60.0])
    unchanged = math.isfinite(change) and abs(change - 1.0) < 0.05
    s_paper = _mean([_paper_spread(rep.reference[REFERENCE_FILES[0]], "L_perp_m"),
                     _paper_spread(rep.reference[REFERENCE_FILES[1]], "L_perp_m")])
    os_ = t3.get(("overshoot_mean_m", 60.0), nan2)
    os_p = p3.get(("overshoot_mean_m", 60.0), nan2)
    t5 = {r["case"]: r for r in rep.tables["table5_steady_state_means.csv"]}
    ss_paper = [_num(r["A_ss_m"]) for name in REFERENCE_FILES[:2]
                for r in rep.reference[name] if _num(r["psi_a_deg"]) in (30.0, 60.0)]
    ekf = rep.navigation == "ekf"
    return {
        "uturn_table": _uturn_rows(t3, p3),
        "factor_sim": _f(factor(t3)), "factor_sea": _f(factor(p3)),
        "lperp60_sea": _f(lp_p[60.0]), "lperp30_sea": _f(lp_p[30.0]),
        "lperp_change_sea": _pct(lp_p[30.0], lp_p[60.0]),
        "lperp_change": (ph["lperp_unchanged"] if unchanged else
                         fill(ph["lperp_changes"], change=_pct(lp[30.0], lp[60.0]))),
        "lperp60": _f(lp[60.0]), "lperp30": _f(lp[30.0]),
        "area60": _f(ar[60.0], 0), "area30": _f(ar[30.0], 0),
        "area60_sea": _f(ar_p[60.0], 0), "area30_sea": _f(ar_p[30.0], 0),
        "ninety": _then(_ninety(ph, t3, p3)),
        "spread_sim": _f(_spread(rep.pooled, "L_perp_m")), "spread_sea": _f(s_paper),
        "noise": ph["noise_ekf" if ekf else "noise_ideal"],
        "overshoot_no": _f(os_[0]), "overshoot_yes": _f(os_[1]),
        "overshoot_no_sea": _f(os_p[0]), "overshoot_yes_sea": _f(os_p[1]),
        "yaw_lag": _f(yaw_rate_lag(rep.sharp[0].columns) if rep.sharp else math.nan, 1),
        "ass_no": _f(t5["straight_line"]["no_adaptation"], 3),
        "ass_yes": _f(t5["straight_line"]["with_adaptation"], 3),
        "ass_sea_min": _f(min(ss_paper)), "ass_sea_max": _f(max(ss_paper)),
        "ekf_band": _then(ph["ekf_band"] if ekf else ""),
        "estimate": _estimate(rep, ph),
        "predictor": _predictor(rep, ph),
        "ninety_adaptation": _ninety_adaptation(rep, ph),
    }


def estimated_line_steady_state(line: Sequence[LineTrial]) -> tuple[float, float]:
    """Straight-line E{A_ss} (30 and 60 deg, no adaptation, with it) measured on the
    navigation estimate of the same runs, as the logs at sea measured it: without the
    estimation error the true track carries about the estimated one."""
    def mean(adaptation: bool) -> float:
        return _mean(
            m["A_ss_m"] for tr in line
            if tr.group.adaptation == adaptation and tr.group.psi_a_deg in (30.0, 60.0)
            for m in reported_manoeuvres(
                tr.group, line_trial_metrics(tr.columns, CROSS_TOL_M["ekf"], "estimate")))
    return mean(False), mean(True)


def _estimate(rep: Reproduction, ph: Mapping[str, str]) -> str:
    """The sentence on the steady state measured on the estimate, under the EKF."""
    if rep.navigation != "ekf":
        return ""
    no, yes = estimated_line_steady_state(rep.pooled)
    return " " + fill(ph["estimate_ekf"], ass_est_no=_f(no, 3), ass_est_yes=_f(yes, 3))


def _predictor(rep: Reproduction, ph: Mapping[str, str]) -> str:
    """The sentence on the filter's surge predictor, when its drag is not the boat's and
    the filter is in the loop."""
    scale = float(rep.overrides.get("navigation.filter.surge_drag_scale", 1.0))
    if rep.navigation != "ekf" or scale == 1.0:
        return ""
    return " " + fill(ph["predictor_drag"], percent=f"{100.0 * abs(scale - 1.0):.0f}",
                      direction=ph["above" if scale > 1.0 else "below"])


def _ninety_adaptation(rep: Reproduction, ph: Mapping[str, str]) -> str:
    """The paragraph on the 90 deg trials with adaptation (a limit cycle in the paper)."""
    rows = [m for tr in rep.pooled if tr.group.adaptation and tr.group.psi_a_deg == 90.0
            for m in tr.rows if m["uturn"]]
    if not rows:
        return ""
    n_cycles = sum(bool(m["oscillating"]) for m in rows)
    ass_sea = _mean(_num(r["A_ss_m"]) for r in rep.reference[REFERENCE_FILES[1]]
                    if _num(r["psi_a_deg"]) == 90.0)
    return fill(ph["ninety_cycle" if n_cycles else "ninety_settles"], n_cycles=n_cycles,
                n_manoeuvres=len(rows), ass=_f(_mean(m["A_ss_m"] for m in rows)),
                ass_sea=_f(ass_sea))


def _bell_values(rep: Reproduction, ph: Mapping[str, str]) -> dict[str, str]:
    """Placeholders of the generic-path part of the discussion (Tables IV-V, Figs. 9-12)."""
    runs = {a: [r.metrics for r in rep.bell if r.adaptation == a] for a in (False, True)}

    def mean_of(adapt: bool, key: str) -> float:
        return _mean(m[key] for m in runs[adapt])

    sh = {r.adaptation: r.metrics for r in rep.sharp}

    def sharp(adapt: bool, key: str) -> str:
        return _f(sh.get(adapt, {}).get(key, math.nan))

    curve_no = mean_of(False, "max_abs_y1_curves_m")
    straight_no = mean_of(False, "max_abs_y1_straight_m")
    if math.isfinite(curve_no) and math.isfinite(straight_no) and \
            curve_no > 1.5 * straight_no:
        cause = ph["cause_lag"]
    else:
        source = ph["source_ekf" if rep.navigation == "ekf" else "source_ideal"]
        cause = fill(ph["cause_not_curvature"], source=source)
    return {
        "curves_no": _f(curve_no), "curves_yes": _f(mean_of(True, "max_abs_y1_curves_m")),
        "straight_no": _f(straight_no),
        "straight_yes": _f(mean_of(True, "max_abs_y1_straight_m")),
        "sharp_curves_no": sharp(False, "max_abs_y1_curves_m"),
        "sharp_curves_yes": sharp(True, "max_abs_y1_curves_m"),
        "cause": cause,
        "sharp_overshoot_no": sharp(False, "overshoot_m"),
        "sharp_overshoot_yes": sharp(True, "overshoot_m"),
        "sharp_diameter_no": sharp(False, "uturn_diameter_m"),
        "sharp_diameter_yes": sharp(True, "uturn_diameter_m"),
    }


def fidelity_checks(rep: Reproduction) -> list[tuple[str, float, str, bool]]:
    """The acceptance criteria of issue 13 on this campaign: ``(criterion, ours, wanted,
    passed)`` (docs/fidelity.md). Table III entries count from its ``L_par``, ``L_perp``
    and ``A_U-turn`` rows (the 60 deg overshoot has criteria of its own)."""
    t3 = {(r["metric"], r["psi_a_deg"]): (r["no_adaptation"], r["with_adaptation"])
          for r in rep.tables["table3_uturn_means.csv"]}
    p3 = _ref_table3(rep.reference[REFERENCE_FILES[2]])
    nan2 = (math.nan, math.nan)
    out: list[tuple[str, float, str, bool]] = []
    os_ = t3.get(("overshoot_mean_m", 60.0), nan2)
    os_p = p3.get(("overshoot_mean_m", 60.0), nan2)
    out.append(("mean overshoot, 60 deg, no adaptation (m)", os_[0],
                f"{0.65 * os_p[0]:.2f}-{1.35 * os_p[0]:.2f} (paper {os_p[0]:.2f} +-35 %)",
                bool(abs(os_[0] - os_p[0]) <= 0.35 * os_p[0])))
    out.append(("mean overshoot, 60 deg, with adaptation (m)", os_[1],
                f"below the one without (paper {os_p[1]:.2f})",
                bool(math.isfinite(os_[1]) and os_[1] < os_[0])))
    ss = {(psi, adapt): _uturn_mean(rep.pooled, psi, adapt, "A_ss_m")
          for psi in (30.0, 60.0, 90.0) for adapt in (False, True)}
    v = ss.get((90.0, True), math.nan)
    out.append(("steady A_ss, 90 deg with adaptation (m)", v, ">= 0.5 (a limit cycle)",
                bool(v >= 0.5)))
    for psi in (30.0, 60.0):
        for adapt in (False, True):
            v = ss.get((psi, adapt), math.nan)
            out.append((f"steady A_ss, {psi:g} deg {'with' if adapt else 'no'} adaptation "
                        "(m)", v, "0.08-0.35", bool(0.08 <= v <= 0.35)))
    worst, worst_name = 0.0, ""
    for (metric, psi), ours in t3.items():
        if metric == "overshoot_mean_m":
            continue
        paper = p3.get((metric, psi), nan2)
        for k, label in ((0, "no"), (1, "with")):
            dev = abs(_ratio(ours[k], paper[k]) - 1.0) if paper[k] else math.inf
            dev = dev if math.isfinite(dev) else math.inf
            if dev >= worst:
                worst, worst_name = dev, f"{metric} {psi:g} deg {label} adaptation"
    out.append((f"Table III, largest deviation ({worst_name}, %)", 100.0 * worst,
                "<= 30", bool(worst <= 0.30)))

    def factor(table) -> float:
        return 1.0 / _mean(_ratio(table.get(("L_perp_m", p), nan2)[1],
                                  table.get(("L_perp_m", p), nan2)[0]) for p in (60.0, 30.0))

    f_sim, f_sea = factor(t3), factor(p3)
    out.append(("L_perp without / with adaptation (30, 60 deg)", f_sim,
                f"{0.8 * f_sea:.2f}-{1.2 * f_sea:.2f} (paper {f_sea:.2f} +-20 %)",
                bool(abs(f_sim - f_sea) <= 0.2 * f_sea)))
    return out


def _md_fidelity(rep: Reproduction) -> str:
    rows = ["| criterion | simulated | wanted | |", "|---|---|---|---|"]
    for name, ours, wanted, ok in fidelity_checks(rep):
        rows.append(f"| {name} | {_f(ours)} | {wanted} | {'pass' if ok else 'FAIL'} |")
    return "\n".join(rows)


def _md_simple(rows: Sequence[Mapping], cols: Sequence[str], headers: Sequence[str]) -> str:
    head = "| " + " | ".join(headers) + " |\n|" + "---|" * len(headers) + "\n"
    body = ["| " + " | ".join(_cell(r[c], c) or "–" for c in cols) + " |" for r in rows]
    return head + "\n".join(body) + "\n"


def _md_table3(rep: Reproduction) -> str:
    p3 = _ref_table3(rep.reference[REFERENCE_FILES[2]])
    rows = ["| metric | psi_a (deg) | no adaptation | with adaptation |", "|---|---|---|---|"]
    for r in rep.tables["table3_uturn_means.csv"]:
        paper = p3.get((r["metric"], r["psi_a_deg"]), (math.nan, math.nan))
        rows.append(f"| E{{{r['metric']}}} | {r['psi_a_deg']:.0f} | "
                    f"{_pair(r['no_adaptation'], paper[0])} | "
                    f"{_pair(r['with_adaptation'], paper[1])} |")
    return "\n".join(rows) + "\n"


def _md_sharp(rep: Reproduction) -> str:
    rows = [f"| {label} | {_f(r['no_adaptation'], 3)} | {_f(r['with_adaptation'], 3)} |"
            for (_, label), r in zip(_SHARP_METRICS, rep.tables["sharp_path.csv"],
                                     strict=True)]
    return "| metric | no adaptation | with adaptation |\n|---|---|---|\n" + "\n".join(rows)


def _incomplete(rep: Reproduction, ph: Mapping[str, str]) -> str:
    """The warning paragraph for runs that did not do everything asked of them."""
    def adaptation(on: bool) -> str:
        return ph["with" if on else "without"]

    missing = [fill(ph["incomplete_line"], psi_a=f"{tr.group.psi_a_deg:.0f}",
                    adaptation=adaptation(tr.group.adaptation))
               for tr in rep.pooled if not tr.complete]
    missing += [fill(ph["incomplete_bell"], variant=r.variant, index=r.index,
                     adaptation=adaptation(r.adaptation))
                for r in (*rep.bell, *rep.sharp) if not r.complete]
    missing = list(dict.fromkeys(missing))  # a group short in several replicates: once
    return fill(ph["incomplete"], missing="; ".join(missing)) if missing else ""


def _header_values(rep: Reproduction, ph: Mapping[str, str]) -> dict[str, str]:
    overrides = ", ".join(f"`{k} = {v}`" for k, v in rep.overrides.items())
    return {
        "command": ph["command_quick" if rep.quick else "command_full"],
        "navigation": rep.navigation,
        "parameter_set": (fill(ph["parameters_overrides"], overrides=overrides)
                          if rep.overrides else ph["parameters_default"]),
        "parameter_origin": ph["origin_overrides" if rep.overrides else "origin_calibrated"],
        "simulation_has": ph["simulation_ekf" if rep.navigation == "ekf" else
                             "simulation_ideal"],
        "incomplete": _incomplete(rep, ph),
        "replicates": ("" if rep.replicates == 1 else " " + fill(
            ph["replicates_many"], n=rep.replicates,
            seeds=", ".join(str(replicate_seed(rep.seed, i)) for i in range(rep.replicates)))),
    }


def render_report(rep: Reproduction) -> str:
    """The Markdown report: :data:`REPORT_TEMPLATE` filled with the tables, the numbers of
    the discussion and the phrases of :data:`PHRASES_TEMPLATE` that fit them."""
    ph = _phrases()
    t = rep.tables
    tables = {
        "table1": _md_line_table(t["table1_line_no_adaptation.csv"],
                                 rep.reference[REFERENCE_FILES[0]]),
        "table2": _md_line_table(t["table2_line_with_adaptation.csv"],
                                 rep.reference[REFERENCE_FILES[1]]),
        "table3": _md_table3(rep),
        "table4": _md_simple(t["table4_path_following.csv"],
                             TABLE_COLUMNS["table4_path_following.csv"],
                             ("n", "no adaptation", "with adaptation")),
        "table5": _md_simple(t["table5_steady_state_means.csv"],
                             TABLE_COLUMNS["table5_steady_state_means.csv"],
                             ("case", "no adaptation", "with adaptation")),
        "generic_runs": _md_simple(
            t["generic_path_runs.csv"], TABLE_COLUMNS["generic_path_runs.csv"],
            ("path", "adaptation", "n", "A_ss (m)", "max abs y1 (m)",
             "max abs y1 curves (m)", "max abs y1 straight (m)", "RMS y1 (m)",
             "U-turn diam. (m)", "overshoot (m)", "min u (m/s)", "length (m)")),
        "sharp_table": _md_sharp(rep),
        "fidelity_table": _md_fidelity(rep),
    }
    text = fill(read_template(REPORT_TEMPLATE), **tables, **_header_values(rep, ph),
                **_line_values(rep, ph), **_bell_values(rep, ph))
    text = re.sub(r"[ \t]+\n", "\n", text)
    return re.sub(r"\n{3,}", "\n\n", text).rstrip("\n") + "\n"


# ----------------------------------------------------------------------------- figures


def _figures(rep: Reproduction) -> dict[str, bytes]:
    from usvgnc.viz.paper_figures import (
        fig7_approach_uturn,
        fig8_line_grid,
        fig_paths,
        fig_time_series,
        png_bytes,
    )

    files = {}
    first = rep.line[0]
    mans = first.maneuvers
    t_end = mans[1]["t_end"] if len(mans) > 1 else float(first.columns["t"][-1])
    files["fig07_approach_uturn.png"] = png_bytes(fig7_approach_uturn(
        first.columns, LINE_POINTS, t_end,
        f"psi_a = {first.group.psi_a_deg:.0f} deg, no adaptation"))
    by = {(tr.group.psi_a_deg, tr.group.adaptation): tr for tr in rep.line}
    panels = []
    for psi in (60.0, 30.0, 90.0):
        for adapt in (False, True):
            if (psi, adapt) in by:
                panels.append((f"psi_a = {psi:.0f} deg, "
                               f"{'with' if adapt else 'no'} adaptation",
                               by[(psi, adapt)].columns))
    files["fig08_line_trials.png"] = png_bytes(fig8_line_grid(panels, LINE_POINTS))

    def pick(runs, adapt):
        return next(r for r in runs if r.adaptation == adapt)

    for name, runs in (("fig09_generic_path.png", rep.bell),
                       ("fig10_sharp_path.png", rep.sharp)):
        files[name] = png_bytes(fig_paths(
            [(f"{'with' if a else 'no'} adaptation", pick(runs, a).columns,
              pick(runs, a).path) for a in (False, True)]))
    for name, adapt in (("fig11_time_series_no_adaptation.png", False),
                        ("fig12_time_series_adaptation.png", True)):
        files[name] = png_bytes(fig_time_series(
            pick(rep.sharp, adapt).columns,
            f"sharp bell path, {'with' if adapt else 'no'} speed adaptation"))
    return files


def render_files(rep: Reproduction, progress: Progress | None = None) -> dict[str, bytes]:
    """Every output file of the campaign as bytes, keyed by path relative to ``DIR``."""
    files = {"report.md": render_report(rep).encode()}
    for name, rows in rep.tables.items():
        files[f"tables/{name}"] = table_csv(name, rows).encode()
    if progress is not None:
        progress(_STAGES[4], 4, len(_STAGES))
    for name, data in _figures(rep).items():
        files[f"figures/{name}"] = data
    return files


def reproduce(out_dir: str | os.PathLike, *, quick: bool = False,
              navigation: str = "ideal", seed: int = 1,
              overrides: Mapping[str, object] | None = None,
              progress: Progress | None = None,
              replicates: int | None = None) -> Reproduction:
    """Run the campaign (:func:`run_reproduction`), render every file, then write them all
    into ``out_dir``, all or nothing (:func:`~usvgnc.experiments.single.publish_dir`).

    Raises
    ------
    OutputError
        ``out_dir`` cannot be written (one line); nothing was changed there.
    """
    rep = run_reproduction(quick=quick, navigation=navigation, seed=seed,
                           overrides=overrides, progress=progress, replicates=replicates)
    files = render_files(rep, progress)
    publish_dir(FsPath(out_dir), files, command="reproduce")
    if progress is not None:
        progress("done", len(_STAGES), len(_STAGES))
    return rep
