"""The compiled-kernel cache keyed on the package's sources (usvgnc._jit, issue 14 item 5).

numba checks a cached function against its own file only: an edit of a kernel inlined from
another file leaves the caller's cache stale. usvgnc caches its kernels in a folder named
by a hash of all its sources, so any edit gives a fresh folder.
"""

import os
import shutil
import subprocess
import sys
import textwrap
import time
from pathlib import Path

import numba
import pytest

import usvgnc._jit as jit

JIT_FILE = Path(jit.__file__)


def _copy_sources(dest: Path) -> Path:
    """The package's .py files (hashed or not) under ``dest``, as in the package."""
    for file in jit.PACKAGE_DIR.rglob("*.py"):
        if "__pycache__" in file.parts:
            continue
        target = dest / file.relative_to(jit.PACKAGE_DIR)
        target.parent.mkdir(parents=True, exist_ok=True)
        shutil.copyfile(file, target)
    return dest


def test_the_key_follows_the_content_of_the_sources(tmp_path):
    pkg = _copy_sources(tmp_path / "usvgnc")
    key = jit.cache_key(pkg)
    assert len(key) == 16 and int(key, 16) >= 0
    # The same sources elsewhere: the same key (CACHE_KEY, unless a source was edited
    # since the import).
    assert key == jit.cache_key(jit.PACKAGE_DIR)
    speed = pkg / "guidance" / "speed.py"
    original = speed.read_bytes()
    speed.write_bytes(original.replace(b"return p.u_bar", b"return 0.5 * p.u_bar", 1))
    assert speed.read_bytes() != original
    edited = jit.cache_key(pkg)
    assert edited != key  # an edit of an inlined callee: a new folder
    speed.write_bytes(original)
    os.utime(speed, (1.0, 1.0))  # the content counts, not the time stamp
    assert jit.cache_key(pkg) == key
    (pkg / "guidance" / "extra.py").write_text("X = 1\n")
    assert jit.cache_key(pkg) not in (key, edited)  # a new module counts too
    (pkg / "guidance" / "extra.py").unlink()
    (pkg / "guidance" / "speed.py").rename(pkg / "guidance" / "speed2.py")
    assert jit.cache_key(pkg) != key  # and where the source lies
    (pkg / "guidance" / "speed2.py").rename(pkg / "guidance" / "speed.py")
    # Not hashed: what no kernel can depend on, and compiled leftovers.
    (pkg / "cli" / "main.py").write_text("changed = True\n")
    (pkg / "api.py").write_text("changed = True\n")
    (pkg / "guidance" / "__pycache__").mkdir()
    (pkg / "guidance" / "__pycache__" / "stale.py").write_text("X = 2\n")
    assert jit.cache_key(pkg) == key


def test_the_key_covers_every_source_a_kernel_can_see():
    hashed = {f.relative_to(jit.PACKAGE_DIR).as_posix() for f in jit.source_files()}
    every = {f.relative_to(jit.PACKAGE_DIR).as_posix()
             for f in jit.PACKAGE_DIR.rglob("*.py") if "__pycache__" not in f.parts}
    left_out = every - hashed
    assert left_out and all(p.split("/")[0] in jit.UNHASHED for p in left_out)
    for must in ("_jit.py", "_rows.py", "sim/kernel.py", "guidance/speed.py",
                 "runtime/core.py", "experiments/batch.py", "__init__.py"):
        assert must in hashed
    # The entries left out hold no kernel (else their edits could go stale again).
    for rel in sorted(left_out):
        text = (jit.PACKAGE_DIR / rel).read_text(encoding="utf-8")
        assert "_jit" not in text and "njit" not in text and "@numba" not in text, rel


def test_hashing_the_sources_is_cheap():
    best = min(_timed(jit.cache_key) for _ in range(5))
    assert best < 0.25, best  # a few ms on an idle core; generous for a loaded CI


def _timed(fn) -> float:
    t0 = time.perf_counter()
    fn()
    return time.perf_counter() - t0


@pytest.mark.skipif(numba.config.DISABLE_JIT, reason="nothing is cached without the JIT")
def test_kernels_are_cached_in_the_keyed_folder_and_numba_config_is_left_alone():
    from usvgnc.experiments import batch
    from usvgnc.guidance.speed import adapted_speed
    from usvgnc.sim.kernel import record_ideal

    assert jit.CACHE_DIR is not None and jit.CACHE_DIR.name == f"usvgnc-{jit.CACHE_KEY}"
    assert jit.CACHE_DIR.is_dir()
    for disp in (adapted_speed, record_ideal, batch._run_rows):  # each kind of decorator
        assert Path(disp._cache._cache_path).parent == jit.CACHE_DIR, disp
    # Only usvgnc's kernels: numba's own setting is what numba read from the environment.
    assert numba.config.CACHE_DIR == os.environ.get("NUMBA_CACHE_DIR", "")


