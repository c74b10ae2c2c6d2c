"""What the commands share: the consoles, the one-line failure, and the small tables of
figures they print (value, unit and what each one is)."""

from collections.abc import Iterable

import typer
from rich.console import Console
from rich.table import Table
from rich.text import Text

__all__ = ["BENCH_NOTE", "COMPILE_NOTE", "bench_rows", "console", "err_console", "fail",
           "figures_table", "run_rows"]

console = Console(emoji=False)
err_console = Console(stderr=True, emoji=False)
"""No emoji codes: a file named ``a:x:b.toml`` prints as it is (rich's ``:x:`` is an emoji,
even with ``markup=False``)."""

COMPILE_NOTE = "Compiling kernels: about a minute the first time, cached afterwards."
"""Said before a run that compiles the closed loop (numba), so a first wait is explained."""


def fail(message: str, code: int = 2) -> None:
    """Print ``error: message`` on one line to stderr and exit with ``code`` (2: bad input)."""
    err_console.print(f"error: {message}", markup=False, highlight=False, soft_wrap=True)
    raise typer.Exit(code=code)


def figures_table(rows: Iterable[tuple[str, str, str, str]], what: str = "figure") -> Table:
    """A small table of figures: one ``(name, value, unit, meaning)`` per row, ``what``
    over the names. Values are right-aligned; no cell is read as rich markup."""
    table = Table(show_edge=False, pad_edge=False, header_style="bold")
    table.add_column(what, no_wrap=True)
    table.add_column("value", justify="right", no_wrap=True)
    table.add_column("unit", no_wrap=True)
    table.add_column("what it is")
    for name, value, unit, meaning in rows:
        table.add_row(*(Text(c) for c in (name, value, unit, meaning)))
    return table


_RUN_FIGURES = (
    ("max_abs_y1_m", "m", "largest cross-track error |y1| while following the path"),
    ("t_converged_s", "s", "time from which |y1| stays within {band} m (after the last U-turn)"),
    ("rms_y1_after_convergence_m", "m", "RMS cross-track error from that time on"),
    ("mean_surge_m_s", "m/s", "mean surge speed through the water"),
    ("distance_along_path_m", "m", "distance the virtual target travelled along the path, "
                                   "all legs"),
    ("distance_over_ground_m", "m", "length of the vehicle's track"),
)


def run_rows(metrics: dict) -> list[tuple[str, str, str, str]]:
    """The headline metrics of a run as :func:`figures_table` rows (``-``: none)."""
    band = metrics.get("convergence_band_m")
    rows = []
    for key, unit, meaning in _RUN_FIGURES:
        value = metrics.get(key)
        rows.append((key, "-" if value is None else f"{value:.3f}", unit,
                     meaning.format(band="the band" if band is None else f"{band:g}")))
    return rows


