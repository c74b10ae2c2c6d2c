"""Simulated navigation sensors: GPS position, compass heading, gyro yaw rate (SPEC 2.5).

Every sensor is described by its rate, white-noise standard deviation and (compass, gyro)
a constant bias; the GPS also by a latency, random outliers and outages (time windows
without fixes). The random part is drawn once, before the run, by
:func:`draw_sensor_noise` with a :class:`numpy.random.Generator` passed in, into a
:class:`SensorNoise` record of per-step arrays. The compiled :func:`measure` then only
reads those arrays: a run is a pure function of its parameters and its seed, and the
same noise record can be replayed against several filters or guidance laws (common
random numbers).

Measurement models at step ``k`` (time ``t_k = k dt``), NED, SI::

    GPS      z_gps = p(t_k - tau) + w_gps,k + o_k       (when gps_valid[k])
    compass  z_psi = wrap(psi_c(t_k) + b_psi + w_psi,k) (when compass_valid[k])
    gyro     z_r   = r(t_k) + b_r + w_r,k               (when gyro_valid[k])

with ``p = (x, y)`` the true position, ``tau`` the GPS latency (whole steps), ``w`` white
Gaussian noise of the stated standard deviations, ``o_k`` an outlier displacement (zero
except with probability ``gps_outlier_prob`` per fix, then of length ``gps_outlier_m`` in a
uniformly random direction) and ``b`` the constant biases. ``psi_c`` is the heading
the compass senses: the true heading, or with ``compass_tau_s > 0`` its first-order
low-pass (the damping of a magnetic compass, or a fluxgate's output filter), kept by the
caller (:func:`compass_lag_step`)::

    tau_c psi_c' = wrap(psi - psi_c),
    psi_c,k = wrap(psi_c,k-1 + (1 - exp(-dt / tau_c)) wrap(psi_k - psi_c,k-1))

(exact for a heading held over each step), so in a steady turn at rate ``r`` the compass
lags the heading by ``r dt exp(-dt/tau_c) / (1 - exp(-dt/tau_c))``, about
``r (tau_c - dt/2)``.

A sensor of rate ``f`` produces a sample at step ``k`` when ``floor(f t_k)`` has advanced
since step ``k - 1`` (and always at step 0): the mean rate is exactly ``f`` for any ``dt``,
and every step when ``f >= 1/dt``. ``f = 0`` disables the sensor.

Geodetic output (:func:`gps_fix_geodetic`) and input (:func:`gps_fix_ned`) go through
:mod:`usvgnc.geo.geodesy`, so that a real receiver's fixes enter the same filter.
"""

from __future__ import annotations

import math
from collections.abc import Iterable
from typing import NamedTuple

import numpy as np

from usvgnc._jit import borrowing_kernel, kernel
from usvgnc.errors import ConfigError
from usvgnc.geo.angles import wrap_angle
from usvgnc.geo.geodesy import geodetic_to_ned, ned_to_geodetic

__all__ = [
    "DEFAULT_SENSORS",
    "Measurements",
    "SensorNoise",
    "SensorParams",
    "check_sensor_params",
    "compass_lag_step",
    "draw_sensor_noise",
    "gps_fix_geodetic",
    "gps_fix_ned",
    "inject_gps_outlier",
    "latency_steps",
    "measure",
    "sample_mask",
]


class SensorParams(NamedTuple):
    """Rates, noise, biases, latency and outliers of the simulated sensors (SI).

    Attributes
    ----------
    gps_rate_hz : float, Hz, >= 0
        GPS fix rate (0 disables the GPS).
    gps_sigma_m : float, m, >= 0
        Standard deviation of the GPS position noise, per axis (north, east).
    gps_latency_s : float, s, >= 0
        Age of a fix when it arrives; rounded to whole simulation steps.
    gps_outlier_prob : float, [0, 1]
        Probability that a fix carries an outlier.
    gps_outlier_m : float, m, >= 0
        Length of an outlier displacement (random direction).
    compass_rate_hz : float, Hz, >= 0
        Compass rate (0 disables it).
    compass_sigma_rad : float, rad, >= 0
        Standard deviation of the compass noise.
    compass_bias_rad : float, rad
        Constant compass bias (not estimated by the 7-state filter).
    gyro_rate_hz : float, Hz, >= 0
        Yaw-rate gyro rate (0 disables it).
    gyro_sigma_rad_s : float, rad/s, >= 0
        Standard deviation of the gyro noise.
    gyro_bias_rad_s : float, rad/s
        Constant gyro bias (not estimated by the 7-state filter).
    compass_tau_s : float, s, >= 0
        Time constant of the compass's first-order low-pass (0: none; the filter does not
        model it).
    """

    gps_rate_hz: float = 1.0
    gps_sigma_m: float = 1.0
    gps_latency_s: float = 0.0
    gps_outlier_prob: float = 0.0
    gps_outlier_m: float = 50.0
    compass_rate_hz: float = 10.0
    compass_sigma_rad: float = math.radians(1.0)
    compass_bias_rad: float = 0.0
    gyro_rate_hz: float = 10.0
    gyro_sigma_rad_s: float = math.radians(0.2)
    gyro_bias_rad_s: float = 0.0
    compass_tau_s: float = 0.0


