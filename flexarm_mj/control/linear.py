"""The paper's controllers: state feedback from the LQR (PD), plus feedforward, plus integral action.

Sign convention: ``u = K e + Ki ∫e + u_ff`` with ``e = x_ref − x`` and K the python-control gain
(``u = −K x`` about the reference). The integral state ``z`` is passed in and its derivative
returned (:mod:`flexarm_mj.control.base`).
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from .. import dynamics
from ..design import LQRDesign
from ..dynamics import ModelSpec
from ..errors import ParameterError
from ..names import POS
from ..params import ArmParams

__all__ = ["Controller", "FEEDFORWARDS", "feedforward_current"]

#: Readings of the paper's feedforward (Eq. 14), see :class:`Controller`.
FEEDFORWARDS = ("physical", "eq14", "eq14_minv")


def feedforward_current(kind: str, x, params: ArmParams, model: ModelSpec = dynamics.CORRECTED):
    """Feedforward current and its Jacobian for states x (..., 8).

    Returns
    -------
    u_ff : ndarray, shape (..., 2) [A]
    du_ff : ndarray, shape (..., 2, 2)
        ∂u_ff/∂(θ1, θ2) [A/rad].
    """
    x = np.asarray(x, float)
    q1, q2 = x[..., 0], x[..., 2]
    g = dynamics.gravity(q1, q2, params)
    G = dynamics.gravity_jacobian(q1, q2, params)
    if kind == "physical":
        return g / params.kt, G / params.kt
    P, dP = dynamics.mass_matrix_inverse_used(q2, params, dynamics.CORRECTED if kind == "eq14_minv" else model)
    d = P @ G
    d[..., :, 1] += np.einsum("...ij,...j->...i", dP, g)
    return np.einsum("...ij,...j->...i", P, g), d


@dataclass
class Controller:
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

    def _u(self, X, Z, X_ref):
        U = (X_ref - X) @ self.K.T
        if self.feedforward is not None:
            U = U + self.feedforward_current(X)
        if self.Ki is not None:
            U = U + Z
        return U

    def current(self, t, x, z, x_ref) -> np.ndarray:
        return self._u(np.asarray(x, float), z, np.asarray(x_ref, float))

    def currents(self, t, X, Z, X_ref) -> np.ndarray:
        return self._u(np.asarray(X, float), Z, np.asarray(X_ref, float))

    def state_derivative(self, t, x, z, x_ref) -> np.ndarray:
        if self.Ki is None:
            return np.zeros(0)
        return self.Ki @ (x_ref[POS] - x[POS])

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
