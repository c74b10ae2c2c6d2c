"""``usvgnc bench --json`` prints one JSON object with the SPEC 3.4 keys (not a timing test)."""

import json

from typer.testing import CliRunner

from usvgnc.cli.main import app


def test_bench_json_has_the_contract_keys():
    res = CliRunner().invoke(app, ["bench", "--json", "--quick", "--vehicles", "1"])
    assert res.exit_code == 0, res.output
    data = json.loads(res.output.strip().splitlines()[-1])
    for key in ("single_steps_per_s", "batch_1thread_steps_per_s",
                "batch_all_cores_steps_per_s", "path_length_ratio"):
        assert data[key] > 0.0
