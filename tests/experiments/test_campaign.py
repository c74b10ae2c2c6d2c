"""Monte Carlo campaigns (SPEC 3.4): expansion, validation, outputs, resume, engines."""

import json
import os
import sys
import threading
from pathlib import Path

import numpy as np
import pandas as pd
import pyarrow.parquet as pq
import pytest
from typer.testing import CliRunner

from usvgnc.cli._common import COMPILE_NOTE
from usvgnc.cli.main import app
from usvgnc.errors import ConfigError
from usvgnc.experiments import batch
from usvgnc.experiments.campaign import CampaignStore, load_campaign, run_campaign

EXAMPLES = Path(__file__).resolve().parents[2] / "examples"

BASE = """
[path]
kind = "line"
points = [[0.0, 0.0], [300.0, 0.0]]

[initial]
x = 0.0
y = -15.0
psi_deg = 90.0

[simulation]
duration = 20.0
"""

# 2 x 2 grid points x 3 random samples x 2 replicates = 24 runs
CAMPAIGN = """
base = "base.toml"
seed = 7
replicates = 2

[grid]
"guidance.psi_a_deg" = [45, 90]
"guidance.k1" = [0.1, 0.3]

[random]
n = 3
"current.north" = [-0.2, 0.2]
"""
N_RUNS = 24


def invoke(*args):
    return CliRunner().invoke(app, ["campaign", *map(str, args)])


def write(tmp_path, campaign=CAMPAIGN, base=BASE, name="camp.toml") -> Path:
    (tmp_path / "base.toml").write_text(base)
    spec = tmp_path / name
    spec.write_text(campaign)
    return spec


def read_runs(out: Path) -> pd.DataFrame:
    return pd.read_parquet(out / "runs.parquet")


@pytest.fixture
def counting(monkeypatch):
    """Count batch runs (one per chunk); optionally fail as if interrupted."""
    calls = []
    state = {"fail_at": None}
    real = batch.accumulate_batch

    def accumulate_batch(built, *args, **kwargs):
        if state["fail_at"] is not None and len(calls) == state["fail_at"]:
            raise KeyboardInterrupt
        calls.append(len(built))
        return real(built, *args, **kwargs)

    monkeypatch.setattr(batch, "accumulate_batch", accumulate_batch)
    return calls, state


# ------------------------------------------------------------------ expansion


def test_expansion_counts_order_and_seeds(tmp_path):
    c = load_campaign(write(tmp_path))
    assert c.n_runs == N_RUNS
    assert c.keys == ("guidance.psi_a_deg", "guidance.k1", "current.north")
    runs = c.run_table()
    assert list(runs.columns) == ["run_id", "seed", *c.keys]
    assert runs["run_id"].tolist() == list(range(N_RUNS))
    # Full factorial: every grid point once per random sample and replicate.
    counts = runs.groupby(["guidance.psi_a_deg", "guidance.k1"]).size()
    assert counts.to_dict() == {(45, 0.1): 6, (45, 0.3): 6, (90, 0.1): 6, (90, 0.3): 6}
    # Order: run_id = (g * n + m) * replicates + r; replicates share their values.
    assert runs.loc[0, ["guidance.psi_a_deg", "guidance.k1"]].tolist() == [45, 0.1]
    assert runs.loc[6, ["guidance.psi_a_deg", "guidance.k1"]].tolist() == [45, 0.3]
    north = runs["current.north"].to_numpy()
    assert np.all((north >= -0.2) & (north <= 0.2))
    assert np.unique(north).size == 3
    assert np.array_equal(north[0::2], north[1::2])
    assert np.array_equal(north[:6], north[6:12])  # same samples at every grid point
    # Seeds: one per run, all distinct, fit a signed 64-bit column, set into the scenario.
    seeds = runs["seed"].to_numpy()
    assert seeds.dtype == np.int64 and np.unique(seeds).size == N_RUNS and seeds.min() >= 0
    assert c.scenario_data(5)["simulation"]["seed"] == seeds[5]
    assert c.scenario_data(5)["guidance"]["k1"] == 0.1
    assert "seed" not in c.base["simulation"]  # the base mapping is never modified


