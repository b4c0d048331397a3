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

__all__ = ["Controller", "GravityCompensation", "FlatTracking", "Saturated", "make_controller", "CONTROLLERS",
           "EXTRA_CONTROLLERS", "FEEDFORWARDS"]

CONTROLLERS = ("pd", "pd_ff", "pid_ff")
#: Controllers beyond the paper (see ``docs/beyond.md``).
EXTRA_CONTROLLERS = ("gc", "flat", "voltage")
FEEDFORWARDS = ("physical", "eq14", "eq14_minv")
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
        """Internal state at t = 0, shape (n_states,)."""
        return np.zeros(self.n_states)

    def feedforward_current(self, x: np.ndarray) -> np.ndarray:
        """Feedforward part of the current, shape (2,) [A]."""
        if self.feedforward is None:
            return np.zeros(2)
        g = dynamics.gravity(x[0], x[2], self.params)
        if self.feedforward == "physical":
            return g / self.params.kt
        P, _ = dynamics.mass_matrix_inverse_used(x[2], self.params, self._ff_model())
        return P @ g

    def _ff_model(self) -> ModelSpec:
        return dynamics.CORRECTED if self.feedforward == "eq14_minv" else self.model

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
                sd = -1.0 if self._ff_model().inverse == "printed" else 1.0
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
                P, dP = dynamics.mass_matrix_inverse_used(x[2], self.params, self._ff_model())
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
                    integral_sign: str = "auto", reference=None, current_limit=None, motor=None):
    """Build one of the paper's controllers, or one beyond it.

    Parameters
    ----------
    name : {"pd", "pd_ff", "pid_ff", "gc", "flat"}
        The paper's three, plus ``gc`` (elastic-joint gravity compensation,
        :class:`GravityCompensation`) and ``flat`` (stable-inversion tracking, :class:`FlatTracking`).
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
    feedforward : {"physical", "eq14", "eq14_minv"}
        Feedforward of ``pd_ff`` / ``pid_ff`` (see :class:`Controller`).
    integral_sign : {"auto", "+", "-"}
        Sign applied to the paper's (positive) integral gains. ``"auto"`` gives the integral the
        sign of K's diagonal, so that it acts in the same direction as the proportional term.
    reference : Reference, optional
        The case's reference (needed by ``flat``: it differentiates the link reference).
    current_limit : float or (2,) array, optional
        Clip the currents to ±limit [A] (:class:`Saturated`).
    motor : DCMotorParams, optional
        Armature circuit of motor 2 for ``voltage`` (case 3; :mod:`flexarm_mj.sources`).
    """
    if name not in CONTROLLERS + EXTRA_CONTROLLERS:
        raise ParameterError(f"unknown controller {name!r}; choose from {', '.join(CONTROLLERS + EXTRA_CONTROLLERS)}")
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
    if name in EXTRA_CONTROLLERS:
        if spec.name != "corrected" or gain != "lqr":
            raise ParameterError(f"controller {name!r} is built on the corrected physics with the LQR gain")
        if name == "gc":
            ctrl = GravityCompensation(name, K, params, design)
        elif name == "voltage":
            from .sources import DCMotorParams, VoltageDrive

            ctrl = VoltageDrive(name, K, motor or DCMotorParams(), params, design)
        else:
            if reference is None:
                raise ParameterError("controller 'flat' needs the case reference (reference=...)")
            ctrl = FlatTracking(name, K, reference, params, design)
        return Saturated(ctrl, current_limit) if current_limit is not None else ctrl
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
    ctrl = Controller(name=name, K=K, Ki=Ki, feedforward=ff, params=params, model=spec, design=design)
    return Saturated(ctrl, current_limit) if current_limit is not None else ctrl


# --------------------------------------------------------------------------------------------
# Beyond the paper: elastic-joint gravity compensation, flatness-based tracking, saturation.
# --------------------------------------------------------------------------------------------

def _gravity_terms(q1, q2, dq1, dq2, p: ArmParams):
    """g(q) (2,), ∂g/∂q (2, 2) and dg/dt = ∂g/∂q q̇ (2,)."""
    g = dynamics.gravity(q1, q2, p)
    G = dynamics.gravity_jacobian(q1, q2, p)
    return g, G, G @ np.array([dq1, dq2])


