"""Flexible-joint two-link arm dynamics: the corrected physics and the paper's printed equations.

State (the paper's x1..x8), shape (8,)::

    x = [θ1, θ̇1, θ2, θ̇2, θM1, θ̇M1, θM2, θ̇M2]     [rad, rad/s]

θ1 is the absolute angle of link 1 from the upward vertical, θ2 the angle of link 2 relative to
link 1, θM1/θM2 the motor shaft angles (after the transmission, so that the spring torque is
ks(θM − θ)). Input u = [i1, i2] are the motor currents [A].

Corrected physics (derived from the energies of Eqs. 2–3 with Euler–Lagrange, Eq. 6)::

    M(θ) θ̈ + c(θ, θ̇) + ka θ̇ + g(θ) = τs,     τs = ks(θM − θ) + bs(θ̇M − θ̇)
    J θ̈M = kt i − bv θ̇M − τs

with M11 = (M1+M2)L1² + M2L2² + 2M2L1L2 cos θ2, M12 = M2L2² + M2L1L2 cos θ2, M22 = M2L2²,
c = [−h(2θ̇1θ̇2 + θ̇2²), h θ̇1²], h = M2L1L2 sin θ2, and g = ∂V/∂θ with
g1 = −(M1+M2)gL1 sin θ1 − M2gL2 sin(θ1+θ2), g2 = −M2gL2 sin(θ1+θ2).

The model "as printed" (Eqs. 12–13) differs by switchable slips, see :class:`ModelSpec` and
``docs/errata.md``.

Each formula is written once over a namespace in :mod:`flexarm_mj.model.arm_terms` (``mass_terms``,
``gravity_terms``, ``gravity_setpoint_terms``, ``link_torque_terms``, …: import them from there);
the functions below are their numpy forms, vectorised over a batch shape. The Jacobians of the state
derivative are CasADi's automatic differentiation of the same terms
(:func:`flexarm_mj.model.symbolic.arm_jacobian`).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from flexarm_mj.model.arm_terms import (coriolis_rate_terms, coulomb_terms, coriolis_terms, deflection_rate, gravity_rate_terms,
                        gravity_setpoint_terms, gravity_terms, inverse_terms, link_torque_rate_terms,
                        link_torque_terms, mass_terms, state_derivative_terms)
from flexarm_mj.errors import ParameterError
from flexarm_mj.model.params import ArmParams

__all__ = ["ModelSpec", "CORRECTED", "PRINTED", "MODELS", "resolve_model", "mass_matrix", "mass_matrix_d2",
           "mass_matrix_inverse_used", "coriolis", "coriolis_rate", "potential", "gravity", "gravity_jacobian",
           "link_torque", "link_torque_rate", "spring_torque", "f", "energy", "dissipation", "static_state"]


@dataclass(frozen=True)
class ModelSpec:
    """Which equations to integrate.

    Parameters
    ----------
    name : str
        Label used in reports.
    inverse : {"true", "printed"}
        ``"true"`` uses M⁻¹. ``"printed"`` uses the p_ij of Eq. 12 as printed:
        p11 = −m22/det, p12 = −m21/det, p21 = −m12/det, p22 = −m11/det (diagonal of M⁻¹ negated).
    motor_spring_sign : {+1, -1}
        Sign of the link angle in the spring torque seen by the motor. +1 is ks(θM − θ)
        (Eq. 10); −1 is the printed motor rows of Eqs. 12–13 and the A matrix (−ks·x1 − ks·x5).
    coriolis : {"physical", "printed"}
        ``"physical"`` uses c from the Lagrangian. ``"printed"`` uses the α, β, γ, δ terms of
        Eq. 12 with c1 = −M2L1L2 sin θ2 θ̇2 and c2 = −2M2L1L2 sin θ2 (2θ̇1 + θ̇2) of Eq. 9.
    """

    name: str
    inverse: str = "true"
    motor_spring_sign: int = 1
    coriolis: str = "physical"

    def __post_init__(self) -> None:
        if self.inverse not in ("true", "printed"):
            raise ParameterError(f"ModelSpec.inverse must be 'true' or 'printed', got {self.inverse!r}")
        if self.motor_spring_sign not in (1, -1):
            raise ParameterError("ModelSpec.motor_spring_sign must be +1 or -1")
        if self.coriolis not in ("physical", "printed"):
            raise ParameterError(f"ModelSpec.coriolis must be 'physical' or 'printed', got {self.coriolis!r}")


CORRECTED = ModelSpec("corrected")
PRINTED = ModelSpec("printed", inverse="printed", motor_spring_sign=-1, coriolis="printed")
MODELS = {"corrected": CORRECTED, "printed": PRINTED}


def resolve_model(model: str | ModelSpec) -> ModelSpec:
    """Return the :class:`ModelSpec` for ``"corrected"``, ``"printed"`` or a spec itself."""
    if isinstance(model, ModelSpec):
        return model
    if not isinstance(model, str) or model not in MODELS:
        raise ParameterError(f"unknown model {model!r}; choose 'corrected' or 'printed'")
    return MODELS[model]


def _arr(*a):
    """Broadcast the arguments to float arrays of one shape (a leading batch shape, possibly ())."""
    return np.broadcast_arrays(*(np.asarray(v, float) for v in a))


def mass_matrix(theta2, p: ArmParams) -> np.ndarray:
    """Link mass matrix M(θ2), shape (..., 2, 2) [kg m^2] (symmetric positive definite).

    ``theta2`` is a float or an array of shape (...,) [rad]; every primitive of this module is
    vectorised over such a leading batch shape.
    """
    (t2,) = _arr(theta2)
    out = np.empty(t2.shape + (2, 2))
    out[..., 0, 0], out[..., 0, 1], out[..., 1, 1] = mass_terms(t2, p)
    out[..., 1, 0] = out[..., 0, 1]
    return out


def mass_matrix_d2(theta2, p: ArmParams, order: int = 1) -> np.ndarray:
    """``order``-th derivative of M with respect to θ2 (order ≥ 1), shape (..., 2, 2) [kg m^2/rad^k]."""
    if order < 1:
        raise ParameterError(f"order must be >= 1, got {order!r}")
    (t2,) = _arr(theta2)
    trig = (np.cos, lambda v: -np.sin(v), lambda v: -np.cos(v), np.sin)[order % 4]
    da = p.M2 * p.L1 * p.L2 * trig(t2)
    out = np.zeros(t2.shape + (2, 2))
    out[..., 0, 0] = 2.0 * da
    out[..., 0, 1] = out[..., 1, 0] = da
    return out


_PRINTED_MASK = np.array([[-1.0, 1.0], [1.0, -1.0]])


def mass_matrix_inverse_used(theta2, p: ArmParams, model: ModelSpec = CORRECTED):
    """The matrix P = [p_ij] the model multiplies forces by, and ∂P/∂θ2; both shape (..., 2, 2).

    P = M⁻¹ for the corrected model; the printed model negates its diagonal (Eq. 12 as printed).
    """
    Minv = np.linalg.inv(mass_matrix(theta2, p))
    dP = -Minv @ mass_matrix_d2(theta2, p) @ Minv
    if model.inverse == "printed":
        return _PRINTED_MASK * Minv, _PRINTED_MASK * dP
    return Minv, dP


def coriolis(theta2, dq1, dq2, p: ArmParams) -> np.ndarray:
    """Coriolis and centrifugal vector c(θ, θ̇), shape (..., 2) [N m]."""
    t2, dq1, dq2 = _arr(theta2, dq1, dq2)
    out = np.empty(t2.shape + (2,))
    out[..., 0], out[..., 1] = coriolis_terms(t2, dq1, dq2, p)
    return out


def coriolis_rate(theta2, dq1, dq2, ddq1, ddq2, p: ArmParams) -> np.ndarray:
    """Time derivative dc/dt along a motion with accelerations (ddq1, ddq2), shape (..., 2) [N m/s]."""
    return np.stack(_arr(*coriolis_rate_terms(*_arr(theta2, dq1, dq2, ddq1, ddq2), p)), axis=-1)


def potential(q1, q2, p: ArmParams) -> np.ndarray:
    """Gravity potential V(θ) of Eq. 3, shape (...) [J] (angles from the upward vertical)."""
    q1, q2 = _arr(q1, q2)
    return p.M1 * p.g * p.L1 * np.cos(q1) + p.M2 * p.g * (p.L1 * np.cos(q1) + p.L2 * np.cos(q1 + q2))


def gravity(q1, q2, p: ArmParams) -> np.ndarray:
    """Gravity vector g(θ) = ∂V/∂θ, shape (..., 2) [N m] (Eq. 9 with θ3 read as θ2)."""
    q1, q2 = _arr(q1, q2)
    out = np.empty(q1.shape + (2,))
    out[..., 0], out[..., 1] = gravity_terms(q1, q2, p)
    return out


def gravity_jacobian(q1, q2, p: ArmParams) -> np.ndarray:
    """∂g/∂θ, shape (..., 2, 2) [N m/rad]."""
    q1, q2 = _arr(q1, q2)
    c12 = -p.M2 * p.g * p.L2 * np.cos(q1 + q2)
    out = np.empty(q1.shape + (2, 2))
    out[..., 0, 0] = -(p.M1 + p.M2) * p.g * p.L1 * np.cos(q1) + c12
    out[..., 0, 1] = out[..., 1, 0] = out[..., 1, 1] = c12
    return out


def link_torque(q, dq, ddq, p: ArmParams) -> np.ndarray:
    """Link-side inverse dynamics: the transmission torque τs that produces the motion, shape (..., 2) [N m].

    τs = M(θ) θ̈ + c(θ, θ̇) + ka θ̇ + g(θ)   (the link rows of the corrected model;
    :func:`~flexarm_mj.model.arm_terms.link_torque_terms`)

    Parameters
    ----------
    q, dq, ddq : array_like, shape (..., 2)
        Link angles [rad], rates [rad/s] and accelerations [rad/s²].
    """
    a = _arr(q, dq, ddq)
    return np.stack(_arr(*link_torque_terms(*(v[..., k] for v in a for k in (0, 1)), p)), axis=-1)


def link_torque_rate(q, dq, ddq, d3q, p: ArmParams) -> np.ndarray:
    """dτs/dt of :func:`link_torque` along the motion, shape (..., 2) [N m/s]; d3q is the jerk [rad/s³]."""
    a = _arr(q, dq, ddq, d3q)
    return np.stack(_arr(*link_torque_rate_terms(*(v[..., k] for v in a for k in (0, 1)), p)), axis=-1)


def spring_torque(x, p: ArmParams) -> np.ndarray:
    """Transmission torque τs = ks(θM − θ) + bs(θ̇M − θ̇) of a state x (..., 8), shape (..., 2) [N m]."""
    x = np.asarray(x, float)
    return p.ks * (x[..., [4, 6]] - x[..., [0, 2]]) + p.bs * (x[..., [5, 7]] - x[..., [1, 3]])


def f(t: float, x: np.ndarray, u: np.ndarray, params: ArmParams, model: ModelSpec = CORRECTED) -> np.ndarray:
    """State derivative ẋ = f(t, x, u), shape (8,).

    A fused scalar fast path: :func:`state_derivative_terms` evaluated with ``math`` (~7 µs per
    call instead of ~40 µs for the array primitives); ``tests/test_dynamics.py`` checks it against
    the primitives at random states for both models, ``tests/test_fast.py`` against its CasADi
    back end.

    Parameters
    ----------
    t : float
        Time [s] (unused; the arm is time-invariant).
    x : array_like, shape (8,)
        State [θ1, θ̇1, θ2, θ̇2, θM1, θ̇M1, θM2, θ̇M2] [rad, rad/s].
    u : array_like, shape (2,)
        Motor currents [A].
    params : ArmParams
    model : ModelSpec
        :data:`CORRECTED` (default) or :data:`PRINTED`.
    """
    return np.array(state_derivative_terms(x, u, params, model))


def energy(x: np.ndarray, params: ArmParams) -> float:
    """Total mechanical energy of the corrected model [J]: kinetic + gravity + spring.

    E = ½θ̇ᵀM(θ)θ̇ + V(θ) + ½ks|θM − θ|² + ½J|θ̇M|², V from Eq. 3.
    Conserved by :func:`f` (corrected) when bs = ka = bv = fc1 = fc2 = 0 and u = 0; otherwise
    dE/dt = kt (i1 θ̇M1 + i2 θ̇M2) − :func:`dissipation` (the balance ``tests/test_dynamics.py`` closes).
    """
    p = params
    q1, dq1, q2, dq2, m1, dm1, m2, dm2 = x
    dq = np.array([dq1, dq2])
    return float(0.5 * dq @ mass_matrix(q2, p) @ dq + potential(q1, q2, p) + 0.5 * p.ks * ((m1 - q1) ** 2 + (m2 - q2) ** 2)
                 + 0.5 * p.J * (dm1 ** 2 + dm2 ** 2))


def dissipation(x: np.ndarray, params: ArmParams) -> float:
    """Power the arm's dampers and frictions remove at state x (8,) [W] (≥ 0; corrected model).

    D = bs|θ̇M − θ̇|² + ka|θ̇|² + bv|θ̇M|² − τf·θ̇, τf the link joints' Coulomb friction
    (:func:`~flexarm_mj.model.arm_terms.coulomb_terms`), so that dE/dt = kt i·θ̇M − D for :func:`energy`.
    """
    p = params
    q1, dq1, q2, dq2, m1, dm1, m2, dm2 = (float(v) for v in x)
    f1, f2 = coulomb_terms(dq1, dq2, p, np)
    return float(p.bs * ((dm1 - dq1) ** 2 + (dm2 - dq2) ** 2) + p.ka * (dq1 ** 2 + dq2 ** 2)
                 + p.bv * (dm1 ** 2 + dm2 ** 2) - f1 * dq1 - f2 * dq2)


def static_state(q1: float, q2: float, params: ArmParams, model: ModelSpec = CORRECTED):
    """Equilibrium holding the links at (q1, q2): state x* (8,) and currents u* (2,) [A].

    For the corrected model the motor angles are θM = θ + g(θ)/ks (the static deflection) and
    the currents kt·i = g(θ).
    """
    p = params
    model = resolve_model(model)
    m1, _, m2, _, _, _ = gravity_setpoint_terms(q1, 0.0, q2, 0.0, p)
    m = np.array([m1, m2])
    s = model.motor_spring_sign
    u = p.ks * (m - s * np.array([q1, q2])) / p.kt
    x = np.array([q1, 0.0, q2, 0.0, m[0], 0.0, m[1], 0.0])
    return x, u
