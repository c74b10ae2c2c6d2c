"""Batched closed-loop simulation: N vehicles in one compiled, thread-parallel call.

Every vehicle has its own parameters, initial state, duration and path. Each runs the very
same step as the single-vehicle simulator
(:func:`usvgnc.sim.kernel.closed_loop_step_owned`, or with ideal navigation
:func:`~usvgnc.sim.kernel.ideal_navigation` then
:func:`~usvgnc.sim.kernel.after_navigation`) and folds
its records into the run metrics on the fly (:func:`usvgnc.metrics.basic.accumulate`), so
no trajectory is kept unless asked for. Vehicles are independent: the result of one never
depends on the others or on the number of threads.

Vehicles are grouped by kind (guidance law, plant, navigation mode): the compiled loops
are specialised on the law and the plant, so each kind runs in its own kernel
specialisation. Inputs travel as rows (:mod:`usvgnc._rows`): the parameter and state
records of a kind's ideal-navigation vehicles are rows of two float64 matrices, rebuilt
inside the compiled loop around one template per kind (their navigation filter records
are unused, so one template's arrays serve them all). EKF vehicles own arrays (sensor
noise, covariance), so theirs travel as typed lists. Accumulated metrics come back as
rows too. The compiled loops release the GIL: each of a pool of Python threads makes one
call over its share of the vehicles (interleaved).
"""

from __future__ import annotations

from collections.abc import Sequence
from concurrent.futures import ThreadPoolExecutor
from dataclasses import dataclass
from pathlib import Path as FsPath

import numba
import numpy as np
from numba.typed import List

from usvgnc._jit import borrowing_kernel, standalone_kernel
from usvgnc._rows import leaf_count, load_row, row_of, store_row
from usvgnc.metrics.basic import (
    CONVERGED_Y1_M,
    accumulate,
    initial_accumulator,
    metrics_records,
    metrics_table,
)
from usvgnc.paths.core import Path, PathArrays
from usvgnc.sim.kernel import (
    COLUMNS,
    NAV_IDEAL,
    after_navigation,
    closed_loop_step_owned,
    ideal_navigation,
    own_navigation,
    record_ekf,
    record_ideal,
    sea_current,
)
from usvgnc.sim.scenario import Scenario, build_path
from usvgnc.sim.simulate import build_sim, n_rows, path_arrays_for

__all__ = ["LANE_WIDTH", "BatchGroup", "BatchInput", "accumulate_batch", "batch_metrics",
           "build_batch", "record_batch", "run_batch", "run_built_batch"]

LANE_WIDTH = 1
"""Vehicles a compiled loop advances together: one. Most of a step is its chain of scalar
libm calls (sin, cos, atan2, tanh), which this numba/llvmlite build cannot vectorise (no
SVML in llvmlite's LLVM; its ``-vector-library`` option is not honoured), and stepping
several vehicles in lock-step through the scalar kernels (a lane each, their records in
rows) measured no faster than this loop (``benchmarks/lane_probe.py``,
``benchmarks/README.md``)."""


@borrowing_kernel
def _run_ekf(sp, path, noise, st, n_steps, band, acc):
    """One EKF vehicle for ``n_steps``, its records folded into ``acc``; ``st`` must own
    its latency buffer (:func:`~usvgnc.sim.kernel.own_navigation`), which the run
    overwrites. No reference counting (nothing is allocated)."""
    for _ in range(n_steps):
        st, rec = closed_loop_step_owned(sp, path, noise, st)
        acc = accumulate(acc, rec, band)
    return acc


@borrowing_kernel
def _run_ideal(sp, path, st, n_steps, band, acc):
    """:func:`_run_ekf` with ideal navigation (no reference counting)."""
    for _ in range(n_steps):
        c_n, c_e = sea_current(sp, st)
        truth = ideal_navigation(st.veh, c_n, c_e)
        st, rec = after_navigation(sp, path, st, st.nav, truth, truth)
        acc = accumulate(acc, rec, band)
    return acc


