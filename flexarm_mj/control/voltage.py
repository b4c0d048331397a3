"""Energy-limited excitation source: motor 2 as a voltage-driven DC motor while link 1 is regulated (case 3)."""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from .. import dynamics
from ..design import LQRDesign
from ..hardware.motor import DCMotorParams
from ..params import ArmParams
from .base import LawBase

__all__ = ["VoltageDrive", "NativeVoltageDrive"]


@dataclass
class VoltageDrive(LawBase):
    """Link 1 regulated by LQR with gravity compensation; motor 2 driven by a voltage (not a current).

    u1 = K1 (x̃gc − x)[θ1, θ̇1, θM1, θ̇M1] + g1/kt, with θ̃M1 shifted by g1(θ̃1, θ2)/ks at the *measured*
    θ2 (link 2 has no reference here); u2 = i2 from the armature circuit: i2 = (V − ke θ̇M2)/R when
    L = 0, else the state z = i2 with L di2/dt = V − R i2 − ke θ̇M2. The rotation speed of link 2 is
    then whatever the motor and the arm settle to: the source is non-ideal.
    """

    name: str
    K: np.ndarray
    motor: DCMotorParams
    params: ArmParams = field(default_factory=ArmParams)
    design: LQRDesign | None = None

    def __post_init__(self):
        self.K1 = np.asarray(self.K, float)[0, [0, 1, 4, 5]]
        self.n_states = 1 if self.motor.L > 0 else 0

    def _u1(self, x, x_ref):
        p = self.params
        g = dynamics.gravity(x_ref[0], x[2], p)
        xs = np.array([x_ref[0], x_ref[1], x_ref[0] + g[0] / p.ks, x_ref[1]])
        return self.K1 @ (xs - x[[0, 1, 4, 5]]) + g[0] / p.kt

    def _du1_dx(self, x, x_ref):
        p = self.params
        G = dynamics.gravity_jacobian(x_ref[0], x[2], p)
        d = np.zeros(8)
        d[[0, 1, 4, 5]] = -self.K1
        d[2] = self.K1[2] * G[0, 1] / p.ks + G[0, 1] / p.kt
        return d

    def _i2_free(self, t, x):
        m = self.motor
        return (m.voltage(t) - m.ke * x[7]) / m.R

    def current(self, t, x, z, x_ref):
        m = self.motor
        i2 = z[0] if self.n_states else self._i2_free(t, x)
        i2 = min(max(i2, -m.i_max), m.i_max)
        return np.array([self._u1(x, x_ref), i2])

    def currents(self, t, X, Z, X_ref) -> np.ndarray:
        """:meth:`current` for N samples at once (vectorised), shape (N, 2) [A]."""
        p, m = self.params, self.motor
        t = np.atleast_1d(np.asarray(t, float))
        X = np.asarray(X, float).reshape(t.size, 8)
        X_ref = np.asarray(X_ref, float).reshape(t.size, 8)
        g = dynamics.gravity(X_ref[:, 0], X[:, 2], p)
        xs = np.column_stack([X_ref[:, 0], X_ref[:, 1], X_ref[:, 0] + g[:, 0] / p.ks, X_ref[:, 1]])
        u1 = (xs - X[:, [0, 1, 4, 5]]) @ self.K1 + g[:, 0] / p.kt
        if self.n_states:
            i2 = np.asarray(Z, float).reshape(t.size, -1)[:, 0]
        else:
            i2 = (m.voltages(t) - m.ke * X[:, 7]) / m.R
        return np.column_stack([u1, np.clip(i2, -m.i_max, m.i_max)])

    def voltages(self, t, X, Z, X_ref) -> np.ndarray:
        """Motor terminal voltages for N samples (contract item 8), shape (N, 2) [V].

        Parameters
        ----------
        t : ndarray, shape (N,)
            Times [s].
        X : ndarray, shape (N, 8)
            States [rad, rad/s].
        Z : ndarray, shape (N, nz)
            Internal states (the armature current i2 [A] when L > 0).
        X_ref : ndarray, shape (N, 8)
            Reference (unused: the voltage does not depend on it).

        Returns
        -------
        ndarray, shape (N, 2)
            Column 0 (motor 1): NaN — motor 1 is an ideal current source here, its armature circuit
            is not modelled. Column 1 (motor 2): the supply V(t) (ramp or profile, clipped to
            ±V_max) while the drive's current limit does not bind; while it binds (|i2| = i_max),
            the voltage R i2 + ke θ̇M2 that holds i2 at the limit (L di2/dt = 0 there). Either way
            V2 = R i2 + ke θ̇M2 + L di2/dt with the current the law applies. During a violent
            start-up that limited voltage can exceed ±V_max: the law limits the current, not the
            voltage, while the limit binds.
        """
        m = self.motor
        t = np.atleast_1d(np.asarray(t, float))
        w = np.asarray(X, float).reshape(t.size, 8)[:, 7]
        v = m.voltages(t)
        if self.n_states:
            z = np.asarray(Z, float).reshape(t.size, -1)[:, 0]
            di = v - m.R * z - m.ke * w
            held = ((z >= m.i_max) & (di > 0)) | ((z <= -m.i_max) & (di < 0))
        else:
            z = (v - m.ke * w) / m.R
            held = np.abs(z) > m.i_max
        v2 = np.where(held, m.R * np.clip(z, -m.i_max, m.i_max) + m.ke * w, v)
        return np.column_stack([np.full(t.size, np.nan), v2])

    def state_derivative(self, t, x, z, x_ref):
        if not self.n_states:
            return np.zeros(0)
        m = self.motor
        di = (m.voltage(t) - m.R * z[0] - m.ke * x[7]) / m.L
        if (z[0] >= m.i_max and di > 0) or (z[0] <= -m.i_max and di < 0):
            di = 0.0  # the drive's current limit: it lowers the voltage to hold i at ±i_max
        return np.array([di])

    def jacobians(self, t, x, z, x_ref):
        m = self.motor
        du_dx = np.zeros((2, 8))
        du_dx[0] = self._du1_dx(x, x_ref)
        nz = self.n_states
        du_dz = np.zeros((2, nz))
        dzd_dx = np.zeros((nz, 8))
        dzd_dz = np.zeros((nz, nz))
        if nz:
            du_dz[1, 0] = 1.0 if abs(z[0]) < m.i_max else 0.0
            dzd_dx[0, 7] = -m.ke / m.L
            dzd_dz[0, 0] = -m.R / m.L
        elif abs(self._i2_free(t, x)) < m.i_max:
            du_dx[1, 7] = -m.ke / m.R
        return du_dx, du_dz, dzd_dx, dzd_dz