def test_the_cache_root():
    assert jit.cache_root("/somewhere/numba") == Path("/somewhere/numba")
    if sys.platform.startswith("linux"):
        assert jit.cache_root(None, {"XDG_CACHE_HOME": "/xdg"}) == Path("/xdg/usvgnc/numba")
        home = Path.home() / ".cache" / "usvgnc" / "numba"
        assert jit.cache_root(None, {}) == home
        assert jit.cache_root(None, {"XDG_CACHE_HOME": "relative"}) == home  # XDG: ignored


def test_old_cache_folders_are_pruned(tmp_path):
    now = time.time()
    ages_h = [0, 1.5, 3, 5, 30, 0.1]  # hours since last use
    folders = []
    for i, age in enumerate(ages_h):
        folder = tmp_path / f"usvgnc-{i:016x}"
        (folder / "sub").mkdir(parents=True)
        (folder / "sub" / "k.nbi").write_bytes(b"x")
        os.utime(folder, (now - age * 3600, now - age * 3600))
        folders.append(folder)
    strangers = [tmp_path / "usvgnc-notahexkey00000", tmp_path / "other"]
    for folder in strangers:
        folder.mkdir()
        os.utime(folder, (now - 1e6, now - 1e6))
    removed = jit.prune_caches(tmp_path, keep=3)
    # Kept: the 3 most recently used (0, 0.1, 1.5 h); removed: the rest, all over an hour.
    assert sorted(removed) == sorted(folders[i] for i in (2, 3, 4))
    assert all(folders[i].is_dir() for i in (0, 1, 5))
    assert all(f.is_dir() for f in strangers)
    # Beyond the newest, folders used within the hour stay (a process may still use them).
    young = tmp_path / f"usvgnc-{99:016x}"
    young.mkdir()
    os.utime(young, (now - 600, now - 600))
    assert jit.prune_caches(tmp_path, keep=1) == [folders[1]]
    assert young.is_dir() and folders[5].is_dir()
    assert jit.prune_caches(tmp_path / "none") == []


# A two-file package: caller.f inlines callee.g, as sim/kernel.py inlines guidance/speed.py.
CALLEE = """
import numba
from {pkg}._jit import kernel

@kernel
def g(x):
    return x + {inc}
"""
CALLER = """
import numba
from {pkg}._jit import standalone_kernel
from {pkg}.callee import g

@standalone_kernel
def f(x):
    return 2.0 * g(x)
"""
PLAIN_JIT = """
import numba

def kernel(fn):
    return numba.njit(cache=True, inline="always")(fn)

def standalone_kernel(fn):
    return numba.njit(cache=True)(fn)
"""


def _package(root: Path, name: str, jit_source: str, inc: float) -> None:
    pkg = root / name
    pkg.mkdir(exist_ok=True)
    (pkg / "__init__.py").write_text("")
    (pkg / "_jit.py").write_text(jit_source)
    (pkg / "callee.py").write_text(CALLEE.format(pkg=name, inc=inc))
    (pkg / "caller.py").write_text(CALLER.format(pkg=name))


def _run_both(root: Path, env: dict) -> dict[str, float]:
    code = textwrap.dedent("""
        import keyed.caller, plain.caller
        print(keyed.caller.f(1.0), plain.caller.f(1.0))
        """)
    out = subprocess.run([sys.executable, "-c", code], cwd=root, env=env, check=True,
                         capture_output=True, text=True, timeout=120).stdout.split()
    return {"keyed": float(out[0]), "plain": float(out[1])}


@pytest.mark.skipif(numba.config.DISABLE_JIT, reason="nothing is cached without the JIT")
def test_an_edited_inlined_callee_is_never_served_stale(tmp_path):
    """Both packages cache on disk; after an edit of the inlined callee, numba's own cache
    keeps the caller's old machine code (stale), the keyed one recompiles."""
    root = tmp_path / "src"
    root.mkdir()
    cache = tmp_path / "numba-cache"
    env = {**os.environ, "PYTHONPATH": str(root), "NUMBA_CACHE_DIR": str(cache)}
    env.pop("NUMBA_DISABLE_JIT", None)
    for inc in (1.0, 2.0):
        _package(root, "keyed", JIT_FILE.read_text(encoding="utf-8"), inc)
        _package(root, "plain", PLAIN_JIT, inc)
        got = _run_both(root, env)
        assert got["keyed"] == 2.0 * (1.0 + inc)
        if inc == 1.0:
            assert got["plain"] == 4.0
            first = sorted(p.name for p in cache.iterdir())
        else:
            assert got["plain"] == 4.0  # stale: what the keyed cache prevents
    # The keyed package's kernels went to a folder of their own per version of the sources,
    # inside the NUMBA_CACHE_DIR the user chose.
    keyed = sorted(p.name for p in cache.iterdir() if p.name.startswith("usvgnc-"))
    assert len(keyed) == 2 and set(first) < set(p.name for p in cache.iterdir())
