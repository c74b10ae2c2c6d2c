"""Extended Kalman filter for position, heading, surge, yaw rate and sea current (SPEC 2.5).

State (NED, SI), ``X = [x, y, psi, u_r, r, c_n, c_e]``: position north/east (m), heading
(rad, wrapped to (-pi, pi]), surge relative to the water (m/s), yaw rate (rad/s) and the
sea current north/east (m/s).

Process model (paper eqs. 1, 5, 6), driven by the propeller rate ``n`` and rudder angle
``delta`` that were applied, with the vehicle's steady leeway ``v_r = -k_v u_r r`` (the
first-order sway model of :mod:`usvgnc.vehicles.charlie` at equilibrium; ``k_v = 0``, the
practical model's neglected sway, unless the plant's leeway model is on)::

    x'   = u_r cos psi - v_r sin psi + c_n,   v_r = -k_v u_r r
    y'   = u_r sin psi + v_r cos psi + c_e
    psi' = r
    m_u u_r' = k_u u_r + k_uu u_r^2 + k_nndd n^2 delta^2 + n^2       (eq. 5)
    I_r r'   = k_r r + k_rr r|r| + k_n n^2 + n^2 delta               (eq. 6; or r' = 0)
    c_n' = c_e' = 0

each row plus white process noise of (two-sided) spectral density ``q``. Eq. 5 makes the
surge an open-loop prediction from the actuators, the paper's "virtual velocity sensor":
no log measures ``u_r``, the GPS sees only the ground velocity, and the filter splits it
into surge and current because eq. 5 is mean-reverting (time constant ``m_u / |k_u + 2
k_uu u|``, about 5 s on Charlie) while the current is a random walk. The yaw rate uses
eq. 6 by default (``yaw_model=True``); with ``yaw_model=False`` it is a random walk, for
vehicles whose yaw model is not trusted (raise ``q_r`` then).

Discretisation over a step ``h`` (a step longer than ``max_predict_dt`` is split): the
mean is integrated with classical RK4, actuators held; the covariance uses the Jacobian
``A = df/dX`` at the prior mean, ``Phi = I + A h + A^2 h^2 / 2`` and the second-order
Van Loan series of the process noise::

    Q_d = Q_c h + (A Q_c + Q_c A^T) h^2 / 2 + A Q_c A^T h^3 / 3,
    Q_c = diag(q_pos, q_pos, q_psi, q_u, q_r, q_current, q_current)

Measurements (all linear but the latency-compensated GPS):

- GPS ``z = p(t - tau) ~ [x - tau vx, y - tau vy]`` with ``vx = u_r cos psi - v_r sin psi
  + c_n``, ``vy = u_r sin psi + v_r cos psi + c_e``: a fix of age ``tau`` is compared with
  the position extrapolated back along the estimated ground velocity (first order in ``tau``), with
  the matching Jacobian; ``tau = 0`` gives ``H = [I_2 0]``.
- compass ``z = psi`` with the residual WRAPPED to (-pi, pi];
- gyro ``z = r``.

Updates use the Joseph form ``P = (I - K H) P (I - K H)^T + K R K^T`` and symmetrise
``P``, which keeps it symmetric positive definite over long runs. Each measurement is
gated: with innovation ``nu`` and covariance ``S = H P H^T + R``, it is rejected when the
squared Mahalanobis distance ``nu^T S^-1 nu`` exceeds ``gate_*``, a chi-square quantile
(99.9 % by default: 13.82 for the 2-dof GPS, 10.83 for the 1-dof compass and gyro). After
``max_gps_rejects`` consecutive rejected fixes (resp. ``max_compass_rejects`` compass
readings) the filter assumes that it, not the sensor, is wrong and re-initialises
position (heading) from the next reading. Between fixes, and through outages, the filter
only predicts (dead reckoning on eq. 5, the compass and the estimated current);
``gps_age_s`` says for how long, so that the caller can take a safe action after a
timeout.

Initialisation: until the first GPS fix (compass reading) the position (heading) is the
prior given at construction; the first fix sets it, with variance ``sigma_gps^2``
(``sigma_compass^2``) and no correlation. The current starts at zero with a generous
standard deviation ``p0_current``.

Default process noise (:func:`ekf_params_from_vehicle`), chosen as physical disturbance
levels, not fudge factors:

- ``q_pos = 1e-3 m^2/s``: white velocity disturbance on ``x'``, ``y'`` (waves,
  unmodelled sway) of 0.03 m/s/sqrt(Hz);
- ``q_psi = 1e-6 rad^2/s``: heading disturbance, 0.06 deg/sqrt(s);
- ``q_u = 1e-3 m^2/s^3``: eq. 5 model error; with its 5 s time constant ``tau_u`` the
  surge error settles near ``sqrt(q_u tau_u / 2) = 0.05 m/s``;
- ``q_r = 1e-4 rad^2/s^3``: eq. 6 model error (1e-2 with the random-walk yaw model);
- ``q_current = 1e-6 m^2/s^3``: slowly varying current, 0.03 m/s drift in 15 min.

The filter is consistent with these values when the truth is the model plus these
disturbances (see ``tests/navigation/test_nav_consistency.py``), and conservative when
the truth is the noise-free model.

Implementation (what the closed loop pays per step). Every equation above is written
once, in kernels that work IN PLACE on a 7-vector and a 7x7 matrix held on the stack
(:func:`_vec`, :func:`_mat`: no heap allocation, no reference counting). They transcribe
the dense matrix code of the filter's first version term by term, each sum in the same
order, with the structurally zero terms skipped (the process Jacobian has 9 non-zero
entries, ``Phi`` 16, ``Q_d`` 26; a compass or gyro row is a unit row, so ``K = P[:, i] /
(P[i, i] + R)`` and the Joseph form reduces to rank-one corrections). Adding a product
with an exact zero changes no finite sum (at most the sign of a zero), so the outputs are
the dense code's to the last bit: checked against the first version on recorded streams
of 10^5 steps when it was replaced, and in ``tests/navigation/test_ekf_fast.py`` against a
dense numpy transcription (to 1e-12, numpy orders its sums differently). Two records
carry the same state:

- :class:`EkfState`: ``xhat`` (7,) and ``P`` (7, 7) arrays, for the object wrapper, the
  real-time runtime and interactive use (:func:`ekf_predict`, :func:`ekf_update_gps`...,
  each returns new arrays);
- :class:`CompactEkfState`: ``xhat`` as a tuple of 7 floats and the upper triangle of the
  (symmetric) ``P`` as a tuple of 28, what :func:`usvgnc.navigation.step.navigation_step`
  carries from step to step: a value, copied like any number, never allocated
  (:func:`ekf_predict_compact`, :func:`ekf_update_gps_compact`...).

Both run the same in-place kernels; :func:`compact_ekf_state` and :func:`expand_ekf_state`
convert between them (exactly: the filter keeps ``P`` exactly symmetric).
"""

from __future__ import annotations

import math
from statistics import NormalDist
from typing import NamedTuple

import numba
import numpy as np
from numba.core import cgutils, types
from numba.extending import intrinsic
from numba.np.arrayobj import populate_array

from usvgnc._jit import borrowing_kernel, kernel, standalone_kernel
from usvgnc.errors import ConfigError
from usvgnc.geo.angles import wrap_angle
from usvgnc.guidance.types import NavSolution
from usvgnc.navigation.sensors import DEFAULT_SENSORS, SensorParams, check_sensor_params
from usvgnc.vehicles.plant import (
    scale_surge_drag,
    surge_acceleration,
    surge_acceleration_du,
    yaw_acceleration,
    yaw_acceleration_dr,
)

