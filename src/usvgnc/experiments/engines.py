"""Execution engines of a Monte Carlo campaign: where the chunks of runs are computed.

A campaign is cut into chunks (:class:`ChunkTask`); an engine computes chunks with
:func:`run_chunk` and yields ``(chunk index, metric columns)`` as they finish, in any order. The
engine never writes results: the driver (:mod:`usvgnc.experiments.campaign`) does, once
per chunk, which is what makes retries of lost work harmless (no duplicates).

- :class:`LocalEngine`: in this process, chunk after chunk (the next one is built while
  one runs).
- :class:`DaskEngine`: a ``distributed`` cluster (a :class:`~distributed.LocalCluster` of
  single-threaded worker processes, or an existing scheduler). Tasks lost with a dead
  worker are rescheduled by the scheduler; a chunk whose workers keep dying is resubmitted
  a bounded number of times.
- :class:`RayEngine`: the same on Ray (optional extra), with Ray's task retries.

Dask and Ray are imported lazily, only when their engine is chosen.
"""

from __future__ import annotations

import importlib
import importlib.util
import logging
import os
import signal
import threading
import uuid
from collections.abc import Iterable, Iterator, Mapping
from concurrent.futures import ThreadPoolExecutor
from dataclasses import dataclass
from pathlib import Path as FsPath
from typing import Any, Protocol

import numba

from usvgnc.errors import ConfigError, USVError
from usvgnc.experiments import batch
from usvgnc.metrics.basic import CONVERGED_Y1_M, metrics_table
from usvgnc.sim.scenario import parse_scenario

__all__ = [
    "ENGINES",
    "CampaignRunError",
    "ChunkTask",
    "DaskEngine",
    "Engine",
    "LocalEngine",
    "RayEngine",
    "chunk_metrics",
    "default_workers",
    "make_engine",
    "prepare_chunk",
    "run_chunk",
    "with_overrides",
]

ENGINES = ("local", "dask", "ray")

WORKER_ENV = {"NUMBA_NUM_THREADS": "1"}
"""Environment of worker processes: one worker stands for one core, so numba must not
start a thread per core in each of them."""

MAX_RESUBMITS = 2
"""Resubmissions of a chunk after the scheduler gave up on it (``KilledWorker``)."""


class CampaignRunError(USVError):
    """A campaign could not finish (lost cluster, a chunk that keeps killing workers).

    Finished chunks stay on disk; re-running the same command resumes.
    """


def with_overrides(base: Mapping[str, Any], overrides: Mapping[str, Any]) -> dict:
    """A copy of a scenario mapping with dotted keys (``"guidance.k1"``) set.

    Only the tables along each dotted path are copied; the base is never modified.
    Raises :class:`ValueError` when a key goes through a value that is not a table.
    """
    out = dict(base)
    for key, value in overrides.items():
        parts = key.split(".")
        node = out
        for depth, part in enumerate(parts[:-1]):
            child = node.get(part, {})
            if not isinstance(child, Mapping):
                raise ValueError(f"'{'.'.join(parts[:depth + 1])}' is not a table")
            node[part] = child = dict(child)
            node = child
        node[parts[-1]] = value
    return out


@dataclass(frozen=True)
class ChunkTask:
    """A chunk of consecutive runs ``start .. start + len(seeds) - 1`` of a campaign.

    ``values[i]`` are the swept values of run ``start + i`` in the order of ``keys``;
    ``seeds[i]`` goes into its ``simulation.seed``. ``base`` is the raw base scenario
    mapping, ``base_dir`` the folder its relative path files are read from, ``source``
    the name used in error messages.
    """

    index: int
    start: int
    base: dict
    keys: tuple[str, ...]
    values: tuple[tuple, ...]
    seeds: tuple[int, ...]
    base_dir: str | None
    source: str

    def __len__(self) -> int:
        return len(self.seeds)

    def scenario_data(self, i: int) -> dict:
        """The scenario mapping of the ``i``-th run of the chunk."""
        over = dict(zip(self.keys, self.values[i], strict=True))
        over["simulation.seed"] = self.seeds[i]
        return with_overrides(self.base, over)


