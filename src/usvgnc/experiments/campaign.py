"""Monte Carlo campaigns (SPEC 3.4): a base scenario, swept and sampled, many runs.

Campaign file (TOML)::

    base = "scenario.toml"        # relative to the campaign file
    description = "..."           # optional, copied into summary.md
    seed = 0                      # campaign seed (default 0)
    replicates = 3                # runs per grid point and random sample (default 1)

    [grid]                        # full factorial over dotted scenario keys
    "guidance.psi_a_deg" = [30.0, 60.0, 90.0]
    "guidance.k1" = [0.1, 0.2]

    [random]                      # optional: n samples, uniform in [low, high]
    n = 8
    "current.north" = [-0.2, 0.2]

Dotted keys may also be written as nested tables (``[grid.guidance] k1 = [...]``).

Run order, and so ``run_id``: grid points in row-major order of the keys as written
(the last key varies fastest), then random samples, then replicates (fastest), i.e.
``run_id = (g * n + m) * replicates + r``. Randomness comes from one
``numpy.random.SeedSequence(seed)``: its child 0 seeds the generator of the random
samples (one row of uniforms per sample, keys in file order); child ``1 + run_id``
gives the run's ``simulation.seed`` (63 bits). Sweeping ``simulation.seed`` is an error.

Every run's scenario is validated with :func:`~usvgnc.sim.scenario.parse_scenario` before
anything runs, so a bad key or value is one :class:`~usvgnc.errors.ConfigError` line
naming the campaign file and the dotted key.

Output directory::

    DIR/manifest.json             pins the campaign (hash of the resolved run table), its
                                  chunk layout and the SHA-256 of every finished chunk
    DIR/chunks/chunk-00000.parquet  one file per finished chunk
    DIR/chunks/manifest-copy.json   a second copy of the manifest
    DIR/runs.parquet              all runs, sorted by run_id (assembled at the end)
    DIR/summary.md, DIR/plot-*.png

Columns of ``runs.parquet``: ``run_id``, ``seed``, every swept key (non-scalar values as
JSON text), then every metric of :func:`usvgnc.metrics.basic.run_metrics` (float64 where
a metric can be missing, missing = null). Re-running on the same directory resumes; a
directory holding another campaign is refused.

Integrity: every file is written atomically (a temporary file in the same folder,
``fsync``, rename, ``fsync`` of the folder; the temporary file is removed on every exit
path, and stale ones of a killed process are removed on resume). A chunk is written first,
then the manifest that records its SHA-256 and size (and then the copy), so a chunk is
trusted only once its checksum is on disk. The manifest carries the SHA-256 of its own
content (``manifest_sha256``, over its canonical JSON). On resume every chunk is verified:
one without a manifest entry, missing, truncated, with another checksum, or that is not
the chunk of this campaign and layout is recomputed, never read; a damaged manifest is
replaced by its copy (or, both damaged, every chunk is recomputed, once a chunk's own
metadata shows that the directory holds this campaign). One log line says how many chunks
were verified and how many are computed, and why.

Chunk layout: chunk 0 holds the first ``first_chunk_size`` runs, every later chunk
``chunk_size`` runs (the last one what is left). With the automatic chunk size the first
chunk is a single run (:data:`FIRST_CHUNK_RUNS`): the first chunk is the one that compiles
the kernels, so a small one lets progress show within seconds of the compilation instead
of after a whole chunk. An explicit chunk size applies to every chunk. The automatic size
(:func:`auto_chunk_size`) comes from the modelled cost of the campaign's runs
(:func:`run_cost`): about :data:`TARGET_CHUNK_S` of wall time per chunk, so that a kill
loses at most about :data:`MAX_LOST_S` of work.
"""

from __future__ import annotations

import contextlib
import hashlib
import io
import itertools
import json
import math
import os
import re
from collections.abc import Callable, Iterator, Mapping
from dataclasses import dataclass, field
from pathlib import Path as FsPath
from typing import Annotated, Any

import numpy as np
import pandas as pd
import pyarrow as pa
import pyarrow.parquet as pq
from pydantic import BaseModel, Field, ValidationError, field_validator

import usvgnc
from usvgnc._validation import LAX, STRICT, first_error, not_a_regular_file, one_line
from usvgnc.errors import ConfigError, OutputError
from usvgnc.experiments.engines import (
    CampaignRunError,
    ChunkTask,
    make_engine,
    with_overrides,
)
from usvgnc.sim.scenario import Scenario, build_path, parse_scenario, read_toml
from usvgnc.sim.simulate import n_rows

__all__ = [
    "STEP_COSTS",
    "Campaign",
    "CampaignResult",
    "CampaignSpec",
    "CampaignStore",
    "RunCost",
    "StepCosts",
    "auto_chunk_size",
    "chunk_runs",
    "load_campaign",
    "parse_campaign",
    "run_campaign",
    "run_cost",
    "write_summary",
]

CAMPAIGN_FORMAT = "usvgnc-campaign/1"
TARGET_CHUNK_S = 5.0
"""Wanted wall time of one chunk (s). The local engine runs one chunk while it writes the
one before, so a kill loses at most two chunks: 2 x 5 s = :data:`MAX_LOST_S`."""
MAX_LOST_S = 10.0
"""Work (s of wall time) a kill may lose with the automatic chunk size, unless a single
run takes longer."""
CHUNKS_PER_WORKER = 4
"""With several chunks at once (dask, ray), at least this many chunks per worker, so that
the workers share the work to its end."""
MAX_CHUNK_RUNS = 10_000
FIRST_CHUNK_RUNS = 1
"""Runs in the first chunk of a campaign with the automatic chunk size: the compilation of
the kernels (the first time) plus one run, after which progress moves."""
MAX_RUNS = 10_000_000
RESERVED_KEYS = ("simulation.seed",)
HEADLINE_METRICS = ("rms_y1_after_convergence_m", "max_abs_y1_m", "t_converged_s",
                    "mean_surge_m_s")
MAX_PLOTS = 8

_KEY_RE = re.compile(r"^[A-Za-z_][A-Za-z0-9_]*(\.[A-Za-z_][A-Za-z0-9_]*)*$")


# --------------------------------------------------------------------------- spec


class RandomSpec(BaseModel):
    """``[random]``: ``n`` samples, each key uniform in ``[low, high]``."""

    model_config = STRICT

    n: int = Field(ge=1, le=MAX_RUNS, description="number of random samples")
    ranges: Annotated[dict[str, Annotated[tuple[float, float], LAX]], LAX] = Field(
        min_length=1, max_length=1000)

    @field_validator("ranges")
    @classmethod
    def _ordered(cls, ranges):
        for key, (low, high) in ranges.items():
            if not (math.isfinite(low) and math.isfinite(high)) or low > high:
                raise ValueError(f"{key}: needs [low, high] with low <= high, finite "
                                 f"(got [{low}, {high}])")
        return ranges


class CampaignSpec(BaseModel):
    """A campaign file, validated (keys as written; see the module docstring)."""

    model_config = STRICT

    base: str = Field(min_length=1, max_length=4096,
                      description="base scenario file, relative to the campaign file")
    description: str = Field("", max_length=10_000)
    seed: int = Field(0, ge=0, le=2**63 - 1, description="campaign seed of the SeedSequence")
    replicates: int = Field(1, ge=1, le=MAX_RUNS, description="runs per sweep point")
    grid: Annotated[dict[str, Annotated[list[Any], LAX]], LAX] = Field({}, max_length=1000)
    random: RandomSpec | None = None

    @field_validator("grid")
    @classmethod
    def _non_empty(cls, grid):
        for key, values in grid.items():
            if not values:
                raise ValueError(f"{key}: needs a non-empty list of values")
        return grid


