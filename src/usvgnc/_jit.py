"""The one compilation switch of the project, and where its compiled code is cached.

Every per-step equation (path query, guidance, speed policy, controllers, dynamics) is a
plain function on numbers decorated with :func:`kernel`. The single-vehicle simulator and
the batched simulator call the very same compiled functions, so there is one source of
truth for every equation. Set ``NUMBA_DISABLE_JIT=1`` to run them as plain Python (for
debugging or coverage).

The on-disk cache, keyed on the sources
---------------------------------------
numba invalidates a cached function when *its own* source file changes, not when a
kernel it inlines from another file does: after an edit of ``guidance/speed.py`` the
cached closed loop of ``sim/kernel.py`` would keep the old speed policy. So every kernel
of usvgnc is cached in a folder named by a hash of what the compiled code can depend on::

    CACHE_KEY = sha256(numba, llvmlite and numpy versions, Python version and machine,
                       then for every usvgnc/**/*.py in path order: path, size, bytes)[:16]
    CACHE_DIR = ROOT / "usvgnc-<CACHE_KEY>"

``ROOT`` is numba's own ``NUMBA_CACHE_DIR`` (``numba.config.CACHE_DIR``) when it is set, so
a chosen cache location is kept (usvgnc's kernels go to a subfolder of it); otherwise the
user cache folder: ``$XDG_CACHE_HOME/usvgnc/numba`` (default ``~/.cache/usvgnc/numba``),
``~/Library/Caches/usvgnc/numba`` on macOS, ``%LOCALAPPDATA%\\usvgnc\\numba`` on Windows.
When ``ROOT`` cannot be written, a folder of the system's temporary directory is used;
when none can, kernels are compiled without a cache (a :class:`RuntimeWarning` says so).

Any edit of any hashed source, or another numba/numpy/Python, so gives a new folder and a
full compilation (about a minute for the closed loop). The files of :data:`UNHASHED`
(``api.py``, ``cli/``, ``web/``) are left out of the hash: they hold no kernel, and the
layers (``tests/test_layers.py``) forbid every module that does to import them, so no
compiled code can depend on them (``tests/test_jit_cache.py`` checks that they hold none).
Hashing the ~100 files (1 MB) takes a few milliseconds at import. Each import marks its
folder as used (its modification time); beyond the :data:`KEEP_CACHES` most recently used
``usvgnc-*`` folders of ``ROOT``, those unused for :data:`PRUNE_AFTER_S` (an hour) are
removed (best effort: a folder that cannot be removed is left for the next time).

The folder is handed to numba only while the decorators below run (numba picks a
function's cache location when its dispatcher is made, at the decorator: ``enable_caching``
reads ``numba.config.CACHE_DIR``), then ``numba.config.CACHE_DIR`` is restored, so numba
code of the user's own in the same process keeps numba's defaults.

What to re-check on a numba upgrade (``pyproject.toml`` bounds numba from above)
------------------------------------------------------------------------------
- That the cache location is still read at decoration time (``Dispatcher.enable_caching``
  -> ``_CacheLocator.from_function`` reading ``config.CACHE_DIR``): ``pytest
  tests/test_jit_cache.py`` checks that a kernel's cache lies in :data:`CACHE_DIR`.
- ``borrowing_kernel``'s ``_nrt=False`` (a private option): still accepted, still bit-for-bit
  the result of the plain step (``tests/sim/test_loops_agree.py``), still faster
  (``usvgnc bench``).
- The intrinsics and type introspection of :mod:`usvgnc._rows` (``tests/test_rows.py``).
- ``usvgnc.api.RunSetup.needs_compile``, which asks the dispatcher's cache index (private).
- ``numba.extending.overload`` dispatch of :mod:`usvgnc._dispatch`.
Then run the whole suite, ``usvgnc bench`` against the figures of the README, and raise
the bound.
"""

from __future__ import annotations

