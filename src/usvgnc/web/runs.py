"""The runs simulated by the web server, kept in memory for downloads (the last 20).

A store holds at most :data:`MAX_RUNS` runs and :data:`MAX_STORED_ROWS` trajectory rows
in all (about 20 MB a 100,000-row run); the oldest runs go first. Nothing is written to
disk: a download is rendered from the run when it is asked for, with the functions that
write the files of ``usvgnc simulate``, so the two give the same bytes.
"""

from __future__ import annotations

import json
import secrets
import threading
from collections import OrderedDict
from dataclasses import dataclass, field
from datetime import UTC, datetime
from typing import Any

from usvgnc.api import Run
from usvgnc.experiments.outputs import trajectory_csv
from usvgnc.web.jsonsafe import finite_or_none

__all__ = ["MAX_RUNS", "MAX_STORED_ROWS", "RunStore", "StoredRun"]

MAX_RUNS = 20
"""Runs kept."""
MAX_STORED_ROWS = 600_000
"""Trajectory rows kept, all runs together."""


@dataclass(frozen=True, eq=False)
class StoredRun:
    """One run of the store: its id, when it was made (UTC, ISO 8601) and the run."""

    run_id: str
    created: str
    run: Run = field(repr=False)

    @property
    def rows(self) -> int:
        """Trajectory rows."""
        return len(self.run.trajectory)

    def summary(self) -> dict[str, Any]:
        """``{"run_id", "created", "rows", "law", "plant", "path_kind", "duration_s",
        "metrics"}`` (metrics with None for non-finite values)."""
        sc = self.run.scenario
        return {"run_id": self.run_id, "created": self.created, "rows": self.rows,
                "law": sc.guidance.law, "plant": sc.vehicle.model, "path_kind": sc.path.kind,
                "duration_s": sc.simulation.duration,
                "metrics": finite_or_none(self.run.metrics)}

    def trajectory_csv(self) -> bytes:
        """``trajectory.csv`` as ``usvgnc simulate`` writes it (every row)."""
        return trajectory_csv(self.run.trajectory)

    def metrics_json(self) -> bytes:
        """``metrics.json`` as ``usvgnc simulate`` writes it."""
        return (json.dumps(dict(self.run.metrics), indent=2) + "\n").encode()


class RunStore:
    """The last runs, newest last; safe to use from several threads."""

    def __init__(self, max_runs: int = MAX_RUNS, max_rows: int = MAX_STORED_ROWS):
        self.max_runs = int(max_runs)
        self.max_rows = int(max_rows)
        self._runs: OrderedDict[str, StoredRun] = OrderedDict()
        self._lock = threading.Lock()

    def add(self, run: Run) -> StoredRun:
        """Keep ``run`` under a new id; drop the oldest runs beyond the limits (the new run
        always stays)."""
        stored = StoredRun(secrets.token_hex(6),
                           datetime.now(UTC).isoformat(timespec="seconds"), run)
        with self._lock:
            self._runs[stored.run_id] = stored
            while len(self._runs) > 1 and (
                    len(self._runs) > self.max_runs
                    or sum(r.rows for r in self._runs.values()) > self.max_rows):
                self._runs.popitem(last=False)
        return stored

    def get(self, run_id: str) -> StoredRun | None:
        """The run of that id, or None (unknown, or dropped)."""
        with self._lock:
            return self._runs.get(run_id)

    def newest_first(self) -> list[StoredRun]:
        """Every run kept, newest first."""
        with self._lock:
            return list(reversed(self._runs.values()))
