"""Crash-consistent outputs: every command's directory is written all or nothing, its
staging files go on every exit path, OS errors are one line (exit 2), Ctrl-C is one line
(exit 130) with no partial output (usvgnc.experiments.single.publish_dir and the
commands simulate, replay, reproduce, compare)."""

import errno
import json
import os
import signal
import sys
import types

import pytest
import typer
from typer.testing import CliRunner

import usvgnc
import usvgnc.api
import usvgnc.experiments.compare.output as compare_output
import usvgnc.experiments.reproduce as reproduce_module
from conftest import LINE_APPROACH_TOML
from usvgnc.cli.main import app
from usvgnc.cli.reproduce import register
from usvgnc.errors import ConfigError, OutputError
from usvgnc.experiments import single
from usvgnc.experiments.single import MARKER, interrupt_guard, publish_dir

NEW = {"a.csv": b"new a\n", "b.json": b"{}\n", "c.png": b"\x89PNG new",
       "sub/d.csv": b"new d\n"}
OLD = {"a.csv": b"old a\n", "b.json": b'{"old": 1}\n', "stale.txt": b"old only\n"}
DEAD_PID = 4_999_999  # above Linux's largest pid_max (2**22): never a live process


def tree(root):
    """Every file under ``root``: relative path -> bytes."""
    return {p.relative_to(root).as_posix(): p.read_bytes()
            for p in sorted(root.rglob("*")) if p.is_file()}


def marker(root):
    return json.loads((root / MARKER).read_bytes())


def earlier_output(tmp_path, extra=None):
    """``tmp_path/out`` holding an earlier output (OLD, its marker) and ``extra`` files."""
    out = tmp_path / "out"
    publish_dir(out, OLD, command="simulate")
    for name, data in (extra or {}).items():
        (out / name).write_bytes(data)
    return out, tree(out)


@pytest.fixture
def no_exchange(monkeypatch):
    """Pretend the system has no atomic exchange (not Linux): the two-rename swap."""
    monkeypatch.setattr(single, "_renameat2", lambda: None)


def fail_at_file(monkeypatch, k, exc, root):
    """Make the ``k``-th file created under ``root`` (os.open with O_CREAT) raise ``exc``."""
    real = os.open
    count = {"n": 0}

    def fake(path, flags, *args, **kwargs):
        if flags & os.O_CREAT and os.fspath(path).startswith(str(root)):
            count["n"] += 1
            if count["n"] == k:
                raise exc
        return real(path, flags, *args, **kwargs)

    monkeypatch.setattr(os, "open", fake)
    return count


ENOSPC = OSError(errno.ENOSPC, os.strerror(errno.ENOSPC))


def writes_under(root, fd) -> bool:
    """Whether the descriptor ``fd`` is a file under ``root`` (Linux: /proc/self/fd)."""
    try:
        return os.readlink(f"/proc/self/fd/{fd}").startswith(str(root))
    except OSError:
        return True


def on_write(monkeypatch, root, k, action):
    """Call ``action()`` at the ``k``-th os.write into a file under ``root``."""
    real = os.write
    calls = {"n": 0}

    def write(fd, data):
        if writes_under(root, fd):
            calls["n"] += 1
            if calls["n"] == k:
                action()
        return real(fd, data)

    monkeypatch.setattr(os, "write", write)


def assert_no_staging(tmp_path):
    names = [p.name for p in tmp_path.rglob("*")]
    assert not [n for n in names if ".tmp-" in n or ".old-" in n or n.startswith(
        (".usvgnc-stage-", ".usvgnc-probe-"))], names


# ------------------------------------------------------------------ all or nothing
def test_a_new_directory_gets_every_file_and_the_marker_last_written(tmp_path):
    out = tmp_path / "deep" / "out"
    assert publish_dir(out, NEW, command="reproduce") == out
    assert tree(out) == {**NEW, MARKER: (out / MARKER).read_bytes()}
    assert marker(out)["files"] == sorted(NEW) and marker(out)["command"] == "reproduce"
    assert_no_staging(tmp_path)


