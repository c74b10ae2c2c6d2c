"""The closed loop of Fig. 2 as one compiled step: navigation -> guidance -> dynamic
controllers -> actuators -> vehicle, for any guidance law on any plant.

The law, the plant and its controllers are whatever the records in :class:`SimParams`
are: :func:`~usvgnc.guidance.law.law_step`, the plant kernels of
:mod:`usvgnc.vehicles.plant` and :func:`~usvgnc.control.contract.plant_control` resolve
from their types when a loop is compiled, so each (law, plant) pair gets its own loop
with both fixed and no per-step test of which they are.

Per step of ``dt``:

1. navigation solution: the true state (``nav_mode = NAV_IDEAL``) or the EKF estimate from
   simulated sensors (``NAV_EKF``, :func:`usvgnc.navigation.step.navigation_step`); with
   the EKF, once no GPS fix has been accepted for ``gps_timeout_s`` the vehicle takes the
   degraded-navigation safe action (slow down and hold its heading, or stop) until fixes
   return;
2. every ``guidance_every`` steps, the guidance step (the law, eqs. 10-11 and path-end
   logic) with period ``guidance_every * dt``; its references are held in between;
3. the plant's dynamic controllers (for Charlie: surge PI -> ``n``, yaw-rate PI scheduled
   on that ``n`` -> ``delta``), fed back with the navigation solution's surge and yaw rate;
3b. the transport delay between the controllers and the actuators (computation, radio
   links; ``[control] delay_s``): a delay line of :data:`DELAY_SLOTS` commands in the
   state, the command applied at step ``k`` the one computed at step ``k - d / dt``
   (``u_c(t - d)``; before ``t = d`` the first command, the boat's state at ``t < 0``);
4. the plant's actuator limits and dynamics;
5. the plant's integration over ``dt`` with the actuators held (RK4 of eqs. 1, 5, 6 for
   Charlie);
6. with ``[environment]`` wind: the gusts' Gauss-Markov step and the wind's surge and yaw
   accelerations (:mod:`usvgnc.sim.disturbance`, off by default); with ``[current]
   sigma_m_s > 0``, the Gauss-Markov step of the varying current (the plant, the truth and
   the sensors of every step see ``sp.current_n + st.current_dn``, :func:`sea_current`).

The single-vehicle simulator (:mod:`usvgnc.sim.simulate`) and the batched runner
(:mod:`usvgnc.experiments.batch`) call the same step: :func:`closed_loop_step_owned` with
the EKF; with ideal navigation, their loops run :func:`ideal_navigation` then
:func:`after_navigation` (steps 2-5, the second half of :func:`closed_loop_step` too).

With the EKF, the only array a run's state holds is the GPS latency buffer of its
navigation state: a run takes its own copy once (:func:`own_navigation`) and the step
then writes into it (:func:`~usvgnc.navigation.step.navigation_step_in_place`), so the
EKF loops allocate nothing and run, like the ideal ones, without reference counting.

Why the ideal loops write those two calls out rather than call a step function: a loop
that never runs the EKF keeps its state in registers (1.4x faster per step), and every
kernel is inlined into its caller at numba-IR level, where each level of nesting makes the
compiler re-process everything below it: one level fewer cuts the first compile of a loop
by a third.
"""

import math
from typing import NamedTuple

import numpy as np

from usvgnc._jit import borrowing_kernel, kernel, standalone_kernel
from usvgnc.control.contract import plant_control
from usvgnc.geo.angles import wrap_angle
from usvgnc.geo.planar import planar_norm
from usvgnc.guidance.mission import guidance_step
from usvgnc.guidance.types import GuidanceErrors, NavSolution
from usvgnc.navigation.step import navigation_step_in_place, own_nav_state
from usvgnc.sim.disturbance import current_step, gust_step
from usvgnc.vehicles.plant import (
    plant_actuate,
    plant_columns,
    plant_disturb,
    plant_inputs,
    plant_step,
)

__all__ = [
    "COLUMNS",
    "DELAY_SLOTS",
    "NAV_EKF",
    "NAV_IDEAL",
    "SimParams",
    "SimState",
    "after_navigation",
    "closed_loop_step",
    "closed_loop_step_owned",
    "ideal_navigation",
    "own_navigation",
    "record_ekf",
    "record_ideal",
    "run_closed_loop",
]

