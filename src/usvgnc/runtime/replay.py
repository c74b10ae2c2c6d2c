"""Replay of a run's MCAP log: its trajectory, metrics and figure (``usvgnc replay``).

A log from a boat (``usvgnc run``), from ``usvgnc sitl`` driven by ``usvgnc run``, or from
a simulated run (``usvgnc simulate --mcap``) is read back (:func:`~usvgnc.runtime.log.
read_log`, tolerant of a file cut short) and turned into the files of ``usvgnc
simulate``: ``trajectory.csv``, ``columns.json``, ``metrics.json``, ``plot.png``, written
by the same code (:func:`usvgnc.experiments.single.render_run_files`,
:func:`~usvgnc.experiments.single.write_run_dir`).

The trajectory has one row per guidance step: each ``/guidance`` message with the
``/navigation`` message of that step (the latest at or before it, within one guidance
period) and, when the log has it (simulated runs), the ``/vehicle`` true state:

- ``x, y, psi, u, v, r, n, delta``: the true state from ``/vehicle``; without it (a boat)
  the navigation solution for ``x .. r`` and NaN for ``v``, ``n``, ``delta``;
- ``s1``, ``y1``: the errors of that position from the step's path point P
  (``x_p``, ``y_p``, ``psi_f`` of ``/guidance``); ``s1_hat``, ``y1_hat``: those guidance
  computed (``/guidance`` ``s1``, ``y1``);
- ``U``, ``chi``, ``beta``: speed and course over ground as navigation knew them (the log
  has no true current), ``beta`` as guidance computed it;
- ``x_hat .. current_e_hat``: the navigation solution; ``gps_age_s``: its fix age;
- ``s, phi, u_ref, r_ref, s_dot, c_c, psi_f, mode, leg, direction``: from ``/guidance``;
- ``lat_deg``, ``lon_deg`` of ``(x, y)`` when the log has a geodetic origin.

Metrics (:func:`usvgnc.metrics.basic.run_metrics`, the metrics of ``simulate``) are
computed from what the vehicle knew: position, surge and ground speed of the navigation
solution and the cross-track error guidance computed. For a simulated log with ideal
navigation that is the truth; with the EKF it is the estimate (``simulate`` computes them
from the true state). They are computed at the guidance rate (``simulate``: every
simulation step); ``nav_degraded`` is ``fix_age_s`` above the configuration's
``navigation.gps_timeout_s`` (scenarios) or ``runtime.nav_timeout_s`` (default 2 s).
``metrics.json`` also holds, under ``"runtime"``, what the log says of the run itself:
its source, the log's completeness, messages per topic, the events, the loop's timing
(latency p50 / p99, deadline misses), the commands, and one entry per ``/path`` with the
metrics of the time it was followed.
"""

from __future__ import annotations

import math
import os
from collections import Counter
from dataclasses import dataclass, field
from pathlib import Path as FsPath

import numpy as np
import pandas as pd

from usvgnc.errors import ConfigError, PathError
from usvgnc.experiments.outputs import trajectory_frame
from usvgnc.experiments.single import (
    check_out_dir,
    output_options,
    render_run_files,
    write_run_dir,
)
from usvgnc.metrics.basic import run_metrics
from usvgnc.paths.core import Path
from usvgnc.runtime.log import LogData, config_value, path_of_message, read_log
from usvgnc.sim.kernel import COLUMNS

__all__ = ["METRICS_BASIS", "Replay", "replay_log", "replay_to_dir"]

METRICS_BASIS = ("navigation solution and guidance errors (what the vehicle knew), at the "
                 "guidance rate")
"""What the metrics of a replayed log are computed from (``runtime.metrics_from``)."""
DEFAULT_NAV_TIMEOUT_S = 2.0
"""Fix age (s) above which navigation counts as degraded when the log's configuration
names no timeout (``usvgnc run``'s default)."""
_MAX_EVENTS = 1000
"""Most events listed in ``metrics.json`` (the count is always complete)."""

_FRAME_EXTRAS = ("s_dot", "c_c", "psi_f", "mode", "leg", "direction", "s1_hat", "y1_hat",
                 "gps_age_s", "nav_degraded")
"""Columns after the SPEC 3.2 contract and the navigation estimates that a log gives."""


