"""Model-based tracking feedforward by stable inversion of the elastic-joint model (``flat``)."""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from .. import dynamics
from ..design import LQRDesign
from ..errors import ParameterError
from ..params import ArmParams

__all__ = ["FlatTracking"]


@dataclass
class FlatTracking:
    """Tracking feedforward from the inverse dynamics of the link reference, plus LQR on the error.

    From the link reference q*(t) and its derivatives (up to the third, given analytically by the
    case's :class:`~flexarm_mj.cases.Reference`), the link equation gives the transmission torque
    τs*(t) = M(q*)q̈* + c(q*, q̇*) + ka q̇* + g(q*) (:func:`flexarm_mj.dynamics.link_torque`).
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
        if not hasattr(self.reference, "angles_at"):
            raise ParameterError("the flat controller needs a Reference with analytic derivatives (angles_at(t, k))")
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
        p = self.params
        q, dq, ddq, tau, dtau = self.link_torque(t)
        z = np.asarray(z, float)
        dd = (tau - p.ks * z) / p.bs
        ddd = (dtau - p.ks * dd) / p.bs
        xs = np.empty(np.shape(tau)[:-1] + (8,))
        xs[..., [0, 2]] = q
        xs[..., [1, 3]] = dq
        xs[..., [4, 6]] = q + z
        xs[..., [5, 7]] = dq + dd
        u_ff = (p.J * (ddq + ddd) + p.bv * (dq + dd) + tau) / p.kt
        return xs, u_ff

    def current(self, t, x, z, x_ref):
        xs, u_ff = self.full_reference(t, z)
        return u_ff + self.K @ (xs - x)

    def currents(self, t, X, Z, X_ref):
        """Vectorised :meth:`current`: t (N,), X (N, 8), Z (N, 2) → (N, 2) [A]."""
        xs, u_ff = self.full_reference(np.atleast_1d(np.asarray(t, float)), Z)
        return u_ff + (xs - np.asarray(X, float)) @ self.K.T

    def state_derivative(self, t, x, z, x_ref):
        return (self.link_torque(t)[3] - self.params.ks * z) / self.params.bs

    def jacobians(self, t, x, z, x_ref):
        p = self.params
        a = -p.ks / p.bs                      # ∂δ̇/∂δ
        du_dz = (self.K[:, [4, 6]] + a * self.K[:, [5, 7]]
                 + (p.J * a * a + p.bv * a) / p.kt * np.eye(2))
        return -self.K.copy(), du_dz, np.zeros((2, 8)), a * np.eye(2)