def test_seeds_are_deterministic_and_independent(tmp_path):
    a = load_campaign(write(tmp_path))
    b = load_campaign(write(tmp_path))
    assert np.array_equal(a.seeds, b.seeds) and np.array_equal(a.samples, b.samples)
    # The documented recipe: SeedSequence(seed) spawns child 0 for the random samples
    # and child 1 + run_id for each run (63 bits of its first 64-bit word).
    children = np.random.SeedSequence(7).spawn(N_RUNS + 1)
    assert a.seeds.tolist() == [int(c.generate_state(1, np.uint64)[0] >> np.uint64(1))
                                for c in children[1:]]
    u = np.random.default_rng(children[0]).uniform([-0.2], [0.2], (3, 1))
    assert np.array_equal(a.samples, u)
    assert a.digest() == b.digest()
    other = load_campaign(write(tmp_path, CAMPAIGN.replace("seed = 7", "seed = 8")))
    assert not np.isin(other.seeds, a.seeds).any()
    assert not np.array_equal(other.samples, a.samples)
    assert other.digest() != a.digest()
    # Child 0 of the SeedSequence draws the samples: changing the grid leaves them alone.
    regrid = load_campaign(write(tmp_path, CAMPAIGN.replace("[0.1, 0.3]", "[0.1, 0.2, 0.3]")))
    assert regrid.n_runs == 36
    assert np.array_equal(regrid.samples, a.samples)
    # Seeds look like independent draws: bits balanced, no correlation with the run id.
    bits = np.unpackbits(a.seeds.view(np.uint8)).mean()
    assert 0.4 < bits < 0.6


def test_nested_tables_are_dotted_keys(tmp_path):
    quoted = '"guidance.psi_a_deg" = [45, 90]\n"guidance.k1" = [0.1, 0.3]'
    bare = CAMPAIGN.replace(quoted, "guidance.psi_a_deg = [45, 90]\nguidance.k1 = [0.1, 0.3]")
    table = CAMPAIGN.replace("[grid]\n" + quoted,
                             "[grid.guidance]\npsi_a_deg = [45, 90]\nk1 = [0.1, 0.3]")
    a = load_campaign(write(tmp_path))
    for text in (bare, table):
        assert text != CAMPAIGN
        b = load_campaign(write(tmp_path, text))
        assert b.keys == a.keys
        assert a.digest() == b.digest()


def test_no_grid_no_random_replicates_only(tmp_path):
    c = load_campaign(write(tmp_path, 'base = "base.toml"\nreplicates = 5\n'))
    assert c.n_runs == 5 and c.keys == ()
    assert np.unique(c.seeds).size == 5


def test_example_campaign(tmp_path):
    c = load_campaign(EXAMPLES / "campaign_gains.toml")
    assert c.n_runs == 3 * 3 * 4
    assert c.keys == ("guidance.psi_a_deg", "guidance.k1", "current.north", "current.east")
    res = invoke(EXAMPLES / "campaign_gains.toml", "--out", tmp_path / "out")
    assert res.exit_code == 0, res.output
    runs = read_runs(tmp_path / "out")
    assert len(runs) == c.n_runs
    assert runs["rms_y1_after_convergence_m"].notna().all()


# ------------------------------------------------------------------ bad input


BAD = [
    ("replicate = 2\n", "camp.toml: replicate: unknown key"),
    ("replicates = 0\n", "camp.toml: replicates: Input should be greater than or equal"),
    ("[grid]\n\"guidance.kk1\" = [0.1]\n", "camp.toml: guidance.kk1: unknown key"),
    ("[grid]\n\"guidanse.k1\" = [0.1]\n", "camp.toml: guidanse: unknown key"),
    ("[grid]\n\"guidance.k1\" = [0.1, -1.0]\n", "camp.toml: guidance.k1: Input should be"),
    ("[grid]\n\"guidance.k1\" = 0.2\n", "camp.toml: grid.guidance.k1: needs a non-empty list"),
    ("[grid]\n\"guidance.k1\" = []\n", "camp.toml: grid.guidance.k1: needs a non-empty list"),
    ("[grid]\n\"simulation.seed\" = [1, 2]\n", "camp.toml: grid.simulation.seed: set by the"),
    ("[grid]\n\"guidance..k1\" = [1]\n", "camp.toml: grid.guidance..k1: not a dotted"),
    ("[grid]\n\"path.points.x\" = [1]\n", "camp.toml: 'path.points' is not a table"),
    ("[random]\nn = 2\n\"current.north\" = [0.2, -0.2]\n",
     "camp.toml: random.current.north: needs [low, high] with low <= high"),
    ("[random]\nn = 2\n\"current.north\" = [0.2]\n",
     "camp.toml: random.current.north: needs [low, high], two numbers"),
    ("[random]\n\"current.north\" = [-0.2, 0.2]\n", "camp.toml: random.n: missing required"),
    ("[random]\nn = 3\n", "camp.toml: random: needs at least one key"),
    ("[random]\nn = 2\n\"current.north\" = [-5.0, 5.0]\n",
     "camp.toml: current.north: Input should be"),
    ("[grid]\n\"current.north\" = [0.1]\n[random]\nn = 2\n\"current.north\" = [-0.2, 0.2]\n",
     "camp.toml: random.current.north: also in [grid]"),
    ("[grid]\n\"speed.u_min\" = [0.6, 1.2]\n", "camp.toml: speed: u_min (1.2)"),
    ("[grid]\n\"path.kind\" = [\"bell\"]\n", "camp.toml: path.points: unknown key"),
    ("[grid]\n\"path.points\" = [[[0.0, 0.0], [0.0, 0.0]]]\n", "camp.toml: path:"),
]