@dataclass(frozen=True, eq=False)
class Replay:
    """A replayed log: trajectory, metrics, the path for the figure, what was read.

    Attributes
    ----------
    trajectory : pandas.DataFrame
        One row per guidance step (module docstring), units in ``attrs["units"]``.
    metrics : dict
        The metrics of ``metrics.json``: those of ``usvgnc simulate``
        (:data:`usvgnc.metrics.basic.METRIC_KEYS`) and ``"runtime"``.
    path : Path
        The last path of the log (the figure's).
    log : LogData
        The messages read and the log's problems.
    file : str
        The log file.
    """

    trajectory: pd.DataFrame = field(repr=False)
    metrics: dict = field(repr=False)
    path: Path
    log: LogData = field(repr=False)
    file: str

    @property
    def title(self) -> str:
        """Figure title: the log's file name."""
        return FsPath(self.file).name


def _frame(data: LogData, topic: str) -> pd.DataFrame:
    frame = data.frame(topic).drop(columns="log_time_ns")
    return frame.sort_values("t", kind="stable").drop_duplicates("t", keep="last")


def _meta(data: LogData) -> dict:
    return data["/meta"][-1] if data["/meta"] else {}


def _period_s(data: LogData, guidance: pd.DataFrame) -> float:
    """The guidance period: ``1 / rate_hz`` of ``/meta``, else the median step."""
    rate = _meta(data).get("rate_hz")
    if isinstance(rate, int | float) and rate > 0:
        return 1.0 / rate
    steps = np.diff(guidance["t"].to_numpy())
    return float(np.median(steps)) if steps.size else 1.0


def _nav_timeout_s(data: LogData) -> float:
    value = config_value(_meta(data).get("config", ""), "navigation.gps_timeout_s",
                         "runtime.nav_timeout_s")
    return float(value) if isinstance(value, int | float) else DEFAULT_NAV_TIMEOUT_S


def _percentile(values: np.ndarray, q: float) -> float | None:
    return float(np.percentile(values, q)) if values.size else None


def _finite(x) -> float | None:
    return None if x is None or not math.isfinite(x) else float(x)


def _rows(data: LogData, period_s: float) -> tuple[pd.DataFrame, int]:
    """Guidance steps with their navigation (and true state): ``(rows, unmatched)``."""
    guidance = _frame(data, "/guidance")
    nav = _frame(data, "/navigation").add_prefix("nav_").rename(columns={"nav_t": "t"})
    rows = pd.merge_asof(guidance, nav, on="t", direction="backward",
                         tolerance=period_s * (1.0 + 1e-6))
    matched = rows["nav_x"].notna().to_numpy()
    rows = rows[matched].reset_index(drop=True)
    if data["/vehicle"]:
        veh = _frame(data, "/vehicle").add_prefix("veh_").rename(columns={"veh_t": "t"})
        rows = pd.merge_asof(rows, veh, on="t", direction="nearest",
                             tolerance=period_s / 2.0)
    return rows, int((~matched).sum())


