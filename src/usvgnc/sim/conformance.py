"""Conformance checkers for the two families of interchangeable parts: guidance laws and
plants (with their controllers), in the spirit of Gymnasium's environment checker.

:func:`check_law` and :func:`check_plant` run a registered part through random states
and degenerate inputs and raise :class:`ConformanceError` listing every violation of its
contract (:mod:`usvgnc.guidance.law`, :mod:`usvgnc.vehicles.plant`,
:mod:`usvgnc.control.contract`). The test suite runs them over every registered law and
plant; a new law or plant is checked the day it is registered.

What they check, for a law: the default parameters build and have the registered type;
outputs (a 12-tuple) are finite on random states on a line, an arc and a polyline with a
corner, in both directions; returned angles are wrapped to (-pi, pi]; the state keeps its
type; the step is deterministic; degenerate inputs (zero speed, on the path, at a corner,
at the centre of curvature) give finite outputs; a vehicle on a straight line, on it and
heading along it, gets ``r_ref = 0`` and ``y1 = 0``; and the command across the +-pi cut is
continuous (a heading of ``pi - e`` and of ``-pi + e`` on a path heading south give small
yaw rates of opposite sense).

For a plant: defaults, initial state (fields ``x, y, psi, u, v, r`` first, surge as asked),
finite and wrapped outputs of every kernel on random states and commands, determinism, a
boat at rest with the propellers off stays at rest in still water and drifts with the
current, and the controllers' outputs are finite and stop the propellers at ``u_ref = 0``.
"""

from __future__ import annotations

import math
from collections.abc import Iterable

import numpy as np

from usvgnc.control.contract import CONTROLLERS, plant_control
from usvgnc.guidance.law import LAWS, LawSpec, law_initial_state, law_step
from usvgnc.guidance.types import NavSolution
from usvgnc.paths import builders
from usvgnc.vehicles.plant import (
    PLANTS,
    PlantSpec,
    plant_actuate,
    plant_columns,
    plant_disturb,
    plant_inputs,
    plant_step,
    surge_acceleration,
    surge_acceleration_du,
    yaw_acceleration,
    yaw_acceleration_dr,
)

__all__ = ["ConformanceError", "check_all", "check_law", "check_plant"]

_LAW_OUTPUTS = ("state", "r_ref", "s_dot", "s1", "y1", "beta", "phi", "c_c", "psi_f",
                "x_p", "y_p", "hint")
_ANGLES = ("beta", "phi", "psi_f")
_DT = 0.1


class ConformanceError(AssertionError):
    """A law or plant breaks its contract; ``problems`` lists every violation found (the
    message shows the first few)."""

    def __init__(self, name: str, problems: list[str]):
        super().__init__(_report(name, problems))
        self.problems = problems


def _finite_leaves(value) -> bool:
    if isinstance(value, tuple):
        return all(_finite_leaves(v) for v in value)
    return isinstance(value, bool | int | float | np.number) and math.isfinite(float(value))


def _wrapped(a: float) -> bool:
    return -math.pi < a <= math.pi


def _nav(x, y, psi, u, r=0.0, cn=0.0, ce=0.0) -> NavSolution:
    return NavSolution(x, y, psi, u, r, u * math.cos(psi) + cn, u * math.sin(psi) + ce, cn, ce)


def _corner_path():
    from usvgnc.paths.core import Path
    return Path.from_points([(0.0, 0.0), (25.0, 0.0), (50.0, 0.0), (50.0, 25.0), (50.0, 50.0)])


# ----------------------------------------------------------------------------- laws