__all__ = [
    "ICE",
    "ICN",
    "IPSI",
    "IR",
    "IU",
    "IX",
    "IY",
    "NP",
    "NX",
    "STATE_NAMES",
    "CompactEkfState",
    "EkfParams",
    "EkfState",
    "ExtendedKalmanFilter",
    "check_ekf_params",
    "chi2_gate",
    "compact_ekf_state",
    "ekf_params_from_vehicle",
    "ekf_predict",
    "ekf_predict_compact",
    "ekf_solution",
    "ekf_solution_leeway",
    "ekf_update_compass",
    "ekf_update_compass_compact",
    "ekf_update_gps",
    "ekf_update_gps_compact",
    "ekf_update_gyro",
    "ekf_update_gyro_compact",
    "expand_ekf_state",
    "heading_innovation",
    "initial_ekf_state",
    "nees",
    "process_jacobian",
    "process_model",
    "state_error",
    "upper_index",
]

NX = 7
"""State dimension."""
NP = NX * (NX + 1) // 2
"""Entries of the upper triangle of ``P`` (28), the covariance of :class:`CompactEkfState`."""
IX, IY, IPSI, IU, IR, ICN, ICE = range(NX)
STATE_NAMES = ("x", "y", "psi", "u", "r", "current_n", "current_e")

_NXX = NX * NX  # stack sizes, literal constants for the compiler
_N2X = 2 * NX
_N4X = 4 * NX
_NGPS = 2  # rows of the GPS measurement


class EkfParams(NamedTuple):
    """Model, noise, gates and prior of the filter (SI; see the module doc for equations).

    Attributes
    ----------
    model : NamedTuple
        The plant's manoeuvring model (eqs. 5-6 for Charlie,
        :class:`~usvgnc.vehicles.charlie.CharlieModel`), the same record the plant and
        its controllers use; its surge and yaw rows are the process model's (see
        :mod:`usvgnc.vehicles.plant`), driven by the plant's actuator pair.
    yaw_model : bool
        ``True``: yaw rate from eq. 6; ``False``: random walk.
    q_pos : float, m^2/s, >= 0
        Spectral density of the velocity disturbance on ``x'`` and ``y'``.
    q_psi : float, rad^2/s, >= 0
        Spectral density on ``psi'``.
    q_u : float, m^2/s^3, >= 0
        Spectral density on ``u_r'`` (eq. 5 model error).
    q_r : float, rad^2/s^3, >= 0
        Spectral density on ``r'``.
    q_current : float, m^2/s^3, >= 0
        Spectral density of the current random walk (per component).
    sigma_gps : float, m, > 0
        GPS noise standard deviation per axis.
    sigma_compass : float, rad, > 0
        Compass noise standard deviation.
    sigma_gyro : float, rad/s, > 0
        Gyro noise standard deviation.
    gps_latency_s : float, s, >= 0
        Age of a GPS fix on arrival (compensated in the measurement model).
    gate_gps : float, > 0
        Mahalanobis gate (squared distance, 2 dof); ``inf`` disables gating.
    gate_compass, gate_gyro : float, > 0
        Mahalanobis gates (1 dof).
    max_gps_rejects : int
        Consecutive rejected fixes after which position is re-initialised (<= 0: never).
    max_compass_rejects : int
        Same for the compass and the heading.
    p0_pos, p0_psi, p0_u, p0_r, p0_current : float, > 0
        Prior standard deviations (m, rad, m/s, rad/s, m/s).
    max_predict_dt : float, s, > 0
        Longest single prediction step; longer gaps are split.
    k_v : float, s, >= 0
        Leeway gain of the process model (``v_r = -k_v u_r r``); 0: sway neglected.
    """

    model: object
    yaw_model: bool
    q_pos: float
    q_psi: float
    q_u: float
    q_r: float
    q_current: float
    sigma_gps: float
    sigma_compass: float
    sigma_gyro: float
    gps_latency_s: float
    gate_gps: float
    gate_compass: float
    gate_gyro: float
    max_gps_rejects: int
    max_compass_rejects: int
    p0_pos: float
    p0_psi: float
    p0_u: float
    p0_r: float
    p0_current: float
    max_predict_dt: float
    k_v: float = 0.0


class EkfState(NamedTuple):
    """Filter state with the estimate and covariance as arrays.

    Attributes
    ----------
    xhat : (7,) float
        Estimate ``[x, y, psi, u_r, r, c_n, c_e]`` (m, m, rad, m/s, rad/s, m/s, m/s).
    P : (7, 7) float
        Error covariance, symmetric positive definite.
    initialised : bool
        Position and heading have been set from a first GPS fix and compass reading.
    gps_age_s : float, s
        Time since the last accepted GPS fix (since construction before the first one).
    n_rejected : int
        Measurements rejected by the gates so far (all sensors).
    pos_init, psi_init : bool
        Position, heading initialised from a measurement.
    gps_reject_run, compass_reject_run : int
        Consecutive rejections of the GPS, compass.
    """

    xhat: np.ndarray
    P: np.ndarray
    initialised: bool
    gps_age_s: float
    n_rejected: int
    pos_init: bool
    psi_init: bool
    gps_reject_run: int
    compass_reject_run: int


class CompactEkfState(NamedTuple):
    """:class:`EkfState` as fixed-size values: what the closed loop carries, no array.

    Attributes
    ----------
    xhat : tuple of 7 float
        Estimate ``[x, y, psi, u_r, r, c_n, c_e]`` (m, m, rad, m/s, rad/s, m/s, m/s).
    p_upper : tuple of 28 float
        Upper triangle of the (symmetric) covariance, row by row: ``P[i, j]`` with
        ``i <= j`` is ``p_upper[upper_index(i, j)]``.
    initialised, gps_age_s, n_rejected, pos_init, psi_init, gps_reject_run,
    compass_reject_run
        As in :class:`EkfState`.
    """

    xhat: tuple
    p_upper: tuple
    initialised: bool
    gps_age_s: float
    n_rejected: int
    pos_init: bool
    psi_init: bool
    gps_reject_run: int
    compass_reject_run: int


# --------------------------------------------------------------------------- storage


def _c_array(context, builder, arrty, data, shape):
    """A C-contiguous array struct over ``data`` with no owner (nothing to count)."""
    itemsize = context.get_constant(types.intp, 8)
    strides = []
    step = itemsize
    for extent in reversed(shape):
        strides.insert(0, step)
        step = builder.mul(step, extent)
    ary = context.make_array(arrty)(context, builder)
    populate_array(ary, data=data, shape=shape, strides=strides, itemsize=itemsize,
                   meminfo=None)
    return ary._getvalue()


@intrinsic
def _stack_array(typingctx, capacity, shape):
    """An uninitialised float64 array of ``shape`` (a tuple of ints, at most
    ``capacity`` entries, a literal) on the caller's stack frame, allocated once at its
    entry: the storage of :func:`_vec`, :func:`_mat`... It must not outlive that frame."""
    if not (isinstance(capacity, types.IntegerLiteral) and isinstance(shape, types.BaseTuple)
            and all(isinstance(t, types.Integer) for t in shape)):
        return None
    size = capacity.literal_value
    arrty = types.Array(types.float64, len(shape), "C")

    def codegen(context, builder, sig, args):
        data = cgutils.alloca_once(builder, context.get_value_type(types.float64), size=size)
        extents = [context.cast(builder, v, t, types.intp) for v, t in
                   zip(cgutils.unpack_tuple(builder, args[1]), sig.args[1], strict=True)]
        return _c_array(context, builder, arrty, data, extents)

    return arrty(capacity, shape), codegen


