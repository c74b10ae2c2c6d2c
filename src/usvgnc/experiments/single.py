"""One simulated run written to a directory (``usvgnc simulate``, ``Run.save``), and the
all-or-nothing writing of every command's output directory (:func:`publish_dir`).

The files of a run: ``trajectory.csv`` (or ``trajectory.parquet``) and ``columns.json``
(unit and meaning of every column), ``metrics.json``, ``plot.png``, optionally
``track.geojson`` / ``track.gpx``, and the marker ``.usvgnc`` that says usvgnc wrote the
directory and lists its files.

``simulate`` and ``replay`` write a directory only when it is new, empty, or marked as
usvgnc's (``force`` overrides). Files of an earlier output that the new one does not
write again are removed (only those listed in the old marker: nothing else in the
directory is touched).

How an output is written (``simulate``, ``replay``, ``reproduce``, ``compare``): every
file is rendered in memory and every option checked first; the files then go into a
staging directory on the same file system, and only once all of them are there is
anything renamed into place, so the output directory ends up with all the new files or
none of them, whatever fails (no space, no permission, Ctrl-C):

- a new directory ``DIR`` is staged as the hidden sibling ``.DIR.tmp-<pid>-<hex>`` and
  renamed to ``DIR`` (one atomic rename);
- a directory holding nothing but an earlier usvgnc output (its marker lists every file
  in it) is replaced whole: the new one is staged as the same sibling and swapped in. On
  Linux that is one atomic exchange (``renameat2`` with ``RENAME_EXCHANGE``); elsewhere
  (or on a file system without it) two renames, ``DIR`` to ``.DIR.old-<pid>-<hex>`` then
  the staging directory to ``DIR``, between which ``DIR`` does not exist for the time of
  one rename (a crash exactly then leaves the old output whole under the ``.old`` name
  and the new one under the ``.tmp`` name); the old directory is then deleted. A process
  whose working directory was the old ``DIR`` is left in the deleted one;
- any other directory (empty, holding your files beside a run, or written with
  ``force``) keeps its identity: the new files are staged inside it
  (``DIR/.usvgnc-stage-<pid>-<hex>``), then renamed over their namesakes one by one, the
  marker last; if one of these renames fails the earlier ones are undone. Only a hard
  kill (SIGKILL, power loss) during those renames, microseconds per file, can leave some
  files new and some old.

Staging directories are removed on every exit path (errors, KeyboardInterrupt); those of
a killed process are removed by the next write to the same directory. Files are flushed
to disk (fsync) before they are renamed into place. SIGINT during the final renames is
held back until they are done, then raised. An :class:`OSError` while writing (EACCES,
ENOSPC, EROFS, ...) becomes an :class:`~usvgnc.errors.OutputError`: one line naming the
directory, nothing left behind. :func:`interrupt_guard` makes a command's Ctrl-C reliable
(a KeyboardInterrupt raised inside a finaliser is lost by Python; the guard remembers the
signal and nothing is renamed into place after it).
"""

from __future__ import annotations

import contextlib
import errno
import functools
import io
import json
import os
import re
import secrets
import shutil
import signal
import stat
import sys
import threading
from collections.abc import Callable, Iterator, Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path as FsPath
from pathlib import PurePosixPath

import matplotlib.pyplot as plt
import pandas as pd

import usvgnc
from usvgnc.errors import ConfigError, OutputError
from usvgnc.experiments.outputs import (
    FORMATS,
    TRACKS,
    columns_json,
    track_geojson,
    track_gpx,
    trajectory_csv,
    trajectory_frame,
    trajectory_parquet,
)
from usvgnc.metrics.basic import run_metrics
from usvgnc.paths.core import Path
from usvgnc.sim.scenario import Scenario
from usvgnc.sim.simulate import check_run, simulate
from usvgnc.viz.runplot import plot_run

__all__ = ["MARKER", "InterruptGuard", "OutputOptions", "check_out_dir", "interrupt_guard",
           "output_options", "publish_dir", "render_run_files", "run_interruptible",
           "run_to_dir", "write_files", "write_run_dir"]

MARKER = ".usvgnc"
"""Marker file of a directory written by usvgnc (JSON: version, command, files)."""