@dataclass
class GravityCompensation:
    """Elastic-joint PD with gravity compensation (``gc``; De Luca, Siciliano & Zollo).

    The motor set-point is shifted by the deflection that gravity at the reference needs,
    θM* = q* + g(q*)/ks (and θ̇M* = q̇* + ∂g/∂q q̇*/ks), and the holding current g(q*)/kt is added::

        u = K (x̃_gc − x) + g(q*)/kt,   e = x̃ − x  as everywhere

    At a constant reference x̃_gc is an exact equilibrium of the corrected model: no steady error.
    """

    name: str
    K: np.ndarray
    params: ArmParams = field(default_factory=ArmParams)
    design: LQRDesign | None = None
    n_states: int = 0

    def initial_state(self) -> np.ndarray:
        return np.zeros(0)

    def shifted_reference(self, x_ref: np.ndarray) -> np.ndarray:
        """x̃ with the motor set-points shifted by the static deflection, shape (8,)."""
        p = self.params
        g, _, gdot = _gravity_terms(x_ref[0], x_ref[2], x_ref[1], x_ref[3], p)
        xs = np.array(x_ref, float)
        xs[4] = x_ref[0] + g[0] / p.ks
        xs[6] = x_ref[2] + g[1] / p.ks
        xs[5] = x_ref[1] + gdot[0] / p.ks
        xs[7] = x_ref[3] + gdot[1] / p.ks
        return xs

    def current(self, t, x, z, x_ref):
        g = dynamics.gravity(x_ref[0], x_ref[2], self.params)
        return self.K @ (self.shifted_reference(x_ref) - x) + g / self.params.kt

    def currents(self, t, X, Z, X_ref):
        return np.array([self.current(ti, xi, None, xr) for ti, xi, xr in zip(np.atleast_1d(t), X, X_ref)])

    def state_derivative(self, t, x, z, x_ref):
        return np.zeros(0)

    def jacobians(self, t, x, z, x_ref):
        return -self.K.copy(), np.zeros((2, 0)), np.zeros((0, 8)), np.zeros((0, 0))