@intrinsic
def _tuple_view(typingctx, values):
    """A tuple of float64 read as a 1-D array (over a stack copy of the tuple)."""
    if not (isinstance(values, types.UniTuple) and values.dtype == types.float64):
        return None
    arrty = types.Array(types.float64, 1, "C")

    def codegen(context, builder, sig, args):
        slot = cgutils.alloca_once(builder, context.get_value_type(sig.args[0]))
        builder.store(args[0], slot)
        data = builder.bitcast(slot, context.get_value_type(types.CPointer(types.float64)))
        n = context.get_constant(types.intp, sig.args[0].count)
        return _c_array(context, builder, arrty, data, [n])

    return arrty(values), codegen


@intrinsic
def _as_tuple(typingctx, a, size):
    """The first ``size`` (a literal) entries of the C-contiguous float64 array ``a`` as a
    tuple (one load; numba's ``to_fixed_tuple`` copies the tuple once per entry)."""
    if not (isinstance(size, types.IntegerLiteral) and isinstance(a, types.Array)
            and a.dtype == types.float64 and a.ndim == 1 and a.layout == "C"):
        return None
    tupty = types.UniTuple(types.float64, size.literal_value)

    def codegen(context, builder, sig, args):
        data = context.make_array(sig.args[0])(context, builder, args[0]).data
        ptr = builder.bitcast(data, context.get_value_type(tupty).as_pointer())
        return builder.load(ptr)

    return tupty(a, size), codegen


if numba.config.DISABLE_JIT:  # the kernels run as Python: plain arrays and tuples
    def _vec():
        return np.zeros(NX)

    def _mat():
        return np.zeros((NX, NX))

    def _upper():
        return np.zeros(NP)

    def _gps_block(rows, cols):
        return np.zeros((rows, cols))

    def _rk4_stages():
        return np.zeros((4, NX))

    def _tuple_view(values):
        return np.array(values, dtype=float)

    def _as_tuple(a, size):
        return tuple(float(v) for v in a[:size])
else:
    @kernel
    def _vec():
        """A 7-vector on the stack of the (inlining) caller; uninitialised."""
        return _stack_array(NX, (NX,))

    @kernel
    def _mat():
        """A 7x7 matrix on the stack of the (inlining) caller; uninitialised."""
        return _stack_array(_NXX, (NX, NX))

    @kernel
    def _upper():
        """28 floats on the caller's stack (an upper triangle); uninitialised."""
        return _stack_array(NP, (NP,))

    @kernel
    def _rk4_stages():
        """4 x 7 on the caller's stack (the RK4 slopes); uninitialised."""
        return _stack_array(_N4X, (4, NX))

    @kernel
    def _gps_block(rows, cols):
        """A ``rows x cols`` matrix (at most 14 entries) on the caller's stack."""
        return _stack_array(_N2X, (rows, cols))


@kernel
def upper_index(i, j):
    """Position of ``P[i, j]`` (``i <= j``) in :attr:`CompactEkfState.p_upper`."""
    return i * NX - (i * (i - 1)) // 2 + (j - i)


@kernel
def _load(st, xs, P):
    """``xs``, ``P`` <- the estimate and covariance of a :class:`CompactEkfState`."""
    xv = _tuple_view(st.xhat)
    pv = _tuple_view(st.p_upper)
    for i in range(NX):
        xs[i] = xv[i]
    k = 0
    for i in range(NX):
        for j in range(i, NX):
            P[i, j] = pv[k]
            P[j, i] = pv[k]
            k += 1


@kernel
def _compact(xs, P, fl):
    """A :class:`CompactEkfState` of ``xs``, the upper triangle of ``P`` and the flags
    ``fl`` (see :func:`_flags`)."""
    pu = _upper()
    k = 0
    for i in range(NX):
        for j in range(i, NX):
            pu[k] = P[i, j]
            k += 1
    return CompactEkfState(_as_tuple(xs, NX), _as_tuple(pu, NP), fl[0], fl[1], fl[2],
                           fl[3], fl[4], fl[5], fl[6])


@kernel
def _flags(st):
    """The scalar fields of a filter state (either record), in field order."""
    return (st.initialised, st.gps_age_s, st.n_rejected, st.pos_init, st.psi_init,
            st.gps_reject_run, st.compass_reject_run)


# --------------------------------------------------------------------------- maths


@kernel
def _derivatives_into(p, xs, c, s, n, delta, f):
    """``f`` <- ``f(X, n, delta)`` of the module doc, with ``c, s = cos, sin psi``."""
    u = xs[IU]
    r = xs[IR]
    w = p.k_v * u * r  # = -v_r, the leeway
    f[IX] = (u * c + w * s) + xs[ICN]
    f[IY] = (u * s - w * c) + xs[ICE]
    f[IPSI] = r
    f[IU] = surge_acceleration(p.model, u, n, delta)
    f[IR] = yaw_acceleration(p.model, r, n, delta) if p.yaw_model else 0.0
    f[ICN] = 0.0
    f[ICE] = 0.0


@kernel
def _jacobian_into(p, xs, c, s, A):
    """``A`` <- ``df/dX`` at ``X`` (9 non-zero entries, 11 with leeway), ``c, s = cos, sin
    psi``."""
    u = xs[IU]
    kr = p.k_v * xs[IR]
    ku = p.k_v * u
    for i in range(NX):
        for j in range(NX):
            A[i, j] = 0.0
    A[IX, IPSI] = -u * s + ku * xs[IR] * c
    A[IX, IU] = c + kr * s
    A[IX, IR] = ku * s
    A[IX, ICN] = 1.0
    A[IY, IPSI] = u * c + ku * xs[IR] * s
    A[IY, IU] = s - kr * c
    A[IY, IR] = -ku * c
    A[IY, ICE] = 1.0
    A[IPSI, IR] = 1.0
    A[IU, IU] = surge_acceleration_du(p.model, u)
    if p.yaw_model:
        A[IR, IR] = yaw_acceleration_dr(p.model, xs[IR])


@standalone_kernel
def process_model(p, xs, n, delta):
    """Continuous-time ``f(X, n, delta)`` of the module doc; returns ``X'`` (7,)."""
    f = np.empty(NX)
    psi = xs[IPSI]
    _derivatives_into(p, xs, math.cos(psi), math.sin(psi), n, delta, f)
    return f


@standalone_kernel
def process_jacobian(p, xs, n, delta):
    """Jacobian ``A = df/dX`` (7, 7) at ``X``.

    ``n`` and ``delta`` enter ``f`` without multiplying a state, so they drop out of
    ``A``; they are arguments for the sake of a uniform signature.
    """
    A = np.empty((NX, NX))
    psi = xs[IPSI]
    _jacobian_into(p, xs, math.cos(psi), math.sin(psi), A)
    return A


@kernel
def _matmul_into(A, B, out):
    """``out <- A @ B``; the products with a zero entry of ``A`` are skipped."""
    m, q = A.shape
    q2 = B.shape[1]
    for i in range(m):
        for j in range(q2):
            out[i, j] = 0.0
        for k in range(q):
            a = A[i, k]
            if a != 0.0:
                for j in range(q2):
                    out[i, j] += a * B[k, j]