DEFAULT_SENSORS = SensorParams()
"""Charlie-like sensors: 1 Hz metre-level GPS, 10 Hz compass (1 deg) and gyro (0.2 deg/s)."""


class SensorNoise(NamedTuple):
    """Per-step random part of the measurements, drawn before the run (length ``n_steps``).

    Attributes
    ----------
    gps_valid : (n,) bool
        A GPS fix arrives at this step (sampled at its rate, not inside an outage).
    gps_noise : (n, 2) float, m
        White noise (north, east), already scaled by ``gps_sigma_m``.
    gps_outlier : (n, 2) float, m
        Outlier displacement (north, east); zero except at outliers.
    compass_valid : (n,) bool
        A compass reading arrives at this step.
    compass_noise : (n,) float, rad
        White compass noise, scaled by ``compass_sigma_rad``.
    gyro_valid : (n,) bool
        A gyro reading arrives at this step.
    gyro_noise : (n,) float, rad/s
        White gyro noise, scaled by ``gyro_sigma_rad_s``.
    """

    gps_valid: np.ndarray
    gps_noise: np.ndarray
    gps_outlier: np.ndarray
    compass_valid: np.ndarray
    compass_noise: np.ndarray
    gyro_valid: np.ndarray
    gyro_noise: np.ndarray


class Measurements(NamedTuple):
    """What the sensors deliver at one step (flags say which readings are present).

    ``gps_x``, ``gps_y`` (m, NED), ``psi`` (rad, wrapped), ``r`` (rad/s); the value of an
    absent reading is 0.0 and must not be used.
    """

    gps_ok: bool
    gps_x: float
    gps_y: float
    compass_ok: bool
    psi: float
    gyro_ok: bool
    r: float


_NONNEG = (
    "gps_rate_hz", "gps_sigma_m", "gps_latency_s", "gps_outlier_m", "compass_rate_hz",
    "compass_sigma_rad", "gyro_rate_hz", "gyro_sigma_rad_s", "compass_tau_s",
)


def check_sensor_params(p: SensorParams) -> SensorParams:
    """Validate ``p``; raise :class:`~usvgnc.errors.ConfigError` naming the field.

    Returns ``p`` with every field converted to ``float``.
    """
    if not isinstance(p, SensorParams):
        raise ConfigError(f"navigation: sensor parameters must be a SensorParams, got "
                          f"{type(p).__name__}")
    values = {}
    for name, value in p._asdict().items():
        try:
            v = float(value)
        except (TypeError, ValueError):
            raise ConfigError(f"navigation: {name} must be a number, got {value!r}") from None
        if not math.isfinite(v):
            raise ConfigError(f"navigation: {name} must be finite, got {v:g}")
        values[name] = v
    for name in _NONNEG:
        if values[name] < 0.0:
            raise ConfigError(f"navigation: {name} must be >= 0, got {values[name]:g}")
    if values["gps_outlier_prob"] > 1.0 or values["gps_outlier_prob"] < 0.0:
        raise ConfigError(f"navigation: gps_outlier_prob must be within [0, 1], got "
                          f"{values['gps_outlier_prob']:g}")
    return SensorParams(**values)


def latency_steps(latency_s: float, dt: float) -> int:
    """GPS latency in whole simulation steps: ``round(latency_s / dt)``."""
    if dt <= 0.0:
        raise ConfigError(f"navigation: dt must be > 0, got {dt:g}")
    return round(latency_s / dt)