@pytest.mark.parametrize(("body", "expected"), BAD, ids=[e for _, e in BAD])
def test_bad_campaign_files_exit_2_with_one_line(tmp_path, body, expected):
    spec = write(tmp_path, 'base = "base.toml"\n' + body)
    res = invoke(spec, "--out", tmp_path / "out")
    assert res.exit_code == 2, res.output
    lines = res.stderr.strip().splitlines()
    assert len(lines) == 1, res.stderr
    assert lines[0].startswith("error: ") and str(spec) in lines[0]
    assert expected in lines[0]
    assert not (tmp_path / "out").exists()


@pytest.mark.parametrize(("campaign", "base", "expected"), [
    ('base = "nope.toml"\n', BASE, "camp.toml: base: scenario file not found"),
    ('base = "."\n', BASE, "is a directory, not a scenario file"),
    ("base = 'base.toml'\n[grid\n", BASE, "camp.toml: invalid TOML"),
    ('base = "base.toml"\n', BASE + "[guidance]\nk9 = 1\n", "base.toml: guidance.k9: unknown"),
    ('base = "base.toml"\n', "[path]\nkind = 'line'\n", "base.toml: path.points: missing"),
    ('base = "base.toml"\n', BASE.replace('"line"', '"file"\nfile = "gone.csv"')
     .replace("points = [[0.0, 0.0], [300.0, 0.0]]", ""), "base.toml: path: "),
    ('base = "base.toml"\nseed = -1\n', BASE, "camp.toml: seed: Input should be greater"),
])
def test_bad_base_or_campaign_file(tmp_path, campaign, base, expected):
    spec = write(tmp_path, campaign, base)
    res = invoke(spec, "--out", tmp_path / "out")
    assert res.exit_code == 2, res.output
    lines = res.stderr.strip().splitlines()
    assert len(lines) == 1 and expected in lines[0], res.stderr


@pytest.mark.parametrize(("args", "expected"), [
    (["--engine", "spark"], "--engine: must be one of local, dask, ray (got 'spark')"),
    (["--address", "tcp://127.0.0.1:1"], "--address: needs --engine dask or ray"),
    (["--workers", "0", "--engine", "dask"], "--workers: must be >= 1 (got 0)"),
    (["--chunk-size", "0"], "--chunk-size: must be >= 1 (got 0)"),
])
def test_bad_options_exit_2(tmp_path, args, expected):
    res = invoke(write(tmp_path), "--out", tmp_path / "out", *args)
    assert res.exit_code == 2, res.output
    assert res.stderr.strip().splitlines() == [f"error: {expected}"]


def test_missing_out_and_missing_spec(tmp_path):
    res = CliRunner().invoke(app, ["campaign", str(write(tmp_path))])
    assert res.exit_code == 2
    assert res.stderr.strip().splitlines() == [
        "error: --out: missing required option (the output directory)"]
    res = invoke(tmp_path / "none.toml", "--out", tmp_path / "out")
    assert res.exit_code == 2
    assert res.stderr.strip().splitlines() == [f"error: {tmp_path / 'none.toml'}: campaign "
                                               "file not found"]