@kernel
def _matmul_bt_into(A, B, out):
    """``out <- A @ B.T``, each entry summed over ``k`` in increasing order; the products
    with a zero entry of ``B`` are skipped (for finite ``A`` a sum of exact zeros changes
    nothing, so the result is the dense sum's to the last bit)."""
    m, q = A.shape
    q2 = B.shape[0]
    for i in range(m):
        for j in range(q2):
            out[i, j] = 0.0
    for j in range(q2):
        for k in range(q):
            b = B[j, k]
            if b != 0.0:
                for i in range(m):
                    out[i, j] += A[i, k] * b


@kernel
def _symmetrise_into(P):
    """``P <- (P + P^T) / 2`` (diagonal untouched)."""
    for i in range(NX):
        for j in range(i + 1, NX):
            v = 0.5 * (P[i, j] + P[j, i])
            P[i, j] = v
            P[j, i] = v


@kernel
def _reset_block_into(P, i, var):
    """Forget every correlation of state ``i`` and set its variance (initialisation)."""
    for j in range(NX):
        P[i, j] = 0.0
        P[j, i] = 0.0
    P[i, i] = var


@kernel
def _predict_once_into(p, xs, P, n, delta, h):
    """One step ``h``: ``P <- Phi P Phi^T + Q_d`` (not symmetrised), ``xs <-`` RK4 mean.

    ``Phi = I + A h + A^2 h^2 / 2`` and ``Q_d = Q_c h + (A Q_c + Q_c A^T) h^2 / 2 + A Q_c
    A^T h^3 / 3`` (module doc), ``A`` the Jacobian at the prior mean. ``A`` has 9
    non-zero entries (:func:`_jacobian_into`), ``Phi`` 16 and ``Q_d`` 26: they are written
    out below, each sum in the order of the dense products ``A @ A``, ``Phi @ P``,
    ``(Phi P) @ Phi^T`` and ``(A Q_c) @ A^T`` (``a_ij``, ``f_ij``: entries of ``A``, ``Phi``).
    """
    psi = xs[IPSI]
    u = xs[IU]
    c = math.cos(psi)
    s = math.sin(psi)
    # the leeway terms (zero without it: adding them then changes no sum)
    kr = p.k_v * xs[IR]
    ku = p.k_v * u
    a02 = -u * s + ku * xs[IR] * c
    a03 = c + kr * s
    a04 = ku * s
    a12 = u * c + ku * xs[IR] * s
    a13 = s - kr * c
    a14 = -ku * c
    du = surge_acceleration_du(p.model, u)
    dr = yaw_acceleration_dr(p.model, xs[IR]) if p.yaw_model else 0.0
    # Phi; A^2 is non-zero at (0, 3) a03 du, (0, 4) a02 + a04 dr, (1, 3) a13 du,
    # (1, 4) a12 + a14 dr, (2, 4) dr, (3, 3) du^2, (4, 4) dr^2
    c2 = 0.5 * h * h
    f02 = h * a02
    f03 = h * a03 + c2 * (a03 * du)
    f04 = h * a04 + c2 * (a02 + a04 * dr)
    f05 = h
    f12 = h * a12
    f13 = h * a13 + c2 * (a13 * du)
    f14 = h * a14 + c2 * (a12 + a14 * dr)
    f16 = h
    f24 = h + c2 * dr
    f33 = (1.0 + h * du) + c2 * (du * du)
    f44 = (1.0 + h * dr) + c2 * (dr * dr)
    # Q_d from A Q_c (aq_ij) and A Q_c A^T (aqa_ij)
    q_pos = p.q_pos
    q_cur = p.q_current
    q_r = p.q_r
    aq02 = a02 * p.q_psi
    aq03 = a03 * p.q_u
    aq04 = a04 * q_r
    aq12 = a12 * p.q_psi
    aq13 = a13 * p.q_u
    aq14 = a14 * q_r
    aq33 = du * p.q_u
    aq44 = dr * q_r
    h2 = 0.5 * h * h
    h3 = h * h * h / 3.0
    Qd = _mat()
    for i in range(NX):
        for j in range(NX):
            Qd[i, j] = 0.0
    Qd[0, 0] = (((aq02 * a02 + aq03 * a03) + aq04 * a04) + q_cur) * h3 + q_pos * h
    Qd[0, 1] = ((aq02 * a12 + aq03 * a13) + aq04 * a14) * h3
    Qd[0, 2] = aq02 * h2 + aq04 * h3
    Qd[0, 3] = aq03 * h2 + (aq03 * du) * h3
    Qd[0, 4] = aq04 * h2 + (aq04 * dr) * h3
    Qd[0, 5] = q_cur * h2
    Qd[1, 0] = ((aq12 * a02 + aq13 * a03) + aq14 * a04) * h3
    Qd[1, 1] = (((aq12 * a12 + aq13 * a13) + aq14 * a14) + q_cur) * h3 + q_pos * h
    Qd[1, 2] = aq12 * h2 + aq14 * h3
    Qd[1, 3] = aq13 * h2 + (aq13 * du) * h3
    Qd[1, 4] = aq14 * h2 + (aq14 * dr) * h3
    Qd[1, 6] = q_cur * h2
    Qd[2, 0] = aq02 * h2 + aq04 * h3
    Qd[2, 1] = aq12 * h2 + aq14 * h3
    Qd[2, 2] = q_r * h3 + p.q_psi * h
    Qd[2, 4] = q_r * h2 + (q_r * dr) * h3
    Qd[3, 0] = aq03 * h2 + (aq33 * a03) * h3
    Qd[3, 1] = aq13 * h2 + (aq33 * a13) * h3
    Qd[3, 3] = (aq33 + aq33) * h2 + (aq33 * du) * h3 + p.q_u * h
    Qd[4, 0] = aq04 * h2 + (aq04 * dr) * h3
    Qd[4, 1] = aq14 * h2 + (aq14 * dr) * h3
    Qd[4, 2] = q_r * h2 + aq44 * h3
    Qd[4, 4] = (aq44 + aq44) * h2 + (aq44 * dr) * h3 + q_r * h
    Qd[5, 0] = q_cur * h2
    Qd[5, 5] = q_cur * h
    Qd[6, 1] = q_cur * h2
    Qd[6, 6] = q_cur * h
    # M = Phi P, row by row
    M = _mat()
    for j in range(NX):
        M[0, j] = (((P[0, j] + f02 * P[2, j]) + f03 * P[3, j]) + f04 * P[4, j]) \
            + f05 * P[5, j]
        M[1, j] = (((P[1, j] + f12 * P[2, j]) + f13 * P[3, j]) + f14 * P[4, j]) \
            + f16 * P[6, j]
        M[2, j] = P[2, j] + f24 * P[4, j]
        M[3, j] = f33 * P[3, j]
        M[4, j] = f44 * P[4, j]
        M[5, j] = P[5, j]
        M[6, j] = P[6, j]
    # P = M Phi^T + Q_d, column by column
    for i in range(NX):
        m0 = M[i, 0]
        m1 = M[i, 1]
        m2 = M[i, 2]
        m3 = M[i, 3]
        m4 = M[i, 4]
        m5 = M[i, 5]
        m6 = M[i, 6]
        P[i, 0] = ((((m0 + m2 * f02) + m3 * f03) + m4 * f04) + m5 * f05) + Qd[i, 0]
        P[i, 1] = ((((m1 + m2 * f12) + m3 * f13) + m4 * f14) + m6 * f16) + Qd[i, 1]
        P[i, 2] = (m2 + m4 * f24) + Qd[i, 2]
        P[i, 3] = m3 * f33 + Qd[i, 3]
        P[i, 4] = m4 * f44 + Qd[i, 4]
        P[i, 5] = m5 + Qd[i, 5]
        P[i, 6] = m6 + Qd[i, 6]
    # the mean: classical RK4 with the actuators held, k[stage] = f(y) with y = xs,
    # xs + h/2 k[0], xs + h/2 k[1], xs + h k[2] (one call site: the plant's kernels are
    # inlined once)
    k = _rk4_stages()
    y = _vec()
    for i in range(NX):
        y[i] = xs[i]
    for stage in range(4):
        _derivatives_into(p, y, math.cos(y[IPSI]), math.sin(y[IPSI]), n, delta, k[stage])
        if stage < 3:
            w = h if stage == 2 else 0.5 * h
            for i in range(NX):
                y[i] = xs[i] + w * k[stage, i]
    b = h / 6.0
    for i in range(NX):
        xs[i] = xs[i] + b * (k[0, i] + 2.0 * k[1, i] + 2.0 * k[2, i] + k[3, i])


