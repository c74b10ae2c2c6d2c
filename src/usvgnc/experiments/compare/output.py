"""Figures and the files of ``usvgnc compare``, written all or nothing (staged, then
renamed into place: :func:`usvgnc.experiments.single.publish_dir`)."""

from __future__ import annotations

import os
from pathlib import Path as FsPath

import numpy as np

from usvgnc.errors import ConfigError
from usvgnc.experiments.compare.measures import _BY_KEY
from usvgnc.experiments.compare.plan import ComparePlan
from usvgnc.experiments.compare.report import _figure_names, _shown, render_report
from usvgnc.experiments.compare.run import Comparison, run_comparison
from usvgnc.experiments.compare.suite import SUITE
from usvgnc.experiments.compare.summary import compare_csv, runs_csv
from usvgnc.experiments.single import publish_dir


def _figures(comp: Comparison) -> dict[str, bytes]:
    from usvgnc.viz.compare_plots import metric_bars_figure, png_bytes, trajectories_figure

    files = {}
    by = {(r["scenario"], r["plant"], r["law"]): r for r in comp.summary}
    for scenario, (traj, bars) in _figure_names(comp).items():
        panels = [(plant, [(law, comp.tracks.get((scenario, plant, law)))
                           for law in comp.plan.laws]) for plant in comp.plan.plants]
        files[traj] = png_bytes(trajectories_figure(
            SUITE[scenario].title, comp.plan.paths[scenario],
            [(p, [(law, tr) for law, tr in tracks if tr is not None])
             for p, tracks in panels]))
        rows = [by[(scenario, p, law)] for p in comp.plan.plants for law in comp.plan.laws]
        keys = [k for k in _shown(SUITE[scenario].kind, rows) if k not in
                ("converged", "uturns_done")]
        means = np.array([[[by[(scenario, p, law)][f"{k}_mean"] for p in comp.plan.plants]
                           for law in comp.plan.laws] for k in keys])
        stds = np.array([[[by[(scenario, p, law)][f"{k}_std"] for p in comp.plan.plants]
                          for law in comp.plan.laws] for k in keys])
        files[bars] = png_bytes(metric_bars_figure(
            SUITE[scenario].title, [_BY_KEY[k].label.replace("\\|", "|") for k in keys],
            list(comp.plan.laws), list(comp.plan.plants), means, stds))
    return files


def render_files(comp: Comparison) -> dict[str, bytes]:
    """Every output file as bytes, keyed by path relative to the output directory."""
    files = {"compare.csv": compare_csv(comp.summary).encode(),
             "runs.csv": runs_csv(comp.runs).encode(),
             "report.md": render_report(comp).encode()}
    files.update(_figures(comp))
    return files


def compare_to_dir(plan: ComparePlan, out_dir: str | os.PathLike, **kwargs) -> Comparison:
    """Run the comparison (``kwargs`` of :func:`run_comparison`), render every file in
    memory, then write them all or none
    (:func:`~usvgnc.experiments.single.publish_dir`: staged, renamed into place, with the
    marker ``.usvgnc``; the files of an earlier comparison there that this one does not
    write again go), so an error or an interrupt leaves no partial result.

    Raises
    ------
    ConfigError
        ``out_dir`` exists and is no directory.
    OutputError
        It cannot be written (one line); nothing was changed there.
    """
    out = FsPath(out_dir)
    if out.exists() and not out.is_dir():
        raise ConfigError(f"--out: {out} exists and is not a directory")
    comp = run_comparison(plan, **kwargs)
    publish_dir(out, render_files(comp), command="compare")
    return comp