def check_law(spec: LawSpec, n_random: int = 200, seed: int = 0) -> None:
    """Check a registered guidance law against its contract; raise
    :class:`ConformanceError` listing the violations (see the module docstring)."""
    problems: list[str] = []
    params = spec.section().to_params()
    if type(params) is not spec.params_type:
        problems.append(f"default parameters are a {type(params).__name__}, not "
                        f"{spec.params_type.__name__}")
        raise ConformanceError(spec.name, problems)
    state0 = law_initial_state(params)
    if not isinstance(state0, tuple) or not _finite_leaves(state0):
        problems.append(f"initial state {state0!r} is not a record of finite numbers")
    rng = np.random.default_rng(seed)
    paths = {"line": builders.line((0.0, 0.0), (200.0, 0.0)),
             "arc": builders.arc((0.0, 0.0), 30.0, 0.0, math.pi),
             "corner": _corner_path()}
    for name, path in paths.items():
        arrays = path.arrays
        for _ in range(n_random // len(paths)):
            sigma = float(rng.uniform(0.0, path.length))
            direction = int(rng.choice((-1, 1)))
            x, y = (float(v) for v in rng.uniform(-60.0, 120.0, 2))
            cn, ce = (float(v) for v in rng.uniform(-0.5, 0.5, 2))
            nav = _nav(x, y, float(rng.uniform(-math.pi, math.pi)),
                       float(rng.uniform(0.0, 2.0)), float(rng.uniform(-0.3, 0.3)), cn, ce)
            _check_law_output(problems, f"{name}, random {nav}", params, state0, nav, arrays,
                              sigma, direction)
    _check_law_degenerate(problems, params, state0, paths)
    _check_law_on_line(problems, params, state0, paths["line"].arrays)
    _check_law_wrap(problems, params, state0)
    if problems:
        raise ConformanceError(spec.name, problems)


def _call_law(params, state, nav, arrays, sigma, direction):
    return law_step(params, state, nav, arrays, float(sigma), int(direction), 0, _DT)


def _check_law_output(problems, where, params, state, nav, arrays, sigma, direction):
    try:
        out = _call_law(params, state, nav, arrays, sigma, direction)
    except Exception as exc:  # a contract violation to report, with the others
        problems.append(f"{where}: step raised {type(exc).__name__}: {exc}")
        return None
    if not isinstance(out, tuple) or len(out) != len(_LAW_OUTPUTS):
        problems.append(f"{where}: step returned {out!r}, not the 12-tuple "
                        f"{_LAW_OUTPUTS}")
        return None
    named = dict(zip(_LAW_OUTPUTS, out, strict=True))
    if type(named["state"]) is not type(state):
        problems.append(f"{where}: the state changed type from {type(state).__name__} to "
                        f"{type(named['state']).__name__}")
    for key, value in named.items():
        if not _finite_leaves(value):
            problems.append(f"{where}: {key} = {value!r} is not finite")
    for key in _ANGLES:
        if _finite_leaves(named[key]) and not _wrapped(float(named[key])):
            problems.append(f"{where}: {key} = {named[key]!r} is not wrapped to (-pi, pi]")
    again = _call_law(params, state, nav, arrays, sigma, direction)
    if repr(again) != repr(out):
        problems.append(f"{where}: not deterministic ({out!r} then {again!r})")
    return named


def _check_law_degenerate(problems, params, state, paths):
    line, arc, corner = (paths[k].arrays for k in ("line", "arc", "corner"))
    cases = [
        ("zero speed", line, 50.0, _nav(50.0, 5.0, 0.3, 0.0)),
        ("zero speed on the path", line, 50.0, _nav(50.0, 0.0, 0.0, 0.0)),
        ("on the path", line, 50.0, _nav(50.0, 0.0, 0.0, 1.0)),
        ("at a corner", corner, 50.0, _nav(50.0, 0.0, 0.0, 1.0)),
        ("at the centre of curvature", arc, 10.0, _nav(0.0, 0.0, 1.0, 1.0)),
        ("at the centre of curvature, at rest", arc, 10.0, _nav(0.0, 0.0, 1.0, 0.0)),
        ("at the path start", line, 0.0, _nav(-10.0, 3.0, 0.0, 1.0)),
        ("at the path end", line, 200.0, _nav(210.0, -3.0, 0.0, 1.0)),
    ]
    for where, arrays, sigma, nav in cases:
        for direction in (1, -1):
            _check_law_output(problems, f"{where} (direction {direction})", params, state,
                              nav, arrays, sigma, direction)


def _check_law_on_line(problems, params, state, line):
    out = _check_law_output(problems, "on a straight line", params, state,
                            _nav(80.0, 0.0, 0.0, 1.0), line, 80.0, 1)
    if out is None or not _finite_leaves(out["r_ref"]):
        return
    r_ref, y1 = out["r_ref"], out["y1"]
    if abs(r_ref) > 1e-9 or abs(y1) > 1e-9:
        problems.append(f"on a straight line, on it and along it: r_ref = {r_ref!r}, "
                        f"y1 = {y1!r} (expected 0: the line must be held with zero error)")


def _check_law_wrap(problems, params, state):
    south = builders.line((100.0, 0.0), (-100.0, 0.0)).arrays  # psi_f = pi
    eps = 0.02
    ra, rb = (_check_law_output(problems, f"heading {psi:+.4f} on a path heading south",
                                params, state, _nav(0.0, 0.0, psi, 1.0), south, 100.0, 1)
              for psi in (math.pi - eps, -math.pi + eps))
    if ra is None or rb is None or not _finite_leaves((ra["r_ref"], rb["r_ref"])):
        return
    a, b = ra["r_ref"], rb["r_ref"]
    if max(abs(a), abs(b)) > 0.5 or a * b > 0.0:
        problems.append(f"across the +-pi cut (path heading south, heading pi -+ {eps}): "
                        f"r_ref = {a!r} and {b!r} (expected small, of opposite sense)")


# ---------------------------------------------------------------------------- plants


def check_plant(spec: PlantSpec, n_random: int = 100, seed: int = 0) -> None:
    """Check a registered plant and its controllers against their contracts; raise
    :class:`ConformanceError` listing the violations (see the module docstring)."""
    problems: list[str] = []
    vp = spec.defaults
    if type(vp) is not spec.params_type:
        problems.append(f"defaults are a {type(vp).__name__}, not {spec.params_type.__name__}")
    if type(vp.model) is not spec.model_type:
        problems.append(f"defaults.model is a {type(vp.model).__name__}, not "
                        f"{spec.model_type.__name__}")
    if spec.name not in CONTROLLERS:
        problems.append("no controllers are registered for it (usvgnc.control.contract)")
        raise ConformanceError(spec.name, problems)
    cp = CONTROLLERS[spec.name].build(vp, CONTROLLERS[spec.name].design)
    st0 = spec.initial_state(vp, 1.0, 2.0, 0.5, spec.cruise_u)
    if type(st0) is not spec.state_type or tuple(st0._fields[:6]) != (
            "x", "y", "psi", "u", "v", "r"):
        problems.append(f"initial state {st0!r} is not a {spec.state_type.__name__} with "
                        "x, y, psi, u, v, r first")
    elif abs(st0.u - spec.cruise_u) > 1e-12:
        problems.append(f"initial state has u = {st0.u}, asked {spec.cruise_u}")
    rng = np.random.default_rng(seed)
    for _ in range(n_random):
        _check_plant_random(problems, vp, cp, st0, rng)
    _check_plant_at_rest(problems, vp, st0)
    _check_controller_stop(problems, cp, vp, st0)
    if problems:
        raise ConformanceError(spec.name, problems)


def _random_state(st0, rng):
    base = [*rng.uniform(-100.0, 100.0, 2), rng.uniform(-math.pi, math.pi),
            rng.uniform(-0.5, 2.5), rng.uniform(-0.5, 0.5), rng.uniform(-0.5, 0.5)]
    actuators = [float(v) * rng.uniform(-1.5, 1.5) if v != 0.0 else rng.uniform(-1.0, 1.0)
                 for v in st0[6:]]
    return type(st0)(*(float(v) for v in (*base, *actuators)))


def _check_plant_random(problems, vp, cp, st0, rng):
    veh = _random_state(st0, rng)
    cn, ce = (float(v) for v in rng.uniform(-0.5, 0.5, 2))
    u_ref, r_ref = float(rng.uniform(-0.5, 2.0)), float(rng.uniform(-0.5, 0.5))
    where = f"state {veh}"
    try:
        _plant_kernels(problems, where, vp, cp, veh, cn, ce, u_ref, r_ref)
    except Exception as exc:  # a contract violation to report, with the others
        problems.append(f"{where}: raised {type(exc).__name__}: {exc}")


def _plant_kernels(problems, where, vp, cp, veh, cn, ce, u_ref, r_ref):
    ctrl = plant_control(cp, u_ref, r_ref, veh.u, veh.r, veh, 0.0, 0.0, _DT)
    if not _finite_leaves(ctrl) or len(ctrl) != 5:
        problems.append(f"{where}: plant_control -> {ctrl!r}")
        return
    act = plant_actuate(vp, veh, ctrl[0], ctrl[1], _DT)
    nxt = plant_step(vp, act, cn, ce, _DT)
    for name, value in (("plant_actuate", act), ("plant_step", nxt),
                        ("plant_inputs", plant_inputs(vp, act)),
                        ("plant_columns", plant_columns(vp, act))):
        if not _finite_leaves(value):
            problems.append(f"{where}: {name} -> {value!r} is not finite")
    if _finite_leaves(nxt) and not _wrapped(nxt.psi):
        problems.append(f"{where}: plant_step psi = {nxt.psi} is not wrapped")
    if type(nxt) is not type(veh) or type(act) is not type(veh):
        problems.append(f"{where}: a kernel changed the state's type")
    if repr(plant_step(vp, act, cn, ce, _DT)) != repr(nxt):
        problems.append(f"{where}: plant_step is not deterministic")
    dist = plant_disturb(vp, nxt, 0.01, 0.002, _DT)
    if type(dist) is not type(veh) or not _finite_leaves(dist) or not (
            math.isclose(dist.u, nxt.u + 0.01 * _DT, abs_tol=1e-12)
            and math.isclose(dist.r, nxt.r + 0.002 * _DT, abs_tol=1e-12)
            and (dist.x, dist.y, dist.psi, dist.v) == (nxt.x, nxt.y, nxt.psi, nxt.v)):
        problems.append(f"{where}: plant_disturb -> {dist!r} is not u + a_u dt, r + a_r dt")
    a, b = plant_inputs(vp, act)
    model = vp.model
    for name, value in (("surge_acceleration", surge_acceleration(model, veh.u, a, b)),
                        ("surge_acceleration_du", surge_acceleration_du(model, veh.u)),
                        ("yaw_acceleration", yaw_acceleration(model, veh.r, a, b)),
                        ("yaw_acceleration_dr", yaw_acceleration_dr(model, veh.r))):
        if not _finite_leaves(value):
            problems.append(f"{where}: {name} -> {value!r} is not finite")


def _stopped(vp, st0):
    """``st0`` at rest with the actuators settled at zero commands."""
    veh = st0._replace(u=0.0, v=0.0, r=0.0)
    for _ in range(200):
        veh = plant_actuate(vp, veh, 0.0, 0.0, _DT)
    return veh


def _check_plant_at_rest(problems, vp, st0):
    veh = _stopped(vp, st0)
    still = veh
    for _ in range(50):
        still = plant_step(vp, still, 0.0, 0.0, _DT)
    if max(abs(still.x - veh.x), abs(still.y - veh.y), abs(still.u), abs(still.v),
           abs(still.r)) > 1e-9:
        problems.append(f"at rest with the propellers off in still water it moved: {still}")
    drift = plant_step(vp, veh, 0.3, -0.2, 1.0)
    if abs(drift.x - veh.x - 0.3) > 1e-6 or abs(drift.y - veh.y + 0.2) > 1e-6:
        problems.append(f"at rest in a current (0.3, -0.2) m/s it moved by "
                        f"({drift.x - veh.x:.6f}, {drift.y - veh.y:.6f}) m in 1 s")


def _check_controller_stop(problems, cp, vp, st0):
    cmd_a, cmd_b, _iu, _ir, _r = plant_control(cp, 0.0, 0.0, st0.u, 0.0, st0, 0.3, 0.0, _DT)
    veh = st0
    for _ in range(200):
        veh = plant_actuate(vp, veh, cmd_a, cmd_b, _DT)
    n, _delta, n_diff = plant_columns(vp, veh)
    if abs(n) > 1e-6 or abs(n_diff) > 1e-6:
        problems.append(f"u_ref = 0 does not stop the propellers (n = {n}, n_diff = {n_diff})")


# ----------------------------------------------------------------------------- all


def check_all(laws: Iterable[str] | None = None, plants: Iterable[str] | None = None) -> None:
    """Check every registered law and plant (or those named)."""
    for name in LAWS if laws is None else laws:
        check_law(LAWS[name])
    for name in PLANTS if plants is None else plants:
        check_plant(PLANTS[name])


def _report(name: str, problems: list[str]) -> str:
    shown = problems[:12]
    more = f"\n  ... and {len(problems) - len(shown)} more" if len(problems) > len(shown) \
        else ""
    return f"{name}: {len(problems)} contract violation(s):\n  " + "\n  ".join(shown) + more