_STAGE = ".usvgnc-stage-"
"""Name prefix of a staging directory inside an output directory."""
_PROBE = ".usvgnc-probe-"
"""Name prefix of the empty directory :func:`check_out_dir` creates to test writing."""


@dataclass(frozen=True)
class OutputOptions:
    """Checked output options of a run (see :func:`output_options`)."""

    format: str = "csv"
    every: int = 1
    tracks: tuple[str, ...] = ()


def output_options(format: str = "csv", every: int = 1, track: str | Sequence[str] = (),
                   origin: tuple[float, float] | None = None,
                   source: str = "<scenario>") -> OutputOptions:
    """Check the output options of a run; raise :class:`ConfigError` (one line) if bad.

    Parameters
    ----------
    format : {"csv", "parquet"}
        Trajectory file format.
    every : int
        Keep every ``every``-th row of the trajectory file and track (1: all).
    track : str or sequence of str
        Track exports among ``"geojson"``, ``"gpx"``; each needs ``origin``.
    origin : (lat_deg, lon_deg), optional
        The scenario's geodetic origin.
    source : str
        The scenario's name in messages.
    """
    if format not in FORMATS:
        raise ConfigError(f"--format: must be csv or parquet (got {format!r})")
    if isinstance(every, bool) or not isinstance(every, int) or every < 1:
        raise ConfigError(f"--every: must be a whole number >= 1 (got {every!r})")
    tracks = (track,) if isinstance(track, str) else tuple(track)
    for t in tracks:
        if t not in TRACKS:
            raise ConfigError(f"--track: must be geojson or gpx (got {t!r})")
    if tracks and origin is None:
        raise ConfigError(f"{source}: --track {tracks[0]} needs a geodetic origin: add "
                          "[geo] origin = [lat, lon] (deg) to the scenario")
    return OutputOptions(format, every, tuple(dict.fromkeys(tracks)))


# ------------------------------------------------------------------ the output directory
def _existing_ancestor(out: FsPath) -> FsPath:
    """The nearest ancestor of ``out`` (itself excluded) that exists."""
    parent = FsPath(os.path.abspath(out)).parent
    while not os.path.lexists(parent) and parent != parent.parent:
        parent = parent.parent
    return parent


def _check_target(out: FsPath) -> None:
    """Refuse an ``out`` that can be no directory: a file, a dangling link, a path under a
    file."""
    if os.path.lexists(out) and not out.exists():
        raise ConfigError(f"{out}: --out is a symbolic link to nothing "
                          f"({os.readlink(out)}); remove it or choose another directory")
    if out.exists() and not out.is_dir():
        raise ConfigError(f"{out}: --out is a file, not a directory")
    if not out.exists():
        base = _existing_ancestor(out)
        if not base.is_dir():
            raise ConfigError(f"{out}: --out cannot be created: {base} is a file, not a "
                              "directory")


def _probe(out: FsPath) -> None:
    """Create and remove an empty directory where the output will be staged, so that a
    directory that cannot be written is refused before any work."""
    base = out if out.is_dir() else _existing_ancestor(out)
    probe = base / f"{_PROBE}{os.getpid()}-{secrets.token_hex(4)}"
    try:
        os.mkdir(probe)
        os.rmdir(probe)
    except OSError as exc:
        raise _output_error(out, exc) from None


def check_out_dir(out_dir: str | os.PathLike, force: bool = False, *,
                  foreign_ok: bool = False, probe: bool = False) -> FsPath:
    """Refuse an output directory that usvgnc may not or cannot write; return it as a path.

    Accepted: a path that does not exist (under a directory), an empty directory, a
    directory holding the :data:`MARKER` of an earlier output, or any directory with
    ``force`` (or ``foreign_ok``, for the commands that write into any directory).

    Parameters
    ----------
    out_dir : str or os.PathLike
        The output directory.
    force : bool
        Accept a non-empty directory that usvgnc did not write.
    foreign_ok : bool
        The same, without the message asking for ``--force``.
    probe : bool
        Also create and remove an empty directory where the output will go, so that a
        read-only or full file system is refused before the work rather than after it.

    Raises
    ------
    ConfigError
        A file, a dangling link, a path under a file, or a foreign non-empty directory.
    OutputError
        With ``probe``: the directory cannot be written.
    """
    out = FsPath(out_dir)
    _check_target(out)
    if out.is_dir() and not (force or foreign_ok) and not (out / MARKER).is_file() \
            and any(out.iterdir()):
        raise ConfigError(f"{out}: --out is a directory that usvgnc did not write and it is "
                          "not empty; choose another, or use --force (Python: force=True) "
                          "to write into it")
    if probe:
        _probe(out)
    return out


