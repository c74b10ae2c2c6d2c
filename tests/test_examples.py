"""Every bundled example scenario validates and runs to a converged path following."""

from pathlib import Path

import pytest

from usvgnc.metrics import run_metrics
from usvgnc.sim.scenario import load_scenario
from usvgnc.sim.simulate import simulate

EXAMPLES = sorted((Path(__file__).parent.parent / "examples").glob("*.toml"))
SCENARIOS = [p for p in EXAMPLES if not p.name.startswith("campaign")]


@pytest.mark.parametrize("file", SCENARIOS, ids=lambda p: p.stem)
def test_example_runs(file):
    sc = load_scenario(file)
    result = simulate(sc, file.parent, str(file))
    m = run_metrics(result.columns)
    assert m["distance_along_path_m"] > 100.0
    assert m["rms_y1_after_convergence_m"] is None or m["rms_y1_after_convergence_m"] < 0.5