@standalone_kernel
def _run_rows(picks, rows, param_rows, state_rows, template, paths, path_index, n_steps,
              band, acc_rows):
    """Ideal-navigation vehicles ``rows[picks]``: vehicle ``rows[j]`` has parameters
    ``param_rows[j]`` and initial state ``state_rows[j]``, rows of ``template = (SimParams,
    SimState, SensorNoise)``; its accumulated metrics go to ``acc_rows[rows[j]]``."""
    for j in picks:
        i = rows[j]
        acc = _run_ideal(load_row(param_rows[j], template[0]), paths[path_index[i]],
                         load_row(state_rows[j], template[1]), n_steps[i], band,
                         initial_accumulator())
        store_row(acc, acc_rows[i])


@standalone_kernel
def _run_lists(picks, rows, params, noises, states, paths, path_index, n_steps, band,
               acc_rows):
    """EKF vehicles: like :func:`_run_rows` with the records in typed lists."""
    for j in picks:
        i = rows[j]
        acc = _run_ekf(params[j], paths[path_index[i]], noises[j], own_navigation(states[j]),
                       n_steps[i], band, initial_accumulator())
        store_row(acc, acc_rows[i])


@standalone_kernel
def _record_rows(picks, rows, param_rows, state_rows, template, paths, path_index, out):
    """Like :func:`_run_rows` but keeps every record: ``out[rows[j], k]`` is step k of that
    vehicle (all vehicles run ``out.shape[1]`` steps)."""
    for j in picks:
        i = rows[j]
        record_ideal(load_row(param_rows[j], template[0]), paths[path_index[i]],
                     load_row(state_rows[j], template[1]), out[i])


@standalone_kernel
def _record_lists(picks, rows, params, noises, states, paths, path_index, out):
    """Like :func:`_record_rows` for the EKF vehicles (typed lists)."""
    for j in picks:
        i = rows[j]
        record_ekf(params[j], paths[path_index[i]], noises[j], states[j], out[i])


@dataclass(eq=False)
class BatchGroup:
    """Vehicles of one kind: one guidance law, one plant, ideal or EKF navigation.

    The kernels are compiled once per kind (the law and the plant are fixed in them), and
    a group's records share their types: rows around one template for ideal navigation,
    typed lists for the EKF. ``rows`` are the vehicle indices in the batch; ideal groups
    have ``param_rows``, ``state_rows`` and ``template = (SimParams, SimState,
    SensorNoise)``, EKF groups ``params``, ``noises`` and ``states`` (lists).
    """

    ekf: bool
    rows: np.ndarray
    param_rows: np.ndarray | None = None
    state_rows: np.ndarray | None = None
    template: tuple | None = None
    params: list | None = None
    noises: list | None = None
    states: list | None = None

    def take(self, positions: np.ndarray, rows: np.ndarray) -> BatchGroup:
        """The group's members at ``positions``, renumbered as batch vehicles ``rows``."""
        if self.ekf:
            pos = positions.tolist()
            return BatchGroup(True, rows, params=[self.params[k] for k in pos],
                              noises=[self.noises[k] for k in pos],
                              states=[self.states[k] for k in pos])
        return BatchGroup(False, rows, self.param_rows[positions], self.state_rows[positions],
                          self.template)


@dataclass(eq=False)
class BatchInput:
    """Inputs of the batch kernels, built once from scenarios (see the module docstring).

    ``groups``: the vehicles by kind (:class:`BatchGroup`); ``paths`` the distinct paths (a
    tuple), ``path_index[i]`` the one of vehicle ``i``; ``n_steps[i]``, ``dts[i]`` its steps
    and step (s).
    """

    groups: tuple
    paths: tuple
    path_index: np.ndarray
    n_steps: np.ndarray
    dts: np.ndarray

    def __len__(self) -> int:
        return int(self.n_steps.size)

    def take(self, indices) -> BatchInput:
        """The batch of vehicles ``indices`` (in that order, repeats allowed)."""
        indices = np.asarray(indices, dtype=np.int64)
        groups = []
        for g in self.groups:
            position = np.full(len(self), -1, dtype=np.int64)
            position[g.rows] = np.arange(g.rows.size)
            picked = position[indices]
            member = picked >= 0
            if member.any():
                groups.append(g.take(picked[member], np.flatnonzero(member)))
        return BatchInput(tuple(groups), self.paths, self.path_index[indices],
                          self.n_steps[indices], self.dts[indices])


