"""The Python API: what a notebook user types.

::

    import usvgnc
    from usvgnc import paths

    path = paths.spline([[0, 0], [100, 40], [200, 0]])
    run = usvgnc.simulate(path=path, guidance={"psi_a_deg": 30}, speed={"adaptation": True})
    run.trajectory          # pandas DataFrame, units in run.trajectory.attrs["units"]
    run.metrics             # the dict of metrics.json
    run.plot()              # matplotlib Figure
    run.save("out")         # the files of `usvgnc simulate`

    runs = usvgnc.campaign("campaign.toml")   # pandas DataFrame, one row per run

The command line is a shell over these functions: ``usvgnc simulate`` calls
:func:`prepare`, :meth:`RunSetup.run` and :meth:`Run.save`, so a scenario gives the same
numbers and files from Python and from the shell. Errors are
:class:`~usvgnc.errors.ConfigError` (and its siblings: :class:`~usvgnc.errors.RunFault` for
a run that leaves physics, :class:`~usvgnc.errors.OutputError` for an output that cannot
be written) with the command line's one-line message; misuse of the functions themselves
(a keyword that is no scenario section, an argument of the wrong type) is a
:class:`TypeError`.
"""

from __future__ import annotations

import contextlib
import math
import os
import tempfile
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path as FsPath
from typing import Any, Literal

import numba
import numpy as np
import pandas as pd
from matplotlib.figure import Figure
from pydantic import BaseModel, ConfigDict, Field, model_validator

from usvgnc._toml import toml_document
from usvgnc.errors import ConfigError
from usvgnc.experiments.campaign import load_campaign, run_campaign
from usvgnc.experiments.outputs import COLUMN_INFO, trajectory_frame
from usvgnc.experiments.single import (
    check_out_dir,
    output_options,
    render_run_files,
    write_run_dir,
)
from usvgnc.metrics.basic import run_metrics
from usvgnc.paths.core import Path
from usvgnc.sim.kernel import (
    COLUMNS,
    NAV_EKF,
    allocate_record,
    record_ekf,
    record_ideal,
    run_closed_loop,
)
from usvgnc.sim.scenario import Scenario, parse_scenario, read_toml
from usvgnc.sim.simulate import build_sim, check_run, n_rows, path_arrays_for
from usvgnc.viz.runplot import plot_run

__all__ = ["DEMO_SCENARIO", "SECTIONS", "ObjectPath", "Run", "RunSetup", "campaign", "prepare",
           "simulate"]

DEMO_SCENARIO: dict[str, Any] = {
    "path": {"kind": "bell", "variant": "paper"},
    "initial": {"x": -20.0, "y": -25.0, "psi_deg": 60.0, "u": 1.0},
    "guidance": {"psi_a_deg": 60.0},
    "speed": {"adaptation": True},
    "mission": {"end": "reverse", "legs": 3, "final": "circle"},
    "simulation": {"duration": 600.0},
}
"""The built-in demo (``usvgnc simulate`` without a file, ``usvgnc.simulate()``): the
paper's bell-shaped path, approached at psi_a = 60 deg and driven alternately in opposite
directions with speed adaptation (paper Sec. 5, Fig. 9)."""
DEMO_SOURCE = "built-in demo"

SECTIONS = tuple(name for name in Scenario.model_fields if name != "path")
"""The scenario tables that :func:`simulate` takes as keyword sections."""


# ------------------------------------------------------------------ a path given as an object
class ObjectPath(BaseModel):
    """The ``[path]`` of a scenario whose path was given as a :class:`Path` (``path=``).

    It describes the object (it is no geometry to rebuild from): the path itself is
    :attr:`Run.path`.
    """

    model_config = ConfigDict(extra="forbid", frozen=True)

    kind: Literal["object"] = "object"
    length_m: float = Field(description="path length (m)")
    samples: int = Field(description="number of samples")
    closed: bool = Field(description="the last sample is the first")
    straight: bool = Field(description="zero curvature everywhere")

    @classmethod
    def of(cls, path: Path) -> ObjectPath:
        """The description of ``path``."""
        return cls(length_m=path.length, samples=path.n_samples, closed=path.closed,
                   straight=bool(np.all(path.arrays.c == 0.0)))


class _ObjectPathScenario(Scenario):
    """A scenario whose ``[path]`` is a :class:`Path` object (validated like any other)."""

    path: ObjectPath

    @model_validator(mode="after")
    def _inversion_on_a_line(self):
        if self.mission.kind == "line_inversion" and not self.path.straight:
            raise ValueError("mission.kind = 'line_inversion' needs a straight path "
                             "(the path given has curvature)")
        return self


