"""The code of README.md and docs/*.md runs as written, and their links lead somewhere.

- Every fenced ``python`` block runs: a page's blocks in order, in one namespace, in a
  temporary working directory that holds a copy of the repository's ``examples/``. A
  block fenced ``python no-run`` is skipped; the page must say why in the paragraph before
  it (the words "not run by the tests").
- Every fenced ``bash`` block runs as one shell session in such a directory (``set -e``:
  each line must succeed, as pasted), with a time limit. Lines that set up the
  environment the tests already run in are left out: ``pip install ...``, creating and
  activating a virtual environment, and ``python -m pytest`` (the suite that runs this).
- Every relative link (and image) points at an existing file, with its ``#anchor`` where it
  names one; the links of docs/ pages stay inside docs/ (mkdocs builds only that folder).
- Every dotted ``usvgnc....`` name in backticks in these pages imports, and every page of
  docs/ is in the site's navigation (mkdocs.yml).
- Every fenced ``toml`` block that is a scenario, or tables of one, is valid (with a
  placeholder ``[path]`` where the block shows other tables only).

The pages simulate for short durations: the whole file runs in well under a minute once
the numba kernels are cached.
"""

from __future__ import annotations

import importlib
import os
import re
import shutil
import subprocess
import sys
import tomllib
import unicodedata
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parent.parent
DOCS = ROOT / "docs"
PAGES = [ROOT / "README.md", *sorted(DOCS.glob("*.md"))]
BASH_TIMEOUT_S = 600.0
"""Limit of one page's bash blocks (s): room for a first compilation of the kernels; with
them cached, README's take about 10 s."""

_FENCE = re.compile(r"^(?P<indent>[ \t]*)```(?P<info>[^\n`]*)\n(?P<body>.*?)^(?P=indent)```[ \t]*$",
                    re.M | re.S)
_SETUP_LINE = re.compile(
    r"^\s*(pip3? install\b|python3? -m pip install\b|python3? -m venv\b"
    r"|(source|\.) \S*bin/activate\b)")
_SUITE_LINE = re.compile(r"^\s*python3? -m pytest\s*$")


def _rel(page: Path) -> str:
    return page.relative_to(ROOT).as_posix()


def code_blocks(page: Path) -> list[tuple[str, str, int]]:
    """``(info, code, line)`` of each fenced block of ``page``, in order."""
    text = page.read_text()
    out = []
    for m in _FENCE.finditer(text):
        indent = len(m.group("indent"))
        body = "".join(line[indent:] if line[:indent].isspace() else line
                       for line in m.group("body").splitlines(keepends=True))
        out.append((m.group("info").strip(), body, text.count("\n", 0, m.start()) + 1))
    return out


def _language(info: str) -> str:
    return info.split()[0] if info else ""


def _pages_with(language: str) -> list[Path]:
    return [p for p in PAGES if any(_language(i) == language for i, _, _ in code_blocks(p))]


def _workdir(tmp_path: Path, text: str) -> Path:
    """A working directory with copies of the repository folders ``text`` refers to."""
    for name in ("examples", "scripts", "benchmarks"):
        if re.search(rf"(?<![\w/.]){name}/", text) and (ROOT / name).is_dir():
            shutil.copytree(ROOT / name, tmp_path / name,
                            ignore=shutil.ignore_patterns("__pycache__", "*.nb?"))
    return tmp_path


# ----------------------------------------------------------------------------- python


@pytest.mark.parametrize("page", _pages_with("python"), ids=_rel)
def test_python_blocks_run(page, tmp_path, monkeypatch):
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    blocks = [(i, c, n) for i, c, n in code_blocks(page) if _language(i) == "python"]
    monkeypatch.chdir(_workdir(tmp_path, page.read_text()))
    namespace: dict = {"__name__": "__main__"}
    ran = 0
    try:
        for info, code, line in blocks:
            if "no-run" in info.split()[1:]:
                continue
            exec(compile(code, f"{_rel(page)}:{line}", "exec"), namespace)
            ran += 1
    finally:
        plt.close("all")
    assert ran > 0