def _kind(sp) -> tuple:
    """What a compiled batch kernel is specialised on: law, plant, navigation mode."""
    return type(sp.law), type(sp.vehicle), sp.nav_mode


def build_batch(scenarios: Sequence[Scenario], base_dir: FsPath | None = None) -> BatchInput:
    """Build every vehicle; runs with identical ``[path]`` sections (and preview horizon)
    share one path."""
    n = len(scenarios)
    paths = []
    path_index = np.empty(n, dtype=np.int64)
    n_steps = np.empty(n, dtype=np.int64)
    dts = np.empty(n)
    built: dict[str, Path] = {}
    arrays: dict[tuple[str, float | None], int] = {}
    members: dict[tuple, dict] = {}
    for i, sc in enumerate(scenarios):
        key = sc.path.model_dump_json()
        if key not in built:
            built[key] = build_path(sc.path, base_dir)
        path = built[key]
        variant = (key, sc.speed.horizon if sc.speed.adaptation else None)
        if variant not in arrays:
            arrays[variant] = len(paths)
            paths.append(path_arrays_for(sc, path))
        path_index[i] = arrays[variant]
        sp, _, st, noise = build_sim(sc, base_dir, path=path)
        m = members.setdefault(_kind(sp), {"rows": [], "a": [], "b": [], "c": [],
                                           "template": (sp, st, noise)})
        m["rows"].append(i)
        if sp.nav_mode == NAV_IDEAL:
            m["a"].append(row_of(sp))
            m["b"].append(row_of(st))
        else:
            m["a"].append(sp)
            m["b"].append(st)
            m["c"].append(noise)
        n_steps[i] = n_rows(sc)
        dts[i] = sc.simulation.dt
    groups = tuple(_group(kind, m) for kind, m in members.items())
    return BatchInput(groups, tuple(paths), path_index, n_steps, dts)


def _group(kind: tuple, m: dict) -> BatchGroup:
    rows = np.array(m["rows"], dtype=np.int64)
    if kind[2] == NAV_IDEAL:
        return BatchGroup(False, rows, _matrix(m["a"]), _matrix(m["b"]), m["template"])
    return BatchGroup(True, rows, params=m["a"], noises=m["c"], states=m["b"])


def _matrix(rows: list[list[float]]) -> np.ndarray:
    return np.array(rows, dtype=np.float64) if rows else np.empty((0, 0))


def run_batch(scenarios: Sequence[Scenario], base_dir: FsPath | None = None,
              threads: int | None = None, band_m: float = CONVERGED_Y1_M) -> list[dict]:
    """Simulate every scenario in one parallel call; return their metrics in order.

    The metrics equal :func:`usvgnc.metrics.run_metrics` of the single-vehicle run.
    ``threads`` limits the threads (default: numba's thread count, all cores).
    """
    if not scenarios:
        return []
    batch = build_batch(scenarios, base_dir)
    return run_built_batch(batch, threads, band_m)


def run_built_batch(batch: BatchInput, threads: int | None = None,
                    band_m: float = CONVERGED_Y1_M) -> list[dict]:
    """Run a batch built by :func:`build_batch`; return the metrics of every vehicle."""
    return batch_metrics(batch, accumulate_batch(batch, threads, band_m), band_m)