@pytest.mark.parametrize("where", ["new", "earlier", "beside a file of yours"])
def test_no_space_at_the_third_file_changes_nothing(tmp_path, monkeypatch, where):
    before = {}
    if where == "new":
        out = tmp_path / "parent" / "out"
    else:
        out, before = earlier_output(tmp_path, {} if where == "earlier" else
                                     {"notes.txt": b"mine"})
    count = fail_at_file(monkeypatch, 3, ENOSPC, tmp_path)
    with pytest.raises(OutputError) as info:
        publish_dir(out, NEW, command="simulate")
    assert count["n"] == 3
    assert str(info.value) == (f"{out}: cannot write the output (No space left on device); "
                               "nothing was written there")
    assert isinstance(info.value, OSError) and "\n" not in str(info.value)
    if where == "new":
        assert not (tmp_path / "parent").exists()  # the parents it made go too
    else:
        assert tree(out) == before
    assert_no_staging(tmp_path)


@pytest.mark.parametrize("where", ["new", "earlier", "beside a file of yours"])
def test_an_interrupt_mid_write_changes_nothing(tmp_path, monkeypatch, where):
    before = {}
    out = tmp_path / "out"
    if where != "new":
        out, before = earlier_output(tmp_path, {} if where == "earlier" else
                                     {"notes.txt": b"mine"})
    def interrupt():
        raise KeyboardInterrupt

    on_write(monkeypatch, tmp_path, 2, interrupt)
    with pytest.raises(KeyboardInterrupt):
        publish_dir(out, NEW, command="simulate")
    assert tree(out) == before if where != "new" else not out.exists()
    assert_no_staging(tmp_path)


@pytest.mark.parametrize("exchange", [True, False], ids=["exchange", "two renames"])
def test_a_rerun_replaces_an_earlier_output_whole(tmp_path, monkeypatch, exchange):
    if not exchange:
        monkeypatch.setattr(single, "_renameat2", lambda: None)
    elif single._renameat2() is None:
        pytest.skip("no renameat2 on this system")
    out, _ = earlier_output(tmp_path)
    os.chmod(out, 0o750)
    publish_dir(out, NEW, command="simulate")
    assert tree(out) == {**NEW, MARKER: (out / MARKER).read_bytes()}  # stale.txt went
    assert (os.stat(out).st_mode & 0o777) == 0o750
    assert sorted(p.name for p in tmp_path.iterdir()) == ["out"]


def test_a_failed_second_rename_of_the_swap_puts_the_earlier_output_back(
        tmp_path, monkeypatch, no_exchange):
    out, before = earlier_output(tmp_path)
    real = os.rename

    def rename(src, dst):
        if str(dst) == str(out) and ".tmp-" in str(src):
            raise OSError(errno.EIO, os.strerror(errno.EIO))
        return real(src, dst)

    monkeypatch.setattr(os, "rename", rename)
    with pytest.raises(OutputError, match=r"cannot write the output \(Input/output error\)"):
        publish_dir(out, NEW, command="simulate")
    assert tree(out) == before
    assert_no_staging(tmp_path)


def test_beside_your_files_the_directory_is_kept_and_only_the_runs_files_change(tmp_path):
    out, _ = earlier_output(tmp_path, {"notes.txt": b"mine"})
    inode = os.stat(out).st_ino
    publish_dir(out, NEW, command="simulate")
    assert os.stat(out).st_ino == inode
    assert tree(out) == {**NEW, "notes.txt": b"mine", MARKER: (out / MARKER).read_bytes()}


def test_a_failed_rename_into_place_undoes_the_earlier_ones(tmp_path, monkeypatch):
    out, before = earlier_output(tmp_path, {"notes.txt": b"mine"})
    real = os.rename
    into_place = {"n": 0}

    def rename(src, dst):
        if ".usvgnc-stage-" in str(src) and ".usvgnc-stage-" not in str(dst):
            into_place["n"] += 1
            if into_place["n"] == 3:
                raise OSError(errno.EROFS, os.strerror(errno.EROFS))
        return real(src, dst)

    monkeypatch.setattr(os, "rename", rename)
    with pytest.raises(OutputError, match="Read-only file system"):
        publish_dir(out, NEW, command="simulate")
    assert into_place["n"] == 3
    assert tree(out) == before
    assert_no_staging(tmp_path)