def prepare_chunk(task: ChunkTask) -> batch.BatchInput:
    """Validate the scenarios of a chunk and build their batch (Python work, holds the
    GIL)."""
    scenarios = [parse_scenario(task.scenario_data(i), task.source) for i in range(len(task))]
    base_dir = FsPath(task.base_dir) if task.base_dir is not None else None
    return batch.build_batch(scenarios, base_dir)


def chunk_metrics(task: ChunkTask, built: batch.BatchInput, acc_rows) -> dict[str, Any]:
    """The metrics of a chunk from its accumulators: one column (numpy array) per metric,
    runs in order, NaN where a metric is missing."""
    table = metrics_table(acc_rows, built.dts, CONVERGED_Y1_M)
    for name, column in table.items():
        if len(column) != len(task):
            raise RuntimeError(f"the batch returned {len(column)} values of {name} for "
                               f"{len(task)} scenarios")
    return table


def run_chunk(task: ChunkTask) -> dict[str, Any]:
    """Build the scenarios of a chunk and simulate them through :mod:`batch`.

    Returns the metric columns of :func:`chunk_metrics`. Runs on workers: it only needs
    ``usvgnc`` importable there.
    """
    built = prepare_chunk(task)
    return chunk_metrics(task, built, batch.accumulate_batch(built))


def _import_extra(module: str, engine: str, extra: str):
    """Import an engine's optional dependency, or say which extra installs it."""
    try:
        return importlib.import_module(module)
    except ImportError:
        raise ConfigError(f"engine '{engine}' needs the [{extra}] extra: "
                          f"pip install 'usvgnc[{extra}]'") from None


def dask_setup(worker) -> None:
    """Dask preload hook of the local cluster's worker processes: leave Ctrl-C to the
    driver, which cancels the work and closes the cluster (no traceback per worker)."""
    if threading.current_thread() is threading.main_thread():
        signal.signal(signal.SIGINT, signal.SIG_IGN)


def default_workers() -> int:
    """Cores this process may use."""
    try:
        return len(os.sched_getaffinity(0))
    except AttributeError:  # not on Linux
        return os.cpu_count() or 1


class Engine(Protocol):
    """Computes chunks; a context manager that owns its cluster connection.

    ``threads_per_chunk``: runs of one chunk computed at once; ``parallel_chunks``: chunks
    computed at once. The campaign sizes its chunks from them
    (:func:`usvgnc.experiments.campaign.auto_chunk_size`).
    """

    name: str
    threads_per_chunk: int
    parallel_chunks: int

    def __enter__(self) -> Engine: ...

    def __exit__(self, *exc) -> None: ...

    def run(self, tasks: Iterable[ChunkTask]) -> Iterator[tuple[int, dict[str, Any]]]:
        """Yield ``(task.index, run_chunk(task))`` for every task, as chunks finish."""
        ...


class LocalEngine:
    """In this process, chunk after chunk, pipelined: while the compiled batch of one chunk
    runs (on every core, without the GIL), the next chunk is built and the previous one's
    metrics are assembled in Python."""

    name = "local"
    parallel_chunks = 1

    @property
    def threads_per_chunk(self) -> int:
        """The batch's threads (numba's thread count: the usable cores by default)."""
        return int(numba.config.NUMBA_NUM_THREADS)

    def __enter__(self) -> LocalEngine:
        return self

    def __exit__(self, *exc) -> None:
        return None

    def run(self, tasks: Iterable[ChunkTask]) -> Iterator[tuple[int, dict[str, Any]]]:
        # At most one chunk in flight: chunk k+1 is built while chunk k runs, chunk k's
        # metrics are assembled (and written by the driver) while chunk k+1 runs. The
        # first chunk runs alone: it may compile the kernels, which needs the GIL.
        with ThreadPoolExecutor(max_workers=1, thread_name_prefix="usvgnc-batch") as pool:
            running = None
            for task in tasks:
                built = prepare_chunk(task)
                finished = None
                if running is not None:
                    finished = (*running[:2], running[2].result())
                running = (task, built, pool.submit(batch.accumulate_batch, built))
                if finished is None:
                    running[2].result()
                else:
                    yield finished[0].index, chunk_metrics(*finished)
            if running is not None:
                yield running[0].index, chunk_metrics(*running[:2], running[2].result())


