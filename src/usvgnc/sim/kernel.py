"""The closed loop of Fig. 2 as one compiled step: navigation -> guidance -> dynamic
controllers -> actuators -> vehicle.

Per step of ``dt``:

1. navigation solution (ideal: the true state);
2. every ``guidance_every`` steps, the guidance step (eqs. 7-11 and path-end logic) with
   period ``guidance_every * dt``; its references are held in between;
3. surge PI -> ``n``, yaw-rate PI (scheduled on that ``n``) -> ``delta`` command;
4. actuator limits (rudder angle and rate, propeller range);
5. RK4 integration of eqs. 1, 5, 6 over ``dt`` with the actuators held.

The single-vehicle simulator (:mod:`usvgnc.sim.simulate`) and any batched runner call the
same :func:`closed_loop_step`.
"""

import math
from typing import NamedTuple

import numpy as np

from usvgnc._jit import kernel, loop_kernel
from usvgnc.control.dynamic import surge_control, yaw_rate_control
from usvgnc.guidance.mission import guidance_step
from usvgnc.guidance.types import GuidanceErrors, NavSolution
from usvgnc.vehicles.charlie import actuator_step, charlie_rk4_step

__all__ = [
    "COLUMNS",
    "SimParams",
    "SimState",
    "closed_loop_step",
    "ideal_navigation",
    "run_closed_loop",
]

COLUMNS = (
    "t", "x", "y", "psi", "u", "v", "r", "U", "chi", "s", "s1", "y1", "beta", "phi",
    "u_ref", "r_ref", "n", "delta",
    # extras, after the contract columns of SPEC 3.2
    "r_cmd", "s_dot", "c_c", "psi_f", "mode", "leg", "direction", "inversions",
)
"""Columns of the trajectory record (SPEC 3.2 order first)."""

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


class SimParams(NamedTuple):
    """Everything constant during a run (all SI)."""

    vehicle: object
    control: object
    gains: object
    speed: object
    mission: object
    current_n: float
    current_e: float
    dt: float
    guidance_every: int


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


@kernel
def ideal_navigation(veh, current_n, current_e):
    """True state as a navigation solution; ground velocity from eq. 1."""
    c = math.cos(veh.psi)
    s = math.sin(veh.psi)
    vx = veh.u * c - veh.v * s + current_n
    vy = veh.u * s + veh.v * c + current_e
    return NavSolution(veh.x, veh.y, veh.psi, veh.u, veh.r, vx, vy, current_n, current_e)


@kernel
def closed_loop_step(sp, path, st):
    """Advance the closed loop by ``sp.dt``.

    Returns ``(new_state, record)`` where ``record`` holds the values of :data:`COLUMNS` at
    the start of the step (state at t, references and actuators applied over [t, t+dt]).
    """
    nav = ideal_navigation(st.veh, sp.current_n, sp.current_e)
    gui = st.gui
    u_ref = st.u_ref
    r_ref = st.r_ref
    err = st.err
    if st.step % sp.guidance_every == 0:
        gui, u_ref, r_ref, err = guidance_step(sp.gains, sp.speed, sp.mission, st.gui, nav,
                                               path, sp.dt * sp.guidance_every)
    veh = st.veh
    n_cmd, integral_u = surge_control(sp.control, u_ref, veh.u, veh.delta, st.integral_u,
                                      sp.dt)
    n_cmd = min(n_cmd, sp.vehicle.n_max)
    delta_cmd, integral_r, r_cmd = yaw_rate_control(sp.control, r_ref, veh.r, n_cmd,
                                                    st.integral_r, sp.dt)
    veh = actuator_step(sp.vehicle, veh, delta_cmd, n_cmd, sp.dt)
    U = math.hypot(nav.vx, nav.vy)
    chi = math.atan2(nav.vy, nav.vx)
    record = (
        st.step * sp.dt, veh.x, veh.y, veh.psi, veh.u, veh.v, veh.r, U, chi,
        err.s, err.s1, err.y1, err.beta, err.phi, u_ref, r_ref, veh.n, veh.delta,
        r_cmd, err.s_dot, err.c_c, err.psi_f, float(gui.mode), float(gui.leg),
        float(gui.direction), float(gui.inversions),
    )
    veh = charlie_rk4_step(sp.vehicle, veh, sp.current_n, sp.current_e, sp.dt)
    new = SimState(veh, gui, integral_u, integral_r, u_ref, r_ref, err, st.step + 1)
    return new, record


@loop_kernel
def run_closed_loop(sp, path, st, out):
    """Run ``out.shape[0]`` steps from ``st``, writing one record per row of ``out``.

    Returns the final state.
    """
    for k in range(out.shape[0]):
        st, rec = closed_loop_step(sp, path, st)
        for j in range(len(rec)):
            out[k, j] = rec[j]
    return st


def empty_errors() -> GuidanceErrors:
    """Errors record before the first guidance step."""
    return GuidanceErrors(0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0)


def allocate_record(n_rows: int) -> np.ndarray:
    """Output buffer for :func:`run_closed_loop`."""
    return np.empty((n_rows, len(COLUMNS)))
