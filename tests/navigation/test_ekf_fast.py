"""The allocation-free EKF against the original dense filter, on recorded sensor streams.

Reference: ``ekf_reference.py`` (the filter as first written: dense numpy matrices, a new
array per operation, the same equations and logic). The streams are recorded from the
package's own sensor models (:func:`~usvgnc.navigation.sensors.draw_sensor_noise`,
:func:`~usvgnc.navigation.sensors.measure`) on a true run of the vehicle model with
process disturbances: GPS outages, random outliers, a burst of outliers long enough to
force the position reset, a compass burst that forces the heading reset, compass and gyro
biases, GPS latency, a heading that crosses +-180 deg, and (second stream) predictions
split into sub-steps and the random-walk yaw model.

Tolerances are absolute, 1e-12 on every state and covariance entry: the two filters sum
the same terms in different orders (numpy's ``@`` against the compiled loops), a
round-off of 1e-16 relative per operation that the filter does not amplify (the largest
values are positions of a few hundred metres; the differences measured are below 1e-13
for the states, 2e-15 for the covariances). The heading is compared modulo 2 pi.
"""

import math

import numba
import numpy as np
import pytest
from ekf_reference import ReferenceEkf
from nav_truth import DT, STRAIGHT_DELTA, simulate_truth, wavy_rudder
from numba.core.runtime import _nrt_python, rtsys

from usvgnc.navigation.ekf import (
    IPSI,
    NP,
    NX,
    _gated_update_into,
    _unit_update_into,
    compact_ekf_state,
    ekf_params_from_vehicle,
    ekf_predict,
    ekf_predict_compact,
    ekf_update_compass,
    ekf_update_compass_compact,
    ekf_update_gps,
    ekf_update_gps_compact,
    ekf_update_gyro,
    ekf_update_gyro_compact,
    expand_ekf_state,
    initial_ekf_state,
    upper_index,
)
from usvgnc.navigation.sensors import SensorParams, draw_sensor_noise, measure
from usvgnc.navigation.step import (
    GPS_ACCEPTED,
    GPS_NONE,
    GPS_REJECTED,
    initial_nav_state,
    make_nav_params,
    navigation_step,
    navigation_step_in_place,
    own_nav_state,
    replay_navigation,
)
from usvgnc.vehicles.charlie import CHARLIE_DEFAULT, VehicleState

ATOL = 1e-12
STREAMS = {
    # 5 min at 0.1 s: latency 0.3 s (3 steps), outliers, outages, biases
    "latency": dict(n=3000, dt=DT, psi0=3.0, seed=2024,
                    sensors=SensorParams(gps_outlier_prob=0.03, gps_latency_s=0.3,
                                         compass_bias_rad=math.radians(2.0),
                                         gyro_bias_rad_s=1e-3),
                    outages=[(60.0, 100.0), (200.0, 203.0)], options={}),
    # 5 min at 0.25 s: every prediction in 3 sub-steps, random-walk yaw, no latency
    "substeps": dict(n=1200, dt=0.25, psi0=2.8, seed=7,
                     sensors=SensorParams(gps_outlier_prob=0.05,
                                          compass_bias_rad=-math.radians(3.0)),
                     outages=[(100.0, 150.0)], options={"yaw_model": False}),
}


