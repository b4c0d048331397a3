"""Energy-limited excitation source: motor 2 as a voltage-driven DC motor while link 1 is regulated (case 3)."""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from flexarm_mj.model import dynamics
from flexarm_mj.model import arm_terms
from flexarm_mj.control.design import LQRDesign
from flexarm_mj.model.forms import ARM_FIELDS, NUMPY, arm_vector, arm_view, clip
from flexarm_mj.hardware.motor import DCMotorParams
from flexarm_mj.model.params import ArmParams
from flexarm_mj.control.base import FormLaw

__all__ = ["VoltageDrive", "NativeVoltageDrive", "held_at_limit"]


def held_at_limit(i, di, i_max, xp):
    """Whether the drive holds the armature current i [A] at its limit ±i_max: at the limit with
    L di/dt pushing beyond it (di [A/s] the free rate); the drive then lowers the voltage so that
    di/dt = 0. Elementwise in ``xp`` (:mod:`flexarm_mj.model.forms`)."""
    return xp.logical_or(xp.logical_and(i >= i_max, di > 0.0), xp.logical_and(i <= -i_max, di < 0.0))


@dataclass
class VoltageDrive(FormLaw):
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

    def form_values(self) -> np.ndarray:
        """v = [K1 (4: gains on θ1, θ̇1, θM1, θ̇M1), arm parameters (ARM_FIELDS), the motor's numbers
        (:meth:`DCMotorParams.form_values`)]."""
        return np.concatenate([self.K1, arm_vector(self.params), np.asarray(self.motor.form_values(), float)])

    def form(self):
        m = self.motor
        return ("voltage", self.n_states, None if m.profile is None else len(m.profile), m.ramp > 0), \
            self.form_values()

    def terms(self, t, x, z, xr, v, xp):
        """u1 by LQR on link 1 with gravity compensation, u2 = i2 from the armature circuit, and
        L di2/dt = V(t) − R i2 − ke θ̇M2 held at 0 while the drive's limit binds (contract item 9)."""
        p, m = arm_view(v, 4), v[4 + len(ARM_FIELDS):]
        R, L, ke, i_max = m[0], m[1], m[2], m[6]
        m1, _, _, _, g1, _ = arm_terms.gravity_setpoint_terms(xr[0], 0.0, x[2], 0.0, p, xp)   # at the measured θ2
        e = (xr[0] - x[0], xr[1] - x[1], m1 - x[4], xr[1] - x[5])
        u1 = v[0] * e[0] + v[1] * e[1] + v[2] * e[2] + v[3] * e[3] + g1 / p.kt
        V = self.motor.supply_terms(t, m, xp)
        if not self.n_states:
            return (u1, clip((V - ke * x[7]) / R, -i_max, i_max, xp)), ()
        di = (V - R * z[0] - ke * x[7]) / L
        held = held_at_limit(z[0], di, i_max, xp)
        return (u1, clip(z[0], -i_max, i_max, xp)), (xp.where(held, 0.0, di),)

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
            held = held_at_limit(z, di, m.i_max, NUMPY)
        else:
            z = (v - m.ke * w) / m.R
            held = np.abs(z) > m.i_max
        v2 = np.where(held, m.R * np.clip(z, -m.i_max, m.i_max) + m.ke * w, v)
        return np.column_stack([np.full(t.size, np.nan), v2])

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

    def form(self):
        return None, ("its second output is the voltage of MuJoCo's dcmotor actuator, not a current (the "
                      "compiled loops' Newton matrix assumes currents)")

    def terms(self, t, x, z, xr, v, xp):
        """[u1 of :class:`VoltageDrive`, V(t)] (its formula; not compiled, see :meth:`form`)."""
        (u1, _), zd = super().terms(t, x, z, xr, v, xp)
        return (u1, self.motor.supply_terms(t, v[4 + len(ARM_FIELDS):], xp)), zd

    def voltages(self, t, X, Z, X_ref) -> np.ndarray:
        """Terminal voltages (N, 2) [V]: motor 1 NaN (ideal current source), motor 2 the supply V(t)
        that MuJoCo's ``dcmotor`` receives (no current limit applies to it)."""
        v = self.motor.voltages(t)
        return np.column_stack([np.full(v.size, np.nan), v])

    def jacobians(self, t, x, z, x_ref):
        du_dx = np.zeros((2, 8))
        du_dx[0] = self._du1_dx(x, x_ref)
        return du_dx, np.zeros((2, 0)), np.zeros((0, 8)), np.zeros((0, 0))