def _flatten(table: Mapping, prefix: str = "") -> dict:
    """``{"guidance": {"k1": [..]}}`` -> ``{"guidance.k1": [..]}``; leaves are non-tables."""
    out = {}
    for key, value in table.items():
        dotted = f"{prefix}{key}"
        if isinstance(value, Mapping):
            out.update(_flatten(value, dotted + "."))
        else:
            out[dotted] = value
    return out


def _restructure(data: dict) -> dict:
    """Flatten ``[grid]``/``[random]`` into dotted keys; split ``random.n`` off."""
    data = dict(data)
    if isinstance(data.get("grid"), Mapping):
        data["grid"] = _flatten(data["grid"])
    if isinstance(data.get("random"), Mapping):
        rnd = dict(data["random"])
        out = {"n": rnd.pop("n")} if "n" in rnd else {}
        out["ranges"] = _flatten(rnd)
        data["random"] = out
    return data


def _format_error(source: str, exc: ValidationError) -> str:
    err, parts, msg = first_error(exc)
    if parts[:2] == ["random", "ranges"]:
        parts.pop(1)
    if parts[:1] == ["grid"] and len(parts) >= 2:
        parts, msg = parts[:2], "needs a non-empty list of values"
    elif parts[:1] == ["random"] and len(parts) >= 2 and parts[1] != "n":
        parts, msg = parts[:2], "needs [low, high], two numbers"
    elif err["type"] == "too_short" and parts == ["random"]:
        msg = "needs at least one key = [low, high]"
    elif err["type"] == "value_error":
        # The validators above say "<dotted key>: <problem>".
        key, sep, rest = msg.partition(": ")
        if sep and parts in (["grid"], ["random"]):
            parts, msg = [*parts, key], rest
    return one_line(source, parts, msg)


def parse_campaign(data: dict, source: str = "<campaign>") -> CampaignSpec:
    """Validate a campaign mapping; raise :class:`ConfigError` with one line on error."""
    try:
        spec = CampaignSpec.model_validate(_restructure(data))
    except ValidationError as exc:
        raise ConfigError(_format_error(source, exc)) from None
    ranges = spec.random.ranges if spec.random is not None else {}
    for section, keys in (("grid", spec.grid), ("random", ranges)):
        for key in keys:
            if not _KEY_RE.match(key):
                raise ConfigError(f"{source}: {section}.{key}: not a dotted scenario key")
            if key in RESERVED_KEYS:
                raise ConfigError(f"{source}: {section}.{key}: set by the campaign "
                                  "(from seed and replicates); do not sweep it")
    for key in ranges:
        if key in spec.grid:
            raise ConfigError(f"{source}: random.{key}: also in [grid]; sweep it in one")
    n_runs = (math.prod(len(v) for v in spec.grid.values())
              * (spec.random.n if spec.random else 1) * spec.replicates)
    if n_runs > MAX_RUNS:
        raise ConfigError(f"{source}: grid: {n_runs} runs, more than the limit of "
                          f"{MAX_RUNS}")
    return spec


# --------------------------------------------------------------------- cost model


@dataclass(frozen=True)
class StepCosts:
    """Constants of the cost model of one navigation mode (CPU seconds on one core)."""

    run_s: float
    """Per run, in Python: scenario validation, building the vehicle (for the EKF, drawing
    its sensor noise), metrics."""
    step_s: float
    """Per step in the compiled loop: dynamics, controllers, metrics (EKF: prediction)."""
    guidance_s: float
    """Per guidance update (law, speed policy, path query)."""
    sample_s: float
    """Per sensor sample folded in by the EKF (GPS, compass, gyro)."""


STEP_COSTS = {
    "ideal": StepCosts(run_s=5.0e-4, step_s=8.4e-8, guidance_s=9.6e-8, sample_s=0.0),
    "ekf": StepCosts(run_s=9.1e-4, step_s=3.8e-7, guidance_s=8.9e-8, sample_s=7.5e-8),
}
"""The cost model's constants, by navigation mode (see :func:`run_cost`).

Fitted by least squares to the CPU time (``time.process_time``, robust to other load) of
:func:`~usvgnc.experiments.engines.run_chunk` on one thread (``NUMBA_NUM_THREADS=1``),
chunks of 12 runs, best of 5, kernels compiled beforehand, the paper's law on Charlie
approaching the bell path with speed adaptation, on the development machine (one core of
an Intel Xeon; 2 cores), with the in-place EKF: 7 ideal settings (duration 10-1000 s,
dt 0.01-0.1 s, guidance 1-100 Hz) within 14 % of the measurements, 9 EKF settings (also
GPS 1-10 Hz, compass 1-100 Hz, gyro 0-100 Hz) within 8 %. Not fitted: the Otter, the L1
law and no speed adaptation came within -23 % to +12 % (ideal) and -14 % to -2 % (EKF).
At dt = 0.1 s with the default sensors an EKF step costs 0.63 us, 3.5 times an ideal one
(0.18 us); a 300 s run 2.7 times (2.8 ms against 1.0 ms). When the kernels change, refit:
``tests/experiments/test_campaign_store.py`` fails when a measured chunk costs more than
twice the model (it would break :data:`MAX_LOST_S`) or less than a quarter of it."""


@dataclass(frozen=True)
class RunCost:
    """Modelled cost of a run (CPU seconds on one core): ``serial_s`` in Python (one
    thread, holding the GIL), ``kernel_s`` in the compiled loop (threads run in parallel)."""

    serial_s: float
    kernel_s: float

    @property
    def total_s(self) -> float:
        return self.serial_s + self.kernel_s

    def wall_s(self, threads: int = 1) -> float:
        """Wall time per run when ``threads`` runs of a chunk are computed at once."""
        return self.serial_s + self.kernel_s / max(threads, 1)


def run_cost(sc: Scenario) -> RunCost:
    """Modelled cost of one run of a validated scenario (see :data:`STEP_COSTS`)::

        cost = run_s + n * (step_s + guidance_s * g + sample_s * m)

    with ``n = duration / dt`` steps, ``g = 1 / round(1 / (guidance.rate_hz * dt))``
    guidance updates per step and ``m = sum(min(1, rate * dt))`` sensor samples per step
    over the GPS, compass and gyro rates (EKF only; a sensor gives at most one sample per
    step). ``run_s`` is the serial part.
    """
    c = STEP_COSTS[sc.navigation.mode]
    dt = sc.simulation.dt
    n = n_rows(sc)
    g = 1.0 / max(1, round(1.0 / (sc.guidance.rate_hz * dt)))
    nv = sc.navigation
    m = sum(min(1.0, rate * dt) for rate in (nv.gps_rate_hz, nv.compass_rate_hz,
                                             nv.gyro_rate_hz))
    per_step = c.step_s + c.guidance_s * g + c.sample_s * m
    return RunCost(c.run_s, n * per_step)