def sample_mask(rate_hz: float, n_steps: int, dt: float) -> np.ndarray:
    """Steps at which a sensor of rate ``rate_hz`` produces a sample (step 0 included).

    A sample is produced when ``floor(rate * k * dt)`` advances (a tiny tolerance absorbs
    the rounding of ``k * dt``); ``rate_hz = 0`` gives no sample at all.
    """
    if rate_hz <= 0.0:
        return np.zeros(n_steps, dtype=bool)
    ticks = np.floor(rate_hz * dt * np.arange(n_steps) + 1e-9)
    mask = np.ones(n_steps, dtype=bool)
    mask[1:] = ticks[1:] > ticks[:-1]
    return mask


def draw_sensor_noise(params: SensorParams, n_steps: int, dt: float,
                      rng: np.random.Generator,
                      gps_outages: Iterable[tuple[float, float]] = ()) -> SensorNoise:
    """Draw the random part of every measurement of a run of ``n_steps`` steps of ``dt``.

    Parameters
    ----------
    params : SensorParams
        Sensor description.
    n_steps : int, >= 0
        Number of simulation steps (step ``k`` at ``t = k dt``).
    dt : float, s, > 0
        Simulation step.
    rng : numpy.random.Generator
        Source of randomness (never a global RNG). The draws are made in a fixed order
        and size whatever the parameters (GPS noise, outlier flags, outlier directions,
        compass noise, gyro noise), so runs that differ only in, say, ``gps_sigma_m`` see
        the same underlying random numbers.
    gps_outages : iterable of (start_s, end_s)
        Windows ``start_s <= t < end_s`` (s) without GPS fixes.

    Returns
    -------
    SensorNoise
    """
    p = check_sensor_params(params)
    if int(n_steps) != n_steps or n_steps < 0:
        raise ConfigError(f"navigation: n_steps must be a non-negative integer, got {n_steps!r}")
    n_steps = int(n_steps)
    if not (dt > 0.0 and math.isfinite(dt)):
        raise ConfigError(f"navigation: dt must be > 0, got {dt!r}")
    if not isinstance(rng, np.random.Generator):
        raise ConfigError("navigation: rng must be a numpy.random.Generator")
    t = dt * np.arange(n_steps)

    gps_valid = sample_mask(p.gps_rate_hz, n_steps, dt)
    for i, window in enumerate(gps_outages):
        try:
            start, end = (float(v) for v in window)
        except (TypeError, ValueError):
            raise ConfigError(f"navigation: gps_outage[{i}] must be (start, end) in s, got "
                              f"{window!r}") from None
        if not (math.isfinite(start) and math.isfinite(end)) or start < 0.0 or end <= start:
            raise ConfigError(f"navigation: gps_outage[{i}] needs 0 <= start < end, got "
                              f"start={start:g} end={end:g}")
        gps_valid &= ~((t >= start) & (t < end))

    gps_noise = p.gps_sigma_m * rng.standard_normal((n_steps, 2))
    is_outlier = rng.random(n_steps) < p.gps_outlier_prob
    bearing = rng.uniform(0.0, 2.0 * math.pi, n_steps)
    gps_outlier = np.zeros((n_steps, 2))
    gps_outlier[is_outlier, 0] = p.gps_outlier_m * np.cos(bearing[is_outlier])
    gps_outlier[is_outlier, 1] = p.gps_outlier_m * np.sin(bearing[is_outlier])
    compass_noise = p.compass_sigma_rad * rng.standard_normal(n_steps)
    gyro_noise = p.gyro_sigma_rad_s * rng.standard_normal(n_steps)
    return SensorNoise(
        gps_valid=np.ascontiguousarray(gps_valid),
        gps_noise=np.ascontiguousarray(gps_noise),
        gps_outlier=gps_outlier,
        compass_valid=sample_mask(p.compass_rate_hz, n_steps, dt),
        compass_noise=np.ascontiguousarray(compass_noise),
        gyro_valid=sample_mask(p.gyro_rate_hz, n_steps, dt),
        gyro_noise=np.ascontiguousarray(gyro_noise),
    )


