"""The EKF as first written (dense numpy matrices, one new array per operation): the
reference the allocation-free filter of :mod:`usvgnc.navigation.ekf` is checked against.

Plain numpy, not compiled, and independent of the package's filter code: the equations
of the module doc of :mod:`usvgnc.navigation.ekf` (process model eqs. 5-6 from the
vehicle's own kernels, second-order ``Phi`` and Van Loan ``Q_d``, latency-compensated GPS,
wrapped compass residual, Joseph-form updates, Mahalanobis gates, re-initialisation after
consecutive rejections), in the dense form and order of the original implementation. The
sums of numpy's ``@`` may be ordered differently from the compiled loops: results agree to
round-off, not necessarily to the last bit.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from usvgnc.vehicles.plant import (
    surge_acceleration,
    surge_acceleration_du,
    yaw_acceleration,
    yaw_acceleration_dr,
)

NX = 7
IX, IY, IPSI, IU, IR, ICN, ICE = range(NX)


def wrap(a: float) -> float:
    """Wrap to (-pi, pi]."""
    if -math.pi < a <= math.pi:
        return a
    w = (a + math.pi) % (2.0 * math.pi)
    return math.pi if w == 0.0 else w - math.pi


def model(p, x, n, delta):
    f = np.zeros(NX)
    f[IX] = x[IU] * math.cos(x[IPSI]) + x[ICN]
    f[IY] = x[IU] * math.sin(x[IPSI]) + x[ICE]
    f[IPSI] = x[IR]
    f[IU] = surge_acceleration(p.model, x[IU], n, delta)
    if p.yaw_model:
        f[IR] = yaw_acceleration(p.model, x[IR], n, delta)
    return f


def jacobian(p, x):
    c, s, u = math.cos(x[IPSI]), math.sin(x[IPSI]), x[IU]
    A = np.zeros((NX, NX))
    A[IX, IPSI], A[IX, IU], A[IX, ICN] = -u * s, c, 1.0
    A[IY, IPSI], A[IY, IU], A[IY, ICE] = u * c, s, 1.0
    A[IPSI, IR] = 1.0
    A[IU, IU] = surge_acceleration_du(p.model, u)
    if p.yaw_model:
        A[IR, IR] = yaw_acceleration_dr(p.model, x[IR])
    return A


@dataclass
class ReferenceEkf:
    """The filter's state and its four operations; ``gate_log`` records every gated
    measurement as ``(sensor, d2, accepted)``."""

    p: object
    x: np.ndarray
    P: np.ndarray
    initialised: bool = False
    gps_age_s: float = 0.0
    n_rejected: int = 0
    pos_init: bool = False
    psi_init: bool = False
    gps_reject_run: int = 0
    compass_reject_run: int = 0
    gate_log: list = field(default_factory=list)

    @classmethod
    def prior(cls, p, x0, y0, psi0, u0, r0=0.0):
        sig = np.array([p.p0_pos, p.p0_pos, p.p0_psi, p.p0_u, p.p0_r, p.p0_current,
                        p.p0_current])
        return cls(p, np.array([x0, y0, wrap(psi0), u0, r0, 0.0, 0.0]), np.diag(sig**2))

    def predict(self, n, delta, dt):
        p = self.p
        if dt == 0.0:
            return
        m = math.ceil(dt / p.max_predict_dt) if dt > p.max_predict_dt else 1
        h = dt / m
        Qc = np.diag([p.q_pos, p.q_pos, p.q_psi, p.q_u, p.q_r, p.q_current, p.q_current])
        for _ in range(m):
            A = jacobian(p, self.x)
            Phi = np.eye(NX) + h * A + (0.5 * h * h) * (A @ A)
            AQ = A @ Qc
            Qd = Qc * h + (AQ + AQ.T) * (0.5 * h * h) + (AQ @ A.T) * (h**3 / 3.0)
            self.P = Phi @ self.P @ Phi.T + Qd
            k1 = model(p, self.x, n, delta)
            k2 = model(p, self.x + 0.5 * h * k1, n, delta)
            k3 = model(p, self.x + 0.5 * h * k2, n, delta)
            k4 = model(p, self.x + h * k3, n, delta)
            self.x = self.x + (h / 6.0) * (k1 + 2.0 * k2 + 2.0 * k3 + k4)
            self.x[IPSI] = wrap(self.x[IPSI])
        self.P = 0.5 * (self.P + self.P.T)
        self.gps_age_s += dt

    def _update(self, sensor, H, R, nu, gate):
        S = H @ self.P @ H.T + R
        d2 = float(nu @ np.linalg.solve(S, nu))
        ok = bool(d2 <= gate)
        self.gate_log.append((sensor, d2, ok))
        if not ok:
            return False
        K = self.P @ H.T @ np.linalg.inv(S)
        self.x = self.x + K @ nu
        IKH = np.eye(NX) - K @ H
        P = IKH @ self.P @ IKH.T + K @ R @ K.T
        self.P = 0.5 * (P + P.T)
        self.x[IPSI] = wrap(self.x[IPSI])
        return True

    def _reset(self, i, var):
        self.P[i, :] = 0.0
        self.P[:, i] = 0.0
        self.P[i, i] = var

    def _gps_reset(self, zx, zy):
        tau, x = self.p.gps_latency_s, self.x
        x[IX] = zx + tau * (x[IU] * math.cos(x[IPSI]) + x[ICN])
        x[IY] = zy + tau * (x[IU] * math.sin(x[IPSI]) + x[ICE])
        self._reset(IX, self.p.sigma_gps**2)
        self._reset(IY, self.p.sigma_gps**2)

    def update_gps(self, zx, zy):
        p, x = self.p, self.x
        if not self.pos_init:
            self._gps_reset(zx, zy)
            self.initialised, self.pos_init = self.psi_init, True
            self.gps_age_s, self.gps_reject_run = 0.0, 0
            return True
        tau, c, s, u = p.gps_latency_s, math.cos(x[IPSI]), math.sin(x[IPSI]), x[IU]
        H = np.zeros((2, NX))
        H[0, IX] = H[1, IY] = 1.0
        H[0, IPSI], H[0, IU], H[0, ICN] = tau * u * s, -tau * c, -tau
        H[1, IPSI], H[1, IU], H[1, ICE] = -tau * u * c, -tau * s, -tau
        hx = x[IX] - tau * (u * c + x[ICN])
        hy = x[IY] - tau * (u * s + x[ICE])
        if self._update("gps", H, np.eye(2) * p.sigma_gps**2, np.array([zx - hx, zy - hy]),
                        p.gate_gps):
            self.gps_age_s, self.gps_reject_run = 0.0, 0
            return True
        self.n_rejected += 1
        self.gps_reject_run += 1
        if 0 < p.max_gps_rejects <= self.gps_reject_run:
            self._gps_reset(zx, zy)
            self.gps_age_s, self.gps_reject_run = 0.0, 0
            return True
        return False

    def update_compass(self, zpsi):
        p = self.p
        if not self.psi_init:
            self.x[IPSI] = wrap(zpsi)
            self._reset(IPSI, p.sigma_compass**2)
            self.initialised, self.psi_init, self.compass_reject_run = self.pos_init, True, 0
            return True
        H = np.zeros((1, NX))
        H[0, IPSI] = 1.0
        nu = np.array([wrap(zpsi - self.x[IPSI])])
        if self._update("compass", H, np.eye(1) * p.sigma_compass**2, nu, p.gate_compass):
            self.compass_reject_run = 0
            return True
        self.n_rejected += 1
        self.compass_reject_run += 1
        if 0 < p.max_compass_rejects <= self.compass_reject_run:
            self.x[IPSI] = wrap(zpsi)
            self._reset(IPSI, p.sigma_compass**2)
            self.compass_reject_run = 0
            return True
        return False

    def update_gyro(self, zr):
        H = np.zeros((1, NX))
        H[0, IR] = 1.0
        if self._update("gyro", H, np.eye(1) * self.p.sigma_gyro**2,
                        np.array([zr - self.x[IR]]), self.p.gate_gyro):
            return True
        self.n_rejected += 1
        return False