def _parse_with_object(data: dict, path: Path, source: str) -> Scenario:
    """Validate ``data`` (no ``[path]``) for a run on ``path``, as :func:`parse_scenario`
    validates a whole scenario (same one-line messages)."""
    data = {**data, "path": ObjectPath.of(path).model_dump()}
    return parse_scenario(data, source, _ObjectPathScenario)


# ------------------------------------------------------------------ results
@dataclass(frozen=True, eq=False)
class Run:
    """One simulated run: the trajectory with units, its metrics, scenario and path.

    Attributes
    ----------
    trajectory : pandas.DataFrame
        One row per step ``t = 0, dt, ..., duration``: the true state and the references
        (SI units, NED frame, radians), navigation estimates and the guidance internals;
        ``lat_deg``, ``lon_deg`` when the scenario has a geodetic origin. Units in
        ``trajectory.attrs["units"]``, meanings in :attr:`columns`.
    metrics : dict
        The metrics of ``metrics.json`` (:func:`usvgnc.metrics.basic.run_metrics`), on
        every row; None where a metric does not exist (a run that never converges).
    scenario : usvgnc.sim.scenario.Scenario
        The validated scenario (every key, defaults filled in). With ``path=`` a
        :class:`Path`, ``scenario.path`` is its :class:`ObjectPath` description.
    path : usvgnc.paths.Path
        The path followed.
    source : str
        The scenario's name in messages: its file, ``"<scenario>"`` or the demo's name.
    """

    trajectory: pd.DataFrame = field(repr=False)
    metrics: dict = field(repr=False)
    scenario: Scenario = field(repr=False)
    path: Path
    source: str = "<scenario>"

    @property
    def origin(self) -> tuple[float, float] | None:
        """``(lat_deg, lon_deg)`` of the local origin, or None (no geodetic outputs)."""
        return _origin(self.scenario, self.path)

    @property
    def columns(self) -> dict[str, dict[str, str]]:
        """``{name: {"unit": ..., "description": ...}}`` of the trajectory's columns (what
        ``columns.json`` holds)."""
        return {name: {"unit": COLUMN_INFO[name][0], "description": COLUMN_INFO[name][1]}
                for name in self.trajectory.columns}

    @property
    def title(self) -> str:
        """Plot title and track name: the scenario file or the demo's name; empty for a
        scenario given as a mapping or an object."""
        return "" if self.source.startswith("<") else self.source

    def plot(self, *, title: str | None = None) -> Figure:
        """The run's figure: path and track, and the time series of the paper's Figs.
        11-12 (y1; u* and u; psi; r* and r; delta), as ``plot.png`` shows it.

        Parameters
        ----------
        title : str, optional
            Title over the track (default :attr:`title`).

        Returns
        -------
        matplotlib.figure.Figure
        """
        columns = {name: self.trajectory[name].to_numpy() for name in self.trajectory.columns}
        return plot_run(columns, self.path, self.title if title is None else title)

    def save(self, out_dir: str | os.PathLike, *, format: str = "csv", every: int = 1,
             track: str | Sequence[str] = (), force: bool = False) -> FsPath:
        """Write the files of ``usvgnc simulate`` into ``out_dir``.

        ``trajectory.csv`` (or ``.parquet``), ``columns.json`` (unit and meaning of every
        column), ``metrics.json``, ``plot.png``, the tracks asked for, and a marker file
        ``.usvgnc``, all or none of them. Nothing is written when an option or the
        directory is refused.

        Parameters
        ----------
        out_dir : str or os.PathLike
            Output directory: new, empty, or written by usvgnc before (its files are
            replaced), unless ``force``.
        format : {"csv", "parquet"}
            Trajectory file format; Parquet carries the units in its metadata.
        every : int
            Keep every ``every``-th row in the trajectory file and tracks (metrics are
            always computed on every row).
        track : {"geojson", "gpx"} or a sequence of them
            Also write the vehicle's track as ``track.geojson`` / ``track.gpx``; needs a
            geodetic origin (``geo={"origin": [lat, lon]}``).
        force : bool
            Write into a non-empty directory that usvgnc did not write (files of the same
            names are replaced; nothing else is touched).

        Returns
        -------
        pathlib.Path
            The output directory.

        Raises
        ------
        ConfigError
            A bad option, a track without a geodetic origin, or a refused directory.
        OutputError
            The directory cannot be written (no permission, no space, a read-only file
            system): one line naming it. The files are written all or none (staged, then
            renamed into place), so nothing of this run is left there, and an earlier run
            in it is untouched.
        """
        options = output_options(format, every, track, self.origin, self.source)
        check_out_dir(out_dir, force)
        files = render_run_files(self.trajectory, self.metrics, self.path, self.title,
                                 options)
        return write_run_dir(out_dir, files, force)

    def save_mcap(self, file: str | os.PathLike, *, start_unix_s: float | None = None
                  ) -> FsPath:
        """Write the run as an MCAP log (``usvgnc simulate --mcap FILE``).

        The topics of a run on a vehicle (:mod:`usvgnc.runtime.topics`), one message per
        guidance step, viewable in Foxglove and replayed by ``usvgnc replay``
        (:func:`usvgnc.runtime.log.simulation_messages` says what each topic holds).

        Parameters
        ----------
        file : str or os.PathLike
            The ``.mcap`` file (replaced if it exists; its folder is created).
        start_unix_s : float, optional
            Wall-clock time of ``t = 0`` for the log times (default: now).

        Returns
        -------
        pathlib.Path
            The file.

        Raises
        ------
        ConfigError
            The file cannot be written (one line naming it).
        """
        from usvgnc.runtime.log import write_simulation_log

        return write_simulation_log(file, self.trajectory, self.scenario, self.path,
                                    source=self.source, origin=self.origin,
                                    start_unix_s=start_unix_s)

    def __repr__(self) -> str:
        t = self.trajectory["t"]
        y1 = self.metrics.get("max_abs_y1_m")
        conv = self.metrics.get("t_converged_s")
        return (f"Run({self.source}: {len(t)} rows, t = {t.iloc[0]:g}..{t.iloc[-1]:g} s, "
                f"max |y1| = {_fmt(y1)} m, converged at {_fmt(conv)} s)")


