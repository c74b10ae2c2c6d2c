"""The navigation step the closed loop calls once per simulation step (SPEC 2.5).

:func:`navigation_step` simulates the sensors at step ``k`` from the true vehicle state
and the pre-drawn noise, runs the EKF and returns its estimate as the
:class:`~usvgnc.guidance.types.NavSolution` guidance sees. Order within a step:

1. push the true position into a ring buffer of the last ``L + 1`` steps (``L`` the GPS
   latency in steps); the GPS of step ``k`` reads the entry of step ``k - L`` (the initial
   position while ``k < L``);
2. predict over ``dt`` with the actuators ``n``, ``delta`` applied over the previous step
   (skipped at ``k == 0``: nothing happened before the first step);
3. update with the measurements available at step ``k``: GPS, then compass, then gyro;
4. output the estimate; the ground velocity is ``vx = u cos psi + c_n``,
   ``vy = u sin psi + c_e``.

:func:`navigation_step` is a pure function of its arguments (no RNG inside, no mutation
of inputs), compiled with :func:`usvgnc._jit.kernel`, so the single and batched simulators
can call it. The filter state travels as a
:class:`~usvgnc.navigation.ekf.CompactEkfState` (tuples of floats, no array): a step
loads it into a 7-vector and a 7x7 matrix on its stack, runs the filter's in-place
kernels on them and stores the result. The only array of the navigation state is the
latency buffer: :func:`navigation_step` copies it (one small allocation per step), and
:func:`navigation_step_in_place`, for loops that own their state, writes into it; such
a loop takes its own copy once per run (:func:`own_nav_state`) and then allocates
nothing at all, so that it can run without reference counting
(:func:`usvgnc._jit.borrowing_kernel`).
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np

from usvgnc._jit import borrowing_kernel, kernel, standalone_kernel
from usvgnc.errors import ConfigError
from usvgnc.navigation.ekf import (
    NX,
    CompactEkfState,
    EkfParams,
    _check_dt,
    _compact,
    _compass_into,
    _flags,
    _gps_into,
    _gyro_into,
    _load,
    _mat,
    _predict_into,
    _solution,
    _vec,
    check_ekf_params,
    compact_ekf_state,
    ekf_params_from_vehicle,
    initial_ekf_state,
)
from usvgnc.navigation.sensors import (
    DEFAULT_SENSORS,
    SensorNoise,
    SensorParams,
    check_sensor_params,
    compass_lag_step,
    latency_steps,
    measure,
)
from usvgnc.vehicles.charlie import CHARLIE_DEFAULT, VehicleState

__all__ = [
    "GPS_ACCEPTED",
    "GPS_NONE",
    "GPS_REJECTED",
    "NavParams",
    "NavReplay",
    "NavState",
    "initial_nav_state",
    "make_nav_params",
    "navigation_step",
    "navigation_step_in_place",
    "own_nav_state",
    "replay_navigation",
]

GPS_NONE = 0
GPS_ACCEPTED = 1
GPS_REJECTED = -1


class NavParams(NamedTuple):
    """Constant part of the navigation (sensors, filter, latency in steps).

    Attributes
    ----------
    sensors : SensorParams
        Simulated sensors (biases are applied by :func:`~usvgnc.navigation.sensors.measure`).
    ekf : EkfParams
        The filter.
    gps_latency_steps : int, >= 0
        GPS latency of the simulation in whole steps.
    """

    sensors: SensorParams
    ekf: EkfParams
    gps_latency_steps: int


class NavState(NamedTuple):
    """Evolving part of the navigation.

    Attributes
    ----------
    ekf : CompactEkfState
        Filter state (estimate, covariance, ``gps_age_s``, ``n_rejected``...) as fixed-size
        values (:func:`~usvgnc.navigation.ekf.expand_ekf_state` gives its arrays).
    pos_buffer : (L + 1, 2) float, m
        Ring buffer of true positions, slot ``k % (L + 1)`` holds step ``k``.
    gps_event : int
        At the last step: ``GPS_NONE`` (no fix), ``GPS_ACCEPTED``, ``GPS_REJECTED``.
    compass_psi : float, rad
        The heading the compass senses at the last step (its low-pass of the true heading,
        :func:`~usvgnc.navigation.sensors.compass_lag_step`; the true heading when the
        compass has no lag).
    """

    ekf: CompactEkfState
    pos_buffer: np.ndarray
    gps_event: int
    compass_psi: float


def make_nav_params(dt: float, vehicle=CHARLIE_DEFAULT,
                    sensors: SensorParams = DEFAULT_SENSORS, ekf: EkfParams | None = None,
                    **ekf_options) -> NavParams:
    """Navigation parameters for a simulation step ``dt`` (s).

    The filter is :func:`~usvgnc.navigation.ekf.ekf_params_from_vehicle` of ``vehicle`` and
    ``sensors`` (keyword ``ekf_options`` are passed on) unless ``ekf`` is given. The GPS
    latency is rounded to whole steps and the filter compensates that rounded value
    (unless ``gps_latency_s`` is among the options, e.g. 0 to study an uncompensated
    receiver).
    """
    s = check_sensor_params(sensors)
    L = latency_steps(s.gps_latency_s, dt)
    if ekf is None:
        ekf_options.setdefault("gps_latency_s", L * dt)
        ekf = ekf_params_from_vehicle(vehicle, s, **ekf_options)
    elif ekf_options:
        raise ConfigError(f"navigation: give either ekf or filter options, not both "
                          f"({', '.join(sorted(ekf_options))})")
    return NavParams(s, check_ekf_params(ekf), L)


def initial_nav_state(nav_params: NavParams, x0: float, y0: float, psi0: float, u0: float,
                      r0: float = 0.0) -> NavState:
    """Navigation state before step 0: the filter prior at the given state, and the
    latency buffer filled with the initial position (m, m, rad, m/s, rad/s)."""
    L = int(nav_params.gps_latency_steps)
    if L < 0:
        raise ConfigError(f"navigation: gps_latency_steps must be >= 0, got {L}")
    buf = np.empty((L + 1, 2))
    buf[:, 0] = float(x0)
    buf[:, 1] = float(y0)
    return NavState(compact_ekf_state(initial_ekf_state(nav_params.ekf, x0, y0, psi0, u0, r0)),
                    buf, GPS_NONE, float(psi0))


@kernel
def own_nav_state(nav_state):
    """``nav_state`` with a private copy of its latency buffer (for
    :func:`navigation_step_in_place`)."""
    return NavState(nav_state.ekf, nav_state.pos_buffer.copy(), nav_state.gps_event,
                    nav_state.compass_psi)


@kernel
def navigation_step(nav_params, nav_state, truth, current_n, current_e, n, delta, k, noise,
                    dt):
    """One navigation step: sensors at step ``k``, EKF predict + updates, estimate out.

    Parameters
    ----------
    nav_params : NavParams
    nav_state : NavState
        State after step ``k - 1`` (from :func:`initial_nav_state` for ``k == 0``); not
        modified (the returned state has a new latency buffer).
    truth : VehicleState
        True vehicle state at ``t_k = k dt`` (only ``x``, ``y``, ``psi``, ``r`` are sensed).
    current_n, current_e : float, m/s
        True current at ``t_k``. The sensors simulated here (GPS, compass, gyro) do not
        observe it; it is in the signature so that a water-speed sensor can be added
        without changing the call.
    n, delta : float
        The plant's actuator pair applied over ``[t_{k-1}, t_k]``
        (:func:`~usvgnc.vehicles.plant.plant_inputs` of the vehicle state at ``t_k``;
        Charlie's propeller rate and rudder angle), ignored at ``k == 0``.
    k : int
        Step index, selects the row of ``noise``; a ``k`` past the end of ``noise`` gives
        no measurement (dead reckoning).
    noise : SensorNoise
    dt : float, s
        Step length.

    Returns
    -------
    (NavState, NavSolution)
    """
    return navigation_step_in_place(nav_params, own_nav_state(nav_state), truth, current_n,
                                    current_e, n, delta, k, noise, dt)


@kernel
def navigation_step_in_place(nav_params, nav_state, truth, current_n, current_e, n, delta,
                             k, noise, dt):
    """:func:`navigation_step` writing the true position of step ``k`` into
    ``nav_state.pos_buffer`` itself, which the returned state shares: nothing is
    allocated. For loops that own the buffer (:func:`own_nav_state` once per run); the
    estimate is :func:`navigation_step`'s to the last bit."""
    L = nav_params.gps_latency_steps
    size = L + 1
    buf = nav_state.pos_buffer
    slot = k % size
    buf[slot, 0] = truth.x
    buf[slot, 1] = truth.y
    old = (slot + 1) % size  # written at step k - L
    psi_c = compass_lag_step(nav_params.sensors, nav_state.compass_psi, truth.psi, dt)
    st, event, sol = _filter_step(nav_params, nav_state.ekf, psi_c, truth.r, n, delta, k,
                                  noise, dt, buf[old, 0], buf[old, 1])
    return NavState(st, buf, event, psi_c), sol


@borrowing_kernel
def _filter_step(nav_params, st, psi, r, n, delta, k, noise, dt, gps_x, gps_y):
    """Steps 2-4 of the module doc on a :class:`~usvgnc.navigation.ekf.CompactEkfState`:
    ``ekf_predict``, then the measurements of step ``k`` (the GPS reads the delayed true
    position ``gps_x``, ``gps_y``) through ``ekf_update_gps``, ``ekf_update_compass``,
    ``ekf_update_gyro``, run on one stack copy of the state; ``psi`` is the heading the
    compass senses. Returns ``(state, gps_event,
    NavSolution)``; nothing here counts references (all records hold numbers only)."""
    p = nav_params.ekf
    xs = _vec()
    P = _mat()
    _load(st, xs, P)
    fl = _flags(st)
    if k > 0:
        _check_dt(dt)
        if dt != 0.0:
            _predict_into(p, xs, P, n, delta, dt)
            fl = (fl[0], fl[1] + dt, fl[2], fl[3], fl[4], fl[5], fl[6])
    m = measure(nav_params.sensors, noise, k, psi, r, gps_x, gps_y)
    event = GPS_NONE
    if m.gps_ok:
        fl, ok = _gps_into(p, fl, xs, P, m.gps_x, m.gps_y)
        event = GPS_ACCEPTED if ok else GPS_REJECTED
    if m.compass_ok:
        fl, _ = _compass_into(p, fl, xs, P, m.psi)
    if m.gyro_ok:
        fl, _ = _gyro_into(p, fl, xs, P, m.r)
    st = _compact(xs, P, fl)
    return st, event, _solution(st, p.k_v)


class NavReplay(NamedTuple):
    """Result of :func:`replay_navigation` (one row per step, after that step's updates)."""

    state: NavState
    xhat: np.ndarray
    P: np.ndarray
    gps_event: np.ndarray
    gps_age_s: np.ndarray


@standalone_kernel
def _replay(nav_params, nav_state, truth, current, noise, dt, xhat, P, event, age):
    xs = _vec()
    Pk = _mat()
    nav_state = own_nav_state(nav_state)
    for k in range(truth.shape[0]):
        veh = VehicleState(truth[k, 0], truth[k, 1], truth[k, 2], truth[k, 3], truth[k, 4],
                           truth[k, 5], truth[k, 6], truth[k, 7])
        nav_state, _ = navigation_step_in_place(nav_params, nav_state, veh, current[k, 0],
                                                current[k, 1], veh.n, veh.delta, k, noise,
                                                dt)
        _load(nav_state.ekf, xs, Pk)
        for i in range(NX):
            xhat[k, i] = xs[i]
            for j in range(NX):
                P[k, i, j] = Pk[i, j]
        event[k] = nav_state.gps_event
        age[k] = nav_state.ekf.gps_age_s
    return nav_state


def replay_navigation(nav_params: NavParams, nav_state: NavState, truth: np.ndarray,
                      noise: SensorNoise, dt: float,
                      current: np.ndarray | None = None) -> NavReplay:
    """Run :func:`navigation_step` over a recorded true trajectory (compiled loop).

    Parameters
    ----------
    nav_params : NavParams
    nav_state : NavState
        State before step 0 (:func:`initial_nav_state`).
    truth : (n, 8) float
        Rows ``VehicleState`` fields ``x, y, psi, u, v, r, delta, n`` at ``t_k = k dt``; the
        ``delta``, ``n`` of row ``k`` are the actuators applied over ``[t_{k-1}, t_k]`` (as
        returned by :func:`~usvgnc.vehicles.charlie.charlie_rk4_step`).
    noise : SensorNoise
        At least ``n`` steps long for measurements at every step.
    dt : float, s
    current : (n, 2) float or None
        True current per step (not sensed; zeros by default).

    Returns
    -------
    NavReplay
        ``state`` after the last step; per step ``xhat`` (n, 7), ``P`` (n, 7, 7),
        ``gps_event`` (n,) (``GPS_NONE``, ``GPS_ACCEPTED``, ``GPS_REJECTED``) and
        ``gps_age_s`` (n,).
    """
    truth = np.ascontiguousarray(truth, dtype=float)
    if truth.ndim != 2 or truth.shape[1] != 8:
        raise ValueError(f"navigation: truth must be (n, 8) VehicleState rows, got "
                         f"{truth.shape}")
    if not dt > 0.0:
        raise ValueError(f"navigation: dt must be > 0, got {dt!r}")
    n = truth.shape[0]
    if current is None:
        current = np.zeros((n, 2))
    current = np.ascontiguousarray(current, dtype=float)
    if current.shape != (n, 2):
        raise ValueError(f"navigation: current must be ({n}, 2), got {current.shape}")
    xhat = np.empty((n, NX))
    P = np.empty((n, NX, NX))
    event = np.zeros(n, dtype=np.int64)
    age = np.empty(n)
    st = _replay(nav_params, nav_state, truth, current, noise, float(dt), xhat, P, event,
                 age)
    return NavReplay(st, xhat, P, event, age)
