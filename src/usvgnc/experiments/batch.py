"""Batched closed-loop simulation: N vehicles in one compiled, thread-parallel call.

Every vehicle has its own parameters, initial state, duration and path. Each runs the very
same :func:`usvgnc.sim.kernel.closed_loop_step` as the single-vehicle simulator and folds
its records into the run metrics on the fly (:func:`usvgnc.metrics.basic.accumulate`), so
no trajectory is kept unless asked for. Vehicles are independent: the result of one never
depends on the others or on the number of threads.
"""

from __future__ import annotations

from collections.abc import Sequence
from contextlib import contextmanager
from pathlib import Path as FsPath

import numba
import numpy as np
from numba import prange
from numba.typed import List

from usvgnc._jit import borrowing_kernel, parallel_kernel, standalone_kernel
from usvgnc.metrics.basic import (
    CONVERGED_Y1_M,
    accumulate,
    initial_accumulator,
    metrics_from_accumulator,
)
from usvgnc.paths.core import Path, PathArrays
from usvgnc.sim.kernel import (
    COLUMNS,
    NAV_EKF,
    closed_loop_step,
    ideal_closed_loop_step,
    run_closed_loop,
)
from usvgnc.sim.scenario import Scenario, build_path
from usvgnc.sim.simulate import build_sim, n_rows, path_arrays_for

__all__ = ["BatchInput", "build_batch", "record_batch", "run_batch", "run_batch_kernel",
           "run_built_batch"]


@standalone_kernel
def _run_one(sp, path, noise, st, n_steps, band, acc):
    """One vehicle for ``n_steps``, its records folded into ``acc``."""
    if sp.nav_mode != NAV_EKF:
        return _run_ideal(sp, path, st, n_steps, band, acc)
    for _ in range(n_steps):
        st, rec = closed_loop_step(sp, path, noise, st)
        acc = accumulate(acc, rec, band)
    return acc


@borrowing_kernel
def _run_ideal(sp, path, st, n_steps, band, acc):
    """:func:`_run_one` with ideal navigation (no reference counting)."""
    for _ in range(n_steps):
        st, rec = ideal_closed_loop_step(sp, path, st)
        acc = accumulate(acc, rec, band)
    return acc


@parallel_kernel
def run_batch_kernel(params, worker_paths, path_index, noises, states, n_steps, band, accs):
    """Run vehicle ``i`` for ``n_steps[i]`` steps on its path; ``accs[i]`` gets its metrics.

    The vehicles are split into ``len(worker_paths)`` contiguous chunks run in parallel;
    chunk ``w`` reads its own copy ``worker_paths[w]`` of the paths, because reference
    counting on arrays shared between threads serialises them on one cache line.
    """
    n = len(states)
    n_workers = len(worker_paths)
    for w in prange(n_workers):
        paths = worker_paths[np.int64(w)]
        for i in range(np.int64(w) * n // n_workers, (np.int64(w) + 1) * n // n_workers):
            accs[i] = _run_one(params[i], paths[path_index[i]], noises[i], states[i],
                               n_steps[i], band, accs[i])


@parallel_kernel
def record_batch_kernel(params, worker_paths, path_index, noises, states, out):
    """Like :func:`run_batch_kernel` but keeps every record: ``out[i, k]`` is step k of
    vehicle i (all vehicles run ``out.shape[1]`` steps)."""
    n = len(states)
    n_workers = len(worker_paths)
    for w in prange(n_workers):
        paths = worker_paths[np.int64(w)]
        for i in range(np.int64(w) * n // n_workers, (np.int64(w) + 1) * n // n_workers):
            run_closed_loop(params[i], paths[path_index[i]], noises[i], states[i], out[i])


class BatchInput:
    """Typed inputs of :func:`run_batch_kernel`, built once from scenarios."""

    def __init__(self, params, paths, path_index, noises, states, n_steps, dts):
        self.params = params
        self.noises = noises
        self.paths = paths
        self.path_index = path_index
        self.states = states
        self.n_steps = n_steps
        self.dts = dts

    def __len__(self) -> int:
        return len(self.states)


def build_batch(scenarios: Sequence[Scenario], base_dir: FsPath | None = None) -> BatchInput:
    """Build every vehicle; runs with identical ``[path]`` sections (and preview horizon)
    share one path."""
    params, paths, noises, states = List(), List(), List(), List()
    path_index = np.empty(len(scenarios), dtype=np.int64)
    n_steps = np.empty(len(scenarios), dtype=np.int64)
    dts = np.empty(len(scenarios))
    built: dict[str, Path] = {}
    arrays: dict[tuple[str, float | None], int] = {}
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
        params.append(sp)
        noises.append(noise)
        states.append(st)
        n_steps[i] = n_rows(sc)
        dts[i] = sc.simulation.dt
    return BatchInput(params, paths, path_index, noises, states, n_steps, dts)


def run_batch(scenarios: Sequence[Scenario], base_dir: FsPath | None = None,
              threads: int | None = None, band_m: float = CONVERGED_Y1_M) -> list[dict]:
    """Simulate every scenario in one parallel call; return their metrics in order.

    The metrics equal :func:`usvgnc.metrics.run_metrics` of the single-vehicle run.
    ``threads`` limits numba's thread pool (default: all cores).
    """
    if not scenarios:
        return []
    batch = build_batch(scenarios, base_dir)
    return run_built_batch(batch, threads, band_m)


def record_batch(scenarios: Sequence[Scenario], base_dir: FsPath | None = None,
                 threads: int | None = None) -> np.ndarray:
    """Trajectories of every scenario, shape ``(N, steps, len(COLUMNS))``, in one parallel
    call. All scenarios must have the same duration and step."""
    batch = build_batch(scenarios, base_dir)
    if len(set(batch.n_steps.tolist())) > 1:
        raise ValueError("record_batch: all scenarios need the same duration and dt")
    out = np.empty((len(batch), int(batch.n_steps[0]), len(COLUMNS)))
    n_threads = _thread_count(threads, len(batch))
    with _threads(n_threads):
        record_batch_kernel(batch.params, _worker_paths(batch, n_threads), batch.path_index,
                            batch.noises, batch.states, out)
    return out


def _thread_count(threads: int | None, n_vehicles: int) -> int:
    n = numba.config.NUMBA_NUM_THREADS if threads is None else threads
    return max(1, min(n, numba.config.NUMBA_NUM_THREADS, n_vehicles))


@contextmanager
def _threads(n: int):
    previous = numba.get_num_threads()
    numba.set_num_threads(n)
    try:
        yield
    finally:
        numba.set_num_threads(previous)


def _worker_paths(batch: BatchInput, n_threads: int) -> List:
    return List([_copy_paths(batch.paths) for _ in range(n_threads)])


def _copy_paths(paths) -> List:
    return List([PathArrays(*(a.copy() if isinstance(a, np.ndarray) else a for a in p))
                 for p in paths])


def run_built_batch(batch: BatchInput, threads: int | None = None,
                    band_m: float = CONVERGED_Y1_M) -> list[dict]:
    """Run a batch built by :func:`build_batch`."""
    accs = List([initial_accumulator() for _ in range(len(batch))])
    n_threads = _thread_count(threads, len(batch))
    with _threads(n_threads):
        run_batch_kernel(batch.params, _worker_paths(batch, n_threads), batch.path_index,
                         batch.noises, batch.states, batch.n_steps, float(band_m), accs)
    return [metrics_from_accumulator(a, float(dt), band_m)
            for a, dt in zip(accs, batch.dts, strict=True)]