@borrowing_kernel
def _predict_into(p, xs, P, n, delta, dt):
    """``xs``, ``P`` <- the prediction over ``dt > 0`` (split into equal sub-steps of at
    most ``p.max_predict_dt``), heading wrapped after each, ``P`` symmetrised at the end."""
    m = 1
    if p.max_predict_dt > 0.0 and dt > p.max_predict_dt:
        m = math.ceil(dt / p.max_predict_dt)
    h = dt / m
    for _ in range(m):
        _predict_once_into(p, xs, P, n, delta, h)
        xs[IPSI] = wrap_angle(xs[IPSI])
    _symmetrise_into(P)


@kernel
def _inv_small_into(S, out):
    m = S.shape[0]
    if m == 1:
        out[0, 0] = 1.0 / S[0, 0]
    else:  # the filter's measurements have 1 or 2 components
        det = S[0, 0] * S[1, 1] - S[0, 1] * S[1, 0]
        out[0, 0] = S[1, 1] / det
        out[1, 1] = S[0, 0] / det
        out[0, 1] = -S[0, 1] / det
        out[1, 0] = -S[1, 0] / det


@kernel
def _gated_update_into(xs, P, H, R, nu, gate):
    """Joseph-form update with a Mahalanobis gate, ``H`` of 1 or 2 rows.

    ``K = P H^T S^-1`` with ``S = H P H^T + R``; when ``d2 = nu^T S^-1 nu <= gate``:
    ``x <- x + K nu``, ``P <- sym((I - K H) P (I - K H)^T + K R K^T)``. Returns ``(d2,
    accepted)``; ``xs``, ``P`` are untouched when rejected.
    """
    m = H.shape[0]
    PHt = _gps_block(NX, m)
    S = _gps_block(m, m)
    Si = _gps_block(m, m)
    _matmul_bt_into(P, H, PHt)
    _matmul_into(H, PHt, S)
    for i in range(m):
        for j in range(m):
            S[i, j] = S[i, j] + R[i, j]
    _inv_small_into(S, Si)
    d2 = 0.0
    for i in range(m):
        for j in range(m):
            d2 += nu[i] * Si[i, j] * nu[j]
    if not d2 <= gate:  # NaN innovations are rejected too
        return d2, False
    K = _gps_block(NX, m)
    KR = _gps_block(NX, m)
    _matmul_into(PHt, Si, K)
    for i in range(NX):
        for j in range(m):
            xs[i] += K[i, j] * nu[j]
    IKH = _mat()
    M = _mat()
    KRK = _mat()
    _matmul_into(K, H, IKH)
    for i in range(NX):
        for j in range(NX):
            IKH[i, j] = (1.0 if i == j else 0.0) - IKH[i, j]
    _matmul_into(IKH, P, M)
    _matmul_bt_into(M, IKH, P)
    _matmul_into(K, R, KR)
    _matmul_bt_into(KR, K, KRK)
    for i in range(NX):
        for j in range(NX):
            P[i, j] = P[i, j] + KRK[i, j]
    _symmetrise_into(P)
    return d2, True


@kernel
def _unit_update_into(xs, P, row, var, nu, gate):
    """:func:`_gated_update_into` for a unit row ``H = e_row`` and ``R = var``, written out.

    ``S = P[row, row] + var``, ``K = P[:, row] / S``; with ``a = 1 - K[row]``,
    ``M = (I - K H) P`` is ``M[i] = P[i] - K[i] P[row]`` (``M[row] = a P[row]``) and
    ``(I - K H) P (I - K H)^T + K R K^T`` is ``M[i, j] - M[i, row] K[j] + var K[i] K[j]``
    (column ``row``: ``a M[i, row] + var K[i] K[row]``): the dense code's terms, in its
    order, without its products by zero.
    """
    si = 1.0 / (P[row, row] + var)
    d2 = nu * si * nu
    if not d2 <= gate:  # NaN innovations are rejected too
        return d2, False
    K = _vec()
    for i in range(NX):
        pim = P[i, row]
        K[i] = pim * si if pim != 0.0 else 0.0
    for i in range(NX):
        xs[i] += K[i] * nu
    a = 1.0 - K[row]
    M = _mat()
    for i in range(NX):
        if i == row:
            for j in range(NX):
                M[i, j] = a * P[row, j] if a != 0.0 else 0.0
        elif K[i] != 0.0:
            ki = K[i]
            for j in range(NX):
                M[i, j] = P[i, j] - ki * P[row, j]
        else:
            for j in range(NX):
                M[i, j] = 0.0 + P[i, j]
    for i in range(NX):
        kr = K[i] * var if K[i] != 0.0 else 0.0
        mir = M[i, row]
        for j in range(NX):
            kj = K[j]
            if j == row:
                v = mir * a if a != 0.0 else 0.0
            elif kj != 0.0:
                v = M[i, j] - mir * kj
            else:
                v = 0.0 + M[i, j]
            P[i, j] = v + kr * kj
    _symmetrise_into(P)
    return d2, True


@kernel
def _gps_model_into(p, xs, H):
    """Predicted fix ``h(X)`` and its Jacobian ``H`` (2, 7), latency ``tau`` compensated."""
    tau = p.gps_latency_s
    c = math.cos(xs[IPSI])
    s = math.sin(xs[IPSI])
    u = xs[IU]
    for i in range(_NGPS):
        for j in range(NX):
            H[i, j] = 0.0
    H[0, IX] = 1.0
    H[1, IY] = 1.0
    hx = xs[IX]
    hy = xs[IY]
    if tau > 0.0:
        r = xs[IR]
        w = p.k_v * u * r  # the leeway -v_r
        hx -= tau * ((u * c + w * s) + xs[ICN])
        hy -= tau * ((u * s - w * c) + xs[ICE])
        H[0, IPSI] = -tau * (-u * s + w * c)
        H[0, IU] = -tau * (c + p.k_v * r * s)
        H[0, ICN] = -tau
        H[1, IPSI] = -tau * (u * c + w * s)
        H[1, IU] = -tau * (s - p.k_v * r * c)
        H[1, ICE] = -tau
        if p.k_v != 0.0:
            H[0, IR] = -tau * p.k_v * u * s
            H[1, IR] = tau * p.k_v * u * c
    return hx, hy