_BENCH_FIGURES = {
    "single_steps_per_s": ("single vehicle", "the plain simulator: one vehicle, every step "
                                             "recorded"),
    "batch_1thread_steps_per_s": ("batch, 1 thread", "{vehicles} at once on one thread, "
                                  "metrics folded in as they run, nothing recorded"),
    "batch_all_cores_steps_per_s": ("batch, all threads", "the same batch on {threads}"),
    "batch_over_single": ("batch / single", "the all-threads batch over the single-vehicle "
                                            "simulator"),
    "lane_width": ("lane width", "vehicles one compiled batch loop advances together"),
    "step_ns": ("step", "one closed-loop step with ideal navigation (1-thread batch)"),
    "step_navigation_ns": ("  ideal navigation", "the true state as the navigation "
                           "solution"),
    "step_guidance_ns": ("  guidance", "path query, guidance law, speed adaptation, "
                         "path-end logic"),
    "step_control_ns": ("  dynamic controllers", "the plant's surge and yaw-rate loops"),
    "step_dynamics_ns": ("  actuators and dynamics", "actuator limits and the plant's RK4 "
                         "step"),
    "step_metrics_ns": ("  online metrics", "the run's metrics folded in"),
    "step_rest_ns": ("  record and loop", "what the parts leave of the step: its record, "
                     "its state passed on, the loop"),
    "path_length_ratio": ("path length ratio", "cost of a step on a 1,000,000-point path "
                          "over a 100-point path (1: independent of the path's length)"),
    "per_step_100_point_path_ns": ("step, 100-point path", "one step of the single "
                                   "simulator"),
    "per_step_1e6_point_path_ns": ("step, 1e6-point path", "one step of the single "
                                   "simulator on a 1,000,000-point path"),
    "batch_ekf_1thread_steps_per_s": ("batch EKF, 1 thread", "the batch on one thread with "
                                      "EKF navigation (GPS, compass and gyro simulated)"),
    "batch_ekf_all_cores_steps_per_s": ("batch EKF, all threads", "the EKF batch on "
                                        "{threads}"),
    "ekf_step_ns": ("EKF step", "one closed-loop step with EKF navigation (1-thread batch)"),
    "ekf_navigation_step_ns": ("  navigation part", "sensors, EKF predict and updates of one "
                               "step"),
    "ekf_rest_of_step_ns": ("  rest of the step", "guidance, control, dynamics and metrics "
                            "of one EKF step"),
    "ekf_predict_ns": ("  EKF predict", "one prediction of the filter"),
    "ekf_update_gps_ns": ("  EKF GPS update", "one GPS fix fused"),
    "ekf_update_compass_ns": ("  EKF compass update", "one compass reading fused"),
    "ekf_update_gyro_ns": ("  EKF gyro update", "one gyro reading fused"),
}
_BENCH_GROUPS = {
    "batch_all_cores_steps_per_s_by_law": ("law {}", "the batch on all threads, this "
                                           "guidance law on Charlie"),
    "batch_all_cores_steps_per_s_by_plant": ("plant {}", "the batch on all threads, the "
                                             "paper's law on this plant"),
}
BENCH_NOTE = ("Throughput of the whole closed loop (path query, guidance, speed adaptation, "
              "controllers, dynamics; ideal navigation unless a row says EKF). A step "
              "advances one vehicle by dt = 0.1 s.")


def _bench_value(key: str, value: float) -> tuple[str, str]:
    if key == "lane_width":
        return f"{value}", "vehicles"
    if key.endswith("steps_per_s"):
        return f"{value / 1e6:.2f}", "million steps/s"
    if key.endswith("_ns"):
        return f"{value:.0f}", "ns"
    return f"{value:.2f}", "x"


def _count(n, word: str) -> str:
    return f"{n:,} {word}{'' if n == 1 else 's'}" if isinstance(n, int) else f"the {word}s"


def _runtime_rows(rate: str, v: dict) -> list[tuple[str, str, str, str]]:
    where = f"the real-time loop at {rate.replace('hz', ' Hz')}, {v['periods']} periods"
    step = "deadline to the end of the period's work"
    guidance = "the compiled guidance step alone"
    return [
        (f"loop {rate} step p50", f"{v['step_p50_ms']:.3f}", "ms", f"{where}: {step}"),
        (f"loop {rate} step p99", f"{v['step_p99_ms']:.3f}", "ms", f"{where}: {step}"),
        (f"loop {rate} guidance p50", f"{v['guidance_p50_ms']:.3f}", "ms",
         f"{where}: {guidance}"),
        (f"loop {rate} guidance p99", f"{v['guidance_p99_ms']:.3f}", "ms",
         f"{where}: {guidance}"),
        (f"loop {rate} missed", f"{v['missed']}", "deadlines", where),
    ]


def bench_rows(result: dict) -> list[tuple[str, str, str, str]]:
    """The figures of ``usvgnc bench`` as :func:`figures_table` rows, with units."""
    rows = []
    for key, value in result.items():
        if key in _BENCH_GROUPS:
            label, meaning = _BENCH_GROUPS[key]
            for name, v in value.items():
                rows.append((label.format(name), *_bench_value("steps_per_s", v), meaning))
        elif key in _BENCH_FIGURES:
            label, meaning = _BENCH_FIGURES[key]
            rows.append((label, *_bench_value(key, value), meaning.format(
                vehicles=_count(result.get("batch_vehicles"), "vehicle"),
                threads=_count(result.get("threads"), "thread"))))
        elif key.startswith("runtime_") and isinstance(value, dict):
            rows.extend(_runtime_rows(key.removeprefix("runtime_"), value))
        elif key not in ("batch_vehicles", "threads"):  # in the meanings above
            rows.append((key, f"{value}", "", ""))
    return rows
