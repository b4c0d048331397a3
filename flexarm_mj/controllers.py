"""The paper's controllers as engine-independent objects: PD from LQR, PD + feedforward, PID + feedforward.

Sign convention: ``u = K e + Ki ∫e + u_ff`` with ``e = x_ref − x`` and K the python-control gain
(``u = −K x`` about the reference). The controller holds no hidden state: an integral state ``z``
(shape ``(n_states,)``) is passed in and its derivative returned, so an ODE solver or a MuJoCo
loop integrates it alongside the arm.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from . import dynamics
from .design import PAPER_K, PAPER_KI, LQRDesign, design_lqr
from .dynamics import ModelSpec, resolve_model
from .params import ArmParams, ParameterError

__all__ = ["Controller", "make_controller", "CONTROLLERS", "FEEDFORWARDS"]

CONTROLLERS = ("pd", "pd_ff", "pid_ff")
FEEDFORWARDS = ("physical", "eq14")
_POS = [0, 2, 4, 6]  # x1, x3, x5, x7


@dataclass
class Controller:
    """State feedback with optional integral action and gravity feedforward.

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
    feedforward : {None, "physical", "eq14"}
        ``"physical"``: the current that holds the links against gravity, g(θ)/kt [A].
        ``"eq14"``: Eq. 14 literally, P(θ2) g(θ), P the model's p_ij (an acceleration
        [rad/s²] added to a current, as printed).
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
        """Internal state at t = 0, shape (n_states,)."""
        return np.zeros(self.n_states)

    def feedforward_current(self, x: np.ndarray) -> np.ndarray:
        """Feedforward part of the current, shape (2,) [A]."""
        if self.feedforward is None:
            return np.zeros(2)
        g = dynamics.gravity(x[0], x[2], self.params)
        if self.feedforward == "physical":
            return g / self.params.kt
        P, _ = dynamics.mass_matrix_inverse_used(x[2], self.params, self.model)
        return P @ g

    def current(self, t: float, x: np.ndarray, z: np.ndarray, x_ref: np.ndarray) -> np.ndarray:
        """Motor currents u, shape (2,) [A], for state x (8,), internal state z, reference x_ref (8,)."""
        u = self.K @ (x_ref - x) + self.feedforward_current(x)
        if self.Ki is not None:
            u = u + z
        return u

    def currents(self, t: np.ndarray, X: np.ndarray, Z: np.ndarray, X_ref: np.ndarray) -> np.ndarray:
        """:meth:`current` for many samples: X, X_ref (N, 8), Z (N, nz) → (N, 2) [A]."""
        U = (X_ref - X) @ self.K.T
        if self.feedforward is not None:
            p = self.params
            q1, q2 = X[:, 0], X[:, 2]
            s12 = p.M2 * p.g * p.L2 * np.sin(q1 + q2)
            g = np.column_stack([-(p.M1 + p.M2) * p.g * p.L1 * np.sin(q1) - s12, -s12])
            if self.feedforward == "physical":
                U = U + g / p.kt
            else:
                a = p.M2 * p.L1 * p.L2 * np.cos(q2)
                m22 = p.M2 * p.L2 ** 2
                m12 = m22 + a
                m11 = (p.M1 + p.M2) * p.L1 ** 2 + m22 + 2.0 * a
                det = m11 * m22 - m12 * m12
                sd = -1.0 if self.model.inverse == "printed" else 1.0
                p11, p12, p22 = sd * m22 / det, -m12 / det, sd * m11 / det
                U = U + np.column_stack([p11 * g[:, 0] + p12 * g[:, 1], p12 * g[:, 0] + p22 * g[:, 1]])
        if self.Ki is not None:
            U = U + Z
        return U

    def state_derivative(self, t: float, x: np.ndarray, z: np.ndarray, x_ref: np.ndarray) -> np.ndarray:
        """ż, shape (n_states,)."""
        if self.Ki is None:
            return np.zeros(0)
        return self.Ki @ (x_ref[_POS] - x[_POS])

    def jacobians(self, t: float, x: np.ndarray, z: np.ndarray, x_ref: np.ndarray):
        """∂u/∂x (2, 8), ∂u/∂z (2, nz), ∂ż/∂x (nz, 8), ∂ż/∂z (nz, nz)."""
        du_dx = -self.K.copy()
        if self.feedforward is not None:
            G = dynamics.gravity_jacobian(x[0], x[2], self.params)
            if self.feedforward == "physical":
                dff = G / self.params.kt
            else:
                g = dynamics.gravity(x[0], x[2], self.params)
                P, dP = dynamics.mass_matrix_inverse_used(x[2], self.params, self.model)
                dff = P @ G
                dff[:, 1] += dP @ g
            du_dx[:, 0] += dff[:, 0]
            du_dx[:, 2] += dff[:, 1]
        nz = self.n_states
        du_dz = np.eye(2) if nz else np.zeros((2, 0))
        dzd_dx = np.zeros((nz, 8))
        if nz:
            dzd_dx[:, _POS] = -self.Ki
        return du_dx, du_dz, dzd_dx, np.zeros((nz, nz))