# ------------------------------------------------------------------ Ctrl-C
@dataclass
class InterruptGuard:
    """State of :func:`interrupt_guard`: whether SIGINT came, and what was written.

    Attributes
    ----------
    installed : bool
        The guard's handler is in place (only in the main thread).
    received : bool
        SIGINT was received under the guard.
    written : list of pathlib.Path
        The output directories renamed into place under the guard.
    """

    installed: bool = False
    received: bool = False
    written: list[FsPath] = field(default_factory=list)

    def check(self) -> None:
        """Raise :class:`KeyboardInterrupt` if SIGINT came but its exception was lost."""
        if self.received:
            raise KeyboardInterrupt

    def message(self, out: str | os.PathLike) -> str:
        """The one line of an interrupted command that writes ``out``."""
        if any(FsPath(w) == FsPath(os.path.abspath(out)) for w in self.written):
            return f"interrupted after {out} was written (it is complete)"
        return f"interrupted; nothing was written to {out}"


class _Sigint:
    """SIGINT bookkeeping shared by :func:`interrupt_guard` and the final renames."""

    guard: InterruptGuard | None = None
    holding = 0  # > 0 while renames into place run: a SIGINT then waits for their end
    held = False  # a SIGINT came while holding


def _on_sigint(signum, frame) -> None:
    if _Sigint.guard is not None:
        _Sigint.guard.received = True
    if _Sigint.holding:
        _Sigint.held = True
        return
    raise KeyboardInterrupt


@contextlib.contextmanager
def interrupt_guard() -> Iterator[InterruptGuard]:
    """Make Ctrl-C reliable for a command that writes an output (the command line).

    Python raises :class:`KeyboardInterrupt` wherever the main thread is when it handles
    the signal; raised inside a finaliser (``__del__``, a weakref callback: numba and
    matplotlib run many) it is printed as "ignored" and lost, and the command would run
    on and write its output. Under the guard the signal is also remembered:
    :func:`publish_dir` then renames nothing into place, and
    :meth:`InterruptGuard.check` raises it again. Outside the main thread (where no
    signal arrives) the guard does nothing.

    Yields
    ------
    InterruptGuard
    """
    guard = InterruptGuard()
    if threading.current_thread() is not threading.main_thread():
        yield guard
        return
    previous = signal.signal(signal.SIGINT, _on_sigint)
    outer, _Sigint.guard = _Sigint.guard, guard
    guard.installed = True
    try:
        yield guard
    finally:
        _Sigint.guard = outer
        signal.signal(signal.SIGINT, previous)


def run_interruptible(work: Callable[[], object], out: str | os.PathLike | None,
                      fail: Callable[..., object]) -> None:
    """Run a command's ``work`` under :func:`interrupt_guard`; on Ctrl-C call
    ``fail(line, code=130)`` with the one line of :meth:`InterruptGuard.message`.

    Any exception after a SIGINT counts as the interrupt: it is its consequence (a module
    import cut half-way, an exit code chosen on a half-done step). ``fail`` is expected to
    end the command (the command line's one-line failure).
    """
    try:
        with interrupt_guard() as guard:
            try:
                work()
                guard.check()
            except KeyboardInterrupt:
                fail(guard.message(out), code=130)
            except Exception:
                if guard.received:
                    fail(guard.message(out), code=130)
                raise
    except KeyboardInterrupt:  # while the guard was being put in place or taken away
        fail(f"interrupted; nothing was written to {out}", code=130)


def _raise_if_interrupted() -> None:
    """Before renaming anything into place: a SIGINT whose exception was lost stops it."""
    if _Sigint.guard is not None and _Sigint.guard.received:
        raise KeyboardInterrupt


