"""Every bundled example scenario validates and runs to a converged path following."""

import tomllib
from pathlib import Path

import pytest

from usvgnc.metrics import run_metrics
from usvgnc.sim.scenario import load_scenario
from usvgnc.sim.simulate import simulate

EXAMPLES_DIR = Path(__file__).parent.parent / "examples"
EXAMPLES = sorted(EXAMPLES_DIR.glob("*.toml"))
# Campaign specs (`usvgnc campaign`), comparison specs (`usvgnc compare`) and run
# configurations (`usvgnc run`) are not scenarios; their names say so.
SPEC_PREFIXES = ("campaign", "compare", "run")
SCENARIOS = [p for p in EXAMPLES if not p.name.startswith(SPEC_PREFIXES)]


@pytest.mark.parametrize("file", SCENARIOS, ids=lambda p: p.stem)
def test_example_runs(file):
    sc = load_scenario(file)
    assert sc.simulation.duration <= 900.0  # examples stay quick to run
    result = simulate(sc, file.parent, str(file))
    m = run_metrics(result.columns)
    assert m["distance_along_path_m"] > 100.0
    assert m["t_converged_s"] is not None, "never settles within the convergence band"
    assert m["rms_y1_after_convergence_m"] < 0.5


def test_one_example_per_path_file_format():
    formats = set()
    for file in SCENARIOS:
        path = tomllib.loads(file.read_text(encoding="utf-8"))["path"]
        if path["kind"] == "file":
            assert (file.parent / path["file"]).is_file()
            formats.add(Path(path["file"]).suffix)
    assert formats >= {".csv", ".gpx", ".plan", ".geojson", ".waypoints"}


@pytest.mark.parametrize("file", sorted(EXAMPLES_DIR.glob("run_*.toml")), ids=lambda p: p.stem)
def test_run_configuration_examples_validate_and_find_their_mission(file):
    from usvgnc.runtime.config import load_run_config
    from usvgnc.runtime.core import mission_path

    cfg = load_run_config(file)
    path = mission_path(cfg, file.parent, str(file))
    assert path.length > 100.0