def make_controller(name: str, params: ArmParams | None = None, model: str | ModelSpec = "corrected",
                    *, gain: str = "lqr", point: str = "printed_A_theta2_pi2",
                    design_params: ArmParams | None = None, feedforward: str = "physical",
                    integral_sign: str = "auto") -> Controller:
    """Build one of the paper's controllers.

    Parameters
    ----------
    name : {"pd", "pd_ff", "pid_ff"}
    params : ArmParams, optional
        Plant parameters (used by the feedforward). Default Table 1.
    model : "corrected", "printed" or ModelSpec
        Model the LQR is designed on and whose p_ij the Eq. 14 feedforward uses.
    gain : {"lqr", "paper"}
        ``"lqr"``: design K with :func:`flexarm_mj.design.design_lqr` (checked). ``"paper"``:
        Eq. 18 as printed, in the paper's own law U = K e with e = x_ref − x (K = PAPER_K); it
        stabilises the printed model only (see ``docs/errata.md``).
    point : str
        Linearisation point (see :data:`flexarm_mj.design.OPERATING_POINTS`).
    design_params : ArmParams, optional
        Parameters the LQR is designed with (default Table 1, as the paper reports one K).
    feedforward : {"physical", "eq14"}
        Feedforward of ``pd_ff`` / ``pid_ff``.
    integral_sign : {"auto", "+", "-"}
        Sign applied to the paper's (positive) integral gains. ``"auto"`` gives the integral the
        sign of K's diagonal, so that it acts in the same direction as the proportional term.
    """
    if name not in CONTROLLERS:
        raise ParameterError(f"unknown controller {name!r}; choose from {', '.join(CONTROLLERS)}")
    params = params or ArmParams()
    spec = resolve_model(model)
    design = None
    if gain == "lqr":
        design = design_lqr(design_params or ArmParams(), spec, point)
        K = design.K
    elif gain == "paper":
        K = PAPER_K.astype(float)
    else:
        raise ParameterError(f"unknown gain {gain!r}; choose 'lqr' or 'paper'")
    Ki = None
    if name == "pid_ff":
        if integral_sign == "auto":
            sign = np.sign(np.mean(np.diag(K[:, [0, 2]])))
        elif integral_sign in ("+", "-"):
            sign = 1.0 if integral_sign == "+" else -1.0
        else:
            raise ParameterError(f"integral_sign must be 'auto', '+' or '-', got {integral_sign!r}")
        Ki = sign * PAPER_KI
    ff = None if name == "pd" else feedforward
    return Controller(name=name, K=K, Ki=Ki, feedforward=ff, params=params, model=spec, design=design)