@contextlib.contextmanager
def _holding_sigint() -> Iterator[None]:
    """Hold SIGINT back while the body runs (the renames into place, or the removal of a
    staging directory), then raise it: an interrupt never cuts them half-way.

    Works under :func:`interrupt_guard`, and in the main thread while Python's own
    handler is in place (swapped for the time of the body); with another handler the
    body just runs. Outside the main thread no signal arrives: nothing to hold.
    """
    if threading.current_thread() is not threading.main_thread():
        yield
        return
    own = None
    if _Sigint.guard is None and signal.getsignal(signal.SIGINT) is signal.default_int_handler:
        own = signal.signal(signal.SIGINT, _on_sigint)
    _Sigint.holding += 1
    try:
        yield
    finally:
        _Sigint.holding -= 1
        if own is not None:
            signal.signal(signal.SIGINT, own)
        if _Sigint.held and not _Sigint.holding:
            _Sigint.held = False
            raise KeyboardInterrupt  # after the body, whatever it raised


# ------------------------------------------------------------------ writing all or nothing
def _output_error(out: FsPath, exc: OSError, extra: str = "") -> OutputError:
    reason = exc.strerror or str(exc) or type(exc).__name__
    return OutputError(f"{out}: cannot write the output ({reason}){extra}; nothing was "
                       "written there")


def _marker(files: Sequence[str], command: str) -> bytes:
    doc = {"written_by": f"usvgnc {usvgnc.__version__}", "command": command,
           "files": sorted(files)}
    return (json.dumps(doc, indent=2) + "\n").encode()


def _safe_name(name: object) -> bool:
    """A relative path inside the directory: no root, no ``..``, not our staging names."""
    if not isinstance(name, str) or not name or "\\" in name or "\0" in name:
        return False
    p = PurePosixPath(name)
    return not p.is_absolute() and all(part not in ("", ".", "..") for part in p.parts) \
        and p.as_posix() == name and not p.parts[0].startswith((_STAGE, _PROBE)) \
        and name != MARKER


def _old_files(out: FsPath) -> list[str]:
    """The files the marker in ``out`` lists (only safe relative names: a marker never
    leads outside the directory)."""
    try:
        files = json.loads((out / MARKER).read_text(encoding="utf-8")).get("files", [])
    except (OSError, ValueError, AttributeError):
        return []
    return [f for f in files if _safe_name(f)] if isinstance(files, list) else []


def _pid_alive(pid: int) -> bool:
    if pid == os.getpid():
        return True
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except OSError:  # exists, not ours (EPERM), or cannot tell
        return True
    return True


def _clean_leftovers(out: FsPath) -> None:
    """Remove the staging directories that a killed process left about ``out``."""
    ours = re.compile(rf"^\.{re.escape(out.name)}\.(?:tmp|old)-(\d+)-[0-9a-f]+$")
    inside = re.compile(rf"^(?:{re.escape(_STAGE)}|{re.escape(_PROBE)})(\d+)-[0-9a-f]+$")
    for folder, pattern in ((out.parent, ours), (out, inside)):
        try:
            names = os.listdir(folder)
        except OSError:
            continue
        for name in names:
            m = pattern.match(name)
            if m and not _pid_alive(int(m.group(1))):
                shutil.rmtree(folder / name, ignore_errors=True)


def _only_ours(out: FsPath, listed: set[str]) -> bool:
    """Whether every entry under ``out`` is a plain file the marker lists (or the
    marker), every folder holding some: the directory is an earlier output, nothing
    else."""
    def walk(folder: str, prefix: str) -> bool:
        with os.scandir(folder) as it:
            entries = list(it)
        if not entries and prefix:
            return False
        for e in entries:
            rel = prefix + e.name
            if e.is_dir(follow_symlinks=False):
                if not walk(e.path, rel + "/"):
                    return False
            elif not (e.is_file(follow_symlinks=False) and (rel in listed or rel == MARKER)):
                return False
        return True

    return walk(str(out), "")


