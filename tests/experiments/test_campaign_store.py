"""Campaign store integrity (issue 14, item 4): checksums, damaged files, temporary files,
unwritable directories, and chunk sizes from the modelled cost of the runs."""

import errno
import json
import math
import os
import shutil
import time
from pathlib import Path

import numpy as np
import pyarrow.parquet as pq
import pytest
from typer.testing import CliRunner

from usvgnc.cli.main import app
from usvgnc.errors import ConfigError, OutputError
from usvgnc.experiments import batch
from usvgnc.experiments import campaign as cmod
from usvgnc.experiments.campaign import (
    CHUNKS_PER_WORKER,
    MAX_CHUNK_RUNS,
    MAX_LOST_S,
    STEP_COSTS,
    TARGET_CHUNK_S,
    CampaignStore,
    RunCost,
    auto_chunk_size,
    chunk_runs,
    load_campaign,
    run_campaign,
    run_cost,
)
from usvgnc.experiments.engines import ChunkTask, chunk_metrics, prepare_chunk
from usvgnc.sim.scenario import parse_scenario

BASE = """
[path]
kind = "line"
points = [[0.0, 0.0], [100.0, 0.0]]

[initial]
x = 0.0
y = -5.0
psi_deg = 90.0

[simulation]
duration = 4.0
"""
# 3 grid points x 2 replicates = 6 runs; chunks of 2 runs: 3 chunks
CAMPAIGN = """
base = "base.toml"
seed = 3
replicates = 2

[grid]
"guidance.k1" = [0.1, 0.2, 0.3]
"""
N_CHUNKS = 3


def _write(folder: Path, campaign: str = CAMPAIGN, base: str = BASE) -> Path:
    (folder / "base.toml").write_text(base)
    spec = folder / "camp.toml"
    spec.write_text(campaign)
    return spec


@pytest.fixture
def no_summary(monkeypatch):
    """summary.md without its plots (the plots take most of a small campaign's time and
    are tested in test_campaign.py)."""
    def write_summary(out_dir, campaign, table, digest=None):
        file = Path(out_dir) / CampaignStore.SUMMARY
        file.write_text(f"{table.num_rows} runs\n")
        return file, []

    monkeypatch.setattr(cmod, "write_summary", write_summary)


@pytest.fixture
def clean(tmp_path, no_summary):
    """A finished campaign: (campaign, its directory, the bytes of every file in it)."""
    camp = load_campaign(_write(tmp_path))
    out = tmp_path / "out"
    result = run_campaign(camp, out, chunk_size=2)
    assert result.n_chunks == N_CHUNKS and result.computed == (0, 1, 2)
    return camp, out, _snapshot(out)


def _snapshot(out: Path) -> dict[str, bytes]:
    return {p.relative_to(out).as_posix(): p.read_bytes()
            for p in sorted(out.rglob("*")) if p.is_file() and p.name != ".lock"}


def _resume(camp, out):
    lines = []
    result = run_campaign(camp, out, chunk_size=2, log=lines.append)
    return result, lines


def _flip(file: Path, position: int) -> None:
    data = bytearray(file.read_bytes())
    data[position] ^= 0xFF
    file.write_bytes(bytes(data))


def _positions(size: int, n: int) -> list[int]:
    return sorted({int(p) for p in np.linspace(0, size - 1, n)})


# ---------------------------------------------------------------- damaged chunks


def test_a_flipped_byte_anywhere_in_a_chunk_is_found_and_recomputed(clean):
    camp, out, ref = clean
    chunk = out / "chunks" / "chunk-00001.parquet"
    positions = _positions(chunk.stat().st_size, 20)
    assert len(positions) == 20
    for pos in positions:
        _flip(chunk, pos)
        result, lines = _resume(camp, out)
        assert result.computed == (1,), pos
        assert lines == [f"{out}: 2 of 3 chunks verified; 1 to compute: "
                         "1 checksum mismatch (chunk 1)"], pos
        # The directory is back to the clean run's, byte for byte (runs.parquet included).
        assert _snapshot(out) == ref, pos


