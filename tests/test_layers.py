"""The dual-loop NGC layering (STYLE.md): lower layers never import higher ones."""

import ast
from pathlib import Path

PACKAGE = Path(__file__).resolve().parent.parent / "src" / "usvgnc"

LAYER = {
    "errors": 0, "_jit": 0, "_toml": 0, "_rows": 0, "_dispatch": 0, "_validation": 0,
    "geo": 1, "paths": 2,
    "guidance": 3, "control": 3, "vehicles": 3,
    "navigation": 4, "sim": 5, "metrics": 6, "viz": 7, "experiments": 8, "runtime": 8.2,
    "api": 8.5, "web": 8.7, "cli": 9,
}
# Siblings of one layer stay independent of each other, except that the dynamic
# controllers are designed on the plant's manoeuvring model (control may import vehicles).
FORBIDDEN = {
    "guidance": {"control", "vehicles", "navigation", "sim"},
    "control": {"guidance"},
    "vehicles": {"guidance", "control"},
}


def _imports(file: Path):
    tree = ast.parse(file.read_text(encoding="utf-8"))
    for node in ast.walk(tree):
        if isinstance(node, ast.ImportFrom) and node.module and node.module.startswith(
                "usvgnc."):
            yield node.module.split(".")[1]
        elif isinstance(node, ast.Import):
            for alias in node.names:
                if alias.name.startswith("usvgnc."):
                    yield alias.name.split(".")[1]


def test_no_module_imports_a_higher_layer():
    problems = []
    for file in PACKAGE.rglob("*.py"):
        rel = file.relative_to(PACKAGE)
        if len(rel.parts) == 1:
            continue  # usvgnc/__init__.py, errors.py, _jit.py
        layer = rel.parts[0]
        for target in _imports(file):
            if target == layer:
                continue
            if LAYER[target] > LAYER[layer] or target in FORBIDDEN.get(layer, ()):
                problems.append(f"{rel} imports usvgnc.{target}")
    assert not problems, problems


def test_every_layer_is_known():
    dirs = {p.name for p in PACKAGE.iterdir() if p.is_dir() and not p.name.startswith("_")
            and p.name != "data"}
    assert dirs <= set(LAYER), dirs - set(LAYER)
