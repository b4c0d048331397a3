"""Elastic-joint PD with gravity compensation (``gc``; De Luca, Siciliano & Zollo, 2005)."""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from flexarm_mj.model import dynamics
from flexarm_mj.model import arm_terms
from flexarm_mj.control.design import LQRDesign
from flexarm_mj.model.forms import arm_vector, arm_view, matvec, rows
from flexarm_mj.model.params import ArmParams
from flexarm_mj.control.base import FormLaw

__all__ = ["GravityCompensation", "shifted_reference"]


def shifted_reference(x_ref, params: ArmParams):
    """x̃ with the motor set-points shifted by the static deflection g(q̃)/ks, shape (..., 8).

    θ̃M = q̃ + g(q̃)/ks and θ̃̇M = q̃̇ + (∂g/∂q q̃̇)/ks
    (:func:`flexarm_mj.model.arm_terms.gravity_setpoint_terms`); also returns g(q̃) (..., 2) [N m].
    """
    xr = np.asarray(x_ref, float)
    m1, dm1, m2, dm2, g1, g2 = np.broadcast_arrays(
        *arm_terms.gravity_setpoint_terms(xr[..., 0], xr[..., 1], xr[..., 2], xr[..., 3], params))
    xs = xr.copy()
    xs[..., 4], xs[..., 5], xs[..., 6], xs[..., 7] = m1, dm1, m2, dm2
    return xs, np.stack([g1, g2], axis=-1)


@dataclass
class GravityCompensation(FormLaw):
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

    def form_values(self) -> np.ndarray:
        """v = [K (16, row-major), arm parameters (ARM_FIELDS)]."""
        return np.concatenate([np.asarray(self.K, float).ravel(), arm_vector(self.params)])

    def form(self):
        return ("gc",), self.form_values()

    def terms(self, t, x, z, xr, v, xp):
        """u = K (x̃_gc − x) + g(q̃)/kt (contract item 9)."""
        p = arm_view(v, 16)
        m1, dm1, m2, dm2, g1, g2 = arm_terms.gravity_setpoint_terms(xr[0], xr[1], xr[2], xr[3], p, xp)
        xs = (xr[0], xr[1], xr[2], xr[3], m1, dm1, m2, dm2)
        u = matvec(rows(v, 0, 2, 8), [xs[j] - x[j] for j in range(8)])
        return (u[0] + g1 / p.kt, u[1] + g2 / p.kt), ()

    def jacobians(self, t, x, z, x_ref):
        return -self.K.copy(), np.zeros((2, 0)), np.zeros((0, 8)), np.zeros((0, 0))
