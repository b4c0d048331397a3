"""Elastic-joint PD with gravity compensation (``gc``; De Luca, Siciliano & Zollo, 2005)."""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from .. import dynamics
from ..design import LQRDesign
from ..params import ArmParams
from .base import LawBase

__all__ = ["GravityCompensation", "shifted_reference"]


def shifted_reference(x_ref, params: ArmParams):
    """x̃ with the motor set-points shifted by the static deflection g(q̃)/ks, shape (..., 8).

    θ̃M = q̃ + g(q̃)/ks and θ̃̇M = q̃̇ + (∂g/∂q q̃̇)/ks; also returns g(q̃) (..., 2) [N m].
    """
    p = params
    xr = np.asarray(x_ref, float)
    g = dynamics.gravity(xr[..., 0], xr[..., 2], p)
    gdot = np.einsum("...ij,...j->...i", dynamics.gravity_jacobian(xr[..., 0], xr[..., 2], p), xr[..., [1, 3]])
    xs = xr.copy()
    xs[..., [4, 6]] = xr[..., [0, 2]] + g / p.ks
    xs[..., [5, 7]] = xr[..., [1, 3]] + gdot / p.ks
    return xs, g


@dataclass
class GravityCompensation(LawBase):
    """The motor set-point shifted by the deflection that gravity at the reference needs, plus the
    holding current g(q*)/kt::

        u = K (x̃_gc − x) + g(q*)/kt,   e = x̃ − x  as everywhere

    At a constant reference x̃_gc is an exact equilibrium of the corrected model: no steady error.
    Stateless; u depends on x only through −K.
    """

    name: str
    K: np.ndarray
    params: ArmParams = field(default_factory=ArmParams)
    design: LQRDesign | None = None
    n_states: int = 0

    def shifted_reference(self, x_ref: np.ndarray) -> np.ndarray:
        """x̃ with the motor set-points shifted by the static deflection, shape (..., 8)."""
        return shifted_reference(x_ref, self.params)[0]

    def _u(self, X, X_ref):
        xs, g = shifted_reference(X_ref, self.params)
        return (xs - np.asarray(X, float)) @ self.K.T + g / self.params.kt

    def current(self, t, x, z, x_ref):
        return self._u(x, x_ref)

    def currents(self, t, X, Z, X_ref):
        return self._u(X, X_ref)

    def jacobians(self, t, x, z, x_ref):
        return -self.K.copy(), np.zeros((2, 0)), np.zeros((0, 8)), np.zeros((0, 0))