def test_without_a_marker_files_are_written_all_or_none_and_others_stay(tmp_path,
                                                                        monkeypatch):
    out, before = earlier_output(tmp_path)
    single.write_files(out, {"x.txt": b"x"})
    assert tree(out) == {**before, "x.txt": b"x"}
    fail_at_file(monkeypatch, 2, ENOSPC, tmp_path)
    with pytest.raises(OutputError):
        single.write_files(out, {"y.txt": b"y", "z.txt": b"z"})
    assert tree(out) == {**before, "x.txt": b"x"}


def test_staging_left_by_a_killed_process_goes_with_the_next_write(tmp_path):
    out, _ = earlier_output(tmp_path)
    dead = [tmp_path / f".out.tmp-{DEAD_PID}-0badc0de", tmp_path / f".out.old-{DEAD_PID}-1",
            out / f".usvgnc-stage-{DEAD_PID}-2"]
    live = tmp_path / f".out.tmp-{os.getppid()}-3"  # a running writer's: left alone
    for d in [*dead, live]:
        d.mkdir()
        (d / "a.csv").write_bytes(b"half")
    publish_dir(out, NEW, command="simulate")
    assert not any(d.exists() for d in dead)
    assert live.exists()
    assert tree(out) == {**NEW, MARKER: (out / MARKER).read_bytes()}


def test_a_marker_never_leads_outside_the_directory(tmp_path):
    out, _ = earlier_output(tmp_path)
    victim = tmp_path / "victim.txt"
    victim.write_text("keep")
    doc = marker(out)
    doc["files"] += ["../victim.txt", str(victim), "sub/../../victim.txt", ".usvgnc"]
    (out / MARKER).write_text(json.dumps(doc))
    publish_dir(out, NEW, command="simulate")
    assert victim.read_text() == "keep"


def test_a_directory_in_the_way_of_a_file_is_one_line_and_nothing_changes(tmp_path):
    out = tmp_path / "out"
    (out / "c.png").mkdir(parents=True)
    (out / "c.png" / "x").write_text("mine")
    with pytest.raises(ConfigError, match=r"cannot write c\.png: a directory of that name"):
        publish_dir(out, NEW, command="simulate")
    assert tree(out) == {"c.png/x": b"mine"}
    assert_no_staging(tmp_path)


# ------------------------------------------------------------------ interrupts
def test_sigint_under_the_guard_stops_before_anything_is_renamed(tmp_path, monkeypatch):
    out, before = earlier_output(tmp_path)
    on_write(monkeypatch, tmp_path, 2, lambda: signal.raise_signal(signal.SIGINT))
    with interrupt_guard() as guard, pytest.raises(KeyboardInterrupt):
        publish_dir(out, NEW, command="simulate")
    assert guard.received and guard.message(out) == f"interrupted; nothing was written to {out}"
    assert tree(out) == before
    assert_no_staging(tmp_path)
    assert signal.getsignal(signal.SIGINT) is signal.default_int_handler


def test_an_interrupt_lost_in_a_finaliser_still_stops_the_write(tmp_path, monkeypatch):
    # Python prints and drops an exception raised in __del__: the KeyboardInterrupt of a
    # SIGINT handled there is lost, yet the guard remembers the signal.
    dropped = []
    monkeypatch.setattr(sys, "unraisablehook", dropped.append)

    class Finalised:
        def __del__(self):
            signal.raise_signal(signal.SIGINT)

    real = os.write

    def write(fd, data):
        Finalised()  # collected at once: SIGINT handled inside __del__
        return real(fd, data)

    monkeypatch.setattr(os, "write", write)
    out = tmp_path / "out"
    with interrupt_guard() as guard:
        with pytest.raises(KeyboardInterrupt):
            publish_dir(out, NEW, command="simulate")
        with pytest.raises(KeyboardInterrupt):
            guard.check()
    assert dropped and dropped[0].exc_type is KeyboardInterrupt
    assert not out.exists()
    assert_no_staging(tmp_path)


