"""L1 nonlinear guidance (Park, Deyst & How 2004) in the form of ArduPilot's AP_L1_Control.

Park et al. (AIAA GNC 2004, eq. 1) command the lateral acceleration

    a = 2 V^2 / L1 sin(eta)

with ``eta`` the angle from the ground velocity to the line L1 from the vehicle to a
reference point on the path at distance L1 (clockwise positive, as our yaw rate).
ArduPilot (``AP_L1_Control::update_waypoint``) sets L1 from a period ``T`` and a
damping ratio ``zeta`` and raises the gain to suit them:

    L1  = zeta T U / pi
    a   = K_L1 U^2 / L1 sin(eta),   K_L1 = 4 zeta^2,   |eta| clamped to pi/2

(``K_L1 = 2``, Park's gain, for ``zeta = 1/sqrt(2)``). Linearised on a straight line,
``y1'' + 2 zeta w y1' + w^2 y1 = 0`` with ``w = 2 pi / T``: ``T`` is the natural period and
``zeta`` the damping ratio of the cross-track response, whatever the speed. The yaw-rate
reference is the rate of turn of that acceleration,

    r* = a / U = K_L1 U sin(eta) / L1 = 4 pi zeta sin(eta) / T,

with ``U`` floored at ``U_COURSE_MIN`` (ArduPilot floors it at 0.1 m/s and turns to the
heading, as :func:`~usvgnc.guidance.frenet.course_over_ground` does), so it stays finite at
rest.

The reference point. P tracks the vehicle's projection
(:func:`~usvgnc.guidance.frenet.tracking_rate`); the reference point is the path point a
distance ``d = max(sqrt(L1^2 - y1^2), |y1|)`` ahead of P along the path. On a line this is
ArduPilot's construction exactly: the point at distance L1 while ``|y1| < L1 / sqrt(2)``,
and beyond, its 45 deg capture angle (``|sin(Nu1)| <= 0.7071``). On a curve it is the
point ``d`` along the path, which differs from the point at distance L1 by ``O(c_c^2 L1^3)``
and keeps Park's anticipation of the turn: on a circle of radius ``R`` the chord to it makes
the angle ``L1 / (2R)`` with the tangent, so ``a = (K_L1 / 2) U^2 / R``.

ArduPilot's ``_prevent_indecision`` is kept (the law's state holds the last ``eta``): when
the vehicle points away from the reference point (``|eta| > 0.9 pi``) and ``eta`` changes
sign between steps, the previous turn direction is held. Its cross-track integrator
(``NAVL1_XTRACK_I``) and its special cases behind the first and past the last waypoint are
not included (the path-end logic is the mission's).

Defaults: ``period_s = 17`` and ``damping = 0.75`` are AP_L1_Control's (plane) defaults.
ArduPilot's Rover overrides the period to 8 s (``NAVL1_PERIOD``, Rover ``config.h``) for a
default cruise speed of 2 m/s (``CRUISE_SPEED``), i.e. ``L1 = 3.8 m``; keeping that L1
length at the paper's 1 m/s would need ``T = 16 s``, and the 17 s default gives
``L1 = 4.1 m`` and a natural frequency of 0.37 rad/s, near the 0.25 rad/s of the paper's
law with its gains (``k1 = 0.2``, ``psi_a k_phi = 0.31 rad/m``). The Rover's 8 s would ask
for 0.79 rad/s, which Charlie's yaw loop cannot follow.
"""

import math
from typing import NamedTuple

from pydantic import BaseModel, Field

from usvgnc._jit import kernel
from usvgnc._validation import STRICT
from usvgnc.geo.angles import wrap_angle
from usvgnc.guidance.frenet import (
    U_COURSE_MIN,
    ahead,
    course_over_ground,
    frenet_errors,
    tracking_rate,
)
from usvgnc.guidance.law import LawSpec, register_law
from usvgnc.guidance.pure_pursuit import bearing_to
from usvgnc.paths.core import path_point

__all__ = ["L1", "L1Params", "L1Section", "L1State", "l1_initial_state", "l1_step",
           "reference_distance"]

_INDECISION = 0.9 * math.pi
"""|eta| (rad) above which a change of sign keeps the previous turn (AP_L1_Control)."""