@dataclass
class FlatTracking:
    """Model-based tracking feedforward by stable inversion of the elastic-joint model (``flat``).

    From the link reference q*(t) and its derivatives (up to the third, given analytically by the
    case's :class:`~flexarm_mj.cases.Reference`), the link equation gives the transmission torque
    τs*(t) = M(q*)q̈* + c(q*, q̇*) + ka q̇* + g(q*). Because the transmission has damping, the
    deflection δ = θM* − q* that delivers it solves ks δ + bs δ̇ = τs*(t): a stable first-order
    system (time constant bs/ks ≈ 1.1 s) integrated as the controller's state z = δ (shape (2,),
    rad), not an algebraic map. The motor equation then gives the feedforward current
    u* = (J θ̈M* + bv θ̇M* + τs*)/kt, and the LQR acts on the error to the full reference::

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
        if not hasattr(self.reference, "angles"):
            raise ParameterError("the flat controller needs a Reference with analytic derivatives (angles(t, k))")

    def _link_torque(self, t):
        """q*, q̇*, q̈* and τs*(t), dτs*/dt, each (2,), from the link reference (last call cached)."""
        cache = self.__dict__.get("_cache")
        if cache is not None and cache[0] == t:
            return cache[1]
        out = self._link_torque_uncached(t)
        self.__dict__["_cache"] = (t, out)
        return out

    def _link_torque_uncached(self, t):
        p = self.params
        q, dq, ddq, d3q = (self.reference.angles(t, k)[:2] for k in range(4))
        M = dynamics.mass_matrix(q[1], p)
        dM = dynamics._mass_matrix_d2(q[1], p) * dq[1]
        hh = p.M2 * p.L1 * p.L2
        h, dh = hh * np.sin(q[1]), hh * np.cos(q[1]) * dq[1]
        c = np.array([-h * (2 * dq[0] * dq[1] + dq[1] ** 2), h * dq[0] ** 2])
        dc = np.array([-dh * (2 * dq[0] * dq[1] + dq[1] ** 2)
                       - h * (2 * ddq[0] * dq[1] + 2 * dq[0] * ddq[1] + 2 * dq[1] * ddq[1]),
                       dh * dq[0] ** 2 + 2 * h * dq[0] * ddq[0]])
        g, _, gdot = _gravity_terms(q[0], q[1], dq[0], dq[1], p)
        tau = M @ ddq + c + p.ka * dq + g
        dtau = dM @ ddq + M @ d3q + dc + p.ka * ddq + gdot
        return q, dq, ddq, tau, dtau

    def initial_state(self) -> np.ndarray:
        return self._link_torque(0.0)[3] / self.params.ks

    def full_reference(self, t, z):
        """x*(t) (8,) and the feedforward current u* (2,) [A] for deflection state z = δ."""
        p = self.params
        q, dq, ddq, tau, dtau = self._link_torque(t)
        dd = (tau - p.ks * z) / p.bs
        ddd = (dtau - p.ks * dd) / p.bs
        xs = np.array([q[0], dq[0], q[1], dq[1], q[0] + z[0], dq[0] + dd[0], q[1] + z[1], dq[1] + dd[1]])
        u_ff = (p.J * (ddq + ddd) + p.bv * (dq + dd) + tau) / p.kt
        return xs, u_ff

    def current(self, t, x, z, x_ref):
        xs, u_ff = self.full_reference(t, z)
        return u_ff + self.K @ (xs - x)

    def currents(self, t, X, Z, X_ref):
        """Vectorised :meth:`current`: t (N,), X (N, 8), Z (N, 2) → (N, 2) [A]."""
        p = self.params
        t = np.atleast_1d(np.asarray(t, float))
        q, dq, ddq, d3q = (self.reference.angles_at(t, k)[:, :2] for k in range(4))
        c2, s2 = np.cos(q[:, 1]), np.sin(q[:, 1])
        hh = p.M2 * p.L1 * p.L2
        m22 = p.M2 * p.L2 ** 2
        m12 = m22 + hh * c2
        m11 = (p.M1 + p.M2) * p.L1 ** 2 + m22 + 2 * hh * c2
        dm12 = -hh * s2 * dq[:, 1]
        h, dh = hh * s2, hh * c2 * dq[:, 1]
        w = 2 * dq[:, 0] * dq[:, 1] + dq[:, 1] ** 2
        dw = 2 * ddq[:, 0] * dq[:, 1] + 2 * dq[:, 0] * ddq[:, 1] + 2 * dq[:, 1] * ddq[:, 1]
        s12 = p.M2 * p.g * p.L2 * np.sin(q[:, 0] + q[:, 1])
        c12 = p.M2 * p.g * p.L2 * np.cos(q[:, 0] + q[:, 1]) * (dq[:, 0] + dq[:, 1])
        g1 = -(p.M1 + p.M2) * p.g * p.L1 * np.sin(q[:, 0]) - s12
        dg1 = -(p.M1 + p.M2) * p.g * p.L1 * np.cos(q[:, 0]) * dq[:, 0] - c12
        tau = np.column_stack([m11 * ddq[:, 0] + m12 * ddq[:, 1] - h * w + p.ka * dq[:, 0] + g1,
                               m12 * ddq[:, 0] + m22 * ddq[:, 1] + h * dq[:, 0] ** 2 + p.ka * dq[:, 1] - s12])
        dtau = np.column_stack([
            2 * dm12 * ddq[:, 0] + dm12 * ddq[:, 1] + m11 * d3q[:, 0] + m12 * d3q[:, 1] - dh * w - h * dw
            + p.ka * ddq[:, 0] + dg1,
            dm12 * ddq[:, 0] + m12 * d3q[:, 0] + m22 * d3q[:, 1] + dh * dq[:, 0] ** 2
            + 2 * h * dq[:, 0] * ddq[:, 0] + p.ka * ddq[:, 1] - c12])
        dd = (tau - p.ks * Z) / p.bs
        ddd = (dtau - p.ks * dd) / p.bs
        XS = np.column_stack([q[:, 0], dq[:, 0], q[:, 1], dq[:, 1], q[:, 0] + Z[:, 0], dq[:, 0] + dd[:, 0],
                              q[:, 1] + Z[:, 1], dq[:, 1] + dd[:, 1]])
        u_ff = (p.J * (ddq + ddd) + p.bv * (dq + dd) + tau) / p.kt
        return u_ff + (XS - X) @ self.K.T

    def state_derivative(self, t, x, z, x_ref):
        return (self._link_torque(t)[3] - self.params.ks * z) / self.params.bs

    def jacobians(self, t, x, z, x_ref):
        p = self.params
        a = -p.ks / p.bs                      # ∂δ̇/∂δ
        du_dz = (self.K[:, [4, 6]] + a * self.K[:, [5, 7]]
                 + (p.J * a * a + p.bv * a) / p.kt * np.eye(2))
        return -self.K.copy(), du_dz, np.zeros((2, 8)), a * np.eye(2)


@dataclass
class Saturated:
    """Any controller with its currents clipped to ±``limit`` [A] (per motor)."""

    inner: object
    limit: np.ndarray

    def __post_init__(self):
        self.limit = np.broadcast_to(np.asarray(self.limit, float), (2,)).copy()
        if not np.all(np.isfinite(self.limit)) or np.any(self.limit <= 0):
            raise ParameterError(f"current limit must be a finite number > 0 [A], got {self.limit}")
        self.name = self.inner.name
        self.n_states = self.inner.n_states

    def initial_state(self):
        return self.inner.initial_state()

    def current(self, t, x, z, x_ref):
        return np.clip(self.inner.current(t, x, z, x_ref), -self.limit, self.limit)

    def currents(self, t, X, Z, X_ref):
        return np.clip(self.inner.currents(t, X, Z, X_ref), -self.limit, self.limit)

    def state_derivative(self, t, x, z, x_ref):
        return self.inner.state_derivative(t, x, z, x_ref)

    def jacobians(self, t, x, z, x_ref):
        du_dx, du_dz, dzd_dx, dzd_dz = self.inner.jacobians(t, x, z, x_ref)
        u = self.inner.current(t, x, z, x_ref)
        free = (np.abs(u) < self.limit)[:, None]
        return du_dx * free, du_dz * free, dzd_dx, dzd_dz