COLUMNS = (
    "t", "x", "y", "psi", "u", "v", "r", "U", "chi", "s", "s1", "y1", "beta", "phi",
    "u_ref", "r_ref", "n", "delta",
    # navigation estimates (equal to the true state with ideal navigation)
    "x_hat", "y_hat", "psi_hat", "u_hat", "r_hat", "current_n_hat", "current_e_hat",
    # extras, after the contract columns of SPEC 3.2
    "r_cmd", "s_dot", "c_c", "psi_f", "mode", "leg", "direction", "inversions",
    "s1_hat", "y1_hat", "gps_age_s", "nav_degraded", "n_diff",
)
"""Columns of the trajectory record (SPEC 3.2 order first).

``s1``, ``y1``, ``beta`` are the TRUE errors with respect to the virtual target P(s);
``s1_hat``, ``y1_hat`` are the errors guidance computed from the navigation solution
(equal with ideal navigation). ``phi`` is the law's desired approach angle (course, or
heading, relative to the path tangent). ``n``, ``delta``, ``n_diff``: the plant's
actuator columns (:func:`~usvgnc.vehicles.plant.plant_columns`).
"""

DELAY_SLOTS = 16
"""Length of the command delay line: a transport delay of at most ``DELAY_SLOTS - 1``
steps."""

NAV_IDEAL = 0
NAV_EKF = 1
DEGRADED_HOLD = 0
DEGRADED_STOP = 1
_HOLD_GAIN = 0.2
"""Heading-hold gain (1/s) of the degraded-navigation safe action."""

# Record indices used by compiled consumers of the record (online metrics).
C_T = COLUMNS.index("t")
C_X = COLUMNS.index("x")
C_Y = COLUMNS.index("y")
C_U = COLUMNS.index("u")
C_GROUND_SPEED = COLUMNS.index("U")
C_Y1 = COLUMNS.index("y1")
C_S_DOT = COLUMNS.index("s_dot")
C_MODE = COLUMNS.index("mode")
C_LEG = COLUMNS.index("leg")
C_NAV_DEGRADED = COLUMNS.index("nav_degraded")


class SimParams(NamedTuple):
    """Everything constant during a run (all SI)."""

    vehicle: object
    control: object
    law: object
    speed: object
    mission: object
    current_n: float
    current_e: float
    dt: float
    guidance_every: int
    nav: object
    nav_mode: int
    gps_timeout_s: float
    degraded_action: int
    degraded_u: float
    delay_steps: int
    disturbance: object


class SimState(NamedTuple):
    """Everything that evolves during a run."""

    veh: object
    gui: object
    integral_u: float
    integral_r: float
    u_ref: float
    r_ref: float
    err: object
    step: int
    nav: object
    degraded: bool
    psi_hold: float
    cmds_a: tuple
    cmds_b: tuple
    gust_u: float
    gust_r: float
    gust_rng: float
    current_dn: float
    current_de: float


NO_COMMANDS = (0.0,) * DELAY_SLOTS
"""An empty command delay line (:class:`SimState` ``cmds_a``, ``cmds_b``)."""


@kernel
def _filled(c):
    """A delay line holding ``c`` in every slot."""
    return (c, c, c, c, c, c, c, c, c, c, c, c, c, c, c, c)


@kernel
def delayed_commands(sp, st, cmd_a, cmd_b):
    """The transport delay: push ``(cmd_a, cmd_b)`` onto the delay lines of ``st`` (newest
    first) and return ``(a, b, cmds_a, cmds_b)``, ``(a, b)`` the commands of
    ``sp.delay_steps`` steps ago (the first command before there were as many); no delay:
    the commands themselves and the lines untouched."""
    if sp.delay_steps <= 0:
        return cmd_a, cmd_b, st.cmds_a, st.cmds_b
    if st.step == 0:
        line_a = _filled(cmd_a)
        line_b = _filled(cmd_b)
    else:
        # numba types a starred tuple display less well than a concatenation
        line_a = (cmd_a,) + st.cmds_a[:-1]  # noqa: RUF005
        line_b = (cmd_b,) + st.cmds_b[:-1]  # noqa: RUF005
    k = sp.delay_steps
    return line_a[k], line_b[k], line_a, line_b


@kernel
def sea_current(sp, st):
    """The true current (m/s, north and east) at this step: the constant part, plus the
    varying part of the state when it is on (the constant part itself, to the bit, when
    it is off)."""
    if sp.disturbance.current_sigma > 0.0:
        return sp.current_n + st.current_dn, sp.current_e + st.current_de
    return sp.current_n, sp.current_e


@kernel
def ideal_navigation(veh, current_n, current_e):
    """True state as a navigation solution; ground velocity from eq. 1."""
    c = math.cos(veh.psi)
    s = math.sin(veh.psi)
    vx = veh.u * c - veh.v * s + current_n
    vy = veh.u * s + veh.v * c + current_e
    return NavSolution(veh.x, veh.y, veh.psi, veh.u, veh.r, vx, vy, current_n, current_e)