_CAPTURE_SIN = math.sqrt(0.5)
"""ArduPilot's limit on sin(Nu1): a 45 deg capture angle."""


class L1Params(NamedTuple):
    """Parameters of the L1 law (module docstring).

    Attributes
    ----------
    period : float, s, > 0
        Natural period ``T`` of the cross-track response (``NAVL1_PERIOD``).
    damping : float, dimensionless, > 0
        Damping ratio ``zeta`` (``NAVL1_DAMPING``); sets ``K_L1 = 4 zeta^2``.
    k_s : float, 1/s, >= 0
        Rate at which P closes its along-track error (tracks the projection).
    """

    period: float
    damping: float
    k_s: float


class L1State(NamedTuple):
    """Last ``eta`` (rad, for the indecision guard) and the reference point's cached path
    segment (a lookup hint only)."""

    last_eta: float
    ref_hint: int


@kernel
def reference_distance(l1, y1):
    """Along-path distance (m) from P to the L1 reference point: ``sqrt(L1^2 - y1^2)``,
    not below ``|y1|`` (the 45 deg capture of ArduPilot)."""
    return max(math.sqrt(max(l1 * l1 - y1 * y1, 0.0)), abs(y1))


@kernel
def _hold_turn(eta, last_eta):
    """ArduPilot's indecision guard: keep the previous turn when pointing away."""
    if abs(eta) > _INDECISION and abs(last_eta) > _INDECISION and eta * last_eta < 0.0:
        return last_eta
    return eta


@kernel
def l1_step(params, state, nav, path, sigma, direction, hint, dt):
    """The law contract's step (:mod:`usvgnc.guidance.law`) of L1 guidance."""
    e = frenet_errors(nav, path, sigma, direction, hint)
    U = max(e.U, U_COURSE_MIN)
    l1 = params.damping * params.period * U / math.pi
    d = reference_distance(l1, e.y1)
    xr, yr, psi_r, _c, _g, ref_hint = path_point(path, ahead(path, sigma, d), direction,
                                                 state.ref_hint)
    bearing = bearing_to(nav.x, nav.y, xr, yr, psi_r)
    eta = _hold_turn(wrap_angle(bearing - course_over_ground(nav)), state.last_eta)
    k_l1 = 4.0 * params.damping * params.damping
    r_ref = k_l1 * U / l1 * math.sin(min(max(eta, -0.5 * math.pi), 0.5 * math.pi))
    s_dot = tracking_rate(e, params.k_s)
    phi = wrap_angle(bearing - e.psi_f)
    return (L1State(eta, ref_hint), r_ref, s_dot, e.s1, e.y1, e.beta, phi, e.c_c, e.psi_f,
            e.x_p, e.y_p, e.hint)


@kernel
def l1_initial_state(params):
    """No previous turn decision, no cached segment."""
    return L1State(0.0, 0)


class L1Section(BaseModel):
    """Scenario keys of ``[guidance.l1]`` (defaults: module docstring)."""

    model_config = STRICT

    period_s: float = Field(17.0, ge=1, le=60, description="s, natural period of the "
                                                           "cross-track response "
                                                           "(NAVL1_PERIOD, range 1-60)")
    damping: float = Field(0.75, ge=0.6, le=1.0, description="damping ratio, K_L1 = 4 "
                                                             "damping^2 (NAVL1_DAMPING, "
                                                             "range 0.6-1.0)")
    k_s: float = Field(1.0, ge=0, le=100, description="1/s, rate at which the path point "
                                                      "tracks the projection, 0 to 100 "
                                                      "(k_s / guidance.rate_hz <= 1)")

    def to_params(self) -> L1Params:
        """The SI parameter record."""
        return L1Params(self.period_s, self.damping, self.k_s)


L1 = register_law(LawSpec(
    name="l1",
    params_type=L1Params,
    step=l1_step,
    initial_state=l1_initial_state,
    section=L1Section,
    summary="lateral acceleration 4 zeta^2 U^2 sin(eta) / L1 towards a path point L1 = "
            "zeta T U / pi ahead (ArduPilot's form); yaw-rate output a / U; current neglected",
    reference="Park, Deyst & How (AIAA GNC 2004) eq. 1; ArduPilot AP_L1_Control "
              "(NAVL1_PERIOD 17 s, NAVL1_DAMPING 0.75)",
))