class DaskEngine:
    """On a dask ``distributed`` cluster.

    Parameters
    ----------
    address : str, optional
        Scheduler address (``tcp://host:8786``). None: start a
        :class:`~distributed.LocalCluster` of ``workers`` single-threaded processes
        (numba limited to one thread each, since each worker stands for one core).
    workers : int, optional
        Worker processes of the local cluster (default: the usable cores); also bounds
        the chunks in flight.
    """

    name = "dask"
    threads_per_chunk = 1
    """Single-threaded workers (a remote cluster's are taken to be so too)."""

    def __init__(self, address: str | None = None, workers: int | None = None) -> None:
        self._distributed = _import_extra("distributed", "dask", "cluster")
        self.address = address
        self.workers = workers or default_workers()
        self.cluster = None
        self.client = None

    @property
    def parallel_chunks(self) -> int:
        """The local cluster's workers; with ``address``, ``workers`` (default: the usable
        cores here), as the cluster is not reached before the chunks are sized."""
        return self.workers

    def __enter__(self) -> DaskEngine:
        d = self._distributed
        if self.address is not None:
            try:
                self.client = d.Client(self.address, timeout="10s")
            except (OSError, TimeoutError, ValueError) as exc:
                raise ConfigError(f"--address {self.address}: cannot connect to the dask "
                                  f"scheduler ({exc})") from None
            return self
        try:
            self.cluster = d.LocalCluster(
                n_workers=self.workers, threads_per_worker=1, processes=True,
                dashboard_address="127.0.0.1:0", env=dict(WORKER_ENV),
                silence_logs=logging.ERROR, preload=[__name__])
            self.client = d.Client(self.cluster)
        except Exception as exc:  # any start-up failure of the cluster: one line
            self.__exit__(None, None, None)
            raise CampaignRunError(f"cannot start a local dask cluster of {self.workers} "
                                   f"workers ({exc})") from None
        return self

    def __exit__(self, *exc) -> None:
        if self.client is not None:
            self.client.close()
            self.client = None
        if self.cluster is not None:
            self.cluster.close()
            self.cluster = None

    @property
    def dashboard_link(self) -> str | None:
        """Where the dask dashboard is, when it runs (it needs bokeh)."""
        if self.client is None or importlib.util.find_spec("bokeh") is None:
            return None
        try:
            return self.client.dashboard_link
        except Exception:  # a scheduler without a dashboard
            return None

    def _in_flight_limit(self) -> int:
        if self.address is None:
            n = self.workers
        else:
            n = sum(self.client.nthreads().values())
        return 2 * max(n, 1) + 2

    def run(self, tasks: Iterable[ChunkTask]) -> Iterator[tuple[int, dict[str, Any]]]:
        d = self._distributed
        client = self.client
        session = uuid.uuid4().hex[:8]
        tasks = iter(tasks)
        owner: dict[Any, ChunkTask] = {}
        resubmits: dict[int, int] = {}
        pending = d.as_completed()
        limit = self._in_flight_limit()

        def submit(task: ChunkTask) -> None:
            attempt = resubmits.get(task.index, 0)
            fut = client.submit(run_chunk, task, pure=False,
                                key=f"usvgnc-chunk-{task.index:05d}-{session}-{attempt}")
            owner[fut] = task
            pending.add(fut)

        def top_up() -> None:
            while len(owner) < limit:
                task = next(tasks, None)
                if task is None:
                    return
                submit(task)

        try:
            top_up()
            while owner:
                fut = next(pending)
                task = owner.pop(fut)
                if fut.status == "finished":
                    result = fut.result()
                    fut.release()
                    yield task.index, result
                elif fut.status == "cancelled":
                    raise CampaignRunError(f"chunk {task.index}: cancelled by the dask "
                                           "scheduler (lost connection?); rerun to resume")
                else:
                    err = fut.exception()
                    fut.release()
                    if isinstance(err, d.KilledWorker):
                        resubmits[task.index] = resubmits.get(task.index, 0) + 1
                        if resubmits[task.index] > MAX_RESUBMITS:
                            raise CampaignRunError(
                                f"chunk {task.index} (runs {task.start}-"
                                f"{task.start + len(task) - 1}) killed its dask workers "
                                f"{MAX_RESUBMITS + 1} times; rerun to retry") from None
                        submit(task)
                    else:
                        raise err
                top_up()
        finally:
            if owner:
                client.cancel(list(owner))