import hashlib
import os
import platform
import re
import shutil
import sys
import tempfile
import time
import warnings
from pathlib import Path

import llvmlite
import numba
import numpy

__all__ = ["CACHE_DIR", "CACHE_KEY", "KEEP_CACHES", "PACKAGE_DIR", "PRUNE_AFTER_S", "UNHASHED",
           "borrowing_kernel", "cache_key", "cache_root", "kernel", "prune_caches",
           "source_files", "standalone_kernel"]

PACKAGE_DIR = Path(__file__).resolve().parent
"""The folder of the ``usvgnc`` package, whose sources key the cache."""

UNHASHED = ("api.py", "cli", "web")
"""Top-level entries of the package left out of the cache key: the layers above every
module that holds a kernel (see the module docstring)."""

KEEP_CACHES = 3
"""Cache folders (``usvgnc-<key>``) kept in the cache root, most recently used first."""

PRUNE_AFTER_S = 3600.0
"""An older folder is removed only once unused for this long (s): a process still running
on other sources (another checkout, an edit ago) may yet compile into it."""

_CACHE_NAME = re.compile(r"^usvgnc-[0-9a-f]{16}$")


def source_files(package_dir: Path = PACKAGE_DIR) -> list[Path]:
    """The ``*.py`` files that key the cache, sorted by their path in the package."""
    files = []
    for folder, subfolders, names in os.walk(package_dir):
        here = Path(folder)
        rel = here.relative_to(package_dir)
        subfolders[:] = [d for d in subfolders if d != "__pycache__"
                         and not (rel == Path() and d in UNHASHED)]
        for name in names:
            if name.endswith(".py") and not (rel == Path() and name in UNHASHED):
                files.append(((rel / name).as_posix(), here / name))
    return [file for _, file in sorted(files)]


def cache_key(package_dir: Path = PACKAGE_DIR) -> str:
    """16 hex digits of the SHA-256 of the tool versions and of :func:`source_files`."""
    digest = hashlib.sha256()
    for part in (numba.__version__, llvmlite.__version__, numpy.__version__,
                 platform.python_implementation(), "{}.{}".format(*sys.version_info[:2]),
                 platform.machine()):
        digest.update(part.encode() + b"\0")
    for file in source_files(package_dir):
        data = file.read_bytes()
        digest.update(f"{file.relative_to(package_dir).as_posix()}\0{len(data)}\0".encode())
        digest.update(data)
    return digest.hexdigest()[:16]


def _user_cache_home(environ) -> Path:
    if sys.platform == "win32":
        return Path(environ.get("LOCALAPPDATA") or Path.home() / "AppData" / "Local")
    if sys.platform == "darwin":
        return Path.home() / "Library" / "Caches"
    xdg = environ.get("XDG_CACHE_HOME", "")
    return Path(xdg) if os.path.isabs(xdg) else Path.home() / ".cache"


def cache_root(numba_cache_dir: str | None = None, environ=None) -> Path:
    """Where the ``usvgnc-<key>`` folders go: ``numba_cache_dir`` (numba's
    ``NUMBA_CACHE_DIR``) when set, else the user cache folder's ``usvgnc/numba``."""
    if numba_cache_dir:
        return Path(numba_cache_dir)
    environ = os.environ if environ is None else environ
    try:
        return _user_cache_home(environ) / "usvgnc" / "numba"
    except RuntimeError:  # no home directory to be found
        return Path(tempfile.gettempdir()) / f"usvgnc-numba-{_user_tag()}"


def _user_tag() -> str:
    getuid = getattr(os, "getuid", None)
    return str(getuid()) if getuid is not None else (os.environ.get("USERNAME") or "user")