def test_sigint_during_the_renames_waits_for_them(tmp_path, monkeypatch):
    real = os.rename

    def rename(src, dst):
        signal.raise_signal(signal.SIGINT)
        return real(src, dst)

    monkeypatch.setattr(os, "rename", rename)
    out = tmp_path / "out"
    with interrupt_guard() as guard, pytest.raises(KeyboardInterrupt):
        publish_dir(out, NEW, command="simulate")
    assert tree(out) == {**NEW, MARKER: (out / MARKER).read_bytes()}  # complete
    assert guard.message(out) == f"interrupted after {out} was written (it is complete)"
    # without the guard (Python's own handler) the renames are held back as well
    monkeypatch.setattr(os, "rename", rename)
    with pytest.raises(KeyboardInterrupt):
        publish_dir(tmp_path / "out2", NEW, command="simulate")
    assert sorted(tree(tmp_path / "out2")) == sorted([*NEW, MARKER])
    assert signal.getsignal(signal.SIGINT) is signal.default_int_handler
    assert_no_staging(tmp_path)


# ------------------------------------------------------------------ the commands
def simulate(tmp_path, *options, out=None):
    sc = tmp_path / "s.toml"
    sc.write_text(LINE_APPROACH_TOML.replace("duration = 60.0", "duration = 5.0"))
    out = tmp_path / "out" if out is None else out
    return CliRunner().invoke(app, ["simulate", str(sc), "--out", str(out), *options]), out


def error_line(res, code):
    lines = [ln for ln in res.output.splitlines() if ln.strip()]
    assert res.exit_code == code, res.output
    assert len(lines) == 1 and lines[0].startswith("error: "), res.output
    return lines[0]


def test_simulate_out_a_file_under_a_file_or_a_dangling_link(tmp_path):
    (tmp_path / "f").write_text("x")
    line = error_line(simulate(tmp_path, out=tmp_path / "f")[0], 2)
    assert line == f"error: {tmp_path / 'f'}: --out is a file, not a directory"
    line = error_line(simulate(tmp_path, out=tmp_path / "f" / "sub")[0], 2)
    assert line == (f"error: {tmp_path / 'f' / 'sub'}: --out cannot be created: "
                    f"{tmp_path / 'f'} is a file, not a directory")
    (tmp_path / "link").symlink_to(tmp_path / "nowhere")
    line = error_line(simulate(tmp_path, out=tmp_path / "link")[0], 2)
    assert "--out is a symbolic link to nothing" in line
    assert (tmp_path / "f").read_text() == "x"


def test_simulate_in_a_directory_it_may_not_write_is_one_line_before_the_run(
        tmp_path, monkeypatch):
    real = os.mkdir

    def mkdir(path, *args, **kwargs):
        if str(tmp_path) in os.fspath(path):
            raise PermissionError(errno.EACCES, os.strerror(errno.EACCES), os.fspath(path))
        return real(path, *args, **kwargs)

    ran = []
    monkeypatch.setattr(os, "mkdir", mkdir)
    monkeypatch.setattr(usvgnc.api.RunSetup, "run", lambda self: ran.append(1))
    res, out = simulate(tmp_path)
    assert error_line(res, 2) == (f"error: {out}: cannot write the output (Permission "
                                  "denied); nothing was written there")
    assert not ran and not out.exists()


@pytest.mark.skipif(not hasattr(os, "geteuid") or os.geteuid() == 0,
                    reason="root ignores permissions")
def test_simulate_in_a_read_only_directory_is_one_line(tmp_path):
    ro = tmp_path / "ro"
    ro.mkdir()
    os.chmod(ro, 0o555)
    try:
        res, out = simulate(tmp_path, out=ro / "out")
        assert "cannot write the output (Permission denied)" in error_line(res, 2)
        assert not out.exists()
    finally:
        os.chmod(ro, 0o755)