class RayEngine:
    """On Ray (the optional ``[ray]`` extra): a local Ray instance or ``address``.

    Ray retries a task whose worker died (``max_retries``); results come back through
    the driver like with the other engines.
    """

    name = "ray"
    MAX_RETRIES = 3
    threads_per_chunk = 1

    def __init__(self, address: str | None = None, workers: int | None = None) -> None:
        self._ray = _import_extra("ray", "ray", "ray")
        self.address = address
        self.workers = workers or default_workers()
        self._started = False

    @property
    def parallel_chunks(self) -> int:
        """``workers`` (default: the usable cores here)."""
        return self.workers

    def __enter__(self) -> RayEngine:
        ray = self._ray
        if not ray.is_initialized():
            try:
                ray.init(address=self.address, log_to_driver=False, configure_logging=False,
                         runtime_env={"env_vars": dict(WORKER_ENV)},
                         **({"num_cpus": self.workers, "include_dashboard": False,
                             "_node_ip_address": "127.0.0.1"}  # a local one stays local
                            if self.address is None else {}))
            except (ConnectionError, RuntimeError, ValueError) as exc:
                where = self.address or "a local Ray instance"
                raise ConfigError(f"--address {where}: cannot start or reach Ray "
                                  f"({exc})") from None
            self._started = True
        return self

    def __exit__(self, *exc) -> None:
        if self._started:
            self._ray.shutdown()
            self._started = False

    def run(self, tasks: Iterable[ChunkTask]) -> Iterator[tuple[int, dict[str, Any]]]:
        ray = self._ray
        options = {"num_cpus": 1, "max_retries": self.MAX_RETRIES}
        if not self._started:  # a cluster we did not start: set the task's environment
            options["runtime_env"] = {"env_vars": dict(WORKER_ENV)}
        remote = ray.remote(**options)(run_chunk)
        limit = 2 * max(self.workers, 1) + 2
        tasks = iter(tasks)
        owner: dict[Any, ChunkTask] = {}
        try:
            while True:
                while len(owner) < limit:
                    task = next(tasks, None)
                    if task is None:
                        break
                    owner[remote.remote(task)] = task
                if not owner:
                    return
                done, _ = ray.wait(list(owner), num_returns=1)
                for ref in done:
                    task = owner.pop(ref)
                    try:
                        result = ray.get(ref)
                    except ray.exceptions.RayTaskError as exc:
                        if isinstance(exc.cause, USVError):
                            raise exc.cause from None
                        raise exc.as_instanceof_cause() from None
                    except ray.exceptions.RayError as exc:
                        raise CampaignRunError(f"chunk {task.index}: lost on Ray "
                                               f"({type(exc).__name__}); rerun to resume"
                                               ) from None
                    yield task.index, result
        finally:
            for ref in owner:
                ray.cancel(ref, force=True)


def make_engine(name: str, address: str | None = None, workers: int | None = None) -> Engine:
    """The engine called ``name`` (one of :data:`ENGINES`); not yet entered."""
    if name == "local":
        if address is not None:
            raise ConfigError("--address: needs --engine dask or ray")
        return LocalEngine()
    if name == "dask":
        return DaskEngine(address, workers)
    if name == "ray":
        return RayEngine(address, workers)
    raise ConfigError(f"--engine: must be one of {', '.join(ENGINES)} (got {name!r})")
