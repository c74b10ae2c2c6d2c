"""Environmental disturbance: wind yaw moment and surge drag, steady plus Gauss-Markov
gusts (issue 13; ``[environment]`` of a scenario).

The wind acts on the hull as a surge force and a yaw moment, given here per unit of
inertia, i.e. as the accelerations they add to eqs. 5-6 (or to any plant's surge and yaw
rows, :func:`~usvgnc.vehicles.plant.plant_disturb`)::

    u' += a_u(t),   a_u = a_u_mean + g_u(t)      (m/s^2; negative: drag of a headwind)
    r' += a_r(t),   a_r = a_r_mean + g_r(t)      (rad/s^2; positive: turns to starboard)

Each gust ``g`` is a first-order Gauss-Markov process of standard deviation ``sigma`` and
correlation time ``tau`` (autocorrelation ``sigma^2 exp(-|dt| / tau)``), discretised
exactly over a step ``h``::

    g_{k+1} = a g_k + sigma sqrt(1 - a^2) w_k,   a = exp(-h / tau),  w_k ~ N(0, 1)

and started in its stationary distribution. The slowly varying sea current (``[current]
sigma_m_s``, ``tau_s``) is the same process per component, ``c_n = c_n_mean + g_n(t)``,
``c_e = c_e_mean + g_e(t)`` (m/s), stepped after the gusts with the same generator
(:func:`current_step`); the plant and the truth of the run see it, the filter estimates
it as its current states. The white noise comes from a generator
carried in the simulation state (Park-Miller MINSTD, ``x <- 48271 x mod (2^31 - 1)``,
exact in float64, so the state travels through the batch's float rows unchanged; Box-
Muller for the normal pairs): a run is the same bit for bit in the single and the batched
simulator, seeded by ``[simulation] seed``. The accelerations are applied after each
integration step (``u += a_u h``, ``r += a_r h``, first order in ``h``).
"""

from __future__ import annotations

import math
from typing import NamedTuple

import numpy as np

from usvgnc._jit import kernel

__all__ = ["NO_DISTURBANCE", "DisturbanceParams", "current_step", "gust_step",
           "initial_current", "initial_gusts", "minstd_next"]

_MINSTD_M = 2147483647.0
_MINSTD_A = 48271.0


class DisturbanceParams(NamedTuple):
    """Wind and gusts (SI).

    Attributes
    ----------
    on : bool
        Apply them (False: the loop skips this stage).
    surge_mean : float, m/s^2
        Steady surge acceleration of the wind (negative: drag).
    yaw_mean : float, rad/s^2
        Steady yaw acceleration of the wind moment.
    surge_sigma : float, m/s^2, >= 0
        Standard deviation of the surge gust.
    yaw_sigma : float, rad/s^2, >= 0
        Standard deviation of the yaw gust.
    tau : float, s, > 0
        Correlation time of the gusts.
    current_sigma : float, m/s, >= 0
        Standard deviation of each component of the varying current (0: constant current,
        this stage skipped).
    current_tau : float, s, > 0
        Its correlation time.
    """

    on: bool
    surge_mean: float
    yaw_mean: float
    surge_sigma: float
    yaw_sigma: float
    tau: float
    current_sigma: float = 0.0
    current_tau: float = 300.0


NO_DISTURBANCE = DisturbanceParams(False, 0.0, 0.0, 0.0, 0.0, 10.0)


@kernel
def minstd_next(x):
    """Next state of the MINSTD generator and its uniform in (0, 1)."""
    p = _MINSTD_A * x  # an integer below 2^47: exact in float64, as every step below
    x = p - _MINSTD_M * math.floor(p / _MINSTD_M)
    if x < 0.0:
        x += _MINSTD_M
    elif x >= _MINSTD_M:
        x -= _MINSTD_M
    return x, x / _MINSTD_M


@kernel
def _normal_pair(rng):
    """Two independent N(0, 1) draws (Box-Muller) and the new generator state."""
    rng, u1 = minstd_next(rng)
    rng, u2 = minstd_next(rng)
    rad = math.sqrt(-2.0 * math.log(u1))
    return rad * math.cos(2.0 * math.pi * u2), rad * math.sin(2.0 * math.pi * u2), rng


@kernel
def gust_step(dp, g_u, g_r, rng, dt):
    """Gusts after ``dt`` (s) and the new generator state: ``(g_u, g_r, rng)``."""
    w1, w2, rng = _normal_pair(rng)
    a = math.exp(-dt / dp.tau)
    b = math.sqrt(max(0.0, 1.0 - a * a))
    return a * g_u + dp.surge_sigma * b * w1, a * g_r + dp.yaw_sigma * b * w2, rng


@kernel
def current_step(dp, g_n, g_e, rng, dt):
    """The varying part of the current after ``dt`` (s), ``g_{k+1} = a g_k + sigma
    sqrt(1 - a^2) w_k`` per component (``a = exp(-dt / current_tau)``), and the new
    generator state: ``(g_n, g_e, rng)``."""
    w1, w2, rng = _normal_pair(rng)
    a = math.exp(-dt / dp.current_tau)
    b = dp.current_sigma * math.sqrt(max(0.0, 1.0 - a * a))
    return a * g_n + b * w1, a * g_e + b * w2, rng


def initial_current(dp: DisturbanceParams, seed: int) -> tuple[float, float]:
    """The varying part of the current at t = 0, drawn from its stationary distribution
    (a stream of ``seed`` of its own: the gusts do not change when it is switched on)."""
    rng = np.random.default_rng(np.random.SeedSequence([int(seed), 17]))
    w = rng.standard_normal(2)
    return float(dp.current_sigma * w[0]), float(dp.current_sigma * w[1])


def initial_gusts(dp: DisturbanceParams, seed: int) -> tuple[float, float, float]:
    """``(g_u, g_r, rng)`` at t = 0: the gusts drawn from their stationary distribution,
    the generator seeded from ``seed`` (in [1, 2^31 - 2])."""
    rng = np.random.default_rng(np.random.SeedSequence([int(seed), 13]))
    w = rng.standard_normal(2)
    state = float(rng.integers(1, 2**31 - 1))
    return float(dp.surge_sigma * w[0]), float(dp.yaw_sigma * w[1]), state
