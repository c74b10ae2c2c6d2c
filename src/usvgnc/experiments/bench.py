"""Throughput benchmarks of the closed loop (``usvgnc bench``, SPEC 3.4 and 4).

Every figure is vehicle-steps per second of the full closed loop: path query, guidance,
speed adaptation, dynamic controllers and RK4 dynamics, with ideal navigation; the paper's
law on Charlie, and by law (on Charlie) and by plant (with the paper's law). The same mix
with EKF navigation (simulated GPS, compass and gyro, the filter in the loop) is timed
too, with the cost of one step split into its parts (:func:`ekf_breakdown`); so is an
ideal-navigation step (:func:`step_breakdown`).

``lane_width`` is :data:`usvgnc.experiments.batch.LANE_WIDTH`, the vehicles one batch loop
advances together (one: see there and ``benchmarks/README.md`` for why).
"""

from __future__ import annotations

import math
import time

import numba
import numpy as np

from usvgnc._jit import borrowing_kernel, kernel, standalone_kernel
from usvgnc.control.contract import plant_control
from usvgnc.experiments.batch import LANE_WIDTH, build_batch, run_built_batch
from usvgnc.guidance import LAWS
from usvgnc.guidance.mission import guidance_step
from usvgnc.metrics.basic import CONVERGED_Y1_M, accumulate, initial_accumulator
from usvgnc.navigation.ekf import (
    ICE,
    ICN,
    IPSI,
    IR,
    IX,
    IY,
    ekf_predict_compact,
    ekf_update_compass_compact,
    ekf_update_gps_compact,
    ekf_update_gyro_compact,
)
from usvgnc.navigation.step import navigation_step_in_place, own_nav_state
from usvgnc.paths.core import Path
from usvgnc.sim.kernel import COLUMNS, allocate_record, ideal_navigation, run_closed_loop
from usvgnc.sim.scenario import parse_scenario
from usvgnc.sim.simulate import build_sim, path_arrays_for
from usvgnc.vehicles import PLANTS
from usvgnc.vehicles.charlie import VehicleState
from usvgnc.vehicles.plant import plant_actuate, plant_step

__all__ = ["batch_steps_per_s", "ekf_breakdown", "run_benchmarks", "step_breakdown"]

_DURATION_S = 300.0
_DT = 0.1


def _scenario(i: int, duration: float = _DURATION_S, law: str = "lapierre",
              plant: str = "charlie", ekf: bool = False):
    """A varied but deterministic approach to the paper's bell path (the paper's law on
    Charlie unless ``law`` and ``plant`` say otherwise); ``ekf``: on the filter's estimates
    from the default sensors, sensor noise seeded by ``i``."""
    guidance = {"law": law}
    if law == "lapierre":
        guidance["psi_a_deg"] = 30.0 + (i % 61)
    simulation = {"duration": duration, "dt": _DT}
    spec = {
        "vehicle": {"model": plant},
        "path": {"kind": "bell", "variant": "paper"},
        "initial": {"x": -20.0 + (i % 7), "y": -25.0 + (i % 11), "psi_deg": 40.0 + i % 40},
        "guidance": guidance,
        "speed": {"adaptation": bool(i % 2)},
        "mission": {"end": "circle"},
        "simulation": simulation,
    }
    if ekf:
        spec["navigation"] = {"mode": "ekf"}
        simulation["seed"] = i
    return parse_scenario(spec)


def _best_of(fn, repeats: int) -> float:
    best = math.inf
    for _ in range(repeats):
        t0 = time.perf_counter()
        fn()
        best = min(best, time.perf_counter() - t0)
    return best


def single_steps_per_s(repeats: int = 5) -> float:
    """The plain single-vehicle simulator (compiled loop writing every record)."""
    sc = _scenario(1)
    sp, path, st, noise = build_sim(sc)
    arrays = path_arrays_for(sc, path)
    out = allocate_record(round(_DURATION_S / _DT) + 1)
    run_closed_loop(sp, arrays, noise, st, out)  # compile / warm
    return out.shape[0] / _best_of(lambda: run_closed_loop(sp, arrays, noise, st, out),
                                   repeats)


def batch_steps_per_s(n_vehicles: int, threads: int | None, repeats: int = 3,
                      law: str = "lapierre", plant: str = "charlie",
                      ekf: bool = False) -> float:
    """Batched closed loop, metrics folded online, on ``threads`` threads (``ekf``: on the
    filter's estimates; 64 distinct vehicles at most, repeated)."""
    distinct = build_batch([_scenario(i, law=law, plant=plant, ekf=ekf)
                            for i in range(min(n_vehicles, 64))])
    batch = distinct.take(np.arange(n_vehicles) % len(distinct))
    run_built_batch(distinct.take(np.arange(min(2, len(distinct)))), threads)  # warm
    steps = float(np.sum(batch.n_steps))
    return steps / _best_of(lambda: run_built_batch(batch, threads), repeats)