@pytest.mark.parametrize("page", _pages_with("python"), ids=_rel)
def test_blocks_that_do_not_run_say_why(page):
    text = page.read_text()
    for info, _, line in code_blocks(page):
        if _language(info) == "python" and "no-run" in info.split()[1:]:
            before = "\n".join(text.splitlines()[max(0, line - 8):line - 1])
            assert "not run by the tests" in before, f"{_rel(page)}:{line}"


# ----------------------------------------------------------------------------- toml


@pytest.mark.parametrize("page", _pages_with("toml"), ids=_rel)
def test_toml_blocks_are_valid_scenario_tables(page):
    from usvgnc.experiments.compare import parse_compare
    from usvgnc.sim.scenario import parse_scenario

    for info, code, line in code_blocks(page):
        if _language(info) != "toml":
            continue
        data = tomllib.loads(code)
        if "base" in data or "grid" in data:  # a campaign: its base file is not here
            continue
        if page.name == "compare.md":  # comparison specs (usvgnc compare)
            parse_compare(data, f"{_rel(page)}:{line}")
            continue
        if page.name == "runtime.md":  # run configurations (usvgnc run), or tables of one
            from usvgnc.runtime.config import parse_run_config

            data.setdefault("mission", {"source": "vehicle"})
            parse_run_config(data, f"{_rel(page)}:{line}")
            continue
        data.setdefault("path", {"kind": "line", "points": [[0.0, 0.0], [100.0, 0.0]]})
        parse_scenario(data, f"{_rel(page)}:{line}")


# ----------------------------------------------------------------------------- bash


def shell_lines(code: str) -> tuple[list[str], list[str]]:
    """``(run, left_out)``: the command lines of a bash block (continuations joined)."""
    joined = re.sub(r"[ \t]*\\\n\s*", " ", code)
    run, left_out = [], []
    for line in joined.splitlines():
        if not line.strip() or line.lstrip().startswith("#"):
            continue
        parts = re.split(r"\s*&&\s*", line)
        while parts and _SETUP_LINE.match(parts[0]):
            left_out.append(parts.pop(0))
        rest = " && ".join(parts)
        if not rest:
            continue
        if _SUITE_LINE.match(rest.split("#")[0]):
            left_out.append(rest)
            continue
        run.append(rest)
    return run, left_out


def test_shell_lines_leave_out_only_the_set_up():
    run, left_out = shell_lines("pip install . && usvgnc simulate --out out\n"
                                "# a comment\n\nusvgnc reproduce \\\n  --out runs/paper\n"
                                "python3 -m venv .venv\nsource .venv/bin/activate\n"
                                "pip install '.[dev]' && python -m pytest\n")
    assert run == ["usvgnc simulate --out out", "usvgnc reproduce --out runs/paper"]
    assert left_out == ["pip install .", "python3 -m venv .venv", "source .venv/bin/activate",
                        "pip install '.[dev]'", "python -m pytest"]


@pytest.mark.parametrize("page", _pages_with("bash"), ids=_rel)
def test_bash_blocks_run(page, tmp_path):
    lines = []
    for info, code, _ in code_blocks(page):
        if _language(info) == "bash":
            lines += shell_lines(code)[0]
    if not lines:
        pytest.skip(f"{_rel(page)}: its bash blocks only set up the environment")
    work = _workdir(tmp_path, page.read_text())
    script = "set -eo pipefail\ntrap 'echo \"failed: $BASH_COMMAND\" >&2' ERR\n" + \
        "\n".join(lines) + "\n"
    env = {**os.environ, "MPLBACKEND": "Agg"}
    bindir = str(Path(sys.executable).parent)
    env["PATH"] = bindir + os.pathsep + env.get("PATH", "")
    proc = subprocess.run(["bash", "-c", script], cwd=work, env=env, capture_output=True,
                          text=True, timeout=BASH_TIMEOUT_S, stdin=subprocess.DEVNULL)
    assert proc.returncode == 0, (f"{_rel(page)}: lines run {lines}\n{proc.stdout[-2000:]}\n"
                                  f"{proc.stderr[-3000:]}")