def _fmt(x) -> str:
    return "-" if x is None or (isinstance(x, float) and not math.isfinite(x)) else f"{x:.3g}"


@dataclass(frozen=True, eq=False)
class RunSetup:
    """A validated scenario with its simulator inputs built, ready to :meth:`run`."""

    scenario: Scenario
    path: Path
    source: str
    _inputs: tuple = field(repr=False)

    @property
    def needs_compile(self) -> bool:
        """Whether running compiles the closed loop (no compiled or cached loop for this
        combination of law, plant and navigation yet): about a minute, once."""
        if numba.config.DISABLE_JIT:
            return False
        sp, arrays, st, noise = self._inputs
        out = allocate_record(1)
        ekf = sp.nav_mode == NAV_EKF
        loop, args = (record_ekf, (sp, arrays, noise, st, out)) if ekf else \
            (record_ideal, (sp, arrays, st, out))
        try:
            sig = tuple(numba.typeof(a) for a in args)
            if sig in loop.overloads:
                return False
            # numba's own test before it loads a cached loop (private, hence the guard)
            cache = loop._cache
            return cache._index_key(sig, loop.targetctx.codegen()) not in \
                cache._cache_file._load_index()
        except Exception:  # another numba: cannot tell
            return True

    def run(self) -> Run:
        """Simulate; rows at ``t = 0, dt, ..., duration``.

        Raises
        ------
        RunFault
            The run left physics (a non-finite state, or a speed beyond
            :data:`~usvgnc.sim.simulate.RUN_BOUNDS`): one line saying when and what.
        """
        sp, arrays, st, noise = self._inputs
        out = allocate_record(n_rows(self.scenario))
        run_closed_loop(sp, arrays, noise, st, out)
        columns = {name: out[:, j] for j, name in enumerate(COLUMNS)}
        check_run(columns, self.source, record=out)
        metrics = run_metrics(columns)
        frame = trajectory_frame(columns, _origin(self.scenario, self.path))
        return Run(frame, metrics, self.scenario, self.path, self.source)


def _origin(scenario: Scenario, path: Path) -> tuple[float, float] | None:
    """The scenario's geodetic origin, else the one its geodetic path file was read about
    (a file's first point when the scenario names no origin)."""
    return scenario.geodetic_origin or getattr(path, "geodetic_origin", None)


# ------------------------------------------------------------------ simulate
ScenarioLike = str | os.PathLike | Mapping | Scenario | None


def _merge(base: Mapping, over: Mapping) -> dict:
    """``base`` with ``over`` merged in, table by table (lists and values replaced)."""
    out = dict(base)
    for key, value in over.items():
        old = out.get(key)
        out[key] = _merge(old, value) if isinstance(value, Mapping) and \
            isinstance(old, Mapping) else value
    return out