def _wavy_path(n_points: int, spacing_m: float = 5.0) -> Path:
    """A gently meandering path of ``n_points`` samples ``spacing_m`` apart."""
    s = np.arange(n_points) * spacing_m
    c = 0.02 * np.sin(2.0 * np.pi * s / 400.0)
    psi = np.concatenate([[0.0], np.cumsum(0.5 * (c[1:] + c[:-1]) * np.diff(s))])
    dx = np.cos(psi)
    dy = np.sin(psi)
    x = np.concatenate([[0.0], np.cumsum(0.5 * (dx[1:] + dx[:-1]) * np.diff(s))])
    y = np.concatenate([[0.0], np.cumsum(0.5 * (dy[1:] + dy[:-1]) * np.diff(s))])
    return Path(s, x, y, psi, c)


def path_length_ratio(repeats: int = 5) -> dict:
    """Per-step cost on a 1,000,000-point path over a 100-point path (same spacing), both
    with the preview tables the simulator builds; the two are timed alternately (best of
    ``repeats`` each) so that drifting machine load does not favour either."""
    sc = parse_scenario({"path": {"kind": "line", "points": [[0.0, 0.0], [1.0, 0.0]]},
                         "initial": {"x": 0.0, "y": -5.0, "psi_deg": 0.0},
                         "mission": {"end": "circle"},
                         "simulation": {"duration": 400.0, "dt": _DT}})
    sp, _, st, noise = build_sim(sc)
    out = allocate_record(round(400.0 / _DT) + 1)
    arrays = {n: path_arrays_for(sc, _wavy_path(n)) for n in (100, 1_000_000)}
    for a in arrays.values():
        run_closed_loop(sp, a, noise, st, out)  # compile / warm
    cost = dict.fromkeys(arrays, math.inf)
    for _ in range(repeats):
        for n, a in arrays.items():
            cost[n] = min(cost[n], _best_of(lambda a=a: run_closed_loop(sp, a, noise, st, out),
                                            1))
    return {"per_step_100_s": cost[100] / out.shape[0],
            "per_step_1e6_s": cost[1_000_000] / out.shape[0],
            "path_length_ratio": cost[1_000_000] / cost[100]}


def by_law_and_plant(n_batch: int, threads: int, repeats: int, laws=None,
                     plants=None) -> tuple[dict, dict]:
    """All-cores batch throughput of every law (or those named) on Charlie, and of the
    paper's law on every plant (or those named); each pair's loop compiles on first use."""
    by_law = {law: batch_steps_per_s(n_batch, threads, repeats, law=law)
              for law in (LAWS if laws is None else laws)}
    by_plant = {plant: batch_steps_per_s(n_batch, threads, repeats, plant=plant)
                for plant in (PLANTS if plants is None else plants)}
    return by_law, by_plant


@standalone_kernel
def _navigation_loop(nav_params, nav_state, truth, noise, dt):
    """The navigation step of the closed loop
    (:func:`~usvgnc.navigation.step.navigation_step_in_place`) over recorded true states,
    as the EKF loops run it: on a private copy of the state, without reference counting."""
    return _navigation_loop_owned(nav_params, own_nav_state(nav_state), truth, noise, dt)


@borrowing_kernel
def _navigation_loop_owned(nav_params, nav_state, truth, noise, dt):
    acc = 0.0
    for k in range(truth.shape[0]):
        veh = VehicleState(truth[k, 0], truth[k, 1], truth[k, 2], truth[k, 3], truth[k, 4],
                           truth[k, 5], truth[k, 6], truth[k, 7])
        nav_state, sol = navigation_step_in_place(nav_params, nav_state, veh, 0.0, 0.0,
                                                  veh.n, veh.delta, k, noise, dt)
        acc += sol.x
    return acc


@standalone_kernel
def _filter_loop(p, st, which, n_calls, dt):
    """``n_calls`` of one filter kernel on :class:`~usvgnc.navigation.ekf.CompactEkfState`
    (0 predict, 1 GPS, 2 compass, 3 gyro), each measurement at the estimate (accepted)."""
    acc = 0.0
    for _ in range(n_calls):
        if which == 0:
            st = ekf_predict_compact(p, st, 1.0, 0.01, dt)
        elif which == 1:
            st, _ = ekf_update_gps_compact(p, st, st.xhat[IX], st.xhat[IY])
        elif which == 2:
            st, _ = ekf_update_compass_compact(p, st, st.xhat[IPSI])
        else:
            st, _ = ekf_update_gyro_compact(p, st, st.xhat[IR])
        acc += st.xhat[ICN] + st.xhat[ICE]
    return acc