@pytest.mark.parametrize("keep", [0, 1, 0.5])
def test_a_truncated_chunk_is_recomputed(clean, keep):
    camp, out, ref = clean
    chunk = out / "chunks" / "chunk-00002.parquet"
    data = chunk.read_bytes()
    chunk.write_bytes(data[:int(len(data) * keep)] if keep != 1 else data[:-1])
    result, lines = _resume(camp, out)
    assert result.computed == (2,)
    assert lines == [f"{out}: 2 of 3 chunks verified; 1 to compute: 1 truncated (chunk 2)"]
    assert _snapshot(out) == ref


def test_a_longer_chunk_or_another_valid_chunk_is_not_trusted(clean):
    camp, out, ref = clean
    chunks = out / "chunks"
    with open(chunks / "chunk-00000.parquet", "ab") as fh:
        fh.write(b"\0")
    # A well-formed chunk file, but not the one the manifest recorded (chunk 2's bytes).
    shutil.copyfile(chunks / "chunk-00002.parquet", chunks / "chunk-00001.parquet")
    result, lines = _resume(camp, out)
    assert result.computed == (0, 1)
    assert lines == [f"{out}: 1 of 3 chunks verified; 2 to compute: "
                     "2 checksum mismatch (chunks 0, 1)"]
    assert _snapshot(out) == ref


def test_a_missing_chunk_file_is_recomputed(clean):
    camp, out, ref = clean
    (out / "chunks" / "chunk-00000.parquet").unlink()
    result, lines = _resume(camp, out)
    assert result.computed == (0,)
    assert lines == [f"{out}: 2 of 3 chunks verified; 1 to compute: 1 file missing (chunk 0)"]
    assert _snapshot(out) == ref


def test_a_chunk_without_manifest_entry_is_recomputed(tmp_path, no_summary, monkeypatch):
    """Killed between a chunk's rename and its manifest entry: the chunk is not trusted."""
    camp = load_campaign(_write(tmp_path))
    ref_dir = tmp_path / "ref"
    run_campaign(camp, ref_dir, chunk_size=2)
    out = tmp_path / "out"
    real = CampaignStore.write_manifest
    calls = []

    def write_manifest(self):
        calls.append(sorted(self.entries))
        if len(calls) == 3:  # the entry of chunk 1 (after: creation, chunk 0)
            raise KeyboardInterrupt
        real(self)

    monkeypatch.setattr(CampaignStore, "write_manifest", write_manifest)
    with pytest.raises(KeyboardInterrupt):
        run_campaign(camp, out, chunk_size=2)
    monkeypatch.setattr(CampaignStore, "write_manifest", real)
    assert (out / "chunks" / "chunk-00001.parquet").exists()
    assert "1" not in json.loads((out / "manifest.json").read_text())["chunks"]
    result, lines = _resume(camp, out)
    assert result.computed == (1, 2)
    assert lines == [f"{out}: 1 of 3 chunks verified; 2 to compute: "
                     "1 no manifest entry (chunk 1), 1 not computed yet"]
    assert _snapshot(out) == _snapshot(ref_dir)


def test_is_done_never_raises_on_garbage(clean):
    camp, out, _ = clean
    store = CampaignStore.open(out, camp)
    chunk = store.chunk_file(1)
    for garbage in (b"", b"PAR1", b"PAR1" + bytes(range(256)) * 4 + b"PAR1",
                    b"\xff\xfe\x00 not utf-8 \x80", chunk.read_bytes()[::-1]):
        chunk.write_bytes(garbage)
        assert not store.is_done(1)
    chunk.unlink()
    chunk.mkdir()  # not even a file
    assert not store.is_done(1)
    assert store.verify() == {1: "unreadable (Is a directory)"}


# ------------------------------------------------------------------ the manifest


def test_a_flipped_byte_anywhere_in_the_manifest_restores_it_from_its_copy(clean):
    camp, out, ref = clean
    manifest = out / "manifest.json"
    for pos in _positions(manifest.stat().st_size, 30):
        _flip(manifest, pos)
        result, lines = _resume(camp, out)
        assert result.computed == (), pos
        assert len(lines) == 1 and lines[0].startswith(
            f"{out}: 3 of 3 chunks verified; 0 to compute; manifest.json: "), (pos, lines)
        assert lines[0].endswith("; restored from chunks/manifest-copy.json"), lines
        assert _snapshot(out) == ref, pos