def _check_sections(sections: Mapping) -> None:
    for name, table in sections.items():
        if name not in SECTIONS:
            raise TypeError(f"simulate() got an unexpected keyword argument {name!r} "
                            f"(scenario sections: {', '.join(SECTIONS)}; the path: path=)")
        if not isinstance(table, Mapping):
            raise TypeError(f"simulate(): {name}= must be a dict of the [{name}] keys, "
                            f"got {type(table).__name__}")


def _scenario_data(scenario: ScenarioLike, demo: bool):
    """``(data or Scenario, base_dir, source)`` of the ``scenario`` argument."""
    if scenario is None:
        return (dict(DEMO_SCENARIO), None, DEMO_SOURCE) if demo else ({}, None, "<scenario>")
    if isinstance(scenario, Scenario):
        return scenario, None, "<scenario>"
    if isinstance(scenario, Mapping):
        return dict(scenario), None, "<scenario>"
    if isinstance(scenario, str | os.PathLike):
        file = FsPath(scenario)
        return read_toml(file), file.parent, str(file)
    raise TypeError("simulate(): scenario must be a TOML file, a dict of its tables or a "
                    f"Scenario, got {type(scenario).__name__}")


def prepare(scenario: ScenarioLike = None, *, path: Path | Mapping | None = None,
            **sections: Mapping) -> RunSetup:
    """Validate a scenario and build its simulator inputs; :func:`simulate` without the
    run (the command line uses it to announce a first compilation). Parameters as
    :func:`simulate`."""
    _check_sections(sections)
    if path is not None and not isinstance(path, Path | Mapping):
        raise TypeError("simulate(): path must be a usvgnc.paths.Path or a dict of the "
                        f"[path] keys, got {type(path).__name__}")
    data, base_dir, source = _scenario_data(scenario, demo=path is None)
    if isinstance(data, Scenario):
        if path is None and data.path.kind == "object":
            raise TypeError("simulate(): this scenario's path was a Path object; pass the "
                            "path again as path=")
        if path is None and not sections:
            sc = data
        else:
            data = data.model_dump()
    if isinstance(data, dict):
        data = _merge(data, sections)
        if isinstance(path, Path):
            data.pop("path", None)
            sc = _parse_with_object(data, path, source)
        else:
            if path is not None:
                data["path"] = dict(path)
            sc = parse_scenario(data, source)
    sp, built, st, noise = build_sim(sc, base_dir, source,
                                     path=path if isinstance(path, Path) else None)
    return RunSetup(sc, built, source, (sp, path_arrays_for(sc, built), st, noise))


def simulate(scenario: ScenarioLike = None, *, path: Path | Mapping | None = None,
             **sections: Mapping) -> Run:
    """Simulate one run.

    Parameters
    ----------
    scenario : str, os.PathLike, dict or Scenario, optional
        A TOML scenario file (relative path files are read next to it), a dict with the
        TOML tables (``{"path": {...}, "guidance": {...}}``; relative files are read from
        the working directory), or a parsed :class:`~usvgnc.sim.scenario.Scenario`
        (likewise). Omitted: every key at its default, or, when no path is given either,
        the built-in demo of ``usvgnc simulate`` (:data:`DEMO_SCENARIO`).
    path : usvgnc.paths.Path or dict, optional
        The path to follow, replacing the scenario's ``[path]``: an object built with
        :mod:`usvgnc.paths` (``paths.spline(...)``, ``paths.load(...)``) or a ``[path]``
        table.
    **sections : dict
        Scenario tables by name (``guidance``, ``speed``, ``initial``, ``mission``,
        ``simulation``, ``geo``, ...; see :data:`SECTIONS`), each merged into the
        scenario's table of that name, e.g. ``guidance={"psi_a_deg": 30}`` changes only
        ``psi_a_deg``. Degrees only in keys ending in ``_deg``, as in scenario files.

    Returns
    -------
    Run

    Raises
    ------
    ConfigError
        A bad scenario: one line naming the file (``<scenario>`` for a dict), the key and
        the problem, the message of ``usvgnc simulate``.
    RunFault
        The run left physics: its state became non-finite, or the vehicle's speed over
        ground or the virtual target's speed along the path exceeded its bound
        (:data:`usvgnc.sim.simulate.RUN_BOUNDS`, 20 m/s). One line saying when and what,
        e.g. ``scenario.toml: at t = 41.3 s the vehicle state became non-finite
        (x = nan)``; no run is returned (``usvgnc simulate`` exits with status 3 and writes
        nothing). :func:`usvgnc.sim.simulate.simulate` gives the raw record of such a run.
    TypeError
        A keyword that is no scenario section, or an argument of the wrong type.

    Examples
    --------
    >>> import usvgnc
    >>> run = usvgnc.simulate({"path": {"kind": "line", "points": [[0, 0], [400, 0]]},
    ...                        "initial": {"y": -30.0}, "simulation": {"duration": 60.0}},
    ...                       guidance={"psi_a_deg": 30.0})
    >>> run.trajectory.attrs["units"]["y1"]
    'm'
    """
    return prepare(scenario, path=path, **sections).run()