def ekf_breakdown(repeats: int = 3, n_calls: int = 200_000) -> dict:
    """Cost of the parts of an EKF step, ns, one thread (best of ``repeats``).

    ``navigation_step_ns``: the whole navigation step of the closed loop (sensors at 1 Hz
    GPS, 10 Hz compass and gyro as in the batch mix, prediction, updates) over a recorded
    closed-loop run; ``predict_ns``, ``update_gps_ns``, ``update_compass_ns``,
    ``update_gyro_ns``: one call of each filter kernel on the compact state (loading and
    storing it included; the navigation step loads and stores it once for all).
    """
    sc = _scenario(1, ekf=True)
    sp, path, st, noise = build_sim(sc)
    out = allocate_record(round(_DURATION_S / _DT) + 1)
    run_closed_loop(sp, path_arrays_for(sc, path), noise, st, out)
    truth = np.ascontiguousarray(out[:, [COLUMNS.index(c) for c in
                                         ("x", "y", "psi", "u", "v", "r", "delta", "n")]])
    nav, dt = st.nav, sp.dt
    _navigation_loop(sp.nav, nav, truth, noise, dt)  # compile / warm
    result = {"navigation_step_ns": 1e9 * _best_of(
        lambda: _navigation_loop(sp.nav, nav, truth, noise, dt), repeats) / truth.shape[0]}
    p = sp.nav.ekf
    ekf, _ = ekf_update_gps_compact(p, nav.ekf, nav.ekf.xhat[IX], nav.ekf.xhat[IY])
    ekf, _ = ekf_update_compass_compact(p, ekf, ekf.xhat[IPSI])  # both initialised
    for which, name in enumerate(("predict", "update_gps", "update_compass", "update_gyro")):
        _filter_loop(p, ekf, which, 1, dt)  # compile / warm
        result[f"{name}_ns"] = 1e9 * _best_of(
            lambda which=which: _filter_loop(p, ekf, which, n_calls, dt), repeats) / n_calls
    return result


_TRUTH = ("x", "y", "psi", "u", "v", "r", "delta", "n")
"""Columns of a recorded Charlie trajectory that rebuild its :class:`VehicleState`."""


@kernel
def _vehicle(truth, k):
    return VehicleState(truth[k, 0], truth[k, 1], truth[k, 2], truth[k, 3], truth[k, 4],
                        truth[k, 5], truth[k, 6], truth[k, 7])


@borrowing_kernel
def _navigation_part(sp, truth, reps):
    """:func:`~usvgnc.sim.kernel.ideal_navigation` of every recorded state."""
    acc = 0.0
    for _ in range(reps):
        for k in range(truth.shape[0]):
            acc += ideal_navigation(_vehicle(truth, k), sp.current_n, sp.current_e).vx
    return acc


@borrowing_kernel
def _guidance_part(sp, path, gui, truth, reps):
    """Navigation then the guidance step (path query, law, speed policy, path-end logic)
    on every recorded state, the guidance state carried along."""
    acc = 0.0
    period = sp.dt * sp.guidance_every
    for _ in range(reps):
        g = gui
        for k in range(truth.shape[0]):
            nav = ideal_navigation(_vehicle(truth, k), sp.current_n, sp.current_e)
            g, u_ref, r_ref, err = guidance_step(sp.law, sp.speed, sp.mission, g, nav, path,
                                                 period)
            acc += u_ref + r_ref + err.y1
    return acc


@borrowing_kernel
def _control_part(sp, truth, refs, reps):
    """The plant's dynamic controllers on the recorded references and states."""
    acc = 0.0
    for _ in range(reps):
        iu = 0.0
        ir = 0.0
        for k in range(truth.shape[0]):
            veh = _vehicle(truth, k)
            a, b, iu, ir, r_cmd = plant_control(sp.control, refs[k, 0], refs[k, 1], veh.u,
                                                veh.r, veh, iu, ir, sp.dt)
            acc += a + b + r_cmd
    return acc


@borrowing_kernel
def _dynamics_part(sp, truth, reps):
    """Actuators and the plant's integration over ``dt`` from every recorded state."""
    acc = 0.0
    for _ in range(reps):
        for k in range(truth.shape[0]):
            veh = _vehicle(truth, k)
            veh = plant_actuate(sp.vehicle, veh, veh.n, veh.delta, sp.dt)
            acc += plant_step(sp.vehicle, veh, sp.current_n, sp.current_e, sp.dt).x
    return acc


@borrowing_kernel
def _metrics_part(records, band, reps):
    """:func:`~usvgnc.metrics.basic.accumulate` over the recorded rows."""
    acc = 0.0
    for _ in range(reps):
        a = initial_accumulator()
        for k in range(records.shape[0]):
            a = accumulate(a, records[k], band)
        acc += a.distance
    return acc