@standalone_kernel
def _gps_model(p, xs):
    """Predicted fix ``h(X)`` and its Jacobian (2, 7), latency ``tau`` compensated."""
    H = np.empty((_NGPS, NX))
    hx, hy = _gps_model_into(p, xs, H)
    return hx, hy, H


@kernel
def _gps_reset_into(p, xs, P, zx, zy):
    """Position from a fix (extrapolated forward by the latency), uncorrelated."""
    tau = p.gps_latency_s
    c = math.cos(xs[IPSI])
    s = math.sin(xs[IPSI])
    w = p.k_v * xs[IU] * xs[IR]
    xs[IX] = zx + tau * ((xs[IU] * c + w * s) + xs[ICN])
    xs[IY] = zy + tau * ((xs[IU] * s - w * c) + xs[ICE])
    var = p.sigma_gps * p.sigma_gps
    _reset_block_into(P, IX, var)
    _reset_block_into(P, IY, var)


@borrowing_kernel
def _gps_into(p, fl, xs, P, zx, zy):
    """GPS fix on ``xs``, ``P`` in place; ``fl`` the flags (:func:`_flags`). Returns
    ``(flags, accepted)``; see :func:`ekf_update_gps`."""
    initialised, age, n_rej, pos_init, psi_init, g_run, c_run = fl
    if not pos_init:
        _gps_reset_into(p, xs, P, zx, zy)
        return (psi_init, 0.0, n_rej, True, psi_init, 0, c_run), True
    H = _gps_block(_NGPS, NX)
    R = _gps_block(_NGPS, _NGPS)
    nu = _gps_block(1, _NGPS)[0]
    hx, hy = _gps_model_into(p, xs, H)
    nu[0] = zx - hx
    nu[1] = zy - hy
    R[0, 0] = p.sigma_gps * p.sigma_gps
    R[0, 1] = 0.0
    R[1, 0] = 0.0
    R[1, 1] = R[0, 0]
    _, ok = _gated_update_into(xs, P, H, R, nu, p.gate_gps)
    if ok:
        xs[IPSI] = wrap_angle(xs[IPSI])
        return (initialised, 0.0, n_rej, pos_init, psi_init, 0, c_run), True
    run = g_run + 1
    if p.max_gps_rejects > 0 and run >= p.max_gps_rejects:
        _gps_reset_into(p, xs, P, zx, zy)
        return (initialised, 0.0, n_rej + 1, pos_init, psi_init, 0, c_run), True
    return (initialised, age, n_rej + 1, pos_init, psi_init, run, c_run), False


@borrowing_kernel
def _compass_into(p, fl, xs, P, zpsi):
    """Compass reading on ``xs``, ``P`` in place; see :func:`ekf_update_compass`."""
    initialised, age, n_rej, pos_init, psi_init, g_run, c_run = fl
    var = p.sigma_compass * p.sigma_compass
    if not psi_init:
        xs[IPSI] = wrap_angle(zpsi)
        _reset_block_into(P, IPSI, var)
        return (pos_init, age, n_rej, pos_init, True, g_run, 0), True
    _, ok = _unit_update_into(xs, P, IPSI, var, heading_innovation(xs[IPSI], zpsi),
                              p.gate_compass)
    if ok:
        xs[IPSI] = wrap_angle(xs[IPSI])
        return (initialised, age, n_rej, pos_init, psi_init, g_run, 0), True
    run = c_run + 1
    if p.max_compass_rejects > 0 and run >= p.max_compass_rejects:
        xs[IPSI] = wrap_angle(zpsi)
        _reset_block_into(P, IPSI, var)
        return (initialised, age, n_rej + 1, pos_init, psi_init, g_run, 0), True
    return (initialised, age, n_rej + 1, pos_init, psi_init, g_run, run), False


@borrowing_kernel
def _gyro_into(p, fl, xs, P, zr):
    """Gyro reading on ``xs``, ``P`` in place; see :func:`ekf_update_gyro`."""
    initialised, age, n_rej, pos_init, psi_init, g_run, c_run = fl
    _, ok = _unit_update_into(xs, P, IR, p.sigma_gyro * p.sigma_gyro, zr - xs[IR],
                              p.gate_gyro)
    if ok:
        xs[IPSI] = wrap_angle(xs[IPSI])
        return fl, True
    return (initialised, age, n_rej + 1, pos_init, psi_init, g_run, c_run), False


# --------------------------------------------------------------------------- kernels


@kernel
def heading_innovation(psi_hat, zpsi):
    """Compass residual ``wrap(z - psi_hat)`` in (-pi, pi] (never the raw difference)."""
    return wrap_angle(zpsi - psi_hat)


@kernel
def _check_dt(dt):
    if dt < 0.0 or not math.isfinite(dt):
        raise ValueError("ekf_predict: dt must be finite and >= 0")


@standalone_kernel
def ekf_predict(p, st, n, delta, dt):
    """Propagate the filter over ``dt`` (s) with the actuators ``n``, ``delta`` held.

    ``dt == 0`` returns ``st`` unchanged; ``dt < 0`` raises ``ValueError``. Steps longer
    than ``p.max_predict_dt`` are split into equal sub-steps. ``gps_age_s`` grows by
    ``dt``.
    """
    _check_dt(dt)
    if dt == 0.0:
        return st
    xs = st.xhat.copy()
    P = st.P.copy()
    _predict_into(p, xs, P, n, delta, dt)
    return EkfState(xs, P, st.initialised, st.gps_age_s + dt, st.n_rejected,
                    st.pos_init, st.psi_init, st.gps_reject_run, st.compass_reject_run)


@kernel
def _array_state(xs, P, fl):
    return EkfState(xs, P, fl[0], fl[1], fl[2], fl[3], fl[4], fl[5], fl[6])


@standalone_kernel
def ekf_update_gps(p, st, zx, zy):
    """Update with a GPS fix ``(zx, zy)`` (m, NED) of age ``p.gps_latency_s``.

    The first fix initialises the position. Returns ``(state, accepted)``; a rejected
    fix (Mahalanobis gate) leaves the estimate untouched and counts in ``n_rejected``.
    After ``p.max_gps_rejects`` consecutive rejections the fix re-initialises the
    position (and counts as accepted).
    """
    xs = st.xhat.copy()
    P = st.P.copy()
    fl, ok = _gps_into(p, _flags(st), xs, P, zx, zy)
    return _array_state(xs, P, fl), ok


@standalone_kernel
def ekf_update_compass(p, st, zpsi):
    """Update with a compass heading ``zpsi`` (rad); the residual is wrapped.

    The first reading initialises the heading. Returns ``(state, accepted)``.
    """
    xs = st.xhat.copy()
    P = st.P.copy()
    fl, ok = _compass_into(p, _flags(st), xs, P, zpsi)
    return _array_state(xs, P, fl), ok


@standalone_kernel
def ekf_update_gyro(p, st, zr):
    """Update with a gyro yaw rate ``zr`` (rad/s). Returns ``(state, accepted)``."""
    xs = st.xhat.copy()
    P = st.P.copy()
    fl, ok = _gyro_into(p, _flags(st), xs, P, zr)
    return _array_state(xs, P, fl), ok