def test_a_flipped_byte_in_the_copy_rewrites_the_copy(clean):
    camp, out, ref = clean
    copy = out / "chunks" / "manifest-copy.json"
    for pos in _positions(copy.stat().st_size, 10):
        _flip(copy, pos)
        result, lines = _resume(camp, out)
        assert result.computed == ()
        assert lines[0].startswith(f"{out}: 3 of 3 chunks verified; 0 to compute; "
                                   "chunks/manifest-copy.json: "), lines
        assert _snapshot(out) == ref, pos


@pytest.mark.parametrize("garbage", [
    b"", b"\x00\x01garbage{", b"[1, 2, 3]", b'{"campaign_hash": "x"}', b"[" * 100_000,
    "{\"chunks\": {}, \"é\": 1}".encode("latin-1"),
], ids=["empty", "binary", "list", "no-checksum", "deep", "latin-1"])
def test_a_garbage_manifest_is_restored_from_its_copy(clean, garbage):
    camp, out, ref = clean
    (out / "manifest.json").write_bytes(garbage)
    result, lines = _resume(camp, out)
    assert result.computed == ()
    assert "restored from chunks/manifest-copy.json" in lines[0]
    assert _snapshot(out) == ref


def test_an_edited_manifest_is_not_trusted(clean):
    """Valid JSON, edited by hand (here: another layout) without its checksum: the copy
    wins, so the chunks keep the layout they were written with."""
    camp, out, ref = clean
    doc = json.loads((out / "manifest.json").read_text())
    doc["chunk_size"] = 3
    (out / "manifest.json").write_text(json.dumps(doc))
    result, lines = _resume(camp, out)
    assert result.computed == ()
    assert "manifest.json: its checksum does not match its content" in lines[0]
    assert _snapshot(out) == ref


def test_both_manifests_damaged_recomputes_every_chunk(clean):
    camp, out, ref = clean
    _flip(out / "manifest.json", 10)
    (out / "chunks" / "manifest-copy.json").unlink()
    result, lines = _resume(camp, out)
    assert result.computed == (0, 1, 2)
    assert lines == [
        f"{out}: 0 of 3 chunks verified; 3 to compute: 3 not computed yet; manifest.json "
        "(not valid JSON) and its copy (missing) are damaged: no chunk can be verified; "
        "3 chunk files discarded"]
    assert _snapshot(out) == ref


def test_both_manifests_damaged_and_no_chunk_of_ours_is_refused(clean, tmp_path):
    camp, out, _ = clean
    for name in ("manifest.json", "chunks/manifest-copy.json"):
        (out / name).write_text("{}")
    other = load_campaign(_write(tmp_path, CAMPAIGN.replace("seed = 3", "seed = 4")))
    with pytest.raises(ConfigError) as err:
        run_campaign(other, out, chunk_size=2)
    assert str(err.value) == (
        f"{out}: manifest.json (no checksum of its own) and its copy (no checksum of its "
        "own) are damaged, and chunks of another campaign; use another --out or remove it")
    for chunk in (out / "chunks").glob("chunk-*"):
        chunk.write_bytes(b"junk")
    with pytest.raises(ConfigError, match="and no readable chunk names this campaign"):
        run_campaign(camp, out, chunk_size=2)
    assert (out / "chunks" / "chunk-00000.parquet").read_bytes() == b"junk"  # untouched


def test_a_manifest_of_another_campaign_is_still_refused(clean, tmp_path):
    _, out, ref = clean
    other = load_campaign(_write(tmp_path, CAMPAIGN.replace("seed = 3", "seed = 4")))
    with pytest.raises(ConfigError, match="holds a different campaign"):
        run_campaign(other, out, chunk_size=2)
    assert _snapshot(out) == ref


def test_manifest_records_each_chunk_checksum(clean):
    import hashlib

    ref = clean[2]
    doc = json.loads(ref["manifest.json"])
    assert ref["chunks/manifest-copy.json"] == ref["manifest.json"]
    assert sorted(doc["chunks"]) == ["0", "1", "2"]
    for i in range(N_CHUNKS):
        data = ref[f"chunks/chunk-{i:05d}.parquet"]
        assert doc["chunks"][str(i)] == {"sha256": hashlib.sha256(data).hexdigest(),
                                         "bytes": len(data)}
    seal = doc.pop("manifest_sha256")
    canonical = json.dumps(doc, sort_keys=True, separators=(",", ":")).encode()
    assert seal == hashlib.sha256(canonical).hexdigest()