def prune_caches(root: Path, keep: int = KEEP_CACHES,
                 min_age_s: float = PRUNE_AFTER_S) -> list[Path]:
    """Remove the ``usvgnc-<key>`` folders of ``root`` beyond the ``keep`` most recently
    used (modification time) that have not been used for ``min_age_s``; return those
    removed. Best effort: a folder that cannot be removed (not ours to delete) stays."""
    now = time.time()
    folders = []
    try:
        for p in Path(root).iterdir():
            if _CACHE_NAME.match(p.name) and p.is_dir():
                folders.append((p.stat().st_mtime, p.name, p))
    except OSError:  # root unreadable, or a folder removed meanwhile: prune next time
        return []
    folders.sort(reverse=True)
    removed = []
    for used, _, old in folders[keep:]:
        if now - used < min_age_s:
            continue
        shutil.rmtree(old, ignore_errors=True)
        if not old.exists():
            removed.append(old)
    return removed


def _writable_folder(folder: Path) -> None:
    """Create ``folder``, check that it takes files, mark it as used (raises OSError)."""
    folder.mkdir(parents=True, exist_ok=True)
    tempfile.TemporaryFile(dir=folder).close()
    os.utime(folder)


def _choose_cache_dir(key: str) -> Path | None:
    roots = [cache_root(numba.config.CACHE_DIR)]
    roots.append(Path(tempfile.gettempdir()) / f"usvgnc-numba-{_user_tag()}")
    problems = []
    for root in roots:
        folder = root / f"usvgnc-{key}"
        try:
            _writable_folder(folder)
        except OSError as exc:
            problems.append(f"{folder}: {exc.strerror or exc}")
            continue
        prune_caches(root)
        return folder
    warnings.warn("usvgnc: no writable folder for the compiled-kernel cache ("
                  + "; ".join(problems) + "); kernels are compiled at every start",
                  RuntimeWarning, stacklevel=3)
    return None


CACHE_KEY: str = cache_key()
"""The cache key of this installation (see the module docstring)."""

CACHE_DIR: Path | None = None if numba.config.DISABLE_JIT else _choose_cache_dir(CACHE_KEY)
"""The folder that holds usvgnc's compiled kernels; None when nothing is cached (JIT
disabled, or no writable folder)."""


def _njit(fn, **options):
    """``numba.njit(**options)(fn)``, cached in :data:`CACHE_DIR`."""
    if CACHE_DIR is None:
        return numba.njit(**options)(fn)
    saved = numba.config.CACHE_DIR
    numba.config.CACHE_DIR = str(CACHE_DIR)
    try:
        return numba.njit(cache=True, **options)(fn)
    finally:
        numba.config.CACHE_DIR = saved


def kernel(fn):
    """Compile ``fn`` in nopython mode with an on-disk cache (no fastmath: bit-exact IEEE).

    Kernels are inlined into their callers at numba-IR level: passing records that hold
    arrays (a path) across a call costs atomic reference-count updates, which dominate
    small functions; inlined, they cancel out.
    """
    return _njit(fn, nogil=True, inline="always")


def standalone_kernel(fn):
    """Compile ``fn`` on its own, called rather than inlined: driver loops (the batch
    calls one per thread, the GIL released) and large matrix code such as the EKF, whose
    inlining would multiply the compile time of every closed loop for no run-time gain."""
    return _njit(fn, nogil=True)


def borrowing_kernel(fn):
    """Like :func:`standalone_kernel`, compiled without numba's reference counting (NRT).

    For hot driver loops that only *borrow* arrays owned by their caller (paths, output
    buffers): every inlined call that passes a record holding arrays (a path has a dozen)
    costs atomic reference-count updates that numba's pruning pass cannot remove across
    branches. Measured on the ideal-navigation closed loop: 367 -> 133 ns per step, with
    bit-identical results. The rules, which the compiler does not check: allocate no
    array, and return no array or record that holds one (the caller would own a reference
    it was never given). Code that allocates (the EKF) stays under :func:`standalone_kernel`.
    """
    return _njit(fn, nogil=True, _nrt=False)