def chunk_runs(cost: RunCost, n_runs: int, threads: int = 1, workers: int = 1) -> int:
    """Runs per chunk for a chunk of about :data:`TARGET_CHUNK_S` of wall time.

    ``threads``: runs of a chunk computed at once (the local engine's threads); ``workers``:
    chunks computed at once (dask, ray). ``k = floor(TARGET_CHUNK_S / cost.wall_s(threads))``,
    at least ``threads`` (a run is never split: one longer than the target gives a chunk of
    one run per thread), at most ``n_runs // (CHUNKS_PER_WORKER * workers)`` with
    several workers, :data:`MAX_CHUNK_RUNS` and ``n_runs``; at least 1. The threads are
    taken to share the compiled part perfectly (measured: 2,000 EKF runs on 2 busy cores
    took 1.2 times the modelled wall time, within the factor 2 between the target and
    :data:`MAX_LOST_S`).
    """
    threads, workers = max(threads, 1), max(workers, 1)
    runs = max(math.floor(TARGET_CHUNK_S / max(cost.wall_s(threads), 1e-12)), threads)
    if workers > 1:
        runs = min(runs, n_runs // (CHUNKS_PER_WORKER * workers))
    return max(1, min(runs, MAX_CHUNK_RUNS, n_runs))


# ----------------------------------------------------------------------- campaign


def _kind(values: list) -> str:
    """Column kind of a list of values: bool, int, float, str, null or json."""
    present = [v for v in values if v is not None]
    if not present:
        return "null"
    if all(isinstance(v, bool) for v in present):
        return "bool"
    if all(isinstance(v, int) and not isinstance(v, bool) for v in present):
        return "int" if len(present) == len(values) else "float"
    if all(isinstance(v, int | float) and not isinstance(v, bool) for v in present):
        return "float"
    if all(isinstance(v, str) for v in present):
        return "str"
    return "json"


_ARROW = {"bool": pa.bool_(), "int": pa.int64(), "float": pa.float64(), "null": pa.float64(),
          "str": pa.string(), "json": pa.string()}


def _json(value: Any) -> str:
    return json.dumps(value, sort_keys=True, separators=(",", ":"), default=str)


def _arrow_column(values: list, kind: str | None = None) -> pa.Array:
    values = [v.item() if isinstance(v, np.generic) else v for v in values]
    kind = kind or _kind(values)
    if kind == "json":
        values = [None if v is None else _json(v) for v in values]
    elif kind == "float":
        values = [None if v is None else float(v) for v in values]
    return pa.array(values, type=_ARROW[kind])


def _metric_column(values) -> pa.Array:
    """A metric column: numbers as float64 (int64 if all integral), NaN/None as null."""
    if isinstance(values, np.ndarray) and values.dtype.kind in "iub":
        return pa.array(values.astype(np.int64))
    if isinstance(values, np.ndarray) and values.dtype.kind == "f":
        return pa.array(values, type=pa.float64(), from_pandas=True)
    return _arrow_column(list(values))


@dataclass(frozen=True)
class Campaign:
    """A validated campaign, expanded into its deterministic run table.

    ``grid_points`` are the full-factorial grid values (row-major, keys in file order),
    ``samples`` the random values (shape ``(n, len(random_keys))``), ``seeds`` the
    ``simulation.seed`` of every run (``int64``, indexed by run id).
    """

    file: FsPath
    spec: CampaignSpec
    base_file: FsPath
    base: dict
    grid_keys: tuple[str, ...]
    grid_points: tuple[tuple, ...]
    random_keys: tuple[str, ...]
    samples: np.ndarray
    seeds: np.ndarray
    run_cost: RunCost
    """Modelled cost of the costliest run (each part the largest over the runs)."""
    file_digests: dict[str, str] = field(default_factory=dict)

    @property
    def keys(self) -> tuple[str, ...]:
        """Swept keys, grid first, in file order."""
        return self.grid_keys + self.random_keys

    @property
    def n_runs(self) -> int:
        """Number of runs: grid points x random samples x replicates."""
        return int(self.seeds.size)

    @property
    def n_samples(self) -> int:
        return int(self.samples.shape[0])

    @property
    def base_dir(self) -> FsPath:
        """Folder the base scenario's relative files are read from."""
        return self.base_file.parent

    def point_values(self, g: int, m: int) -> tuple:
        """Swept values of grid point ``g`` and random sample ``m``."""
        return self.grid_points[g] + tuple(float(x) for x in self.samples[m])

    def run_values(self, run_id: int) -> tuple:
        """Swept values of a run, in the order of :attr:`keys`."""
        point, _ = divmod(run_id, self.spec.replicates)
        g, m = divmod(point, self.n_samples)
        return self.point_values(g, m)

    def scenario_data(self, run_id: int) -> dict:
        """The scenario mapping of a run (base + swept values + seed)."""
        over = dict(zip(self.keys, self.run_values(run_id), strict=True))
        over["simulation.seed"] = int(self.seeds[run_id])
        return with_overrides(self.base, over)

    def run_table(self) -> pd.DataFrame:
        """``run_id``, ``seed`` and the swept values of every run."""
        cols = self.sweep_columns(0, self.n_runs)
        return pa.table(cols).to_pandas()

    def sweep_kinds(self) -> dict[str, str]:
        """Column kind of each swept key, from all its values."""
        kinds = {}
        for j, key in enumerate(self.grid_keys):
            kinds[key] = _kind([p[j] for p in self.grid_points])
        for key in self.random_keys:
            kinds[key] = "float"
        return kinds

    def sweep_columns(self, start: int, stop: int) -> dict[str, pa.Array]:
        """Arrow columns ``run_id``, ``seed`` and swept keys of runs ``start..stop-1``."""
        values = [self.run_values(i) for i in range(start, stop)]
        cols = {"run_id": pa.array(np.arange(start, stop, dtype=np.int64)),
                "seed": pa.array(self.seeds[start:stop])}
        for j, (key, kind) in enumerate(self.sweep_kinds().items()):
            cols[key] = _arrow_column([v[j] for v in values], kind)
        return cols

    def task(self, index: int, start: int, stop: int) -> ChunkTask:
        """The chunk of runs ``start..stop-1``."""
        return ChunkTask(
            index=index, start=start, base=self.base, keys=self.keys,
            values=tuple(self.run_values(i) for i in range(start, stop)),
            seeds=tuple(int(s) for s in self.seeds[start:stop]),
            base_dir=str(self.base_dir), source=str(self.file))

    def digest(self) -> str:
        """SHA-256 of the resolved run table (base, swept values, seeds, path files)."""
        doc = {
            "format": CAMPAIGN_FORMAT,
            "base": self.base,
            "files": self.file_digests,
            "keys": list(self.keys),
            "grid_points": [list(p) for p in self.grid_points],
            "samples": self.samples.tolist(),
            "replicates": self.spec.replicates,
            "seeds": self.seeds.tolist(),
        }
        return hashlib.sha256(_json(doc).encode()).hexdigest()


def _child(seed: int, i: int) -> np.random.SeedSequence:
    """``SeedSequence(seed).spawn(...)[i]``, made directly (no list of all children)."""
    return np.random.SeedSequence(seed, spawn_key=(i,))


def _seeds(seed: int, n_runs: int) -> tuple[np.random.SeedSequence, np.ndarray]:
    """Child 0 of ``SeedSequence(seed)`` for the random samples; child ``1 + i`` gives the
    63-bit seed of run ``i``."""
    seeds = np.fromiter((int(_child(seed, 1 + i).generate_state(1, np.uint64)[0] >> 1)
                         for i in range(n_runs)), dtype=np.int64, count=n_runs)
    return _child(seed, 0), seeds


def load_campaign(file: str | FsPath) -> Campaign:
    """Read, validate and expand a campaign file (see the module docstring)."""
    file = FsPath(file)
    spec = parse_campaign(read_toml(file, "campaign"), str(file))
    base_file = FsPath(spec.base)
    if not base_file.is_absolute():
        base_file = file.parent / base_file
    what = not_a_regular_file(base_file)
    if what is not None:
        raise ConfigError(f"{file}: base: {base_file} is {what}, not a scenario file")
    if not base_file.is_file():
        raise ConfigError(f"{file}: base: scenario file not found ({base_file})")
    base = read_toml(base_file, "base scenario")

    grid_keys = tuple(spec.grid)
    grid_points = tuple(itertools.product(*spec.grid.values())) if grid_keys else ((),)
    random_keys = tuple(spec.random.ranges) if spec.random else ()
    n_samples = spec.random.n if spec.random else 1
    n_runs = len(grid_points) * n_samples * spec.replicates
    sampler, seeds = _seeds(spec.seed, n_runs)
    if spec.random:
        low, high = (np.array(v, dtype=float) for v in zip(*spec.random.ranges.values(),
                                                           strict=True))
        samples = np.random.default_rng(sampler).uniform(low, high, (n_samples, low.size))
    else:
        samples = np.empty((1, 0))
    draft = Campaign(file, spec, base_file, base, grid_keys, grid_points, random_keys,
                     samples, seeds, run_cost=RunCost(0.0, 0.0))
    cost, digests = _validate_runs(draft)
    return Campaign(file, spec, base_file, base, grid_keys, grid_points, random_keys,
                    samples, seeds, run_cost=cost, file_digests=digests)


def _validate_runs(c: Campaign) -> tuple[RunCost, dict[str, str]]:
    """Validate every distinct run (replicates differ by seed only); build its paths.

    Returns the modelled cost of the costliest run (:func:`run_cost`, each part the largest
    over the runs) and the digests of the path files used.
    """
    try:
        parse_scenario(c.base, str(c.base_file))
        base_error = None
    except ConfigError as exc:
        base_error = exc
    serial_s = kernel_s = 0.0
    paths: dict[str, Any] = {}
    for g, m in itertools.product(range(len(c.grid_points)), range(c.n_samples)):
        over = dict(zip(c.keys, c.point_values(g, m), strict=True))
        try:
            data = with_overrides(c.base, over)
        except ValueError as exc:
            raise ConfigError(f"{c.file}: {exc}") from None
        try:
            sc = parse_scenario(data, str(c.file))
        except ConfigError as exc:
            # The base alone fails the same way: blame the base file, not the campaign.
            if base_error is not None and (str(base_error).partition(": ")[2]
                                           == str(exc).partition(": ")[2]):
                raise base_error from None
            if over:
                values = ", ".join(f"{k} = {v!r}" for k, v in over.items())
                raise ConfigError(f"{exc} [at {values}]") from None
            raise
        cost = run_cost(sc)
        serial_s, kernel_s = max(serial_s, cost.serial_s), max(kernel_s, cost.kernel_s)
        paths.setdefault(_json(sc.path.model_dump(mode="json")), sc.path)
    path_swept = any(k == "path" or k.startswith("path.") for k in c.keys)
    source = str(c.file) if path_swept else str(c.base_file)
    digests = {}
    for section in paths.values():
        build_path(section, c.base_dir, source)
        if section.kind == "file":
            f = FsPath(section.file)
            f = f if f.is_absolute() else c.base_dir / f
            digests[section.file] = hashlib.sha256(f.read_bytes()).hexdigest()
    return RunCost(serial_s, kernel_s), digests


def auto_chunk_size(campaign: Campaign, threads: int = 1, workers: int = 1) -> int:
    """:func:`chunk_runs` for the costliest run of the campaign (:attr:`Campaign.run_cost`),
    so that no chunk takes much longer than :data:`TARGET_CHUNK_S`."""
    return chunk_runs(campaign.run_cost, campaign.n_runs, threads, workers)


# -------------------------------------------------------------------------- store


_TMP_RE = re.compile(r"^\..+\.\d+\.tmp$")
MAX_MANIFEST_BYTES = 256 * 2**20
"""A manifest larger than this is not read (damaged)."""


def _write_all(fd: int, data: bytes) -> None:
    """Write ``data`` to the file descriptor ``fd`` (all of it, or raise OSError)."""
    view = memoryview(data)
    while view:
        view = view[os.write(fd, view):]


def _fsync_dir(folder: FsPath) -> None:
    """Make a rename in ``folder`` durable (POSIX; nothing to do elsewhere)."""
    if os.name != "posix":
        return
    fd = os.open(folder, os.O_RDONLY)
    try:
        os.fsync(fd)
    finally:
        os.close(fd)


def _write_atomic(path: FsPath, data: bytes) -> None:
    """Write ``data`` to ``path`` atomically and durably: a temporary file in the same
    folder, ``fsync``, rename over ``path``, ``fsync`` of the folder. The temporary file
    never survives: it is removed on every exit path (errors and interrupts included)."""
    tmp = path.with_name(f".{path.name}.{os.getpid()}.tmp")
    try:
        fd = os.open(tmp, os.O_WRONLY | os.O_CREAT | os.O_TRUNC, 0o666)
        try:
            _write_all(fd, data)
            os.fsync(fd)
        finally:
            os.close(fd)
        os.replace(tmp, path)
        _fsync_dir(path.parent)
    except BaseException as exc:
        with contextlib.suppress(OSError):
            tmp.unlink(missing_ok=True)
        if isinstance(exc, OSError):  # name the file meant, not the temporary one
            raise OSError(exc.errno, exc.strerror or str(exc), str(path)) from None
        raise


@contextlib.contextmanager
def _writing(out_dir: FsPath) -> Iterator[None]:
    """Turn an OSError while writing into ``out_dir`` into one :class:`OutputError` line
    naming the directory, the file and the system's reason (read-only, full...)."""
    try:
        yield
    except OutputError:
        raise
    except OSError as exc:
        what = ""
        if exc.filename is not None:
            name = FsPath(os.fsdecode(exc.filename))
            with contextlib.suppress(ValueError):
                name = name.relative_to(out_dir)
            what = "" if name == FsPath() else f" {name}"
        raise OutputError(f"{out_dir}: cannot write{what}: "
                          f"{exc.strerror or exc}") from None


def _parquet_bytes(table: pa.Table) -> bytes:
    buf = io.BytesIO()
    pq.write_table(table, buf)
    return buf.getvalue()


def _canonical(doc: Mapping) -> bytes:
    return json.dumps(doc, sort_keys=True, separators=(",", ":"), ensure_ascii=True).encode()


def _sealed(doc: Mapping) -> bytes:
    """The manifest file: ``doc`` and the SHA-256 of its canonical JSON."""
    body = {k: v for k, v in doc.items() if k != "manifest_sha256"}
    seal = hashlib.sha256(_canonical(body)).hexdigest()
    return (json.dumps({**body, "manifest_sha256": seal}, indent=1) + "\n").encode()


def _read_sealed(file: FsPath) -> tuple[dict | None, str]:
    """A manifest file and its problem: ``(doc, "")`` when intact, ``(None, why)`` when
    missing or damaged (unreadable, not JSON, not an object, wrong self-checksum)."""
    try:
        if file.stat().st_size > MAX_MANIFEST_BYTES:
            return None, f"larger than {MAX_MANIFEST_BYTES} bytes"
        text = file.read_bytes().decode("utf-8")
        doc = json.loads(text)
    except FileNotFoundError:
        return None, "missing"
    except OSError as exc:
        return None, f"unreadable ({exc.strerror or exc})"
    except (ValueError, RecursionError):  # bad UTF-8 or JSON (UnicodeDecodeError is one)
        return None, "not valid JSON"
    if not isinstance(doc, dict) or not isinstance(doc.get("manifest_sha256"), str):
        return None, "no checksum of its own"
    body = {k: v for k, v in doc.items() if k != "manifest_sha256"}
    if hashlib.sha256(_canonical(body)).hexdigest() != doc["manifest_sha256"]:
        return None, "its checksum does not match its content"
    return doc, ""


def _entries(doc: Mapping) -> dict[int, dict]:
    """The chunk entries of an intact manifest: ``{index: {"sha256", "bytes"}}``."""
    chunks = doc.get("chunks", {})
    out = {}
    if isinstance(chunks, Mapping):
        for key, entry in chunks.items():
            if (isinstance(key, str) and key.isdigit() and isinstance(entry, Mapping)
                    and isinstance(entry.get("sha256"), str)
                    and isinstance(entry.get("bytes"), int)):
                out[int(key)] = {"sha256": entry["sha256"], "bytes": entry["bytes"]}
    return out


def _chunk_campaign_hash(file: FsPath) -> str | None:
    """The campaign hash in an untrusted chunk file's metadata; None if unreadable."""
    try:
        meta = pq.read_metadata(file).metadata or {}
        return meta.get(b"usvgnc.campaign_hash", b"").decode("ascii") or None
    except Exception:  # any damage: pyarrow, OSError, decoding
        return None


@dataclass
class CampaignStore:
    """Chunk files and manifest of a campaign in its output directory."""

    out_dir: FsPath
    campaign: Campaign
    digest: str
    chunk_size: int
    first_chunk_size: int | None = None
    """Runs in chunk 0; None: ``chunk_size`` like every other chunk."""
    entries: dict[int, dict] = field(default_factory=dict)
    """SHA-256 and size of every chunk recorded in the manifest (trusted after
    :meth:`verify`)."""
    notes: list[str] = field(default_factory=list)
    """What opening the directory found (a damaged manifest), for the resume line."""

    MANIFEST = "manifest.json"
    MANIFEST_COPY = "manifest-copy.json"
    RUNS = "runs.parquet"
    SUMMARY = "summary.md"

    @property
    def chunk_dir(self) -> FsPath:
        return self.out_dir / "chunks"

    @property
    def manifest_files(self) -> tuple[FsPath, FsPath]:
        """The manifest and its copy."""
        return self.out_dir / self.MANIFEST, self.chunk_dir / self.MANIFEST_COPY

    @property
    def _first(self) -> int:
        first = self.first_chunk_size or self.chunk_size
        return min(first, self.campaign.n_runs)

    @property
    def n_chunks(self) -> int:
        rest = self.campaign.n_runs - self._first
        return 1 + -(-rest // self.chunk_size)

    def bounds(self, index: int) -> tuple[int, int]:
        """First and one-past-last run id of chunk ``index``."""
        if index == 0:
            return 0, self._first
        start = self._first + (index - 1) * self.chunk_size
        return start, min(start + self.chunk_size, self.campaign.n_runs)

    def chunk_file(self, index: int) -> FsPath:
        return self.chunk_dir / f"chunk-{index:05d}.parquet"

    @classmethod
    def open(cls, out_dir: FsPath, campaign: Campaign, chunk_size: int | None = None,
             log: Callable[[str], None] | None = None, *, threads: int = 1,
             workers: int = 1) -> CampaignStore:
        """Create the directory and manifest, or check that they hold this campaign.

        ``threads``, ``workers``: the engine's parallelism, for :func:`auto_chunk_size`
        (used only when the directory is created without a ``chunk_size``). An OSError
        while writing becomes one :class:`~usvgnc.errors.OutputError` line naming the
        directory.
        """
        out_dir = FsPath(out_dir)
        if out_dir.exists() and not out_dir.is_dir():
            raise ConfigError(f"{out_dir}: --out is not a directory")
        with _writing(out_dir):
            return cls._open(out_dir, campaign, chunk_size, log, threads, workers)

    @classmethod
    def _open(cls, out_dir, campaign, chunk_size, log, threads, workers) -> CampaignStore:
        digest = campaign.digest()
        primary = out_dir / cls.MANIFEST
        copy = out_dir / "chunks" / cls.MANIFEST_COPY
        manifest, why = _read_sealed(primary)
        backup, why_copy = _read_sealed(copy)
        notes = []
        if manifest is not None and backup != manifest:
            notes.append(f"chunks/{cls.MANIFEST_COPY}: "
                         f"{'out of date' if backup else why_copy}; rewritten")
        elif manifest is None and backup is not None:
            manifest = backup
            notes.append(f"{cls.MANIFEST}: {why}; restored from chunks/{cls.MANIFEST_COPY}")
        elif manifest is None and (why, why_copy) != ("missing", "missing"):
            return cls._adopt(out_dir, campaign, digest, chunk_size, threads, workers,
                              f"{cls.MANIFEST} ({why}) and its copy ({why_copy}) are "
                              "damaged")
        if manifest is None:
            if (out_dir / cls.RUNS).exists() or (out_dir / "chunks").exists():
                raise ConfigError(f"{out_dir}: holds results without a campaign manifest; "
                                  "use another --out")
            store = cls._new(out_dir, campaign, digest, chunk_size, threads, workers)
            store.write_manifest()
            return store
        try:
            old_digest, old_size = manifest["campaign_hash"], int(manifest["chunk_size"])
            old_first = int(manifest.get("first_chunk_size", old_size))
            old_version = manifest.get("usvgnc_version")
            if old_size < 1 or old_first < 1:
                raise ValueError("chunk sizes must be >= 1")
        except (ValueError, KeyError, TypeError) as exc:
            raise ConfigError(f"{primary}: not a campaign manifest ({exc}); use another "
                              "--out") from None
        if old_digest != digest:
            raise ConfigError(
                f"{out_dir}: holds a different campaign (from "
                f"{manifest.get('campaign', '?')}); use another --out or remove it")
        if old_version != usvgnc.__version__:
            raise ConfigError(f"{out_dir}: campaign started with usvgnc {old_version}, "
                              f"this is {usvgnc.__version__}; use another --out")
        if chunk_size is not None and chunk_size != old_size and log is not None:
            log(f"{out_dir} was started with --chunk-size {old_size}; keeping it")
        store = cls(out_dir, campaign, digest, old_size, old_first, _entries(manifest),
                    notes)
        store.chunk_dir.mkdir(exist_ok=True)
        if notes:  # put the intact manifest back in both places
            store.write_manifest()
        return store

    @classmethod
    def _new(cls, out_dir, campaign, digest, chunk_size, threads, workers) -> CampaignStore:
        if chunk_size is not None:
            store = cls(out_dir, campaign, digest, chunk_size)
        else:
            store = cls(out_dir, campaign, digest,
                        auto_chunk_size(campaign, threads, workers), FIRST_CHUNK_RUNS)
        out_dir.mkdir(parents=True, exist_ok=True)
        return store

    @classmethod
    def _adopt(cls, out_dir, campaign, digest, chunk_size, threads, workers,
               why: str) -> CampaignStore:
        """Both manifests damaged: start over if the chunks' own metadata show that the
        directory holds this campaign (and no other); refuse it otherwise."""
        chunk_dir = out_dir / "chunks"
        files = sorted(chunk_dir.glob("chunk-*.parquet")) if chunk_dir.is_dir() else []
        hashes = {h for h in map(_chunk_campaign_hash, files) if h is not None}
        if hashes != {digest}:
            found = ("chunks of another campaign" if hashes
                     else "no readable chunk names this campaign")
            raise ConfigError(f"{out_dir}: {why}, and {found}; use another --out or "
                              "remove it")
        for file in files:  # untrusted, perhaps of another layout: recomputed
            file.unlink()
        store = cls._new(out_dir, campaign, digest, chunk_size, threads, workers)
        store.notes.append(f"{why}: no chunk can be verified; {len(files)} chunk files "
                           "discarded")
        store.write_manifest()
        return store

    def manifest(self) -> dict:
        """The manifest's content (without its own checksum)."""
        c = self.campaign
        return {
            "format": CAMPAIGN_FORMAT,
            "campaign": str(c.file),
            "base": str(c.base_file),
            "campaign_hash": self.digest,
            "n_runs": c.n_runs,
            "chunk_size": self.chunk_size,
            "first_chunk_size": self._first,
            "n_chunks": self.n_chunks,
            "keys": list(c.keys),
            "usvgnc_version": usvgnc.__version__,
            "chunks": {str(i): self.entries[i] for i in sorted(self.entries)},
        }

    def write_manifest(self) -> None:
        """Write the manifest, then its copy (each atomically, with its own checksum).

        A new directory gets its ``chunks`` folder only after its manifest: a directory
        with a ``chunks`` folder and no manifest holds results that are not ours.
        """
        data = _sealed(self.manifest())
        primary, copy = self.manifest_files
        _write_atomic(primary, data)
        self.chunk_dir.mkdir(exist_ok=True)
        _write_atomic(copy, data)

    def _metadata(self, index: int) -> dict[bytes, bytes]:
        start, stop = self.bounds(index)
        return {b"usvgnc.campaign_hash": self.digest.encode(),
                b"usvgnc.chunk": str(index).encode(),
                b"usvgnc.runs": f"{start}-{stop}".encode()}

    def _check(self, index: int) -> tuple[bytes | None, str]:
        """The verified bytes of chunk ``index``, or None and why it cannot be trusted."""
        file = self.chunk_file(index)
        entry = self.entries.get(index)
        try:
            data = file.read_bytes()
        except FileNotFoundError:
            return None, "not computed yet" if entry is None else "file missing"
        except OSError as exc:
            return None, f"unreadable ({exc.strerror or exc})"
        if entry is None:
            return None, "no manifest entry"
        if len(data) < entry["bytes"]:
            return None, "truncated"
        if len(data) != entry["bytes"] or hashlib.sha256(data).hexdigest() != entry["sha256"]:
            return None, "checksum mismatch"
        try:  # our own bytes: checked against the layout, not against damage
            meta = pq.read_metadata(pa.BufferReader(data))
            stored = meta.metadata or {}
            start, stop = self.bounds(index)
            ours = meta.num_rows == stop - start and all(
                stored.get(k) == v for k, v in self._metadata(index).items())
        except Exception:  # not a parquet file after all
            ours = False
        if not ours:
            return None, "not this chunk of this campaign"
        return data, ""

    def is_done(self, index: int) -> bool:
        """Whether chunk ``index`` is on disk, verified (manifest checksum, metadata)."""
        return self._check(index)[0] is not None

    def verify(self) -> dict[int, str]:
        """Check every chunk; forget the entries that do not hold. Returns the chunks
        still to compute, in order, with why (``"not computed yet"``, ``"checksum
        mismatch"``...)."""
        todo = {}
        for i in range(self.n_chunks):
            data, why = self._check(i)
            if data is None:
                todo[i] = why
                self.entries.pop(i, None)
        for i in [i for i in self.entries if i >= self.n_chunks]:
            del self.entries[i]
        return todo

    def pending(self) -> list[int]:
        """Chunks still to compute, in order (see :meth:`verify`)."""
        return list(self.verify())

    def remove_stale_temporaries(self) -> int:
        """Remove the temporary files a killed process left (``.NAME.PID.tmp``); return
        how many. Call it holding :meth:`lock`: no other writer is then at work."""
        removed = 0
        for folder in (self.out_dir, self.chunk_dir):
            if not folder.is_dir():
                continue
            for file in folder.iterdir():
                if _TMP_RE.match(file.name) and file.is_file():
                    file.unlink(missing_ok=True)
                    removed += 1
        return removed

    def resume_line(self, todo: Mapping[int, str], stale: int = 0) -> str:
        """One line: chunks verified, chunks to compute and why."""
        n = self.n_chunks
        line = f"{self.out_dir}: {n - len(todo)} of {_plural(n, 'chunk')} verified"
        reasons: dict[str, list[int]] = {}
        for i, why in todo.items():
            reasons.setdefault(why, []).append(i)
        parts = []
        for why, chunks in reasons.items():
            part = f"{len(chunks)} {why}"
            if why != "not computed yet":
                shown = ", ".join(str(i) for i in chunks[:5])
                part += f" (chunk{'s' if len(chunks) > 1 else ''} {shown}"
                part += ", ...)" if len(chunks) > 5 else ")"
            parts.append(part)
        line += f"; {len(todo)} to compute" + (f": {', '.join(parts)}" if parts else "")
        extra = list(self.notes)
        if stale:
            extra.append(f"removed {_plural(stale, 'stale temporary file')}")
        return line + "".join(f"; {note}" for note in extra)

    def write_chunk(self, index: int, metrics: Mapping[str, Any]) -> FsPath:
        """Write the results of chunk ``index``, then the manifest entry with its SHA-256.

        ``metrics``: one column per metric (a sequence with a value per run, NaN or None
        where missing, which is stored as null).
        """
        start, stop = self.bounds(index)
        cols = self.campaign.sweep_columns(start, stop)
        for name, values in metrics.items():
            if len(values) != stop - start:
                raise CampaignRunError(f"chunk {index}: {len(values)} values of {name} for "
                                       f"{stop - start} runs")
            if name in cols:
                raise CampaignRunError(f"metric {name!r} clashes with a run column")
            cols[name] = _metric_column(values)
        table = pa.table(cols).replace_schema_metadata(self._metadata(index))
        data = _parquet_bytes(table)
        file = self.chunk_file(index)
        with _writing(self.out_dir):
            self.entries.pop(index, None)
            _write_atomic(file, data)
            self.entries[index] = {"sha256": hashlib.sha256(data).hexdigest(),
                                   "bytes": len(data)}
            self.write_manifest()
        return file

    def assemble(self) -> pa.Table:
        """All chunks as one table sorted by ``run_id`` (each verified against its checksum
        as it is read; each run once)."""
        tables = []
        for i in range(self.n_chunks):
            data, why = self._check(i)
            if data is None:
                raise CampaignRunError(f"{self.chunk_file(i)}: {why}; rerun to resume")
            tables.append(pq.read_table(pa.BufferReader(data)).replace_schema_metadata(None))
        try:
            table = pa.concat_tables(tables, promote_options="permissive")
        except pa.ArrowException as exc:
            raise CampaignRunError(f"{self.chunk_dir}: chunks do not agree ({exc})") from None
        table = table.sort_by("run_id")
        ids = table.column("run_id").to_numpy()
        if not np.array_equal(ids, np.arange(self.campaign.n_runs)):
            raise CampaignRunError(f"{self.chunk_dir}: run ids are not "
                                   f"0..{self.campaign.n_runs - 1} exactly once")
        return table.replace_schema_metadata({b"usvgnc.campaign_hash": self.digest.encode()})

    def discard(self) -> None:
        """Remove the manifests and folders of a directory that holds no chunk yet (best
        effort: called after an error, which is what gets reported)."""
        with contextlib.suppress(OSError):
            if any(self.chunk_dir.glob("chunk-*.parquet")):
                return
            for file in (*self.manifest_files, self.out_dir / ".lock"):
                file.unlink(missing_ok=True)
            self.remove_stale_temporaries()
            for folder in (self.chunk_dir, self.out_dir):
                folder.rmdir()

    def lock(self) -> contextlib.AbstractContextManager[None]:
        """Hold an exclusive lock on the directory (one driver per campaign directory)."""
        return _dir_lock(self.out_dir)


@contextlib.contextmanager
def _dir_lock(out_dir: FsPath) -> Iterator[None]:
    """An exclusive lock on ``out_dir/.lock`` (POSIX; no lock elsewhere)."""
    try:
        import fcntl
    except ImportError:  # not POSIX: no lock
        yield
        return
    with _writing(out_dir):
        fh = open(out_dir / ".lock", "w")
    with fh:
        try:
            fcntl.flock(fh, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except OSError:
            raise ConfigError(f"{out_dir}: in use by another campaign process") from None
        try:
            yield
        finally:
            fcntl.flock(fh, fcntl.LOCK_UN)


# ------------------------------------------------------------------------ running


def _span(bounds: tuple[int, int]) -> int:
    return bounds[1] - bounds[0]


@dataclass(frozen=True)
class CampaignResult:
    """What :func:`run_campaign` did and wrote."""

    out_dir: FsPath
    runs_file: FsPath
    summary_file: FsPath
    plots: tuple[FsPath, ...]
    n_runs: int
    n_chunks: int
    chunk_size: int
    computed: tuple[int, ...]
    """Indices of the chunks computed by this call (the others were on disk, verified)."""
    faulted: tuple[int, ...] = ()
    """Run ids of the runs that left physics (``fault_t_s`` set: their metrics are not to
    be trusted)."""


def run_campaign(
    campaign: Campaign,
    out_dir: str | FsPath,
    engine: str = "local",
    address: str | None = None,
    workers: int | None = None,
    chunk_size: int | None = None,
    progress: Callable[[int, int], None] | None = None,
    log: Callable[[str], None] | None = None,
) -> CampaignResult:
    """Run (or resume) a campaign into ``out_dir``; write runs.parquet and summary.md.

    Parameters
    ----------
    campaign : Campaign
        From :func:`load_campaign`.
    out_dir : path
        Output directory; an existing one must hold the same campaign (resume: every
        chunk on disk is verified against the manifest's checksum, the others computed).
    engine : {"local", "dask", "ray"}
        Where chunks run (see :mod:`usvgnc.experiments.engines`).
    address : str, optional
        Scheduler (dask) or cluster (ray) address; None starts a local one.
    workers : int, optional
        Worker processes of a local dask/ray cluster (default: the usable cores).
    chunk_size : int, optional
        Runs per chunk (default: :func:`auto_chunk_size` for the engine's parallelism,
        after a first chunk of :data:`FIRST_CHUNK_RUNS`); fixed when the directory is
        created.
    progress : callable, optional
        ``progress(done_runs, total_runs)``: at start (``done_runs`` counts the runs
        already on disk) and after each chunk.
    log : callable, optional
        Receives one-line notes (on resume: chunks verified, chunks to compute and why).

    Raises
    ------
    ConfigError
        Bad options, a directory of another campaign or in use: one line.
    OutputError
        A directory that cannot be written (read-only, full): one line naming it.
    CampaignRunError
        A started campaign could not finish; finished chunks are kept.
    """
    if chunk_size is not None and chunk_size < 1:
        raise ConfigError(f"--chunk-size: must be >= 1 (got {chunk_size})")
    if workers is not None and workers < 1:
        raise ConfigError(f"--workers: must be >= 1 (got {workers})")
    out_dir = FsPath(out_dir)
    if out_dir.exists() and not out_dir.is_dir():
        raise ConfigError(f"{out_dir}: --out is not a directory")
    eng = make_engine(engine, address, workers)  # fails early when an extra is missing
    created = not out_dir.exists()
    with _writing(out_dir):
        out_dir.mkdir(parents=True, exist_ok=True)
    store = None
    fresh = False
    computed: list[int] = []
    try:
        with _dir_lock(out_dir):
            fresh = not any(f.exists() for f in (out_dir / CampaignStore.MANIFEST,
                                                 out_dir / "chunks" /
                                                 CampaignStore.MANIFEST_COPY))
            store = CampaignStore.open(out_dir, campaign, chunk_size, log,
                                       threads=eng.threads_per_chunk,
                                       workers=eng.parallel_chunks)
            with _writing(out_dir):
                stale = store.remove_stale_temporaries()
            todo = store.verify()
            if not fresh and log is not None:
                log(store.resume_line(todo, stale))
            pending = list(todo)
            n_runs = campaign.n_runs
            done = n_runs - sum(_span(store.bounds(i)) for i in pending)
            if progress is not None:
                progress(done, n_runs)
            if pending:
                with eng:
                    link = getattr(eng, "dashboard_link", None)
                    if link and log is not None:
                        log(f"dask dashboard: {link}")
                    tasks = (campaign.task(i, *store.bounds(i)) for i in pending)
                    for index, metrics in eng.run(tasks):
                        store.write_chunk(index, metrics)
                        computed.append(index)
                        done += _span(store.bounds(index))
                        if progress is not None:
                            progress(done, n_runs)
            table = store.assemble()
            runs_file = out_dir / store.RUNS
            with _writing(out_dir):
                _write_atomic(runs_file, _parquet_bytes(table))
                summary_file, plots = write_summary(out_dir, campaign, table, store.digest)
    except (ConfigError, OutputError, CampaignRunError):
        if fresh and not computed:  # e.g. no scheduler at --address: leave nothing behind
            if store is not None:
                store.discard()
            if created:
                with contextlib.suppress(OSError):
                    (out_dir / ".lock").unlink(missing_ok=True)
                    out_dir.rmdir()
        raise
    return CampaignResult(out_dir, runs_file, summary_file, tuple(plots), campaign.n_runs,
                          store.n_chunks, store.chunk_size, tuple(computed),
                          _faulted_runs(table.to_pandas()))


def _faulted_runs(df: pd.DataFrame) -> tuple[int, ...]:
    """Run ids of the rows whose ``fault_t_s`` is set."""
    if "fault_t_s" not in df.columns:
        return ()
    return tuple(int(i) for i in df.loc[df["fault_t_s"].notna(), "run_id"])


# ------------------------------------------------------------------------ summary


def _fmt(x: Any) -> str:
    if x is None or (isinstance(x, float) and not math.isfinite(x)):
        return "-"
    if isinstance(x, float | np.floating):
        return f"{x:.4g}"
    return str(x)


def _unique(values: list) -> list:
    """Distinct values in first-seen order (values may be lists or tables)."""
    seen: dict[str, Any] = {}
    for v in values:
        seen.setdefault(_json(v), v)
    return list(seen.values())


def _plural(n: int, word: str) -> str:
    return f"{n} {word}{'' if n == 1 else 's'}"


def _md_table(header: list[str], rows: list[list[str]]) -> list[str]:
    def line(cells: list[str]) -> str:
        return "| " + " | ".join(c.replace("|", "\\|") for c in cells) + " |"

    return [line(header), "|" + "---|" * len(header)] + [line(r) for r in rows]


def _metric_frame(df: pd.DataFrame, campaign: Campaign) -> pd.DataFrame:
    """The numeric metric columns (booleans as 0/1)."""
    skip = {"run_id", "seed", *campaign.keys}
    cols = {}
    for name in df.columns:
        if name in skip:
            continue
        s = df[name]
        if pd.api.types.is_bool_dtype(s) or pd.api.types.is_numeric_dtype(s):
            cols[name] = s.astype(float)
    return pd.DataFrame(cols, index=df.index)


def _headline(metrics: pd.DataFrame) -> list[str]:
    """Up to three metrics to plot: the usual ones first, those that vary first."""
    usable = [c for c in metrics.columns if metrics[c].notna().any()]
    ranked = [c for c in HEADLINE_METRICS if c in usable]
    ranked += [c for c in usable if c not in ranked]
    varying = [c for c in ranked if metrics[c].nunique() > 1]
    return (varying or ranked)[:3]


def _safe_name(key: str) -> str:
    return re.sub(r"[^A-Za-z0-9._-]", "_", key)


def _plot_against(df: pd.DataFrame, metrics: pd.DataFrame, key: str, names: list[str],
                  grid: bool) -> bytes:
    """Metrics against one swept key: every run, and mean ± std per grid value."""
    from matplotlib.figure import Figure

    fig = Figure(figsize=(4.2 * len(names), 3.4), layout="constrained")
    axes = fig.subplots(1, len(names), squeeze=False)[0]
    x = df[key]
    numeric = pd.api.types.is_numeric_dtype(x) and not pd.api.types.is_bool_dtype(x)
    if numeric:
        xs = x.astype(float)
        pos = np.array(sorted(xs.dropna().unique()), dtype=float)
        labels = None
    else:
        labels = list(dict.fromkeys(x.astype(str)))
        xs = x.astype(str).map({v: i for i, v in enumerate(labels)}).astype(float)
        pos = np.arange(len(labels), dtype=float)
    for ax, name in zip(axes, names, strict=True):
        y = metrics[name]
        ax.plot(xs, y, "o", ms=3, alpha=0.35, color="C0", label="runs")
        if grid:
            groups = y.groupby(xs)
            mean = groups.mean().reindex(pos).to_numpy()
            std = groups.std().reindex(pos).fillna(0.0).to_numpy()
            ax.errorbar(pos, mean, yerr=std, fmt="s-" if numeric else "s", color="C3", ms=4,
                        capsize=3, label="mean ± std")
            ax.legend(fontsize=7, loc="best")
        if labels is not None:
            ax.set_xticks(pos, labels, rotation=30, fontsize=7)
        ax.set_xlabel(key)
        ax.set_ylabel(name)
        ax.grid(True, lw=0.3)
    fig.suptitle(f"{', '.join(names)} against {key}", fontsize=9)
    buf = io.BytesIO()
    fig.savefig(buf, format="png", dpi=100)
    return buf.getvalue()


def _histograms(metrics: pd.DataFrame, names: list[str]) -> bytes:
    from matplotlib.figure import Figure

    fig = Figure(figsize=(4.2 * len(names), 3.4), layout="constrained")
    axes = fig.subplots(1, len(names), squeeze=False)[0]
    for ax, name in zip(axes, names, strict=True):
        ax.hist(metrics[name].dropna(), bins=20, color="C0")
        ax.set_xlabel(name)
        ax.set_ylabel("runs")
        ax.grid(True, lw=0.3)
    buf = io.BytesIO()
    fig.savefig(buf, format="png", dpi=100)
    return buf.getvalue()


def write_summary(out_dir: FsPath, campaign: Campaign, table: pa.Table,
                  digest: str | None = None) -> tuple[FsPath, list[FsPath]]:
    """Write ``summary.md`` (statistics) and its plots; return their paths.

    Statistics per metric over all runs (count of non-missing values, mean, sample
    standard deviation, min, max), then mean ± std per value of every grid key.
    """
    out_dir = FsPath(out_dir)
    df = table.to_pandas()
    metrics = _metric_frame(df, campaign)
    spec = campaign.spec
    lines = [f"# Campaign `{campaign.file.name}`", ""]
    if spec.description:
        lines += [spec.description.strip(), ""]
    n_grid = len(campaign.grid_points)
    n_rand = spec.random.n if spec.random else 1
    lines += [
        f"- base scenario: `{campaign.base_file.name}`",
        f"- runs: {campaign.n_runs} = {_plural(n_grid, 'grid point')} x "
        f"{_plural(n_rand, 'random sample')} x {_plural(spec.replicates, 'replicate')}",
        f"- campaign seed: {spec.seed}"
        + (f"; campaign hash `{digest[:16]}`" if digest else ""),
    ]
    for key in campaign.grid_keys:
        values = ", ".join(_json(v) if isinstance(v, list | dict) else _fmt(v)
                           for v in spec.grid[key])
        lines.append(f"- grid `{key}`: {values}")
    for key in campaign.random_keys:
        low, high = spec.random.ranges[key]
        lines.append(f"- random `{key}`: uniform in [{_fmt(low)}, {_fmt(high)}]")
    faulted = _faulted_runs(df)
    if faulted:
        shown = ", ".join(str(i) for i in faulted[:10]) + (", ..." if len(faulted) > 10 else "")
        lines.append(f"- **{_plural(len(faulted), 'run')} left physics** (a non-finite state "
                     "or a speed beyond its bound, `fault_t_s` in runs.parquet): their "
                     f"metrics are not to be trusted; run ids {shown}")
    lines += ["- all runs: [runs.parquet](runs.parquet)", "", "## All runs", "",
              "Missing values (e.g. a run that never converged) are left out of the "
              "statistics; `n` counts the others. `std` is the sample standard deviation.",
              ""]
    rows = []
    for name in metrics.columns:
        s = metrics[name]
        rows.append([f"`{name}`", str(int(s.notna().sum())), _fmt(s.mean()), _fmt(s.std()),
                     _fmt(s.min()), _fmt(s.max())])
    lines += _md_table(["metric", "n", "mean", "std", "min", "max"], rows)

    kinds = campaign.sweep_kinds()
    for key in campaign.grid_keys:
        levels = _unique(spec.grid[key])
        labels = [_json(v) if kinds[key] == "json" else v for v in levels]
        masks = [(df[key] == lab).to_numpy() for lab in labels]
        lines += ["", f"## By `{key}`", "", "Mean ± std over the runs of each value "
                  "(`[k/n]`: only k of the n runs have the metric).", ""]
        header = ["metric"] + [_json(v) if kinds[key] == "json" else _fmt(v)
                               for v in levels]
        rows = [["runs"] + [str(int(mk.sum())) for mk in masks]]
        for name in metrics.columns:
            row = [f"`{name}`"]
            for mk in masks:
                s = metrics[name][mk]
                valid = int(s.notna().sum())
                cell = f"{_fmt(s.mean())} ± {_fmt(s.std())}" if valid else "-"
                if 0 < valid < mk.sum():
                    cell += f" [{valid}/{int(mk.sum())}]"
                row.append(cell)
            rows.append(row)
        lines += _md_table(header, rows)

    plots: list[FsPath] = []
    names = _headline(metrics)
    figures: list[tuple[str, str, bytes]] = []
    if names:
        for key in campaign.keys[:MAX_PLOTS]:
            data = _plot_against(df, metrics, key, names, key in campaign.grid_keys)
            figures.append((f"plot-{_safe_name(key)}.png", f"against `{key}`", data))
        if not campaign.keys:
            figures.append(("plot-metrics.png", "distributions",
                            _histograms(metrics, names)))
    if figures:
        lines += ["", "## Plots", ""]
    for fname, what, data in figures:
        path = out_dir / fname
        _write_atomic(path, data)
        plots.append(path)
        lines += [f"{', '.join(f'`{n}`' for n in names)} {what}:", "",
                  f"![{what}]({fname})", ""]
    summary = out_dir / CampaignStore.SUMMARY
    _write_atomic(summary, ("\n".join(lines).rstrip() + "\n").encode())
    return summary, plots