# ------------------------------------------------------------- temporary files


def test_stale_temporary_files_are_removed_on_resume(clean):
    camp, out, ref = clean
    stale = [out / ".runs.parquet.4242.tmp", out / "chunks" / ".chunk-00001.parquet.77.tmp",
             out / ".manifest.json.1.tmp"]
    for file in stale:
        file.write_bytes(b"partial")
    keep = out / "notes.tmp"  # not one of ours
    keep.write_text("mine")
    result, lines = _resume(camp, out)
    assert result.computed == ()
    assert lines == [f"{out}: 3 of 3 chunks verified; 0 to compute; "
                     "removed 3 stale temporary files"]
    assert not any(f.exists() for f in stale)
    assert keep.read_text() == "mine"
    keep.unlink()
    assert _snapshot(out) == ref


def _temporaries(folder: Path) -> list[Path]:
    return [p for p in folder.rglob("*.tmp")]


@pytest.mark.parametrize("fault", [KeyboardInterrupt, OSError(errno.ENOSPC,
                                                              "No space left on device")],
                         ids=["interrupt", "disk-full"])
@pytest.mark.parametrize("nth", [1, 2, 4, 7])
def test_a_write_cut_short_leaves_no_temporary_file(tmp_path, no_summary, monkeypatch,
                                                    fault, nth):
    camp = load_campaign(_write(tmp_path))
    ref = tmp_path / "ref"
    run_campaign(camp, ref, chunk_size=2)
    real = cmod._write_all
    writes = []

    def write_all(fd, data):
        writes.append(len(data))
        if len(writes) == nth:  # half of it, then the fault
            os.write(fd, data[:len(data) // 2])
            raise fault
        real(fd, data)

    monkeypatch.setattr(cmod, "_write_all", write_all)
    out = tmp_path / "out"
    expected = KeyboardInterrupt if fault is KeyboardInterrupt else OutputError
    with pytest.raises(expected) as err:
        run_campaign(camp, out, chunk_size=2)
    if expected is OutputError:
        assert str(err.value).startswith(f"{out}: cannot write ")
        assert str(err.value).endswith(": No space left on device")
        assert ".tmp" not in str(err.value)
        assert "\n" not in str(err.value)
    assert _temporaries(tmp_path) == []
    monkeypatch.setattr(cmod, "_write_all", real)
    run_campaign(camp, out, chunk_size=2)  # resumes (or starts again) to the same result
    assert _snapshot(out) == _snapshot(ref)
    assert _temporaries(tmp_path) == []


# ------------------------------------------------------- unwritable directories


def _invoke(*args):
    return CliRunner().invoke(app, ["campaign", *map(str, args)])


def test_an_out_below_a_file_is_one_line_exit_2(tmp_path):
    spec = _write(tmp_path)
    (tmp_path / "file").write_text("x")
    out = tmp_path / "file" / "out"
    res = _invoke(spec, "--out", out, "--chunk-size", "2")
    assert res.exit_code == 2, res.output
    assert res.stderr.strip().splitlines() == [
        f"error: {out}: cannot write: Not a directory"]


def test_a_full_disk_is_one_line_exit_2_and_nothing_left(tmp_path, monkeypatch):
    def write_all(fd, data):
        raise OSError(errno.ENOSPC, "No space left on device")

    monkeypatch.setattr(cmod, "_write_all", write_all)
    out = tmp_path / "out"
    res = _invoke(_write(tmp_path), "--out", out, "--chunk-size", "2")
    assert res.exit_code == 2, res.output
    assert res.stderr.strip().splitlines() == [
        f"error: {out}: cannot write manifest.json: No space left on device"]
    assert not out.exists()  # a new directory that could take nothing is removed


@pytest.mark.skipif(os.name != "posix" or os.geteuid() == 0,
                    reason="needs POSIX permissions that apply (not root)")
def test_a_read_only_directory_is_one_line_exit_2(tmp_path):
    spec = _write(tmp_path)
    out = tmp_path / "out"
    assert _invoke(spec, "--out", out, "--chunk-size", "2").exit_code == 0
    (out / "chunks" / "chunk-00001.parquet").unlink()
    for folder in (out / "chunks", out):
        folder.chmod(0o555)
    try:
        res = _invoke(spec, "--out", out, "--chunk-size", "2")
    finally:
        for folder in (out, out / "chunks"):
            folder.chmod(0o755)
    assert res.exit_code == 2, res.output
    lines = res.stderr.strip().splitlines()
    assert lines[-1].startswith(f"error: {out}: cannot write") and "Permission denied" in \
        lines[-1], res.stderr


# ------------------------------------------------------------------ chunk size


def _scenario(mode: str, duration: float = 300.0, **nav):
    return parse_scenario({"path": {"kind": "line", "points": [[0.0, 0.0], [500.0, 0.0]]},
                           "navigation": {"mode": mode, **nav},
                           "simulation": {"duration": duration, "dt": 0.1}})


def test_run_cost_is_the_documented_model():
    ideal, ekf = STEP_COSTS["ideal"], STEP_COSTS["ekf"]
    # 300 s at dt 0.1: 3001 steps, guidance (10 Hz) every step
    assert run_cost(_scenario("ideal")) == RunCost(
        ideal.run_s, 3001 * (ideal.step_s + ideal.guidance_s))
    # EKF, default sensors: GPS 1 Hz (0.1 sample/step), compass and gyro 10 Hz (1 each)
    assert math.isclose(run_cost(_scenario("ekf")).kernel_s,
                        3001 * (ekf.step_s + ekf.guidance_s + 2.1 * ekf.sample_s))
    # No gyro, compass at 1 Hz: 0.2 samples per step; guidance at 1 Hz: every 10th step
    sc = parse_scenario({"path": {"kind": "line", "points": [[0.0, 0.0], [500.0, 0.0]]},
                         "guidance": {"rate_hz": 1.0},
                         "navigation": {"mode": "ekf", "gyro_rate_hz": 0.0,
                                        "compass_rate_hz": 1.0},
                         "simulation": {"duration": 300.0, "dt": 0.1}})
    assert math.isclose(run_cost(sc).kernel_s,
                        3001 * (ekf.step_s + 0.1 * ekf.guidance_s + 0.2 * ekf.sample_s))
    assert run_cost(sc).serial_s == ekf.run_s
    # Steps: the cost is linear in the duration, for the compiled part only.
    long, short = run_cost(_scenario("ekf", 600.0)), run_cost(_scenario("ekf", 300.0))
    assert long.serial_s == short.serial_s
    assert long.kernel_s / short.kernel_s == pytest.approx(6001 / 3001)


def test_chunk_sizes_of_ekf_and_ideal_campaigns_are_in_the_ratio_of_their_costs(tmp_path):
    sizes, costs = {}, {}
    for mode in ("ideal", "ekf"):
        folder = tmp_path / mode
        folder.mkdir()
        base = BASE.replace("duration = 4.0", "duration = 300.0") + \
            f'\n[navigation]\nmode = "{mode}"\n'
        camp = load_campaign(_write(folder, 'base = "base.toml"\nreplicates = 6000\n', base))
        costs[mode] = camp.run_cost.total_s
        assert camp.run_cost == run_cost(parse_scenario(camp.scenario_data(0)))
        sizes[mode] = auto_chunk_size(camp)  # one thread, one worker
        # As many runs as fit the target: one more would not.
        assert sizes[mode] * costs[mode] <= TARGET_CHUNK_S < (sizes[mode] + 1) * costs[mode]
    ratio = sizes["ideal"] / sizes["ekf"]
    assert ratio == pytest.approx(costs["ekf"] / costs["ideal"], rel=0.01)
    assert ratio > 2  # the EKF's runs cost more: fewer of them per chunk


def test_the_issue_campaign_is_no_longer_one_chunk(tmp_path):
    """2,000 EKF runs of about a minute of one core's work in all were one chunk: a kill
    lost all of it. Now chunks of at most about TARGET_CHUNK_S."""
    base = BASE.replace("duration = 4.0", "duration = 4800.0") + \
        '\n[navigation]\nmode = "ekf"\n'
    camp = load_campaign(_write(tmp_path, 'base = "base.toml"\nreplicates = 2000\n', base))
    assert 45.0 < camp.n_runs * camp.run_cost.total_s < 90.0  # the issue's minute of work
    size = auto_chunk_size(camp, threads=2)
    n_chunks = 1 + math.ceil((camp.n_runs - 1) / size)  # a first chunk of one run
    assert n_chunks >= 7
    assert size * camp.run_cost.wall_s(2) <= TARGET_CHUNK_S


@pytest.mark.parametrize("threads", [1, 2, 16])
@pytest.mark.parametrize("workers", [1, 3])
@pytest.mark.parametrize("kernel_s", [1e-5, 2e-3, 0.3, 4.0, 60.0])
def test_a_chunk_stays_within_the_bound(threads, workers, kernel_s):
    cost = RunCost(5e-4, kernel_s)
    n_runs = 1_000_000
    k = chunk_runs(cost, n_runs, threads, workers)
    assert 1 <= k <= MAX_CHUNK_RUNS
    # Chunk wall time, not counting on the pipelining: every serial part, then the runs
    # interleaved over the threads.
    wall = k * cost.serial_s + math.ceil(k / threads) * cost.kernel_s
    if cost.wall_s(threads) * threads <= TARGET_CHUNK_S:
        assert wall <= TARGET_CHUNK_S * 1.0 + cost.kernel_s  # the target, give or take a run
        assert wall <= MAX_LOST_S
        # ... and not much less, unless capped
        if k < MAX_CHUNK_RUNS:
            assert (k + 1) * cost.wall_s(threads) > TARGET_CHUNK_S
    else:  # a run longer than the target: one run per thread, never split
        assert k == threads
    assert TARGET_CHUNK_S * 2 == MAX_LOST_S  # two chunks at most are lost (pipeline)


def test_several_workers_get_several_chunks_each():
    cheap = RunCost(1e-4, 1e-4)
    assert chunk_runs(cheap, 100) == 100  # one worker: one chunk is best
    k = chunk_runs(cheap, 100, workers=4)
    assert math.ceil(100 / k) >= CHUNKS_PER_WORKER * 4
    assert chunk_runs(cheap, 5, workers=8) == 1
    assert chunk_runs(RunCost(0.0, 0.0), 10**7) == MAX_CHUNK_RUNS


def test_the_engine_parallelism_sizes_the_chunks(tmp_path, no_summary):
    base = BASE.replace("duration = 4.0", "duration = 300.0") + '\n[navigation]\nmode = "ekf"\n'
    camp = load_campaign(_write(tmp_path, 'base = "base.toml"\nreplicates = 4000\n', base))
    one, two = auto_chunk_size(camp, threads=1), auto_chunk_size(camp, threads=2)
    assert one < two <= 2 * one + 1
    store = CampaignStore.open(tmp_path / "out", camp, threads=2)
    assert (store.first_chunk_size, store.chunk_size) == (1, two)


def test_the_model_holds_against_the_measured_cost():
    """CPU time on one thread (robust to other load) of real chunks against the model.
    Above twice the model, a chunk sized for TARGET_CHUNK_S would exceed MAX_LOST_S; below
    a quarter, chunks are needlessly small. Either way: refit STEP_COSTS."""
    for mode, runs in (("ideal", 24), ("ekf", 12)):
        sc = _scenario(mode, duration=60.0)
        task = ChunkTask(index=0, start=0, base=sc.model_dump(mode="json"), keys=(),
                         values=((),) * runs, seeds=tuple(range(runs)), base_dir=None,
                         source="<test>")

        def one_core(task=task):  # run_chunk, on one thread
            built = prepare_chunk(task)
            chunk_metrics(task, built, batch.accumulate_batch(built, threads=1))

        one_core()  # compiled, warm
        best = math.inf
        for _ in range(2):
            t0 = time.process_time()
            one_core()
            best = min(best, time.process_time() - t0)
        modelled = runs * run_cost(sc).total_s
        assert modelled / 4 < best < modelled * MAX_LOST_S / TARGET_CHUNK_S, \
            (mode, best, modelled)


def test_chunk_files_hold_their_rows(clean):
    camp, out, _ = clean
    table = pq.read_table(out / "runs.parquet")
    assert table.column("run_id").to_pylist() == list(range(camp.n_runs))