def test_simulate_on_a_full_disk_keeps_the_earlier_run(tmp_path, monkeypatch):
    res, out = simulate(tmp_path)
    assert res.exit_code == 0, res.output
    before = tree(out)
    fail_at_file(monkeypatch, 3, ENOSPC, tmp_path)
    res, _ = simulate(tmp_path, "--track", "gpx", "--format", "parquet")
    assert error_line(res, 2).startswith("error:")  # no origin: refused first
    res, _ = simulate(tmp_path, "--format", "parquet")
    assert error_line(res, 2) == (f"error: {out}: cannot write the output (No space left "
                                  "on device); nothing was written there")
    assert tree(out) == before
    assert_no_staging(tmp_path)


def test_simulate_interrupted_while_writing_is_130_with_one_line(tmp_path, monkeypatch):
    on_write(monkeypatch, tmp_path, 2, lambda: signal.raise_signal(signal.SIGINT))
    res, out = simulate(tmp_path)
    assert error_line(res, 130) == f"error: interrupted; nothing was written to {out}"
    assert not out.exists()
    assert_no_staging(tmp_path)


def test_simulate_with_mcap_writes_the_log_and_the_directory_or_neither(tmp_path,
                                                                         monkeypatch):
    log = tmp_path / "logs" / "run.mcap"
    # the directory cannot be written: no log either
    fail_at_file(monkeypatch, 3, ENOSPC, tmp_path)
    res, out = simulate(tmp_path, "--mcap", str(log))
    assert error_line(res, 2) == (f"error: {out}: cannot write the output (No space left "
                                  "on device); nothing was written there")
    assert not out.exists() and not log.exists()
    assert not log.parent.exists() or not any(log.parent.iterdir())
    monkeypatch.undo()
    # the log cannot be written: no directory either
    import usvgnc.runtime.log as log_module

    def full(*args, **kwargs):
        raise OSError(errno.ENOSPC, os.strerror(errno.ENOSPC))

    monkeypatch.setattr(log_module, "LogWriter", full)
    res, out = simulate(tmp_path, "--mcap", str(log))
    assert error_line(res, 2) == (f"error: {log}: cannot write the MCAP log (No space left "
                                  "on device); nothing was written there")
    assert not out.exists() and not log.exists()
    monkeypatch.undo()
    # both fine: both there, no temporary file left
    res, out = simulate(tmp_path, "--mcap", str(log))
    assert res.exit_code == 0, res.output
    assert (out / "trajectory.csv").exists() and log.stat().st_size > 0
    assert sorted(p.name for p in log.parent.iterdir()) == ["run.mcap"]


def fake_reproduction(monkeypatch, files):
    monkeypatch.setattr(reproduce_module, "run_reproduction", lambda **kw: "rep")
    monkeypatch.setattr(reproduce_module, "render_files", lambda rep, progress=None: files)


def test_reproduce_writes_all_or_nothing_and_a_rerun_drops_stale_files(tmp_path,
                                                                       monkeypatch):
    out = tmp_path / "out"
    first = {"report.md": b"1", "tables/t1.csv": b"1", "figures/old.png": b"1"}
    fake_reproduction(monkeypatch, first)
    reproduce_module.reproduce(out)
    assert marker(out)["files"] == sorted(first)
    second = {"report.md": b"2", "tables/t1.csv": b"2", "figures/new.png": b"2"}
    fake_reproduction(monkeypatch, second)
    fail_at_file(monkeypatch, 3, ENOSPC, tmp_path)
    with pytest.raises(OutputError):
        reproduce_module.reproduce(out)
    assert {k: v for k, v in tree(out).items() if k != MARKER} == first
    monkeypatch.undo()
    fake_reproduction(monkeypatch, second)
    reproduce_module.reproduce(out)
    assert {k: v for k, v in tree(out).items() if k != MARKER} == second
    assert not (out / "figures" / "old.png").exists()
    assert_no_staging(tmp_path)