def _write_file(path: FsPath, data: bytes) -> None:
    """Write a new file and flush it to disk (so that a rename never exposes it short)."""
    flags = os.O_WRONLY | os.O_CREAT | os.O_EXCL | getattr(os, "O_CLOEXEC", 0) \
        | getattr(os, "O_BINARY", 0)
    fd = os.open(path, flags, 0o666)
    try:
        view = memoryview(data)
        while view:
            view = view[os.write(fd, view):]
        os.fsync(fd)
    finally:
        os.close(fd)


def _write_tree(root: FsPath, files: Mapping[str, bytes]) -> None:
    for rel, data in files.items():
        dest = root / rel
        dest.parent.mkdir(parents=True, exist_ok=True)
        _write_file(dest, data)


@functools.cache
def _renameat2():
    """Linux's ``renameat2`` from the C library, or None."""
    if not sys.platform.startswith("linux"):
        return None
    import ctypes

    try:
        fn = ctypes.CDLL(None, use_errno=True).renameat2
    except (OSError, AttributeError):
        return None
    fn.argtypes = [ctypes.c_int, ctypes.c_char_p, ctypes.c_int, ctypes.c_char_p,
                   ctypes.c_uint]
    fn.restype = ctypes.c_int
    return fn


_AT_FDCWD = -100
_RENAME_EXCHANGE = 2


def _exchange(a: FsPath, b: FsPath) -> bool:
    """Swap two paths in one atomic step; False (nothing done) where the system cannot."""
    fn = _renameat2()
    if fn is None:
        return False
    import ctypes

    if fn(_AT_FDCWD, os.fsencode(a), _AT_FDCWD, os.fsencode(b), _RENAME_EXCHANGE) == 0:
        return True
    err = ctypes.get_errno()
    if err in (errno.ENOSYS, errno.EINVAL, errno.ENOTSUP, errno.EOPNOTSUPP, errno.EPERM):
        return False
    raise OSError(err, os.strerror(err), str(a), None, str(b))


def _swappable(out: FsPath, listed: set[str]) -> bool:
    """Whether ``out`` can be replaced whole: an earlier output and nothing else, on the
    file system of its parent, not the working directory."""
    try:
        if out.is_symlink() or os.path.ismount(out) or not (out / MARKER).is_file():
            return False
        if os.stat(out).st_dev != os.stat(out.parent).st_dev:
            return False
        here, real = os.path.realpath(os.getcwd()), os.path.realpath(out)
        if os.path.commonpath([here, real]) == real:  # a shell's working directory in it
            return False
    except OSError:
        return False
    return _only_ours(out, listed)


def _mkdirs(folder: FsPath) -> list[FsPath]:
    """Create ``folder`` and its missing parents; return those created, deepest last."""
    missing = []
    while not os.path.lexists(folder):
        missing.append(folder)
        if folder.parent == folder:
            break
        folder = folder.parent
    created = []
    for d in reversed(missing):
        os.mkdir(d)
        created.append(d)
    return created


def _remove_dirs(created: Sequence[FsPath]) -> None:
    for d in reversed(created):
        with contextlib.suppress(OSError):
            os.rmdir(d)  # only if still empty


def _written(out: FsPath) -> None:
    """Note that ``out`` is in place (for the guard's message, should SIGINT come now)."""
    if _Sigint.guard is not None:
        _Sigint.guard.written.append(out)


def _sibling(out: FsPath, kind: str) -> FsPath:
    return out.parent / f".{out.name}.{kind}-{os.getpid()}-{secrets.token_hex(4)}"


def _publish_new(out: FsPath, files: Mapping[str, bytes]) -> None:
    created = _mkdirs(out.parent)
    stage = _sibling(out, "tmp")
    try:
        os.mkdir(stage)  # not mkdtemp: the directory gets the usual permissions
        _write_tree(stage, files)
        _raise_if_interrupted()
        with _holding_sigint():
            os.rename(stage, out)
            _written(out)
    except BaseException:
        with _holding_sigint():
            shutil.rmtree(stage, ignore_errors=True)
            _remove_dirs(created)
        raise