@dataclass
class NativeVoltageDrive(VoltageDrive):
    """:class:`VoltageDrive` for a MuJoCo model whose motor 2 is MuJoCo's own ``dcmotor`` actuator.

    Its second output is the voltage V(t) [V] (MuJoCo computes τ = kt/R (V − ke θ̇M2)), not a current.
    Used only to cross-check the co-simulated armature circuit
    (:func:`flexarm_mj.analysis.validation.native_dcmotor_check`).
    """

    def current(self, t, x, z, x_ref):
        return np.array([self._u1(x, x_ref), self.motor.voltage(t)])

    def currents(self, t, X, Z, X_ref) -> np.ndarray:
        t = np.atleast_1d(np.asarray(t, float))
        Z = np.zeros((t.size, 0)) if Z is None else Z
        return LawBase.currents(self, t, X, Z, X_ref)

    def voltages(self, t, X, Z, X_ref) -> np.ndarray:
        """Terminal voltages (N, 2) [V]: motor 1 NaN (ideal current source), motor 2 the supply V(t)
        that MuJoCo's ``dcmotor`` receives (no current limit applies to it)."""
        v = self.motor.voltages(t)
        return np.column_stack([np.full(v.size, np.nan), v])

    def jacobians(self, t, x, z, x_ref):
        du_dx = np.zeros((2, 8))
        du_dx[0] = self._du1_dx(x, x_ref)
        return du_dx, np.zeros((2, 0)), np.zeros((0, 8)), np.zeros((0, 0))