@standalone_kernel
def ekf_predict_compact(p, st, n, delta, dt):
    """:func:`ekf_predict` on a :class:`CompactEkfState` (nothing allocated)."""
    _check_dt(dt)
    if dt == 0.0:
        return st
    xs = _vec()
    P = _mat()
    _load(st, xs, P)
    _predict_into(p, xs, P, n, delta, dt)
    return _compact(xs, P, (st.initialised, st.gps_age_s + dt, st.n_rejected, st.pos_init,
                            st.psi_init, st.gps_reject_run, st.compass_reject_run))


@standalone_kernel
def ekf_update_gps_compact(p, st, zx, zy):
    """:func:`ekf_update_gps` on a :class:`CompactEkfState` (nothing allocated)."""
    xs = _vec()
    P = _mat()
    _load(st, xs, P)
    fl, ok = _gps_into(p, _flags(st), xs, P, zx, zy)
    return _compact(xs, P, fl), ok


@standalone_kernel
def ekf_update_compass_compact(p, st, zpsi):
    """:func:`ekf_update_compass` on a :class:`CompactEkfState` (nothing allocated)."""
    xs = _vec()
    P = _mat()
    _load(st, xs, P)
    fl, ok = _compass_into(p, _flags(st), xs, P, zpsi)
    return _compact(xs, P, fl), ok


@standalone_kernel
def ekf_update_gyro_compact(p, st, zr):
    """:func:`ekf_update_gyro` on a :class:`CompactEkfState` (nothing allocated)."""
    xs = _vec()
    P = _mat()
    _load(st, xs, P)
    fl, ok = _gyro_into(p, _flags(st), xs, P, zr)
    return _compact(xs, P, fl), ok


@standalone_kernel
def ekf_solution(st):
    """The estimate (of either state record) as a
    :class:`~usvgnc.guidance.types.NavSolution` (ground velocity ``vx = u cos psi + c_n``,
    ``vy = u sin psi + c_e``)."""
    return _solution(st, 0.0)


@standalone_kernel
def ekf_solution_leeway(p, st):
    """:func:`ekf_solution` with the filter's leeway ``v_r = -k_v u r`` in the ground
    velocity (``p``: the :class:`EkfParams`)."""
    return _solution(st, p.k_v)


@kernel
def _solution(st, k_v):
    """:func:`ekf_solution`, inlined; ``k_v`` the leeway gain (0: none)."""
    xs = st.xhat
    psi = xs[IPSI]
    u = xs[IU]
    c = math.cos(psi)
    s = math.sin(psi)
    w = k_v * u * xs[IR]
    vx = (u * c + w * s) + xs[ICN]
    vy = (u * s - w * c) + xs[ICE]
    return NavSolution(xs[IX], xs[IY], psi, u, xs[IR], vx, vy, xs[ICN], xs[ICE])


# --------------------------------------------------------------------------- Python side


def chi2_gate(prob: float, dof: int) -> float:
    """Chi-square quantile ``prob`` for ``dof`` = 1 or 2 degrees of freedom (closed forms:
    ``z^2`` with ``z`` the two-sided normal quantile, and ``-2 ln(1 - prob)``)."""
    if not 0.0 < prob < 1.0:
        raise ConfigError(f"navigation: gate_prob must be within (0, 1), got {prob:g}")
    if dof == 1:
        return NormalDist().inv_cdf(0.5 + 0.5 * prob) ** 2
    if dof == 2:
        return -2.0 * math.log1p(-prob)
    raise ValueError(f"navigation: chi2_gate supports 1 or 2 dof, got {dof}")


_POSITIVE = ("sigma_gps", "sigma_compass", "sigma_gyro", "gate_gps",
             "gate_compass", "gate_gyro", "p0_pos", "p0_psi", "p0_u", "p0_r", "p0_current",
             "max_predict_dt")
_NONNEG = ("q_pos", "q_psi", "q_u", "q_r", "q_current", "gps_latency_s", "k_v")


def check_ekf_params(p: EkfParams) -> EkfParams:
    """Validate ``p`` (raise :class:`~usvgnc.errors.ConfigError` naming the field) and
    return it with numba-stable types (floats, bool, ints)."""
    if not isinstance(p, EkfParams):
        raise ConfigError(f"navigation: filter parameters must be an EkfParams, got "
                          f"{type(p).__name__}")
    values = {}
    for name, value in p._asdict().items():
        if name == "model":  # validated with the plant
            values[name] = value
            continue
        if name == "yaw_model":
            values[name] = bool(value)
            continue
        if name in ("max_gps_rejects", "max_compass_rejects"):
            if int(value) != value:
                raise ConfigError(f"navigation: {name} must be an integer, got {value!r}")
            values[name] = int(value)
            continue
        try:
            v = float(value)
        except (TypeError, ValueError):
            raise ConfigError(f"navigation: {name} must be a number, got {value!r}") from None
        if math.isnan(v) or (math.isinf(v) and not name.startswith("gate_")):
            raise ConfigError(f"navigation: {name} must be finite, got {v:g}")
        values[name] = v
    for name in _POSITIVE:
        if not values[name] > 0.0:
            raise ConfigError(f"navigation: {name} must be > 0, got {values[name]:g}")
    for name in _NONNEG:
        if values[name] < 0.0:
            raise ConfigError(f"navigation: {name} must be >= 0, got {values[name]:g}")
    return EkfParams(**values)


def ekf_params_from_vehicle(
    vp,
    sensors: SensorParams = DEFAULT_SENSORS,
    *,
    yaw_model: bool = True,
    q_pos: float = 1e-3,
    q_psi: float = 1e-6,
    q_u: float = 1e-3,
    q_r: float | None = None,
    q_current: float = 1e-6,
    gate_prob: float = 0.999,
    max_gps_rejects: int = 5,
    max_compass_rejects: int = 20,
    p0_pos: float = 10.0,
    p0_psi: float = math.pi,
    p0_u: float = 0.3,
    p0_r: float = 0.1,
    p0_current: float = 0.5,
    max_predict_dt: float = 0.1,
    gps_latency_s: float | None = None,
    leeway: bool = True,
    surge_drag_scale: float = 1.0,
) -> EkfParams:
    """Filter parameters with the model of ``vp`` and the noise of ``sensors``.

    Parameters
    ----------
    vp : plant parameters
        The vehicle; the filter takes its manoeuvring model ``vp.model`` (eqs. 5-6 for
        Charlie) and neglects sway.
    sensors : SensorParams
        Measurement standard deviations and GPS latency come from here.
    yaw_model : bool
        Eq. 6 for the yaw rate (default) or a random walk.
    q_pos, q_psi, q_u, q_r, q_current : float
        Process noise spectral densities (m^2/s, rad^2/s, m^2/s^3, rad^2/s^3, m^2/s^3).
        ``q_r`` defaults to 1e-4 with eq. 6 and 1e-2 with the random walk.
    gate_prob : float, (0, 1)
        Probability content of the Mahalanobis gates (chi-square quantiles).
    max_gps_rejects, max_compass_rejects : int
        Consecutive rejections before a re-initialisation (<= 0: never).
    p0_pos, p0_psi, p0_u, p0_r, p0_current : float
        Prior standard deviations (m, rad, m/s, rad/s, m/s).
    max_predict_dt : float, s
        Longest single prediction step.
    gps_latency_s : float or None, s
        Latency the filter compensates; default ``sensors.gps_latency_s``.
    leeway : bool
        Model the vehicle's leeway (``k_v = vp.k_v``) when its sway model is on (a plant
        with a ``sway`` flag and a ``k_v`` gain); ``False``: neglect sway.
    surge_drag_scale : float, > 0
        The filter's surge model has the boat's drag coefficients times this factor
        (:func:`~usvgnc.vehicles.plant.scale_surge_drag`): an identification error of the
        open-loop surge predictor, the paper's "virtual velocity sensor" (eq. 5 integrated
        online from ``n`` and ``delta``). 1 (default): the filter's model is the boat's.
        Above 1 the predictor's steady surge is low; in steady straight motion the GPS
        moves the difference into the estimated current, which then points the wrong way
        after a turn until the filter re-converges.

    Returns
    -------
    EkfParams
    """
    s = check_sensor_params(sensors)
    if q_r is None:
        q_r = 1e-4 if yaw_model else 1e-2
    return check_ekf_params(EkfParams(
        model=scale_surge_drag(vp.model, surge_drag_scale), yaw_model=yaw_model,
        q_pos=q_pos, q_psi=q_psi, q_u=q_u, q_r=q_r, q_current=q_current,
        # a zero-noise sensor would make S singular: floor the filter's sigmas
        sigma_gps=max(s.gps_sigma_m, 1e-3), sigma_compass=max(s.compass_sigma_rad, 1e-5),
        sigma_gyro=max(s.gyro_sigma_rad_s, 1e-6),
        gps_latency_s=s.gps_latency_s if gps_latency_s is None else gps_latency_s,
        gate_gps=chi2_gate(gate_prob, 2), gate_compass=chi2_gate(gate_prob, 1),
        gate_gyro=chi2_gate(gate_prob, 1), max_gps_rejects=max_gps_rejects,
        max_compass_rejects=max_compass_rejects, p0_pos=p0_pos, p0_psi=p0_psi, p0_u=p0_u,
        p0_r=p0_r, p0_current=p0_current, max_predict_dt=max_predict_dt,
        k_v=float(vp.k_v) if leeway and getattr(vp, "sway", False) is True
        and hasattr(vp, "k_v") else 0.0,
    ))