def _publish_swap(out: FsPath, files: Mapping[str, bytes]) -> None:
    stage = _sibling(out, "tmp")
    try:
        os.mkdir(stage)
        os.chmod(stage, stat.S_IMODE(os.stat(out).st_mode))
        _write_tree(stage, files)
        _raise_if_interrupted()
        with _holding_sigint():
            if _exchange(stage, out):
                old = stage  # now holds the earlier output
            else:
                old = _sibling(out, "old")
                os.rename(out, old)
                try:
                    os.rename(stage, out)
                except BaseException:
                    os.rename(old, out)
                    raise
            _written(out)
            shutil.rmtree(old, ignore_errors=True)
    except BaseException:
        with _holding_sigint():
            shutil.rmtree(stage, ignore_errors=True)
        raise


def _publish_merge(out: FsPath, files: Mapping[str, bytes], stale: Sequence[str]) -> None:
    stage = out / f"{_STAGE}{os.getpid()}-{secrets.token_hex(4)}"
    new, aside = stage / "new", stage / "old"
    try:
        os.mkdir(stage)
        for rel in files:
            dest = out / rel
            if dest.is_dir() and not dest.is_symlink():
                raise ConfigError(f"{out}: cannot write {rel}: a directory of that name is "
                                  "in the way (remove it or choose another --out)")
        _write_tree(new, files)
        _raise_if_interrupted()
        with _holding_sigint():
            _rename_all_in(out, new, aside, list(files))
            _written(out)
            for rel in stale:
                with contextlib.suppress(FileNotFoundError):
                    os.unlink(out / rel)
                _remove_dirs([out / p for p in reversed(PurePosixPath(rel).parents[:-1])])
            shutil.rmtree(stage, ignore_errors=True)
    except BaseException:
        with _holding_sigint():
            shutil.rmtree(stage, ignore_errors=True)
        raise


def _rename_all_in(out: FsPath, new: FsPath, aside: FsPath, names: Sequence[str]) -> None:
    """Rename ``new/<name>`` to ``out/<name>`` for every name in order, the earlier
    namesakes moved to ``aside``; on a failure put everything back as it was."""
    done: list[tuple[FsPath, FsPath | None]] = []
    created: list[FsPath] = []
    try:
        for rel in names:
            dest = out / rel
            created += _mkdirs(dest.parent)
            old = None
            if os.path.lexists(dest):
                old = aside / rel
                old.parent.mkdir(parents=True, exist_ok=True)
                os.rename(dest, old)
            done.append((dest, old))
            os.rename(new / rel, dest)
    except BaseException as exc:
        problems = []
        for dest, old in reversed(done):
            try:
                if old is not None:
                    os.replace(old, dest)
                else:
                    with contextlib.suppress(FileNotFoundError):
                        os.unlink(dest)
            except OSError as undo:
                problems.append(f"{dest.relative_to(out)}: {undo.strerror or undo}")
        _remove_dirs(created)
        if problems and isinstance(exc, OSError):
            raise OSError(exc.errno, f"{exc.strerror or exc}; and the earlier files could "
                          f"not all be put back ({', '.join(problems)})") from exc
        raise


def publish_dir(out_dir: str | os.PathLike, files: Mapping[str, bytes], *,
                command: str | None = None) -> FsPath:
    """Write ``files`` into ``out_dir``, all of them or none (see the module docstring).

    The directory is not checked here for whether usvgnc may write it
    (:func:`check_out_dir` does that); a file, a dangling link or a path under a file is
    refused.

    Parameters
    ----------
    out_dir : str or os.PathLike
        The output directory (created with its parents if missing).
    files : mapping of str to bytes
        Relative paths (``"report.md"``, ``"figures/a.png"``) to contents.
    command : str, optional
        The command writing: a :data:`MARKER` listing the files is written with them, and
        the files of the earlier output that this one does not write again go. None: no
        marker (files of an earlier output stay).

    Returns
    -------
    pathlib.Path
        ``out_dir``.

    Raises
    ------
    OutputError
        The directory cannot be written (one line naming it, with the system's reason);
        nothing was changed there.
    ConfigError
        ``out_dir`` can be no directory, or a directory is in the way of a file.
    KeyboardInterrupt
        SIGINT before the renames into place (nothing was changed), or during them
        (raised after them: the output is complete).
    """
    out = FsPath(out_dir)
    for rel in files:
        if not _safe_name(rel):
            raise ValueError(f"publish_dir: {rel!r} is no relative file name")
    _check_target(out)
    full = FsPath(os.path.abspath(out))
    try:
        _clean_leftovers(full)
        listed = set(_old_files(full)) if full.is_dir() else set()
        if command is not None:
            files = {**files, MARKER: _marker(list(files), command)}
        if not full.exists():
            _publish_new(full, files)
        elif command is not None and _swappable(full, listed):
            _publish_swap(full, files)
        else:
            stale = sorted(listed - set(files)) if command is not None else []
            _publish_merge(full, files, stale)
    except OSError as exc:
        raise _output_error(out, exc) from exc
    return out


