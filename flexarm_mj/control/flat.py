"""Model-based tracking feedforward by stable inversion of the elastic-joint model (``flat``)."""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from flexarm_mj.model import dynamics
from flexarm_mj.model import arm_terms
from flexarm_mj.control.design import LQRDesign
from flexarm_mj.errors import ParameterError
from flexarm_mj.model.forms import ARM_FIELDS, arm_vector, arm_view, matvec, rows
from flexarm_mj.model.params import ArmParams
from flexarm_mj.control.base import FormLaw

__all__ = ["FlatTracking", "flat_setpoint_terms"]


def flat_setpoint_terms(q, dq, ddq, tau, dtau, delta, p):
    """The full reference and feedforward of the ``flat`` law from the link reference, as entries.

    Parameters
    ----------
    q, dq, ddq : sequences of 2 entries
        Link reference θ*, θ̇*, θ̈* [rad, rad/s, rad/s²].
    tau, dtau : sequences of 2 entries
        τs* and dτs*/dt [N m, N m/s] (:func:`flexarm_mj.model.arm_terms.link_torque_terms` and its rate).
    delta : sequence of 2 entries
        The deflection state δ [rad].
    p : ArmParams-like (floats or symbols)

    Returns
    -------
    xs : tuple of 8 entries
        x*(t, δ): θM* = θ* + δ, θ̇M* = θ̇* + δ̇ with δ̇, δ̈ from ks δ + bs δ̇ = τs*
        (:func:`flexarm_mj.model.arm_terms.deflection_rate`).
    u_ff : tuple of 2 entries
        (J θ̈M* + bv θ̇M* + τs*)/kt [A].
    ddelta : tuple of 2 entries
        δ̇ [rad/s] (the state derivative).
    """
    dd = tuple(arm_terms.deflection_rate(tau[i], delta[i], p) for i in range(2))
    ddd = tuple(arm_terms.deflection_rate(dtau[i], dd[i], p) for i in range(2))
    xs = (q[0], dq[0], q[1], dq[1], q[0] + delta[0], dq[0] + dd[0], q[1] + delta[1], dq[1] + dd[1])
    u_ff = tuple((p.J * (ddq[i] + ddd[i]) + p.bv * (dq[i] + dd[i]) + tau[i]) / p.kt for i in range(2))
    return xs, u_ff, dd


@dataclass
class FlatTracking(FormLaw):
    """Tracking feedforward from the inverse dynamics of the link reference, plus LQR on the error.

    From the link reference q*(t) and its derivatives (up to the third, given analytically by the
    case's :class:`~flexarm_mj.model.cases.Reference`), the link equation gives the transmission torque
    τs*(t) = M(q*)q̈* + c(q*, q̇*) + ka q̇* + g(q*) (:func:`flexarm_mj.model.dynamics.link_torque`).
    Because the transmission has damping, the deflection δ = θM* − q* that delivers it solves
    ks δ + bs δ̇ = τs*(t): a stable first-order system (time constant bs/ks ≈ 1.1 s) integrated as
    the controller's state z = δ (shape (2,), rad), not an algebraic map. The motor equation then
    gives the feedforward current u* = (J θ̈M* + bv θ̇M* + τs*)/kt, and the LQR acts on the error
    to the full reference::

        u = u*(t, δ) + K (x*(t, δ) − x)

    Assumes: the corrected model with exactly known parameters, no current limit, a link
    reference three times differentiable, bs > 0. δ(0) = τs*(0)/ks (the quasi-static deflection).
    """

    name: str
    K: np.ndarray
    reference: object
    params: ArmParams = field(default_factory=ArmParams)
    design: LQRDesign | None = None
    n_states: int = 2

    def __post_init__(self):
        if self.params.bs <= 0:
            raise ParameterError("the flat controller needs bs > 0 (the inversion divides by bs)")
        if not hasattr(self.reference, "angle_terms"):
            raise ParameterError("the flat controller needs a Reference (flexarm_mj.model.cases.Reference) with analytic "
                                 "derivatives (angles_at(t, k))")
        self._cache = (None, None)

    def link_torque(self, t):
        """(q*, q̇*, q̈*, τs*, dτs*/dt) at times t (...,), each (..., 2); scalar t cached."""
        if np.ndim(t) == 0 and self._cache[0] == t:
            return self._cache[1]
        tt = np.atleast_1d(np.asarray(t, float))
        q, dq, ddq, d3q = (self.reference.angles_at(tt, k)[:, :2] for k in range(4))
        p = self.params
        out = (q, dq, ddq, dynamics.link_torque(q, dq, ddq, p), dynamics.link_torque_rate(q, dq, ddq, d3q, p))
        if np.ndim(t) == 0:
            out = tuple(v[0] for v in out)
            self._cache = (t, out)
        return out

    def initial_state(self) -> np.ndarray:
        return self.link_torque(0.0)[3] / self.params.ks

    def full_reference(self, t, z):
        """x*(t) (..., 8) and the feedforward current u* (..., 2) [A] for deflection state z = δ."""
        q, dq, ddq, tau, dtau = (np.moveaxis(np.asarray(a, float), -1, 0) for a in self.link_torque(t))
        z = np.moveaxis(np.asarray(z, float), -1, 0)
        xs, u_ff, _ = flat_setpoint_terms(q, dq, ddq, tau, dtau, z, self.params)
        return np.stack(np.broadcast_arrays(*xs), axis=-1), np.stack(np.broadcast_arrays(*u_ff), axis=-1)

    def form_values(self) -> np.ndarray:
        """v = [K (16, row-major), arm parameters (ARM_FIELDS), the reference's numbers]."""
        return np.concatenate([np.asarray(self.K, float).ravel(), arm_vector(self.params),
                               np.asarray(self.reference.form_values(), float)])

    def form(self):
        key, why = self.reference.form()
        if key is None:
            return None, f"its reference: {why}"
        return ("flat", key), self.form_values()

    def terms(self, t, x, z, xr, v, xp):
        """u = u*(t, δ) + K (x*(t, δ) − x), δ̇ = (τs*(t) − ks δ)/bs (contract item 9).

        The link reference's derivatives up to the third come from the reference's own formula
        (``angle_terms``, orders 0–3) at t, so the compiled law needs no sampled input.
        """
        p = arm_view(v, 16)
        q, dq, ddq, d3q = (self.reference.angle_terms(t, k, v[16 + len(ARM_FIELDS):], xp)[:2] for k in range(4))
        tau = arm_terms.link_torque_terms(q[0], q[1], dq[0], dq[1], ddq[0], ddq[1], p, xp)
        dtau = arm_terms.link_torque_rate_terms(q[0], q[1], dq[0], dq[1], ddq[0], ddq[1], d3q[0], d3q[1], p, xp)
        xs, u_ff, dd = flat_setpoint_terms(q, dq, ddq, tau, dtau, z, p)
        u = matvec(rows(v, 0, 2, 8), [xs[j] - x[j] for j in range(8)])
        return (u_ff[0] + u[0], u_ff[1] + u[1]), dd

    def jacobians(self, t, x, z, x_ref):
        p = self.params
        a = -p.ks / p.bs                      # ∂δ̇/∂δ
        du_dz = (self.K[:, [4, 6]] + a * self.K[:, [5, 7]]
                 + (p.J * a * a + p.bv * a) / p.kt * np.eye(2))
        return -self.K.copy(), du_dz, np.zeros((2, 8)), a * np.eye(2)