def _columns(rows: pd.DataFrame, has_truth: bool, nav_timeout_s: float
             ) -> tuple[dict[str, np.ndarray], dict[str, np.ndarray]]:
    """``(trajectory columns, metric columns)``: the frame's columns (module docstring)
    and the same with the navigation solution in place of the true state."""
    def col(name: str) -> np.ndarray:
        return rows[name].to_numpy(dtype=float)

    n = len(rows)
    nan = np.full(n, np.nan)
    vx, vy = col("nav_vx"), col("nav_vy")
    psi_f = col("psi_f")
    cf, sf = np.cos(psi_f), np.sin(psi_f)
    c = {
        "t": col("t"), "U": np.hypot(vx, vy), "chi": np.arctan2(vy, vx),
        "s": col("s"), "beta": col("beta"), "phi": col("phi"), "u_ref": col("u_ref"),
        "r_ref": col("r_ref"), "x_hat": col("nav_x"), "y_hat": col("nav_y"),
        "psi_hat": col("nav_psi"), "u_hat": col("nav_u"), "r_hat": col("nav_r"),
        "current_n_hat": col("nav_current_n"), "current_e_hat": col("nav_current_e"),
        "s_dot": col("s_dot"), "c_c": col("c_c"), "psi_f": psi_f,
        "mode": col("mode"), "leg": col("leg"), "direction": col("direction"),
        "s1_hat": col("s1"), "y1_hat": col("y1"), "gps_age_s": col("nav_fix_age_s"),
    }
    c["nav_degraded"] = (c["gps_age_s"] > nav_timeout_s).astype(float)
    truth = has_truth and rows["veh_x"].notna().all()
    for name, nav_name in (("x", "x_hat"), ("y", "y_hat"), ("psi", "psi_hat"),
                           ("u", "u_hat"), ("r", "r_hat")):
        c[name] = col(f"veh_{name}") if truth else c[nav_name]
    for name in ("v", "n", "delta"):
        c[name] = col(f"veh_{name}") if truth else nan
    dx, dy = c["x"] - col("x_p"), c["y"] - col("y_p")
    c["s1"] = cf * dx + sf * dy if truth else c["s1_hat"]
    c["y1"] = -sf * dx + cf * dy if truth else c["y1_hat"]
    # What the vehicle knew, for the metrics (every column of the record; those the
    # metrics do not read are the frame's or zero).
    zeros = np.zeros(n)
    known = {name: c.get(name, zeros) for name in COLUMNS}
    known.update(x=c["x_hat"], y=c["y_hat"], psi=c["psi_hat"], u=c["u_hat"], r=c["r_hat"],
                 s1=c["s1_hat"], y1=c["y1_hat"])
    return c, known


def _metrics(known: dict[str, np.ndarray], period_s: float) -> dict:
    """:func:`run_metrics` of the rows, its step-sum metrics scaled to the guidance period
    (``run_metrics`` takes the step from the first two rows; a live log's steps jitter)."""
    metrics = run_metrics(known)
    t = known["t"]
    dt0 = float(t[1] - t[0]) if t.size > 1 else 0.0
    if dt0 > 0.0 and abs(dt0 - period_s) > 1e-9 * period_s:
        for key in ("distance_along_path_m", "nav_degraded_s"):
            if metrics.get(key) is not None:
                metrics[key] = metrics[key] * period_s / dt0
    return metrics


def _slice(known: dict[str, np.ndarray], keep: np.ndarray) -> dict[str, np.ndarray]:
    return {name: a[keep] for name, a in known.items()}


def _runtime(data: LogData, known: dict, period_s: float, unmatched: int,
             paths: list[dict]) -> dict:
    """The ``"runtime"`` entry of ``metrics.json``: what the log says of the run."""
    meta = _meta(data)
    timing = _frame(data, "/timing")
    latency = timing["latency_s"].to_numpy(dtype=float)
    period = timing["period_s"].to_numpy(dtype=float)
    commands = data["/command"]
    events = sorted(data["/event"], key=lambda e: e["t"])
    t = known["t"]
    segments = []
    for i, msg in enumerate(paths):
        t_end = paths[i + 1]["t"] if i + 1 < len(paths) else math.inf
        keep = (t >= msg["t"]) & (t < t_end)
        segments.append({
            "t_s": float(msg["t"]), "length_m": float(msg["length_m"]),
            "closed": bool(msg["closed"]), "samples": len(msg["s"]),
            "steps": int(keep.sum()),
            "metrics": _metrics(_slice(known, keep), period_s) if keep.sum() >= 1 else None,
        })
    return {
        "metrics_from": METRICS_BASIS,
        "source": meta.get("source"), "version": meta.get("version"),
        "law": meta.get("law"), "plant": meta.get("plant"), "rate_hz": meta.get("rate_hz"),
        "start_unix_s": meta.get("start_unix_s"),
        "origin": (None if meta.get("origin_lat_deg") is None
                   else [meta["origin_lat_deg"], meta["origin_lon_deg"]]),
        "log": {
            "complete": data.complete, "truncated_bytes": data.truncated_bytes,
            "damaged_records": data.damaged_records, "invalid_messages":
            data.invalid_messages, "problems": data.problems(),
            "messages": {topic: len(m) for topic, m in data.messages.items()},
            "other_topics": dict(data.other_topics),
            "guidance_steps": int(t.size), "guidance_without_navigation": unmatched,
        },
        "timing": {
            "steps": int(latency.size),
            "latency_p50_s": _percentile(latency, 50), "latency_p99_s":
            _percentile(latency, 99), "latency_max_s": _finite(latency.max())
            if latency.size else None,
            "period_mean_s": _finite(period.mean()) if period.size else None,
            "period_max_s": _finite(period.max()) if period.size else None,
            "deadline_misses": int(timing["missed"].max()) if latency.size else 0,
        },
        "commands": {
            "sent": sum(1 for c in commands if c["sent"]),
            "not_sent": sum(1 for c in commands if not c["sent"]),
            "reasons": dict(Counter(c["reason"] for c in commands)),
        },
        "events_total": len(events),
        "events": [{"t": e["t"], "kind": e["kind"], "detail": e["detail"]}
                   for e in events[:_MAX_EVENTS]],
        "paths": segments,
    }