def write_files(out_dir: FsPath, files: dict[str, bytes]) -> None:
    """Write ``files`` (paths relative to ``out_dir`` -> bytes), all or none, without a
    marker (:func:`publish_dir` with ``command=None``)."""
    publish_dir(out_dir, files)


def write_run_dir(out_dir: str | os.PathLike, files: Mapping[str, bytes], force: bool = False,
                  command: str = "simulate") -> FsPath:
    """Write a run's ``files`` (name -> bytes) and the marker into ``out_dir``.

    Checks the directory (:func:`check_out_dir`) again, then writes all or nothing
    (:func:`publish_dir`): the files of the earlier run that are not written again go.
    """
    out = check_out_dir(out_dir, force)
    return publish_dir(out, files, command=command)


# ------------------------------------------------------------------ a run's files
def _png(columns, path: Path, title: str) -> bytes:
    fig = plot_run(columns, path, title)
    buf = io.BytesIO()
    try:
        fig.savefig(buf, format="png", dpi=110)
    finally:
        plt.close(fig)
    return buf.getvalue()


def render_run_files(frame: pd.DataFrame, metrics: Mapping, path: Path, title: str,
                     options: OutputOptions) -> dict[str, bytes]:
    """The files of a run, as bytes keyed by file name (no marker).

    Parameters
    ----------
    frame : pandas.DataFrame
        The full-rate trajectory (:func:`~usvgnc.experiments.outputs.trajectory_frame`).
    metrics : mapping
        Its metrics (computed on every row, whatever ``options.every``).
    path : Path
        The path followed (for the plot).
    title : str
        Plot title and track name.
    options : OutputOptions
        From :func:`output_options`.
    """
    every = options.every
    if options.format == "csv":
        files = {"trajectory.csv": trajectory_csv(frame, every)}
    else:
        files = {"trajectory.parquet": trajectory_parquet(frame, every)}
    files["columns.json"] = columns_json(list(frame.columns))
    files["metrics.json"] = (json.dumps(dict(metrics), indent=2) + "\n").encode()
    columns = {name: frame[name].to_numpy() for name in frame.columns}
    files["plot.png"] = _png(columns, path, title)
    name = title or "usvgnc run"
    if "geojson" in options.tracks:
        files["track.geojson"] = track_geojson(frame, name, every)
    if "gpx" in options.tracks:
        files["track.gpx"] = track_gpx(frame, name, every, f"usvgnc {usvgnc.__version__}")
    return files


def run_to_dir(scenario: Scenario, out_dir: FsPath, base_dir: FsPath | None = None,
               source: str = "<scenario>", force: bool = False) -> dict:
    """Simulate a parsed scenario, write its files (CSV, no track) into ``out_dir`` and
    return its metrics. :func:`usvgnc.simulate` and ``Run.save`` do the same with all
    the options.

    Raises
    ------
    ConfigError
        A refused directory.
    RunFault
        The run left physics (:func:`usvgnc.sim.simulate.check_run`); nothing is written.
    OutputError
        The directory cannot be written.
    """
    options = output_options(origin=scenario.geodetic_origin, source=source)
    check_out_dir(out_dir, force)
    result = simulate(scenario, base_dir, source)
    check_run(result.columns, source)
    metrics = run_metrics(result.columns)
    frame = trajectory_frame(result.columns,
                             scenario.geodetic_origin or result.path.geodetic_origin)
    write_run_dir(out_dir, render_run_files(frame, metrics, result.path, source, options),
                  force)
    return metrics