def step_breakdown(repeats: int = 3, reps: int = 20) -> dict:
    """Cost of the parts of an ideal-navigation step, ns, one thread (best of ``repeats``).

    Each part runs alone, as compiled in the closed loop, over the states of a recorded
    run of the bench mix (the paper's law on Charlie, speed adaptation on):
    ``navigation_ns`` (the true state as a navigation solution), ``guidance_ns`` (path
    query, law, speed policy, path-end logic), ``control_ns`` (the dynamic controllers),
    ``dynamics_ns`` (actuators and the RK4 step), ``metrics_ns`` (the online metrics).
    The step's own cost is the 1-thread batch's; what the parts leave of it (the record,
    the state passed on, the loop) is the caller's to compute (:func:`run_benchmarks`
    reports 0 when the parts, timed alone, add up to more: in the loop they overlap).
    """
    sc = _scenario(1)
    sp, path, st, noise = build_sim(sc)
    arrays = path_arrays_for(sc, path)
    out = allocate_record(round(_DURATION_S / _DT) + 1)
    run_closed_loop(sp, arrays, noise, st, out)
    truth = np.ascontiguousarray(out[:, [COLUMNS.index(c) for c in _TRUTH]])
    refs = np.ascontiguousarray(out[:, [COLUMNS.index("u_ref"), COLUMNS.index("r_ref")]])
    band = CONVERGED_Y1_M
    parts = {
        "navigation": lambda n: _navigation_part(sp, truth, n),
        "guidance": lambda n: _guidance_part(sp, arrays, st.gui, truth, n),
        "control": lambda n: _control_part(sp, truth, refs, n),
        "dynamics": lambda n: _dynamics_part(sp, truth, n),
        "metrics": lambda n: _metrics_part(out, band, n),
    }
    result = {}
    for name, fn in parts.items():
        fn(1)  # compile / warm
        result[f"{name}_ns"] = 1e9 * _best_of(lambda fn=fn: fn(reps), repeats) / (
            reps * out.shape[0])
    result["guidance_ns"] -= result["navigation_ns"]  # its loop navigates too
    return result


def run_benchmarks(n_batch: int = 10_000, quick: bool = False, laws=None,
                   plants=None) -> dict:
    """All throughput figures of SPEC 3.4 as one JSON-ready dict (``laws``, ``plants``:
    the ones timed by law and by plant, default all registered)."""
    repeats = 1 if quick else 3
    single = single_steps_per_s(repeats + 2)
    one = batch_steps_per_s(n_batch, 1, repeats)
    cores = numba.config.NUMBA_NUM_THREADS
    allc = batch_steps_per_s(n_batch, cores, repeats)
    lengths = path_length_ratio(repeats + 2)
    by_law, by_plant = by_law_and_plant(n_batch, cores, repeats, laws, plants)
    ekf_one = batch_steps_per_s(n_batch, 1, repeats, ekf=True)
    ekf_all = batch_steps_per_s(n_batch, cores, repeats, ekf=True)
    parts = ekf_breakdown(repeats, 20_000 if quick else 200_000)
    step = step_breakdown(repeats, 5 if quick else 20)
    step_ns = 1e9 / one
    return {
        "single_steps_per_s": single,
        "batch_1thread_steps_per_s": one,
        "batch_all_cores_steps_per_s": allc,
        "batch_vehicles": n_batch,
        "threads": cores,
        "batch_over_single": allc / single,
        "lane_width": LANE_WIDTH,
        "step_ns": step_ns,
        "step_navigation_ns": step["navigation_ns"],
        "step_guidance_ns": step["guidance_ns"],
        "step_control_ns": step["control_ns"],
        "step_dynamics_ns": step["dynamics_ns"],
        "step_metrics_ns": step["metrics_ns"],
        "step_rest_ns": max(step_ns - sum(step.values()), 0.0),
        "path_length_ratio": lengths["path_length_ratio"],
        "per_step_100_point_path_ns": lengths["per_step_100_s"] * 1e9,
        "per_step_1e6_point_path_ns": lengths["per_step_1e6_s"] * 1e9,
        "batch_all_cores_steps_per_s_by_law": by_law,
        "batch_all_cores_steps_per_s_by_plant": by_plant,
        "batch_ekf_1thread_steps_per_s": ekf_one,
        "batch_ekf_all_cores_steps_per_s": ekf_all,
        "ekf_step_ns": 1e9 / ekf_one,
        "ekf_navigation_step_ns": parts["navigation_step_ns"],
        "ekf_rest_of_step_ns": 1e9 / ekf_one - parts["navigation_step_ns"],
        "ekf_predict_ns": parts["predict_ns"],
        "ekf_update_gps_ns": parts["update_gps_ns"],
        "ekf_update_compass_ns": parts["update_compass_ns"],
        "ekf_update_gyro_ns": parts["update_gyro_ns"],
    }
