"""The paper's controllers: state feedback from the LQR (PD), plus feedforward, plus integral action.

Sign convention: ``u = K e + Ki ∫e + u_ff`` with ``e = x_ref − x`` and K the python-control gain
(``u = −K x`` about the reference). The integral state ``z`` is passed in and its derivative
returned (:mod:`flexarm_mj.control.base`).
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from flexarm_mj.model import dynamics
from flexarm_mj.model import arm_terms
from flexarm_mj.control.design import LQRDesign
from flexarm_mj.model.dynamics import ModelSpec
from flexarm_mj.errors import ParameterError
from flexarm_mj.model.forms import NUMPY, arm_vector, arm_view, matvec, rows
from flexarm_mj.names import POS
from flexarm_mj.model.params import ArmParams
from flexarm_mj.control.base import FormLaw

__all__ = ["Controller", "FEEDFORWARDS", "feedforward_current", "feedforward_terms"]

#: Readings of the paper's feedforward (Eq. 14), see :class:`Controller`.
FEEDFORWARDS = ("physical", "eq14", "eq14_minv")


def feedforward_terms(kind: str, q1, q2, p, model: ModelSpec = dynamics.CORRECTED, xp=NUMPY):
    """Entries (u_ff1, u_ff2) of the feedforward ``kind`` at link angles (q1, q2) [rad], in ``xp``.

    ``"physical"``: g(θ)/kt [A]; ``"eq14"``: P(θ2) g(θ) with the p_ij of ``model``; ``"eq14_minv"``:
    M⁻¹(θ2) g(θ) (see :class:`Controller`). ``p``: anything with the attributes of ArmParams.
    """
    g1, g2 = arm_terms.gravity_terms(q1, q2, p, xp)
    if kind == "physical":
        return g1 / p.kt, g2 / p.kt
    p11, p12, p21, p22 = arm_terms.inverse_terms(q2, p, dynamics.CORRECTED if kind == "eq14_minv" else model, xp)
    return p11 * g1 + p12 * g2, p21 * g1 + p22 * g2


def feedforward_current(kind: str, x, params: ArmParams, model: ModelSpec = dynamics.CORRECTED):
    """Feedforward current and its Jacobian for states x (..., 8).

    Returns
    -------
    u_ff : ndarray, shape (..., 2) [A]
        :func:`feedforward_terms`.
    du_ff : ndarray, shape (..., 2, 2)
        ∂u_ff/∂(θ1, θ2) [A/rad] (written by hand; the contract test checks it).
    """
    x = np.asarray(x, float)
    q1, q2 = x[..., 0], x[..., 2]
    u_ff = np.stack(np.broadcast_arrays(*feedforward_terms(kind, q1, q2, params, model)), axis=-1)
    g = dynamics.gravity(q1, q2, params)
    G = dynamics.gravity_jacobian(q1, q2, params)
    if kind == "physical":
        return u_ff, G / params.kt
    P, dP = dynamics.mass_matrix_inverse_used(q2, params, dynamics.CORRECTED if kind == "eq14_minv" else model)
    d = P @ G
    d[..., :, 1] += np.einsum("...ij,...j->...i", dP, g)
    return u_ff, d


@dataclass
class Controller(FormLaw):
    """State feedback with optional integral action and feedforward (the paper's ``pd``, ``pd_ff``, ``pid_ff``).

    ``u = K (x_ref − x) + w + u_ff(x)`` where ``w = Ki ∫(x_ref − x)[x1, x3, x5, x7] dt`` is the
    integral state (``z = w``, shape (2,), in A) when ``Ki`` is given.

    Parameters
    ----------
    name : str
        ``"pd"``, ``"pd_ff"``, ``"pid_ff"`` or a user label.
    K : ndarray, shape (2, 8)
        Feedback gain [A/rad, A s/rad].
    Ki : ndarray, shape (2, 4), optional
        Integral gains on e1, e3, e5, e7 [A/(rad s)].
    feedforward : {None, "physical", "eq14", "eq14_minv"}
        ``"physical"``: the current that holds the links against gravity, g(θ)/kt [A].
        ``"eq14"``: Eq. 14 literally, P(θ2) g(θ), P the model's p_ij (an acceleration
        [rad/s²] added to a current, as printed). ``"eq14_minv"``: the same with the true M⁻¹
        whatever the model (what a numerical ``inv(M)`` in the authors' code would give).
    params : ArmParams
        Parameters used for the feedforward.
    model : ModelSpec
        Model whose p_ij the ``"eq14"`` feedforward uses.
    """

    name: str
    K: np.ndarray
    Ki: np.ndarray | None = None
    feedforward: str | None = None
    params: ArmParams = field(default_factory=ArmParams)
    model: ModelSpec = dynamics.CORRECTED
    design: LQRDesign | None = None

    def __post_init__(self) -> None:
        self.K = np.asarray(self.K, float)
        if self.K.shape != (2, 8):
            raise ParameterError(f"K must have shape (2, 8), got {self.K.shape}")
        if self.Ki is not None:
            self.Ki = np.asarray(self.Ki, float)
            if self.Ki.shape != (2, 4):
                raise ParameterError(f"Ki must have shape (2, 4), got {self.Ki.shape}")
        if self.feedforward not in (None, *FEEDFORWARDS):
            raise ParameterError(
                f"unknown feedforward {self.feedforward!r}; choose from {', '.join(FEEDFORWARDS)}")

    @property
    def n_states(self) -> int:
        """Number of internal (integral) states."""
        return 0 if self.Ki is None else 2

    def initial_state(self) -> np.ndarray:
        return np.zeros(self.n_states)

    def feedforward_current(self, x: np.ndarray) -> np.ndarray:
        """Feedforward part of the current, shape (..., 2) [A]."""
        x = np.asarray(x, float)
        if self.feedforward is None:
            return np.zeros(x.shape[:-1] + (2,))
        return feedforward_current(self.feedforward, x, self.params, self.model)[0]

    def form_values(self) -> np.ndarray:
        """v = [K (16, row-major), Ki (8, if integral), arm parameters (ARM_FIELDS, if feedforward)]."""
        parts = [self.K.ravel()] + ([self.Ki.ravel()] if self.Ki is not None else [])
        return np.concatenate(parts + ([arm_vector(self.params)] if self.feedforward is not None else []))

    def form(self):
        ff = self.feedforward
        return ("linear", ff, self.n_states, self.model if ff == "eq14" else None), self.form_values()

    def terms(self, t, x, z, xr, v, xp):
        """u = K (x̃ − x) + u_ff(θ) + w and ẇ = Ki (x̃ − x)[θ1, θ2, θM1, θM2] (contract item 9)."""
        u = matvec(rows(v, 0, 2, 8), [xr[j] - x[j] for j in range(8)])
        k = 16 if self.Ki is None else 24
        if self.feedforward is not None:
            f = feedforward_terms(self.feedforward, x[0], x[2], arm_view(v, k), self.model, xp)
            u = (u[0] + f[0], u[1] + f[1])
        if self.Ki is None:
            return u, ()
        return (u[0] + z[0], u[1] + z[1]), matvec(rows(v, 16, 2, 4), [xr[j] - x[j] for j in POS])

    def jacobians(self, t, x, z, x_ref):
        du_dx = -self.K.copy()
        if self.feedforward is not None:
            dff = feedforward_current(self.feedforward, x, self.params, self.model)[1]
            du_dx[:, 0] += dff[:, 0]
            du_dx[:, 2] += dff[:, 1]
        nz = self.n_states
        du_dz = np.eye(2) if nz else np.zeros((2, 0))
        dzd_dx = np.zeros((nz, 8))
        if nz:
            dzd_dx[:, POS] = -self.Ki
        return du_dx, du_dz, dzd_dx, np.zeros((nz, nz))