@pytest.mark.parametrize(("module", "engine", "message"), [
    ("ray", "ray", "engine 'ray' needs the [ray] extra: pip install 'usvgnc[ray]'"),
    ("distributed", "dask",
     "engine 'dask' needs the [cluster] extra: pip install 'usvgnc[cluster]'"),
])
def test_missing_engine_extra(tmp_path, monkeypatch, module, engine, message):
    monkeypatch.setitem(sys.modules, module, None)  # import fails as if not installed
    res = invoke(write(tmp_path), "--out", tmp_path / "out", "--engine", engine)
    assert res.exit_code == 2, res.output
    assert res.stderr.strip().splitlines() == [f"error: {message}"]
    assert not (tmp_path / "out").exists()


# ------------------------------------------------------------ outputs, determinism


def test_outputs_and_determinism(tmp_path):
    spec = write(tmp_path)
    outs = [tmp_path / "a", tmp_path / "b", tmp_path / "c"]
    for out, extra in zip(outs, ([], [], ["--chunk-size", "5"]), strict=True):
        res = invoke(spec, "--out", out, *extra)
        assert res.exit_code == 0, res.output
        assert f"Wrote {out / 'runs.parquet'} ({N_RUNS} runs" in res.stdout
    runs = read_runs(outs[0])
    assert list(runs.columns[:5]) == ["run_id", "seed", "guidance.psi_a_deg", "guidance.k1",
                                      "current.north"]
    for metric in ("max_abs_y1_m", "t_converged_s", "rms_y1_after_convergence_m",
                   "mean_surge_m_s", "distance_along_path_m", "legs_started"):
        assert metric in runs.columns
    assert runs["run_id"].tolist() == list(range(N_RUNS))
    assert runs["seed"].tolist() == load_campaign(spec).seeds.tolist()
    assert runs["max_abs_y1_m"].eq(15.0).all()
    # Same spec and seed: identical files, whatever the chunking.
    for out in outs[1:]:
        pd.testing.assert_frame_equal(read_runs(out), runs)
        assert pq.read_table(out / "runs.parquet").equals(pq.read_table(outs[0] / "runs.parquet"))
    assert len(list((outs[2] / "chunks").glob("chunk-*.parquet"))) == 5
    # Replicates of one point agree while navigation is ideal (seeds do not matter yet).
    assert np.allclose(runs["max_abs_y1_m"][0::2], runs["max_abs_y1_m"][1::2])
    summary = (outs[0] / "summary.md").read_text()
    assert "## All runs" in summary and "## By `guidance.psi_a_deg`" in summary
    assert "| `rms_y1_after_convergence_m` |" in summary
    links = [line.split("](")[1].rstrip(")") for line in summary.splitlines()
             if line.startswith("![")]
    assert "plot-guidance.psi_a_deg.png" in links and "plot-current.north.png" in links
    for link in links:
        assert (outs[0] / link).read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"


def test_replicates_only_summary_has_histograms(tmp_path):
    out = tmp_path / "out"
    res = invoke(write(tmp_path, 'base = "base.toml"\nreplicates = 3\n'), "--out", out)
    assert res.exit_code == 0, res.output
    assert len(read_runs(out)) == 3
    assert "![distributions](plot-metrics.png)" in (out / "summary.md").read_text()


# --------------------------------------------------------------------- resume


def _mtimes(out: Path) -> dict[str, int]:
    return {p.name: p.stat().st_mtime_ns for p in sorted((out / "chunks").glob("chunk-*"))}


def test_resume_after_interruption(tmp_path, counting):
    calls, state = counting
    spec = write(tmp_path)
    ref = tmp_path / "ref"
    assert invoke(spec, "--out", ref, "--chunk-size", "5").exit_code == 0
    assert calls == [5, 5, 5, 5, 4]

    calls.clear()
    state["fail_at"] = 2  # Ctrl-C while the third chunk runs
    out = tmp_path / "out"
    res = invoke(spec, "--out", out, "--chunk-size", "5")
    assert res.exit_code == 130
    # The note on the compilation of the first run, then the error in one line.
    assert [line for line in res.stderr.splitlines() if line] == [
        COMPILE_NOTE,
        f"error: interrupted; finished chunks are kept in {out / 'chunks'}: run the same "
        "command again to resume"]
    done = _mtimes(out)
    assert sorted(done) == ["chunk-00000.parquet", "chunk-00001.parquet"]
    assert not (out / "runs.parquet").exists()

    calls.clear()
    state["fail_at"] = None
    res = invoke(spec, "--out", out, "--chunk-size", "5")
    assert res.exit_code == 0, res.output
    assert calls == [5, 5, 4]  # only the missing chunks ran
    assert "2 already done" in res.stdout
    after = _mtimes(out)
    assert {k: after[k] for k in done} == done  # untouched chunks were not rewritten
    runs = read_runs(out)
    assert runs["run_id"].is_unique and len(runs) == N_RUNS
    pd.testing.assert_frame_equal(runs, read_runs(ref))