def accumulate_batch(batch: BatchInput, threads: int | None = None,
                     band_m: float = CONVERGED_Y1_M) -> np.ndarray:
    """Run a batch; return the accumulators (:class:`~usvgnc.metrics.basic.RunAccumulator`)
    of its vehicles as rows. Releases the GIL while the vehicles run."""
    acc_rows = np.empty((len(batch), leaf_count(initial_accumulator())))
    band = float(band_m)
    n_threads = _thread_count(threads, len(batch))
    for g in batch.groups:
        if not g.ekf:
            _in_threads(n_threads, g.rows.size, lambda picks, paths, g=g: _run_rows(
                picks, g.rows, g.param_rows, g.state_rows, g.template, paths,
                batch.path_index, batch.n_steps, band, acc_rows), batch.paths, False)
        else:
            params, noises, states = _typed_ekf(g)
            _in_threads(n_threads, g.rows.size, lambda picks, paths, g=g, params=params,
                        noises=noises, states=states: _run_lists(
                picks, g.rows, params, noises, states, paths, batch.path_index,
                batch.n_steps, band, acc_rows), batch.paths, True)
    return acc_rows


def batch_metrics(batch: BatchInput, acc_rows: np.ndarray,
                  band_m: float = CONVERGED_Y1_M) -> list[dict]:
    """The metrics of every vehicle from the rows of :func:`accumulate_batch`."""
    return metrics_records(metrics_table(acc_rows, batch.dts, band_m))


def record_batch(scenarios: Sequence[Scenario], base_dir: FsPath | None = None,
                 threads: int | None = None) -> np.ndarray:
    """Trajectories of every scenario, shape ``(N, steps, len(COLUMNS))``, in one parallel
    call. All scenarios must have the same duration and step."""
    batch = build_batch(scenarios, base_dir)
    if len(set(batch.n_steps.tolist())) > 1:
        raise ValueError("record_batch: all scenarios need the same duration and dt")
    out = np.empty((len(batch), int(batch.n_steps[0]), len(COLUMNS)))
    n_threads = _thread_count(threads, len(batch))
    for g in batch.groups:
        if not g.ekf:
            _in_threads(n_threads, g.rows.size, lambda picks, paths, g=g: _record_rows(
                picks, g.rows, g.param_rows, g.state_rows, g.template, paths,
                batch.path_index, out), batch.paths, False)
        else:
            params, noises, states = _typed_ekf(g)
            _in_threads(n_threads, g.rows.size, lambda picks, paths, g=g, params=params,
                        noises=noises, states=states: _record_lists(
                picks, g.rows, params, noises, states, paths, batch.path_index, out),
                batch.paths, True)
    return out


def _typed_ekf(g: BatchGroup) -> tuple[List, List, List]:
    return List(g.params), List(g.noises), List(g.states)


def _thread_count(threads: int | None, n_vehicles: int) -> int:
    n = numba.config.NUMBA_NUM_THREADS if threads is None else threads
    return max(1, min(n, numba.config.NUMBA_NUM_THREADS, n_vehicles))


def _in_threads(n_threads: int, n: int, work, paths: tuple, private_paths: bool) -> None:
    """Run ``work(picks, paths)`` for the positions ``0..n-1`` on ``n_threads`` threads.

    Thread ``t`` takes the positions ``t, t + n_threads, ...`` in one call of a compiled
    kernel that releases the GIL: one call per thread, so a busy Python thread (the
    campaign building its next chunk) never holds a kernel up between blocks, and the
    interleaving balances runs of unequal cost laid out in order (a swept duration).
    ``private_paths``: give each thread its own copy of the paths, for kernels that
    reference-count them at every step (the EKF loop): counts on arrays shared between
    threads serialise them on one cache line.
    """
    if n_threads == 1:
        work(np.arange(n, dtype=np.int64), paths)
        return

    def part(t):
        work(np.arange(t, n, n_threads, dtype=np.int64),
             _copy_paths(paths) if private_paths else paths)

    with ThreadPoolExecutor(max_workers=n_threads) as pool:
        for future in [pool.submit(part, t) for t in range(n_threads)]:
            future.result()


def _copy_paths(paths: tuple) -> tuple:
    return tuple(PathArrays(*(a.copy() if isinstance(a, np.ndarray) else a for a in p))
                 for p in paths)