class Stream:
    """A recorded run: truth, noise, the measurements of every step, the parameters."""

    def __init__(self, n, dt, psi0, seed, sensors, outages, options):
        rng = np.random.default_rng(seed)
        rudder = (wavy_rudder(n, 0.08, 50.0, dt=dt) + wavy_rudder(n, 0.04, 13.0, 1.0, dt=dt)
                  - STRAIGHT_DELTA)
        self.truth = simulate_truth(n, rudder, current=(-0.2, 0.25), psi0=psi0,
                                    q=(1e-3, 1e-6, 1e-3, 1e-4, 1e-6), rng=rng, dt=dt)
        self.params = make_nav_params(dt, sensors=sensors, **options)
        noise = draw_sensor_noise(self.params.sensors, n, dt, rng, gps_outages=outages)
        compass = noise.compass_noise.copy()
        k0 = n // 2
        compass[k0:k0 + 25] += math.pi / 2  # > max_compass_rejects: the heading resets
        outlier = noise.gps_outlier.copy()
        burst = np.flatnonzero(noise.gps_valid & (np.arange(n) >= 3 * n // 4))[:6]
        outlier[burst, 0] += 40.0  # > max_gps_rejects: the position resets
        self.noise = noise._replace(compass_noise=compass, gps_outlier=outlier)
        self.n, self.dt = n, dt
        v0 = self.truth.veh[0]
        self.prior = (v0[0], v0[1], v0[2] - 1.0, v0[3])  # heading prior 1 rad off
        L = self.params.gps_latency_steps
        self.measurements = []
        for k in range(n):
            veh = self.truth.veh[k]
            lag = self.truth.veh[max(k - L, 0)]  # the latency buffer: the start while k < L
            self.measurements.append(measure(self.params.sensors, self.noise, k, veh[2],
                                             veh[5], lag[0], lag[1]))

    def actuators(self, k):
        veh = self.truth.veh[k]
        return veh[7], veh[6]  # n, delta applied over [t_{k-1}, t_k]


def run_reference(s: Stream):
    """The reference over the stream: per step x (n, 7), P (n, 7, 7), GPS event, GPS age,
    and the returned flag of every update in order."""
    ref = ReferenceEkf.prior(s.params.ekf, *s.prior)
    x = np.empty((s.n, NX))
    P = np.empty((s.n, NX, NX))
    event = np.full(s.n, GPS_NONE)
    age = np.empty(s.n)
    flags = []
    for k, m in enumerate(s.measurements):
        if k > 0:
            ref.predict(*s.actuators(k), s.dt)
        if m.gps_ok:
            ok = ref.update_gps(m.gps_x, m.gps_y)
            event[k] = GPS_ACCEPTED if ok else GPS_REJECTED
            flags.append(("gps", ok))
        if m.compass_ok:
            flags.append(("compass", ref.update_compass(m.psi)))
        if m.gyro_ok:
            flags.append(("gyro", ref.update_gyro(m.r)))
        x[k], P[k], age[k] = ref.x, ref.P, ref.gps_age_s
    return x, P, event, age, flags, ref


def step_by_step(s: Stream):
    """The per-update kernels driven from Python on both records (compact and arrays);
    returns per step the compact state, the array state, and the update flags."""
    p = s.params.ekf
    arr = initial_ekf_state(p, *s.prior)
    comp = compact_ekf_state(arr)
    comps, arrs, flags = [], [], []
    for k, m in enumerate(s.measurements):
        if k > 0:
            n, delta = s.actuators(k)
            comp = ekf_predict_compact(p, comp, n, delta, s.dt)
            arr = ekf_predict(p, arr, n, delta, s.dt)
        for ok_name, compact_update, array_update, z in (
                ("gps", ekf_update_gps_compact, ekf_update_gps, (m.gps_x, m.gps_y)),
                ("compass", ekf_update_compass_compact, ekf_update_compass, (m.psi,)),
                ("gyro", ekf_update_gyro_compact, ekf_update_gyro, (m.r,))):
            if getattr(m, f"{ok_name}_ok"):
                comp, ok = compact_update(p, comp, *z)
                arr, ok_arr = array_update(p, arr, *z)
                assert ok == ok_arr
                flags.append((ok_name, bool(ok)))
        comps.append(comp)
        arrs.append(arr)
    return comps, arrs, flags


@pytest.fixture(scope="module", params=sorted(STREAMS))
def stream(request):
    s = Stream(**STREAMS[request.param])
    return s, run_reference(s)


def heading_close(a, b):
    d = (np.asarray(a) - np.asarray(b) + math.pi) % (2.0 * math.pi) - math.pi
    return np.max(np.abs(d))


def test_replay_matches_the_dense_filter_to_1e_12(stream):
    s, (x_ref, P_ref, event_ref, age_ref, _, ref) = stream
    rep = replay_navigation(s.params, initial_nav_state(s.params, *s.prior), s.truth.veh,
                            s.noise, s.dt, current=s.truth.current)
    # the stream exercises what it is meant to
    assert np.sum(event_ref == GPS_REJECTED) >= 10 and np.sum(event_ref == GPS_NONE) > 0
    assert ref.n_rejected > 30
    assert np.sum(np.abs(np.diff(s.truth.x[:, IPSI])) > math.pi) >= 1  # crosses +-180 deg
    others = [i for i in range(NX) if i != IPSI]
    np.testing.assert_allclose(rep.xhat[:, others], x_ref[:, others], rtol=0.0, atol=ATOL)
    assert heading_close(rep.xhat[:, IPSI], x_ref[:, IPSI]) <= ATOL
    assert np.all((rep.xhat[:, IPSI] > -math.pi) & (rep.xhat[:, IPSI] <= math.pi))
    np.testing.assert_allclose(rep.P, P_ref, rtol=0.0, atol=ATOL)
    np.testing.assert_array_equal(rep.gps_event, event_ref)
    np.testing.assert_allclose(rep.gps_age_s, age_ref, rtol=0.0, atol=ATOL)
    assert rep.state.ekf.n_rejected == ref.n_rejected
    assert (rep.state.ekf.gps_reject_run, rep.state.ekf.compass_reject_run) == \
        (ref.gps_reject_run, ref.compass_reject_run)


def test_update_kernels_match_the_dense_filter_and_each_other(stream):
    s, (x_ref, P_ref, _, _, flags_ref, _) = stream
    comps, arrs, flags = step_by_step(s)
    assert flags == flags_ref  # every gate decision, reset and initialisation
    rep = replay_navigation(s.params, initial_nav_state(s.params, *s.prior), s.truth.veh,
                            s.noise, s.dt, current=s.truth.current)
    for k in range(0, s.n, 7):
        full = expand_ekf_state(comps[k])
        # the compact record, the array record and the fused navigation step: one filter
        np.testing.assert_array_equal(full.xhat, arrs[k].xhat)
        np.testing.assert_array_equal(full.P, arrs[k].P)
        np.testing.assert_array_equal(full.xhat, rep.xhat[k])
        np.testing.assert_array_equal(full.P, rep.P[k])
        assert full.gps_age_s == arrs[k].gps_age_s == rep.gps_age_s[k]
        assert heading_close(full.xhat[IPSI], x_ref[k, IPSI]) <= ATOL
        np.testing.assert_allclose(full.P, P_ref[k], rtol=0.0, atol=ATOL)


def test_compact_state_round_trip_and_layout():
    p = ekf_params_from_vehicle(CHARLIE_DEFAULT)
    rng = np.random.default_rng(3)
    G = rng.standard_normal((NX, NX))
    st = initial_ekf_state(p, 1.0, 2.0, 0.3, 1.1)._replace(P=G @ G.T, n_rejected=4,
                                                           gps_reject_run=2)
    c = compact_ekf_state(st)
    assert len(c.xhat) == NX and len(c.p_upper) == NP == 28
    for i in range(NX):
        for j in range(i, NX):
            assert c.p_upper[upper_index(i, j)] == st.P[i, j]
    back = expand_ekf_state(c)
    np.testing.assert_array_equal(back.P, st.P)
    np.testing.assert_array_equal(back.xhat, st.xhat)
    assert back[2:] == st[2:]
    with pytest.raises(ValueError, match="xhat"):
        compact_ekf_state(st._replace(P=np.eye(3)))


@pytest.mark.parametrize("row", [IPSI, 4])
def test_unit_row_update_is_the_dense_joseph_update_to_the_bit(row):
    """The compass and gyro updates, written out for a unit row, against the general
    Joseph-form code (which the GPS uses) on random covariances and innovations."""
    rng = np.random.default_rng(row)
    var = 1e-4
    for trial in range(200):
        G = rng.standard_normal((NX, NX)) * rng.uniform(0.01, 2.0)
        P = G @ G.T + np.diag(rng.uniform(1e-8, 1.0, NX))
        P = 0.5 * (P + P.T)
        if trial % 5 == 0:
            P[row, :3] = P[:3, row] = 0.0  # exact zeros in K
            P[row, row] = 0.5
        x = rng.standard_normal(NX)
        nu = rng.normal(0.0, 0.02)
        gate = math.inf if trial % 3 else 10.83
        x1, P1 = x.copy(), P.copy()
        d2a, oka = _unit_update_into(x1, P1, row, var, nu, gate)
        H = np.zeros((1, NX))
        H[0, row] = 1.0
        x2, P2 = x.copy(), P.copy()
        d2b, okb = _gated_update_into(x2, P2, H, np.full((1, 1), var), np.array([nu]), gate)
        assert (oka, d2a) == (okb, d2b)
        np.testing.assert_array_equal(x1, x2)
        np.testing.assert_array_equal(P1, P2)


@numba.njit
def _in_place_loop(nav_params, nav_state, truth, noise, dt):
    for k in range(truth.shape[0]):
        veh = VehicleState(truth[k, 0], truth[k, 1], truth[k, 2], truth[k, 3], truth[k, 4],
                           truth[k, 5], truth[k, 6], truth[k, 7])
        nav_state, _ = navigation_step_in_place(nav_params, nav_state, veh, 0.0, 0.0, veh.n,
                                                veh.delta, k, noise, dt)
    return nav_state


@numba.njit
def _pure_loop(nav_params, nav_state, truth, noise, dt):
    for k in range(truth.shape[0]):
        veh = VehicleState(truth[k, 0], truth[k, 1], truth[k, 2], truth[k, 3], truth[k, 4],
                           truth[k, 5], truth[k, 6], truth[k, 7])
        nav_state, _ = navigation_step(nav_params, nav_state, veh, 0.0, 0.0, veh.n,
                                       veh.delta, k, noise, dt)
    return nav_state


def _allocations(fn, *args) -> int:
    _nrt_python.memsys_enable_stats()
    try:
        before = rtsys.get_allocation_stats().alloc
        fn(*args)
        return rtsys.get_allocation_stats().alloc - before
    finally:
        _nrt_python.memsys_disable_stats()


def test_the_in_place_step_allocates_nothing_and_equals_the_pure_step():
    s = Stream(**{**STREAMS["latency"], "n": 600})
    st0 = initial_nav_state(s.params, *s.prior)
    pure = _pure_loop(s.params, st0, s.truth.veh, s.noise, s.dt)
    own = own_nav_state(st0)
    fast = _in_place_loop(s.params, own, s.truth.veh, s.noise, s.dt)
    assert fast.ekf == pure.ekf  # the same filter state, to the last bit
    np.testing.assert_array_equal(fast.pos_buffer, pure.pos_buffer)
    assert fast.pos_buffer is not st0.pos_buffer
    np.testing.assert_array_equal(st0.pos_buffer,
                                  initial_nav_state(s.params, *s.prior).pos_buffer)
    short, long = s.truth.veh[:20], s.truth.veh
    # per step: nothing for the in-place step, the buffer copy for the pure one
    assert _allocations(_in_place_loop, s.params, own, short, s.noise, s.dt) == \
        _allocations(_in_place_loop, s.params, own, long, s.noise, s.dt)
    assert _allocations(_pure_loop, s.params, st0, long, s.noise, s.dt) - \
        _allocations(_pure_loop, s.params, st0, short, s.noise, s.dt) == long.shape[0] - 20
