"""Guidance step: any guidance law + speed policy + behaviour at the path ends.

The law is whichever :mod:`usvgnc.guidance.law` resolves from the type of its parameter
record (the paper's virtual-target law, eqs. 7-9, or another); the step below is the same
for all of them. Each law's path point P (the virtual target, or the tracked closest
point) moves at the rate ``s'`` the law returns.

The virtual target abscissa is integrated from eq. 9 and constrained to ``[0, s_max]``
(paper Sec. 3.2, "Behavior at path beginning and end"). Holding ``s`` at 0 makes the
vehicle approach the start along the start tangent, which is safe; holding it at
``s_max`` would make it run on along the end tangent, which is not. When the target reaches
``s_max`` a path-end action is taken instead:

- ``END_STOP``: propellers off (``u* = 0``, ``r* = 0``); the boat coasts to rest.
- ``END_CIRCLE``: the paper's safety manoeuvre, constant yaw rate at low speed.
- ``END_REVERSE``: the path is driven back from end to start (the paper's trials), for
  ``legs`` traversals in all; then the ``final`` action (stop or circle).
- ``END_LOOP``: a closed path is followed round again without a jump, ``legs``
  traversals, then ``final``. (An open path would be restarted at its beginning, a jump
  of the target that eq. 9 races back to the vehicle: scenarios and run configurations
  refuse it.)

``legs = 0`` means "no limit" for reverse and loop.

Line-inversion trials (paper Sec. 5): with ``inversions > 0`` the target line's direction
is inverted (instant E) each time the vehicle has been in steady state for ``steady_s``
seconds, ``inversions`` times; after the last one and a last ``steady_s`` of steady state
the ``final`` action is taken. Steady state, for this trigger, means
``|y1| <= steady_band_m`` and ``|beta - phi| <= steady_angle`` continuously. The target
keeps its place on the line at the inversion (``sigma -> s_max - sigma``), so the line
must extend far enough both ways.
"""

from typing import NamedTuple

from usvgnc._jit import kernel
from usvgnc.geo.angles import wrap_angle
from usvgnc.guidance.law import law_initial_state, law_step
from usvgnc.guidance.speed import adapted_speed
from usvgnc.guidance.types import GuidanceErrors
from usvgnc.paths.core import exact_max_abs_curvature, tabulated_max_abs_curvature

__all__ = [
    "END_CIRCLE",
    "END_LOOP",
    "END_REVERSE",
    "END_STOP",
    "MODE_CIRCLE",
    "MODE_FOLLOW",
    "MODE_STOP",
    "GuidanceState",
    "MissionParams",
    "guidance_step",
    "initial_guidance_state",
]

END_STOP = 0
END_CIRCLE = 1
END_REVERSE = 2
END_LOOP = 3

MODE_FOLLOW = 0
MODE_CIRCLE = 1
MODE_STOP = 2


class MissionParams(NamedTuple):
    """What to do at the path end.

    Attributes
    ----------
    end : int
        One of ``END_STOP``, ``END_CIRCLE``, ``END_REVERSE``, ``END_LOOP``.
    legs : int, >= 0
        Path traversals before the final action (reverse, loop); 0 = unlimited.
    final : int
        ``END_STOP`` or ``END_CIRCLE``: the action after the last leg.
    circle_r : float, rad/s
        Yaw rate of the safety manoeuvre (positive: clockwise).
    circle_u : float, m/s
        Surge of the safety manoeuvre.
    inversions : int, >= 0
        Line inversions of a line-inversion trial (0: an ordinary mission).
    steady_s : float, s
        Time in steady state before each inversion.
    steady_band_m : float, m
        Cross-track band of the steady-state trigger.
    steady_angle : float, rad
        ``|beta - phi|`` band of the steady-state trigger.
    """

    end: int
    legs: int
    final: int
    circle_r: float
    circle_u: float
    inversions: int
    steady_s: float
    steady_band_m: float
    steady_angle: float


class GuidanceState(NamedTuple):
    """State of the guidance: path point, traversal, cached segment indices, mode, the
    line-inversion counters (time in steady state, inversions done) and the law's own
    state (``law``: its integrator or estimate; restarted whenever P jumps)."""

    sigma: float
    direction: int
    hint: int
    hint_a: int
    hint_b: int
    leg: int
    mode: int
    steady_time: float
    inversions: int
    law: tuple


def initial_guidance_state(law_params, sigma0: float = 0.0,
                           direction: int = 1) -> GuidanceState:
    """Guidance state with the path point at traversal abscissa ``sigma0`` (m), first leg,
    for the law whose parameter record is ``law_params``."""
    return GuidanceState(float(sigma0), int(direction), 0, 0, 0, 1, MODE_FOLLOW, 0.0, 0,
                         law_initial_state(law_params))


@kernel
def _end_mode(action):
    return MODE_STOP if action == END_STOP else MODE_CIRCLE