def test_resume_after_lost_or_corrupt_chunk(tmp_path, counting):
    calls, _ = counting
    spec = write(tmp_path)
    out = tmp_path / "out"
    assert invoke(spec, "--out", out, "--chunk-size", "5").exit_code == 0
    ref = read_runs(out)
    before = _mtimes(out)
    (out / "chunks" / "chunk-00001.parquet").unlink()
    (out / "chunks" / "chunk-00003.parquet").write_bytes(b"not parquet")
    calls.clear()
    # A different --chunk-size on resume keeps the layout the directory was made with.
    res = invoke(spec, "--out", out, "--chunk-size", "7")
    assert res.exit_code == 0, res.output
    assert "was started with --chunk-size 5; keeping it" in res.stderr
    assert calls == [5, 5]
    after = _mtimes(out)
    for name in ("chunk-00000.parquet", "chunk-00002.parquet", "chunk-00004.parquet"):
        assert after[name] == before[name]
    pd.testing.assert_frame_equal(read_runs(out), ref)
    # Complete: a rerun computes nothing and rewrites the same result.
    calls.clear()
    assert invoke(spec, "--out", out).exit_code == 0
    assert calls == []
    pd.testing.assert_frame_equal(read_runs(out), ref)


# ------------------------------------------------------------------- progress


def test_first_chunk_is_one_run_and_progress_counts_runs(tmp_path, counting, monkeypatch):
    calls, _ = counting
    campaign = load_campaign(write(tmp_path))
    first_reported = threading.Event()
    seen = []

    def progress(done, total):
        seen.append((done, total))
        if done > 0:
            first_reported.set()

    # The second chunk waits (up to 10 s) for the first run to be reported: the report
    # comes while the rest of the campaign is still running, not after it.
    during = []
    counted = batch.accumulate_batch

    def accumulate_batch(built, *args, **kwargs):
        if calls:
            during.append(first_reported.wait(timeout=10.0))
        return counted(built, *args, **kwargs)

    monkeypatch.setattr(batch, "accumulate_batch", accumulate_batch)
    out = tmp_path / "out"
    result = run_campaign(campaign, out, progress=progress)
    # Default layout: the run that compiles the kernels alone, then the automatic size.
    assert calls == [1, N_RUNS - 1]
    assert (result.n_chunks, result.chunk_size) == (2, N_RUNS)
    assert during == [True]
    assert seen == [(0, N_RUNS), (1, N_RUNS), (N_RUNS, N_RUNS)]
    manifest = json.loads((out / "manifest.json").read_text())
    assert (manifest["first_chunk_size"], manifest["chunk_size"]) == (1, N_RUNS)
    # The layout is kept on resume: a lost second chunk is the 23 runs after the first.
    (out / "chunks" / "chunk-00001.parquet").unlink()
    calls.clear()
    seen.clear()
    run_campaign(campaign, out, progress=progress)
    assert calls == [N_RUNS - 1]
    assert seen == [(1, N_RUNS), (N_RUNS, N_RUNS)]


def test_explicit_chunk_size_applies_to_every_chunk(tmp_path, counting):
    calls, _ = counting
    campaign = load_campaign(write(tmp_path))
    seen = []
    run_campaign(campaign, tmp_path / "out", chunk_size=10, progress=lambda *a: seen.append(a))
    assert calls == [10, 10, 4]
    assert seen == [(0, N_RUNS), (10, N_RUNS), (20, N_RUNS), (N_RUNS, N_RUNS)]