def inject_gps_outlier(noise: SensorNoise, step: int, north_m: float,
                       east_m: float) -> SensorNoise:
    """A copy of ``noise`` whose GPS fix at ``step`` is displaced by (north_m, east_m) m.

    Raises ``ValueError`` when no fix arrives at ``step`` (outside the run, between two
    samples or inside an outage): an outlier needs a fix to ride on.
    """
    n = noise.gps_valid.shape[0]
    if not 0 <= step < n:
        raise ValueError(f"navigation: step {step} is outside the run (0..{n - 1})")
    if not noise.gps_valid[step]:
        raise ValueError(f"navigation: no GPS fix at step {step} to carry an outlier")
    outlier = noise.gps_outlier.copy()
    outlier[step, 0] = float(north_m)
    outlier[step, 1] = float(east_m)
    return noise._replace(gps_outlier=outlier)


@kernel
def compass_lag_step(params, psi_c, psi, dt):
    """The heading the compass senses at this step, from ``psi_c`` at the previous one and
    the true heading ``psi`` (rad) now (module doc); ``psi`` itself when
    ``params.compass_tau_s`` is 0."""
    if params.compass_tau_s <= 0.0:
        return psi
    a = 1.0 - math.exp(-dt / params.compass_tau_s)
    return wrap_angle(psi_c + a * wrap_angle(psi - psi_c))


@borrowing_kernel
def measure(params, noise, k, psi, r, gps_x, gps_y):
    """Measurements available at step ``k`` (see the module doc for the models).

    Parameters
    ----------
    params : SensorParams
        Biases (the noise is in ``noise`` already scaled).
    noise : SensorNoise
        Per-step random part, from :func:`draw_sensor_noise`.
    k : int
        Step index; a step outside ``noise`` yields no measurement at all.
    psi, r : float, rad and rad/s
        Heading the compass senses (the true heading, or its low-pass
        :func:`compass_lag_step`) and true yaw rate at step ``k``.
    gps_x, gps_y : float, m
        True position at the instant the fix was taken, ``t_k - tau`` (the delayed copy
        kept by the caller; the true position at step ``k`` when the latency is zero).

    Returns
    -------
    Measurements
    """
    if k < 0 or k >= noise.gps_valid.shape[0]:
        return Measurements(False, 0.0, 0.0, False, 0.0, False, 0.0)
    gps_ok = bool(noise.gps_valid[k])
    zx = 0.0
    zy = 0.0
    if gps_ok:
        zx = gps_x + noise.gps_noise[k, 0] + noise.gps_outlier[k, 0]
        zy = gps_y + noise.gps_noise[k, 1] + noise.gps_outlier[k, 1]
    compass_ok = bool(noise.compass_valid[k])
    zpsi = 0.0
    if compass_ok:
        zpsi = wrap_angle(psi + params.compass_bias_rad + noise.compass_noise[k])
    gyro_ok = bool(noise.gyro_valid[k])
    zr = 0.0
    if gyro_ok:
        zr = r + params.gyro_bias_rad_s + noise.gyro_noise[k]
    return Measurements(gps_ok, zx, zy, compass_ok, zpsi, gyro_ok, zr)


def _origin(origin) -> tuple[float, float, float]:
    try:
        vals = [float(v) for v in origin]
    except (TypeError, ValueError):
        raise ValueError(f"navigation: origin must be (lat_deg, lon_deg[, alt_m]), got "
                         f"{origin!r}") from None
    if len(vals) not in (2, 3):
        raise ValueError(f"navigation: origin must be (lat_deg, lon_deg[, alt_m]), got "
                         f"{origin!r}")
    return vals[0], vals[1], vals[2] if len(vals) == 3 else 0.0


def gps_fix_geodetic(north_m, east_m, origin):
    """A fix in the local NED plane as a receiver reports it: geodetic latitude/longitude.

    Parameters
    ----------
    north_m, east_m : float or array, m
        Position in the local NED plane (e.g. ``Measurements.gps_x``, ``gps_y``).
    origin : (lat_deg, lon_deg) or (lat_deg, lon_deg, alt_m)
        Origin of the NED plane (WGS84, degrees and ellipsoidal metres).

    Returns
    -------
    lat_deg, lon_deg : float or array, deg
        WGS84, at the height of the origin.
    """
    lat0, lon0, h0 = _origin(origin)
    return ned_to_geodetic(north_m, east_m, lat0, lon0, alt=h0, origin_alt=h0)


def gps_fix_ned(lat_deg, lon_deg, origin):
    """A receiver's fix (WGS84 degrees) in the local NED plane, for the filter (m)."""
    lat0, lon0, h0 = _origin(origin)
    return geodetic_to_ned(lat_deg, lon_deg, lat0, lon0, alt=h0, origin_alt=h0)