def initial_ekf_state(p: EkfParams, x0: float, y0: float, psi0: float, u0: float,
                      r0: float = 0.0, current_n0: float = 0.0,
                      current_e0: float = 0.0) -> EkfState:
    """Prior state (before any measurement) with the diagonal covariance ``p.p0_*^2``."""
    xhat = np.array([x0, y0, wrap_angle(float(psi0)), u0, r0, current_n0, current_e0],
                    dtype=float)
    if not np.all(np.isfinite(xhat)):
        raise ConfigError("navigation: the initial state contains NaN or infinite values")
    sig = np.array([p.p0_pos, p.p0_pos, p.p0_psi, p.p0_u, p.p0_r, p.p0_current,
                    p.p0_current])
    return EkfState(xhat, np.diag(sig * sig), False, 0.0, 0, False, False, 0, 0)


def compact_ekf_state(st: EkfState) -> CompactEkfState:
    """``st`` as a :class:`CompactEkfState` (``P`` must be symmetric: its upper triangle
    is kept)."""
    xhat = np.asarray(st.xhat, dtype=float)
    P = np.asarray(st.P, dtype=float)
    if xhat.shape != (NX,) or P.shape != (NX, NX):
        raise ValueError(f"navigation: a filter state needs xhat (7,) and P (7, 7), got "
                         f"{xhat.shape} and {P.shape}")
    rows, cols = np.triu_indices(NX)
    return CompactEkfState(tuple(float(v) for v in xhat),
                           tuple(float(v) for v in P[rows, cols]), bool(st.initialised),
                           float(st.gps_age_s), int(st.n_rejected), bool(st.pos_init),
                           bool(st.psi_init), int(st.gps_reject_run),
                           int(st.compass_reject_run))


def expand_ekf_state(st: CompactEkfState) -> EkfState:
    """``st`` as an :class:`EkfState` (new arrays; ``P`` filled from its upper triangle)."""
    P = np.empty((NX, NX))
    rows, cols = np.triu_indices(NX)
    P[rows, cols] = st.p_upper
    P[cols, rows] = st.p_upper
    return EkfState(np.array(st.xhat, dtype=float), P, st.initialised, st.gps_age_s,
                    st.n_rejected, st.pos_init, st.psi_init, st.gps_reject_run,
                    st.compass_reject_run)


def state_error(xhat, x_true):
    """``xhat - x_true`` with the heading component wrapped (arrays (..., 7))."""
    e = np.asarray(xhat, dtype=float) - np.asarray(x_true, dtype=float)
    e[..., IPSI] = (e[..., IPSI] + np.pi) % (2.0 * np.pi) - np.pi
    return e


def nees(xhat, P, x_true):
    """Normalised estimation error squared ``e^T P^-1 e`` (heading wrapped).

    ``xhat`` (..., 7), ``P`` (..., 7, 7), ``x_true`` (..., 7); returns (...).
    """
    e = state_error(xhat, x_true)
    sol = np.linalg.solve(np.asarray(P, dtype=float), e[..., None])[..., 0]
    return np.einsum("...i,...i->...", e, sol)


class ExtendedKalmanFilter:
    """Object wrapper over the compiled kernels (same maths, one source of truth).

    Examples
    --------
    >>> from usvgnc.vehicles.charlie import CHARLIE_DEFAULT
    >>> f = ExtendedKalmanFilter(ekf_params_from_vehicle(CHARLIE_DEFAULT), 0.0, 0.0, 0.0, 1.0)
    >>> f.update_gps(0.5, -0.2)
    True
    >>> f.predict(1.0, 0.0, 0.1)
    """

    def __init__(self, params: EkfParams, x0: float, y0: float, psi0: float, u0: float,
                 r0: float = 0.0) -> None:
        self.params = check_ekf_params(params)
        self.state = initial_ekf_state(self.params, x0, y0, psi0, u0, r0)

    @property
    def x(self) -> np.ndarray:
        """Estimate ``[x, y, psi, u_r, r, c_n, c_e]`` (a copy)."""
        return self.state.xhat.copy()

    @property
    def P(self) -> np.ndarray:  # noqa: N802 (filterpy's name for the covariance)
        """Error covariance (a copy)."""
        return self.state.P.copy()

    @property
    def solution(self) -> NavSolution:
        """The estimate as a navigation solution."""
        return ekf_solution_leeway(self.params, self.state)

    def predict(self, n: float, delta: float, dt: float) -> None:
        """Propagate over ``dt`` (s) with propeller rate ``n`` and rudder ``delta`` (rad)."""
        if dt < 0.0:
            raise ValueError(f"navigation: dt must be >= 0, got {dt:g}")
        self.state = ekf_predict(self.params, self.state, float(n), float(delta), float(dt))

    def update_gps(self, north_m: float, east_m: float) -> bool:
        """GPS fix in the local NED plane; returns whether it passed the gate."""
        self.state, ok = ekf_update_gps(self.params, self.state, float(north_m),
                                        float(east_m))
        return bool(ok)

    def update_compass(self, psi: float) -> bool:
        """Compass heading (rad); returns whether it passed the gate."""
        self.state, ok = ekf_update_compass(self.params, self.state, float(psi))
        return bool(ok)

    def update_gyro(self, r: float) -> bool:
        """Gyro yaw rate (rad/s); returns whether it passed the gate."""
        self.state, ok = ekf_update_gyro(self.params, self.state, float(r))
        return bool(ok)