@kernel
def _navigate(sp, noise, st, truth):
    """Navigation solution for this step and the new navigation state (``truth``: the
    true state as a navigation solution, returned as is with ideal navigation); the EKF's
    latency buffer is updated in place."""
    if sp.nav_mode == NAV_EKF:
        a, b = plant_inputs(sp.vehicle, st.veh)
        c_n, c_e = sea_current(sp, st)
        return navigation_step_in_place(sp.nav, st.nav, st.veh, c_n, c_e, a, b, st.step,
                                        noise, sp.dt)
    return st.nav, truth


@kernel
def _degraded_references(sp, nav_state, nav, u_ref, r_ref, psi_hold, was_degraded):
    """Safe action after ``gps_timeout_s`` without an accepted GPS fix (EKF only).

    Hold: slow to ``degraded_u`` and hold the heading of the timeout instant on the compass
    (``r* = -k wrap(psi_hat - psi_hold)``); stop: propellers off. Returns
    ``(u_ref, r_ref, degraded, psi_hold)``.
    """
    if sp.nav_mode != NAV_EKF or nav_state.ekf.gps_age_s <= sp.gps_timeout_s:
        return u_ref, r_ref, False, psi_hold
    if not was_degraded:
        psi_hold = nav.psi
    if sp.degraded_action == DEGRADED_STOP:
        return 0.0, 0.0, True, psi_hold
    return min(u_ref, sp.degraded_u), -_HOLD_GAIN * wrap_angle(nav.psi - psi_hold), True, \
        psi_hold


@kernel
def own_navigation(st):
    """``st`` with its own copy of the navigation latency buffer (see
    :func:`closed_loop_step_owned`)."""
    return SimState(st.veh, st.gui, st.integral_u, st.integral_r, st.u_ref, st.r_ref,
                    st.err, st.step, own_nav_state(st.nav), st.degraded, st.psi_hold,
                    st.cmds_a, st.cmds_b, st.gust_u, st.gust_r, st.gust_rng, st.current_dn,
                    st.current_de)


@kernel
def closed_loop_step(sp, path, noise, st):
    """Advance the closed loop by ``sp.dt``.

    ``noise`` is the run's pre-drawn :class:`~usvgnc.navigation.sensors.SensorNoise` (unused
    with ideal navigation). Returns ``(new_state, record)`` where ``record`` holds the
    values of :data:`COLUMNS` at the start of the step (state at t, references and
    actuators applied over [t, t+dt]). ``st`` is not modified (with the EKF the new state
    has a copy of its latency buffer: loops use :func:`closed_loop_step_owned`).
    """
    if sp.nav_mode == NAV_EKF:
        st = own_navigation(st)
    # closed_loop_step_owned written out: a level of inlining fewer to compile
    c_n, c_e = sea_current(sp, st)
    truth = ideal_navigation(st.veh, c_n, c_e)
    nav_state, nav = _navigate(sp, noise, st, truth)
    return after_navigation(sp, path, st, nav_state, nav, truth)


@kernel
def closed_loop_step_owned(sp, path, noise, st):
    """:func:`closed_loop_step` for a loop that owns ``st`` (:func:`own_navigation` once
    per run): with the EKF, the new state shares the latency buffer of ``st``, written in
    place; nothing is allocated."""
    c_n, c_e = sea_current(sp, st)
    truth = ideal_navigation(st.veh, c_n, c_e)
    nav_state, nav = _navigate(sp, noise, st, truth)
    return after_navigation(sp, path, st, nav_state, nav, truth)