@kernel
def _advance_target(law_params, mission, path, st, sigma_new, hint, hint_a, hint_b, law):
    """Integrate and constrain the target; apply the end action when it reaches s_max.

    ``law``: the law's new state, kept while P moves on and restarted when it jumps."""
    L = path.length
    if sigma_new < 0.0:
        sigma_new = 0.0
    if sigma_new < L:
        return GuidanceState(sigma_new, st.direction, hint, hint_a, hint_b, st.leg, st.mode,
                             st.steady_time, st.inversions, law)
    more_legs = mission.legs == 0 or st.leg < mission.legs
    if mission.end == END_LOOP and more_legs:
        if path.closed:  # round again without a jump
            return GuidanceState(sigma_new - L, st.direction, hint, hint_a, hint_b,
                                 st.leg + 1, MODE_FOLLOW, st.steady_time, st.inversions, law)
        return GuidanceState(0.0, st.direction, hint, hint_a, hint_b, st.leg + 1,
                             MODE_FOLLOW, st.steady_time, st.inversions,
                             law_initial_state(law_params))
    if mission.end == END_REVERSE and more_legs:
        return GuidanceState(0.0, -st.direction, hint, hint_a, hint_b, st.leg + 1,
                             MODE_FOLLOW, st.steady_time, st.inversions,
                             law_initial_state(law_params))
    action = mission.end if mission.end <= END_CIRCLE else mission.final
    return GuidanceState(L, st.direction, hint, hint_a, hint_b, st.leg, _end_mode(action),
                         st.steady_time, st.inversions, law)


@kernel
def _line_inversion(law_params, mission, path, st, y1, beta, phi, dt):
    """Steady-state timer and the inversion of the target line (paper Sec. 5)."""
    steady = abs(y1) <= mission.steady_band_m and abs(wrap_angle(beta - phi)) <= \
        mission.steady_angle
    steady_time = st.steady_time + dt if steady else 0.0
    if steady_time < mission.steady_s - 1e-9:  # tolerate the round-off of summed dt
        return GuidanceState(st.sigma, st.direction, st.hint, st.hint_a, st.hint_b, st.leg,
                             st.mode, steady_time, st.inversions, st.law)
    if st.inversions < mission.inversions:
        return GuidanceState(path.length - st.sigma, -st.direction, st.hint, st.hint_a,
                             st.hint_b, st.leg, st.mode, 0.0, st.inversions + 1,
                             law_initial_state(law_params))
    return GuidanceState(st.sigma, st.direction, st.hint, st.hint_a, st.hint_b, st.leg,
                         _end_mode(mission.final), steady_time, st.inversions, st.law)


@kernel
def guidance_step(law_params, speed, mission, st, nav, path, dt):
    """One guidance period: the law (eqs. 7-9 for the paper's), eqs. 10-11 and the
    path-end logic.

    Parameters
    ----------
    law_params : a registered law's parameter record (e.g. LapierreGains)
    speed : SpeedParams
    mission : MissionParams
    st : GuidanceState
    nav : NavSolution
        Vehicle state as known to guidance (true or estimated).
    path : PathArrays
    dt : float, s, > 0
        Guidance period, the step of the virtual-target integration.

    Returns
    -------
    (GuidanceState, u_ref, r_ref, GuidanceErrors)
        ``u_ref`` (m/s) and ``r_ref`` (rad/s) are unsaturated references.
    """
    if dt <= 0.0:
        raise ValueError("guidance_step: dt must be > 0")
    law, r_ref, s_dot, s1, y1, beta, phi, c_c, psi_f, x_p, y_p, hint = law_step(
        law_params, st.law, nav, path, st.sigma, st.direction, st.hint, dt)
    if st.mode != MODE_FOLLOW:
        err = GuidanceErrors(st.sigma, 0.0, s1, y1, beta, phi, c_c, psi_f, x_p, y_p)
        held = GuidanceState(st.sigma, st.direction, hint, st.hint_a, st.hint_b, st.leg,
                             st.mode, st.steady_time, st.inversions, st.law)
        if st.mode == MODE_STOP:
            return held, 0.0, 0.0, err
        return held, mission.circle_u, mission.circle_r, err
    hint_a = st.hint_a
    hint_b = st.hint_b
    c_max = 0.0
    if speed.adaptation:
        if path.preview_h == speed.horizon:
            c_max = tabulated_max_abs_curvature(path, hint, st.direction)
        else:
            c_max, hint_a, hint_b = exact_max_abs_curvature(
                path, st.sigma, st.sigma + speed.horizon, st.direction, hint_a, hint_b)
    u_ref = adapted_speed(speed, r_ref, c_max)
    new = _advance_target(law_params, mission, path, st, st.sigma + s_dot * dt, hint, hint_a,
                          hint_b, law)
    if mission.inversions > 0 and new.mode == MODE_FOLLOW:
        new = _line_inversion(law_params, mission, path, new, y1, beta, phi, dt)
    err = GuidanceErrors(st.sigma, s_dot, s1, y1, beta, phi, c_c, psi_f, x_p, y_p)
    if new.mode != MODE_FOLLOW:
        u_ref = 0.0 if new.mode == MODE_STOP else mission.circle_u
        r_ref = 0.0 if new.mode == MODE_STOP else mission.circle_r
    return new, u_ref, r_ref, err