def test_resume_of_a_directory_without_a_first_chunk_size(tmp_path, counting):
    calls, _ = counting
    campaign = load_campaign(write(tmp_path))
    out = tmp_path / "out"
    run_campaign(campaign, out, chunk_size=5)
    manifest = json.loads((out / "manifest.json").read_text())
    del manifest["first_chunk_size"]  # written before the key existed: all chunks alike
    (out / "manifest.json").write_text(json.dumps(manifest))
    (out / "chunks" / "chunk-00004.parquet").unlink()
    calls.clear()
    run_campaign(campaign, out)
    assert calls == [4]


def test_cli_says_the_first_run_compiles_only_when_there_is_work(tmp_path):
    spec = write(tmp_path, 'base = "base.toml"\nreplicates = 2\n')
    out = tmp_path / "out"
    res = invoke(spec, "--out", out)
    assert res.exit_code == 0, res.output
    assert res.stderr.count(COMPILE_NOTE) == 1
    res = invoke(spec, "--out", out)  # complete: nothing runs
    assert res.exit_code == 0, res.output
    assert COMPILE_NOTE not in res.stderr


def test_refuses_a_directory_of_another_campaign(tmp_path):
    spec = write(tmp_path, 'base = "base.toml"\nreplicates = 2\n')
    out = tmp_path / "out"
    assert invoke(spec, "--out", out).exit_code == 0
    other = write(tmp_path, 'base = "base.toml"\nreplicates = 3\n', name="other.toml")
    res = invoke(other, "--out", out)
    assert res.exit_code == 2
    assert res.stderr.strip().splitlines() == [
        f"error: {out}: holds a different campaign (from {spec}); use another --out or "
        "remove it"]
    # A changed base scenario is a different campaign too.
    write(tmp_path, 'base = "base.toml"\nreplicates = 2\n', BASE.replace("20.0", "21.0"))
    res = invoke(spec, "--out", out)
    assert res.exit_code == 2 and "holds a different campaign" in res.stderr
    # Results without a manifest are not ours to overwrite.
    stray = tmp_path / "stray"
    (stray / "chunks").mkdir(parents=True)
    res = invoke(spec, "--out", stray)
    assert res.exit_code == 2 and "without a campaign manifest" in res.stderr


def test_store_rejects_foreign_chunk_file(tmp_path):
    a = load_campaign(write(tmp_path))
    store = CampaignStore.open(tmp_path / "x", a, chunk_size=5)
    store.write_chunk(0, {"m": [1.0] * 5})
    assert store.is_done(0) and not store.is_done(1)
    with pytest.raises(Exception, match="5 runs"):
        store.write_chunk(1, {"m": [1.0] * 4})
    b = load_campaign(write(tmp_path, CAMPAIGN.replace("seed = 7", "seed = 9")))
    other = CampaignStore.open(tmp_path / "y", b, chunk_size=5)
    os.replace(store.chunk_file(0), other.chunk_file(0))
    assert not other.is_done(0)  # the chunk of another campaign is not taken as done
    with pytest.raises(ConfigError, match="holds a different campaign"):
        CampaignStore.open(tmp_path / "x", b)


# -------------------------------------------------------------------- engines


@pytest.fixture(params=[None, 0], ids=["scheduler-retries", "engine-resubmits"])
def dask_cluster(request):
    """A 2-worker cluster; with allowed-failures = 0 the scheduler gives up on a chunk at
    the first dead worker (KilledWorker) and the engine must resubmit it."""
    import dask

    distributed = pytest.importorskip("distributed")
    config = ({} if request.param is None
              else {"distributed.scheduler.allowed-failures": request.param})
    with dask.config.set(config), \
            distributed.LocalCluster(n_workers=2, threads_per_worker=1, processes=True,
                                     dashboard_address="127.0.0.1:0") as cluster, \
            distributed.Client(cluster) as client:
        yield cluster, client


def _kill_worker_on_first_chunk(marker: str) -> None:
    """Installed in every worker: the first chunk anywhere kills its worker process."""
    from usvgnc.experiments import batch as worker_batch

    real = worker_batch.accumulate_batch

    def accumulate_batch(built, *args, **kwargs):
        try:
            fd = os.open(marker, os.O_CREAT | os.O_EXCL | os.O_WRONLY)
        except FileExistsError:
            return real(built, *args, **kwargs)
        os.write(fd, str(os.getpid()).encode())
        os.close(fd)
        os._exit(1)

    worker_batch.accumulate_batch = accumulate_batch