def replay_log(file: str | os.PathLike) -> Replay:
    """Rebuild a run from its MCAP log: trajectory, metrics, path (module docstring).

    Parameters
    ----------
    file : str or os.PathLike
        The log (``usvgnc run``, ``usvgnc sitl`` + ``run``, ``simulate --mcap``).

    Returns
    -------
    Replay

    Raises
    ------
    ConfigError
        No such file, not an MCAP file, or a log without the messages a replay needs
        (``/path``, ``/guidance`` with ``/navigation``): one line naming the file.
    """
    data = read_log(file)
    name = data.file
    if not data["/path"]:
        raise ConfigError(f"{name}: no /path message: not a usvgnc run log, or the run "
                          "ended before its first path")
    if not data["/guidance"] or not data["/navigation"]:
        raise ConfigError(f"{name}: no /guidance or /navigation message: the run made no "
                          "guidance step")
    paths = sorted(data["/path"], key=lambda m: m["t"])
    try:
        path = path_of_message(paths[-1])
    except PathError as exc:
        raise ConfigError(f"{name}: /path at t = {paths[-1]['t']:g} s: {exc}") from None
    guidance = _frame(data, "/guidance")
    period_s = _period_s(data, guidance)
    rows, unmatched = _rows(data, period_s)
    if rows.empty:
        raise ConfigError(f"{name}: no /guidance message has the /navigation of its step")
    columns, known = _columns(rows, bool(data["/vehicle"]), _nav_timeout_s(data))
    metrics = _metrics(known, period_s)
    metrics["runtime"] = _runtime(data, known, period_s, unmatched, paths)
    meta = _meta(data)
    origin = (None if meta.get("origin_lat_deg") is None
              else (float(meta["origin_lat_deg"]), float(meta["origin_lon_deg"])))
    full = trajectory_frame({name_: columns.get(name_, np.full(len(rows), np.nan))
                             for name_ in COLUMNS}, origin)
    keep = [c for c in full.columns if c in columns or c in ("lat_deg", "lon_deg")]
    order = [c for c in COLUMNS[:25] if c in keep] + \
        [c for c in _FRAME_EXTRAS if c in keep] + \
        [c for c in ("lat_deg", "lon_deg") if c in keep]
    frame = full[order].copy()
    frame.attrs["units"] = {c: full.attrs["units"][c] for c in order}
    return Replay(frame, metrics, path, data, name)


def replay_to_dir(file: str | os.PathLike, out_dir: str | os.PathLike, *,
                  format: str = "csv", every: int = 1, force: bool = False) -> Replay:
    """Replay a log and write the files of ``usvgnc simulate`` into ``out_dir``.

    ``trajectory.csv`` (or ``.parquet``), ``columns.json``, ``metrics.json``,
    ``plot.png`` and the marker, with the rules of ``simulate`` for the directory (new,
    empty, or usvgnc's; ``force`` otherwise). Options are checked before the log is read.

    Raises
    ------
    ConfigError
        A bad option or directory, or a log that cannot be replayed (:func:`replay_log`).
    """
    options = output_options(format, every, (), None, str(file))
    check_out_dir(out_dir, force)
    replay = replay_log(file)
    files = render_run_files(replay.trajectory, replay.metrics, replay.path, replay.title,
                             options)
    write_run_dir(out_dir, files, force, command="replay")
    return replay