# ----------------------------------------------------------------------------- links


_LINK = re.compile(r"!?\[[^\]]*\]\(\s*<?([^)\s>]+)>?(?:\s+\"[^\"]*\")?\s*\)")
_REF_LINK = re.compile(r"^\s*\[[^\]]+\]:\s*(\S+)", re.M)


def _prose(text: str) -> str:
    """``text`` without fenced blocks and inline code spans."""
    text = _FENCE.sub("", text)
    return re.sub(r"(`+)(?:(?!\1).)+?\1", "", text, flags=re.S)


def _slug(heading: str) -> str:
    """Anchor of a heading, as Python-Markdown's ``toc`` makes it (markup dropped)."""
    text = unicodedata.normalize("NFKD", heading.replace("`", "").replace("*", ""))
    text = re.sub(r"[^\w\s-]", "", text.encode("ascii", "ignore").decode()).strip().lower()
    return re.sub(r"[-\s]+", "-", text)


def anchors(page: Path) -> set[str]:
    """Anchors of the headings of a markdown page."""
    return {_slug(m.group(1)) for m in re.finditer(r"^#{1,6}\s+(.+?)\s*#*\s*$",
                                                   _FENCE.sub("", page.read_text()), re.M)}


def links(page: Path) -> list[str]:
    prose = _prose(page.read_text())
    return _LINK.findall(prose) + _REF_LINK.findall(prose)


def test_anchors_are_those_of_python_markdown():
    assert _slug('How "converged" is decided') == "how-converged-is-decided"
    assert _slug("Why `distance_along_path_m` differs") == "why-distance_along_path_m-differs"


@pytest.mark.parametrize("page", PAGES, ids=_rel)
def test_relative_links_point_at_files(page):
    for target in links(page):
        if re.match(r"^[a-z][a-z0-9+.-]*:", target):  # http:, https:, mailto:
            continue
        file_part, _, anchor = target.partition("#")
        dest = (page.parent / file_part).resolve() if file_part else page
        assert dest.exists(), f"{_rel(page)}: {target} -> no such file"
        if page.parent == DOCS:
            assert DOCS in dest.parents or dest == DOCS, \
                f"{_rel(page)}: {target} leaves docs/ (the site has only docs/)"
        if anchor and dest.suffix == ".md":
            assert anchor in anchors(dest), f"{_rel(page)}: {target} -> no such heading"


def test_every_page_is_in_the_site_nav():
    nav = re.findall(r"^\s*-\s*(?:[^:\n]+:\s*)?(\S+\.md)\s*$",
                     (ROOT / "mkdocs.yml").read_text(), re.M)
    assert sorted(nav) == sorted(p.name for p in DOCS.glob("*.md")), "mkdocs.yml nav"


# ----------------------------------------------------------------------------- names


def _resolves(dotted: str) -> bool:
    parts = dotted.split(".")
    for i in range(len(parts), 0, -1):
        try:
            obj = importlib.import_module(".".join(parts[:i]))
        except ImportError:
            continue
        try:
            for attr in parts[i:]:
                obj = getattr(obj, attr)
        except AttributeError:
            return False
        return True
    return False


@pytest.mark.parametrize("page", PAGES, ids=_rel)
def test_dotted_names_import(page):
    names = set(re.findall(r"`(usvgnc(?:\.[A-Za-z_]\w*)+)(?:\(\))?`",
                           _FENCE.sub("", page.read_text())))
    missing = sorted(n for n in names if not _resolves(n))
    assert not missing, f"{_rel(page)}: {missing}"