@pytest.mark.slow
def test_dask_local_cluster_equals_local(tmp_path):
    spec = write(tmp_path)
    assert invoke(spec, "--out", tmp_path / "local", "--chunk-size", "4").exit_code == 0
    res = invoke(spec, "--out", tmp_path / "dask", "--engine", "dask", "--workers", "2",
                 "--chunk-size", "4")
    assert res.exit_code == 0, res.output
    pd.testing.assert_frame_equal(read_runs(tmp_path / "dask"), read_runs(tmp_path / "local"))


@pytest.mark.slow
def test_dask_killed_worker_loses_and_duplicates_nothing(tmp_path, dask_cluster, monkeypatch,
                                                         request):
    import cloudpickle
    import distributed

    cluster, client = dask_cluster
    spec = write(tmp_path)
    campaign = load_campaign(spec)
    ref = run_campaign(campaign, tmp_path / "local", chunk_size=3)
    marker = tmp_path / "killed"
    cloudpickle.register_pickle_by_value(sys.modules[__name__])
    try:
        client.run(_kill_worker_on_first_chunk, str(marker))
    finally:
        cloudpickle.unregister_pickle_by_value(sys.modules[__name__])
    pids = set(client.run(os.getpid).values())
    writes = []
    real_write = CampaignStore.write_chunk

    def write_chunk(self, index, metrics):
        writes.append(index)
        return real_write(self, index, metrics)

    monkeypatch.setattr(CampaignStore, "write_chunk", write_chunk)
    submits = []
    real_submit = distributed.Client.submit

    def submit(self, *args, **kwargs):
        submits.append(kwargs["key"])
        return real_submit(self, *args, **kwargs)

    monkeypatch.setattr(distributed.Client, "submit", submit)
    res = run_campaign(campaign, tmp_path / "dask", engine="dask",
                       address=cluster.scheduler_address, chunk_size=3)
    assert int(marker.read_text()) in pids  # a worker really died mid-campaign
    # Retried by the scheduler (same task), or resubmitted by the engine after
    # KilledWorker (the running chunk and those queued on the dead worker).
    assert {int(k.split("-")[2]) for k in submits} == set(range(ref.n_chunks))
    if request.node.callspec.id == "engine-resubmits":
        assert len(submits) > ref.n_chunks
    else:
        assert len(submits) == ref.n_chunks
    assert sorted(writes) == list(range(ref.n_chunks))  # each chunk written once
    assert sorted(res.computed) == list(range(ref.n_chunks))
    runs = read_runs(tmp_path / "dask")
    assert runs["run_id"].is_unique
    pd.testing.assert_frame_equal(runs, read_runs(tmp_path / "local"))


@pytest.mark.slow
def test_ray_engine_equals_local(tmp_path):
    pytest.importorskip("ray")
    spec = write(tmp_path, CAMPAIGN.replace("replicates = 2", "replicates = 1"))
    campaign = load_campaign(spec)
    run_campaign(campaign, tmp_path / "local", chunk_size=4)
    run_campaign(campaign, tmp_path / "ray", engine="ray", workers=2, chunk_size=4)
    pd.testing.assert_frame_equal(read_runs(tmp_path / "ray"), read_runs(tmp_path / "local"))


def test_a_run_that_left_physics_is_flagged_counted_and_named(tmp_path, monkeypatch):
    from usvgnc.metrics.basic import RunAccumulator

    real = batch.accumulate_batch
    t_fault = RunAccumulator._fields.index("t_fault")

    def accumulate_batch(built, *args, **kwargs):
        rows = real(built, *args, **kwargs)
        if len(built) > 3:  # the first chunk of the automatic size is one run
            rows[3, t_fault] = 5.0  # as the accumulator flags a NaN state at t = 5 s
        return rows

    monkeypatch.setattr(batch, "accumulate_batch", accumulate_batch)
    out = tmp_path / "out"
    res = invoke(write(tmp_path), "--out", out, "--chunk-size", "24")
    assert res.exit_code == 0, res.output
    runs = read_runs(out)
    flagged = runs.loc[runs["fault_t_s"].notna(), "run_id"].tolist()
    assert flagged == [3] and runs["fault_t_s"].notna().sum() == 1
    assert ("warning: 1 run left physics (first: run 3; fault_t_s in runs.parquet): their "
            "metrics are not to be trusted") in res.stderr
    assert "- **1 run left physics**" in (out / "summary.md").read_text()