@kernel
def after_navigation(sp, path, st, nav_state, nav, truth):
    """Guidance, safe action, controllers, actuators and dynamics of one step.

    ``nav_state``, ``nav``: the navigation state and solution of this step; ``truth``: the
    true state as a navigation solution (:func:`ideal_navigation`), also ``nav`` with ideal
    navigation. Returns ``(new_state, record)`` like :func:`closed_loop_step`.
    """
    gui = st.gui
    u_ref = st.u_ref
    r_ref = st.r_ref
    err = st.err
    if st.step % sp.guidance_every == 0:
        gui, u_ref, r_ref, err = guidance_step(sp.law, sp.speed, sp.mission, st.gui, nav,
                                               path, sp.dt * sp.guidance_every)
    u_ref, r_ref, degraded, psi_hold = _degraded_references(
        sp, nav_state, nav, u_ref, r_ref, st.psi_hold, st.degraded)
    cmd_a, cmd_b, integral_u, integral_r, r_cmd = plant_control(
        sp.control, u_ref, r_ref, nav.u, nav.r, st.veh, st.integral_u, st.integral_r, sp.dt)
    cmd_a, cmd_b, cmds_a, cmds_b = delayed_commands(sp, st, cmd_a, cmd_b)
    veh = plant_actuate(sp.vehicle, st.veh, cmd_a, cmd_b, sp.dt)
    n_col, delta_col, n_diff = plant_columns(sp.vehicle, veh)
    # true errors with respect to the target P; true ground velocity (eq. 1)
    vx = truth.vx
    vy = truth.vy
    cf = math.cos(err.psi_f)
    sf = math.sin(err.psi_f)
    dx = veh.x - err.x_p
    dy = veh.y - err.y_p
    chi = math.atan2(vy, vx)
    degraded_flag = 1.0 if degraded else 0.0
    record = (
        st.step * sp.dt, veh.x, veh.y, veh.psi, veh.u, veh.v, veh.r, planar_norm(vx, vy), chi,
        err.s, cf * dx + sf * dy, -sf * dx + cf * dy, wrap_angle(chi - err.psi_f), err.phi,
        u_ref, r_ref, n_col, delta_col,
        nav.x, nav.y, nav.psi, nav.u, nav.r, nav.current_n, nav.current_e,
        r_cmd, err.s_dot, err.c_c, err.psi_f, float(gui.mode), float(gui.leg),
        float(gui.direction), float(gui.inversions), err.s1, err.y1,
        _gps_age(sp, nav_state), degraded_flag, n_diff,
    )
    c_n, c_e = sea_current(sp, st)
    veh = plant_step(sp.vehicle, veh, c_n, c_e, sp.dt)
    dp = sp.disturbance
    g_u = st.gust_u
    g_r = st.gust_r
    rng = st.gust_rng
    if dp.on:
        veh = plant_disturb(sp.vehicle, veh, dp.surge_mean + g_u, dp.yaw_mean + g_r, sp.dt)
        g_u, g_r, rng = gust_step(dp, g_u, g_r, rng, sp.dt)
    d_n = st.current_dn
    d_e = st.current_de
    if dp.current_sigma > 0.0:
        d_n, d_e, rng = current_step(dp, d_n, d_e, rng, sp.dt)
    new = SimState(veh, gui, integral_u, integral_r, u_ref, r_ref, err, st.step + 1,
                   nav_state, degraded, psi_hold, cmds_a, cmds_b, g_u, g_r, rng, d_n, d_e)
    return new, record


@kernel
def _gps_age(sp, nav_state):
    return nav_state.ekf.gps_age_s if sp.nav_mode == NAV_EKF else 0.0


def run_closed_loop(sp, path, noise, st, out):
    """Run ``out.shape[0]`` steps from ``st``, writing one record per row of ``out``.

    Calls the loop of the navigation mode (each is compiled only when first used).
    """
    if sp.nav_mode == NAV_EKF:
        record_ekf(sp, path, noise, st, out)
    else:
        record_ideal(sp, path, st, out)


@standalone_kernel
def record_ekf(sp, path, noise, st, out):
    """:func:`run_closed_loop` with EKF navigation (on a copy of the state's latency
    buffer: ``st`` is not modified)."""
    _record_ekf_owned(sp, path, noise, own_navigation(st), out)


@borrowing_kernel
def _record_ekf_owned(sp, path, noise, st, out):
    """:func:`record_ekf`'s loop, on a state it owns (no reference counting)."""
    for k in range(out.shape[0]):
        st, rec = closed_loop_step_owned(sp, path, noise, st)
        for j in range(len(rec)):
            out[k, j] = rec[j]


@borrowing_kernel
def record_ideal(sp, path, st, out):
    """:func:`run_closed_loop` with ideal navigation (no reference counting)."""
    for k in range(out.shape[0]):
        c_n, c_e = sea_current(sp, st)
        truth = ideal_navigation(st.veh, c_n, c_e)
        st, rec = after_navigation(sp, path, st, st.nav, truth, truth)
        for j in range(len(rec)):
            out[k, j] = rec[j]


def empty_errors() -> GuidanceErrors:
    """Errors record before the first guidance step."""
    return GuidanceErrors(0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0)


def allocate_record(n_rows: int) -> np.ndarray:
    """Output buffer for :func:`run_closed_loop`."""
    return np.empty((n_rows, len(COLUMNS)))