def test_reproduce_cli_full_disk_and_interrupt_are_one_line(tmp_path, monkeypatch):
    cli = typer.Typer()
    cli.callback()(lambda: None)
    register(cli)
    fake_reproduction(monkeypatch, {"report.md": b"r", "tables/a.csv": b"a",
                                    "figures/f.png": b"f"})
    out = tmp_path / "out"
    fail_at_file(monkeypatch, 3, ENOSPC, tmp_path)
    res = CliRunner().invoke(cli, ["reproduce", "--out", str(out), "--quick"])
    assert error_line(res, 2) == (f"error: {out}: cannot write the output (No space left "
                                  "on device); nothing was written there")
    assert not out.exists()
    monkeypatch.setattr(reproduce_module, "render_files",
                        lambda rep, progress=None: signal.raise_signal(signal.SIGINT))
    res = CliRunner().invoke(cli, ["reproduce", "--out", str(out), "--quick"])
    assert error_line(res, 130) == f"error: interrupted; nothing was written to {out}"
    assert not out.exists()
    assert_no_staging(tmp_path)


def test_compare_writes_all_or_nothing(tmp_path, monkeypatch):
    comp = types.SimpleNamespace()
    monkeypatch.setattr(compare_output, "run_comparison", lambda plan, **kw: comp)
    monkeypatch.setattr(compare_output, "render_files",
                        lambda c: {"compare.csv": b"c", "report.md": b"r",
                                   "figures/a.png": b"a"})
    out = tmp_path / "out"
    (out).mkdir()
    (out / "mine.txt").write_text("mine")
    fail_at_file(monkeypatch, 2, ENOSPC, tmp_path)
    with pytest.raises(OutputError):
        compare_output.compare_to_dir(None, out)
    assert tree(out) == {"mine.txt": b"mine"}
    monkeypatch.undo()
    monkeypatch.setattr(compare_output, "run_comparison", lambda plan, **kw: comp)
    monkeypatch.setattr(compare_output, "render_files",
                        lambda c: {"compare.csv": b"c", "figures/a.png": b"a"})
    assert compare_output.compare_to_dir(None, out) is comp
    assert marker(out)["command"] == "compare"
    assert {k: v for k, v in tree(out).items() if k != MARKER} == {
        "compare.csv": b"c", "figures/a.png": b"a", "mine.txt": b"mine"}
    assert_no_staging(tmp_path)


def test_an_error_after_a_lost_interrupt_is_the_interrupt(tmp_path, monkeypatch):
    # SIGINT handled inside a finaliser (exception lost), then a failure that follows
    # from it (the issue saw an ImportError traceback): one line, exit 130.
    monkeypatch.setattr(sys, "unraisablehook", lambda info: None)

    class Finalised:
        def __del__(self):
            signal.raise_signal(signal.SIGINT)

    def render(*args, **kwargs):
        Finalised()
        raise ImportError("cannot import name 'x' from partially initialized module")

    monkeypatch.setattr(single, "render_run_files", render)
    monkeypatch.setattr(usvgnc.api, "render_run_files", render)
    res, out = simulate(tmp_path)
    assert error_line(res, 130) == f"error: interrupted; nothing was written to {out}"
    assert not out.exists()


SIGINT_SCRIPT = """
import os, signal, sys
import usvgnc.experiments.single as single
from usvgnc.cli.main import main

real = single._write_file
def write(path, data):
    if path.name == "metrics.json":
        os.kill(os.getpid(), signal.SIGINT)
    real(path, data)
single._write_file = write
sys.argv = ["usvgnc", "simulate", sys.argv[1], "--out", sys.argv[2]]
main()
"""


def test_the_console_script_on_a_real_sigint_exits_130_with_one_line(tmp_path):
    import subprocess

    sc = tmp_path / "s.toml"
    sc.write_text(LINE_APPROACH_TOML.replace("duration = 60.0", "duration = 5.0"))
    out = tmp_path / "out"
    proc = subprocess.run([sys.executable, "-c", SIGINT_SCRIPT, str(sc), str(out)],
                          capture_output=True, text=True, timeout=300)
    assert proc.returncode == 130, proc.stderr
    assert proc.stderr.strip().splitlines() == [
        f"error: interrupted; nothing was written to {out}"]
    assert sorted(p.name for p in tmp_path.iterdir()) == ["s.toml"]