# ------------------------------------------------------------------ campaign
def _toml(doc: Mapping) -> str:
    try:
        return toml_document(doc)
    except TypeError as exc:
        raise TypeError(f"campaign(): {exc}") from None


def _absolute_path_file(scenario: Mapping) -> dict:
    """A scenario mapping whose relative ``[path] file`` is resolved from the working
    directory (where a dict scenario reads its files)."""
    path = scenario.get("path")
    if isinstance(path, Mapping) and isinstance(path.get("file"), str | os.PathLike):
        return {**scenario, "path": {**path, "file": str(FsPath(path["file"]).resolve())}}
    return dict(scenario)


def _write_campaign(spec: Mapping, folder: FsPath) -> tuple[FsPath, dict[str, str]]:
    """Write a campaign mapping as files that :func:`load_campaign` reads; return the
    campaign file and the names its messages should use for the files written."""
    doc = dict(spec)
    names = {}
    file = folder / "campaign.toml"
    names[str(file)] = "<campaign>"
    base = doc.get("base")
    if isinstance(base, Mapping):
        base_file = folder / "base.toml"
        base_file.write_text(_toml(_absolute_path_file(base)), encoding="utf-8")
        doc["base"] = str(base_file)
        names[str(base_file)] = "<base scenario>"
    elif isinstance(base, str | os.PathLike):
        doc["base"] = str(FsPath(base).resolve())
    file.write_text(_toml(doc), encoding="utf-8")
    return file, names


def _renamed(exc: ConfigError, names: Mapping[str, str]) -> ConfigError:
    text = str(exc)
    for written, name in names.items():
        text = text.replace(written, name)
    return ConfigError(text)


def campaign(spec: str | os.PathLike | Mapping, *, engine: str = "local",
             out: str | os.PathLike | None = None) -> pd.DataFrame:
    """Run a Monte Carlo campaign and return its runs table.

    Parameters
    ----------
    spec : str, os.PathLike or dict
        A campaign TOML file, or a dict with its keys: ``base`` (a scenario file, relative
        to the working directory, or a dict scenario), ``replicates``, ``seed``,
        ``grid`` (dotted scenario keys to lists of values, full factorial), ``random``
        (``n`` and dotted keys to ``[low, high]``).
    engine : {"local", "dask", "ray"}
        Where the runs execute (dask and ray need their extras installed).
    out : str or os.PathLike, optional
        Output directory (``runs.parquet``, ``summary.md``, plots); running again on the
        same one resumes. Default: a temporary directory, removed afterwards.

    Returns
    -------
    pandas.DataFrame
        One row per run: ``run_id``, ``seed``, every swept value, every metric of
        ``metrics.json`` (missing values as NaN), as ``runs.parquet``.

    Raises
    ------
    ConfigError
        A bad campaign or scenario (one line naming the file, ``<campaign>`` for a dict,
        and the key).
    """
    if not isinstance(spec, str | os.PathLike | Mapping):
        raise TypeError("campaign(): spec must be a campaign TOML file or a dict of its keys, "
                        f"got {type(spec).__name__}")
    with contextlib.ExitStack() as stack:
        names: dict[str, str] = {}
        if isinstance(spec, Mapping):
            folder = FsPath(stack.enter_context(tempfile.TemporaryDirectory(
                prefix="usvgnc-spec-")))
            file, names = _write_campaign(spec, folder)
        else:
            file = FsPath(spec)
        out_dir = out if out is not None else stack.enter_context(
            tempfile.TemporaryDirectory(prefix="usvgnc-campaign-"))
        try:
            result = run_campaign(load_campaign(file), out_dir, engine=engine)
        except ConfigError as exc:
            raise _renamed(exc, names) from None
        return pd.read_parquet(result.runs_file)
