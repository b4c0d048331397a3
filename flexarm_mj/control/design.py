"""Linearisation of the arm and a checked LQR design (the paper's Q, R and Eq. 18 gain).

Sign convention: ``u = -K (x - x*) + u*`` (python-control's), i.e. ``u = K e + u*`` with the
package's error ``e = x_ref - x``. The paper writes ``U = K e`` with its K = −(ours) and, to
produce its tables, ``e = x − x_ref`` (see ``docs/errata.md``).
"""

from __future__ import annotations

import dataclasses
import threading
from contextlib import contextmanager
from dataclasses import dataclass

import numpy as np

from flexarm_mj.model import dynamics
from flexarm_mj.model.dynamics import ModelSpec, resolve_model
from flexarm_mj.model.symbolic import arm_jacobian
from flexarm_mj.errors import DesignError, ParameterError
from flexarm_mj.model.params import ArmParams

__all__ = ["PAPER_Q", "PAPER_R", "PAPER_K", "PAPER_KI", "linearize", "lqr", "LQRDesign", "design_lqr",
           "OPERATING_POINTS", "operating_point", "one_blas_thread"]

#: Q and R of Section 4 (weights on x1..x8 and on the two currents).
PAPER_Q = np.diag([1e9, 1e2, 1e9, 1e2, 1e9, 1e2, 1e9, 1e2])
PAPER_R = np.diag([1e-3, 1e-3])

#: Eq. 18 as printed (the paper's sign: U = K e). Ours is −PAPER_K.
PAPER_K = np.array([
    [-708316, -5234.9, 989.1866, 1928.63, -705899.35, 74.66, -1086.83, 0.15],
    [1036.83, 1928.9, -707146.8, -3008.18, -989.18, 0.150, -707630.3, 74.84],
])

#: Integral gains of Section 4 on ∫e1, ∫e3, ∫e5, ∫e7 for u1 (row 0) and u2 (row 1) [A/(rad s)].
PAPER_KI = np.array([
    [2179449.33, 224821.58, 2280104.28, 21848.79],
    [162457.09, 2950790.59, 170105.19, 300778.54],
])


def linearize(params: ArmParams, x_op=None, u_op=None, model: str | ModelSpec = "corrected",
              include_gravity: bool = True):
    """Linearise ẋ = f(x, u) at (x_op, u_op) with the Jacobian by automatic differentiation (:func:`~flexarm_mj.model.symbolic.arm_jacobian`).

    Parameters
    ----------
    params : ArmParams
    x_op : array_like, shape (8,), optional
        Operating state (default: all zeros).
    u_op : array_like, shape (2,), optional
        Operating currents [A] (default zeros; they do not enter A or B).
    model : "corrected", "printed" or ModelSpec
    include_gravity : bool
        If False, drop the gravity Jacobian (the paper's printed A matrix has none).

    Returns
    -------
    A : ndarray, shape (8, 8)
    B : ndarray, shape (8, 2)
    """
    model = resolve_model(model)
    x_op = np.zeros(8) if x_op is None else np.asarray(x_op, float)
    u_op = np.zeros(2) if u_op is None else np.asarray(u_op, float)
    p = params if include_gravity else params.replace(g=0.0)
    return arm_jacobian(x_op, u_op, p, model)


_BLAS = []   # the threadpoolctl controller, made on first use (~5 ms: it scans the loaded libraries)
_BLAS_LOCK = threading.Lock()


@contextmanager
def one_blas_thread():
    """Context manager: OpenBLAS on one thread inside it (the previous setting restored on exit, ~20 µs).

    scipy's CARE solver calls OpenBLAS routines (triangular solves) that hand 8×8 problems to a
    worker thread; that thread then busy-waits ~0.1 s for more work, a whole core spinning after
    every design (measured: 2× the CPU of a ``simulate`` call, and a slower integration after it on
    2 shared cores). One thread is also the faster choice at these sizes. The setting is
    process-wide, so callers in other threads wait for the lock (a design takes ~1 ms).
    """
    with _BLAS_LOCK:
        if not _BLAS:
            from threadpoolctl import ThreadpoolController

            _BLAS.append(ThreadpoolController())
        with _BLAS[0].limit(limits=1, user_api="blas"):
            yield


def lqr(A, B, Q=PAPER_Q, R=PAPER_R, *, residual_tol: float = 1e-6):
    """Continuous-time LQR, solved and checked.

    Solves with ``scipy.linalg.solve_continuous_are`` — what python-control's
    ``control.lqr(A, B, Q, R, method="scipy")`` calls, without its ~1 s import (its default slycot
    path failed or returned a wrong K without an error on these badly conditioned problems, see
    FIELD-NOTES) — then
    checks the relative Riccati residual ‖AᵀS + SA − SBR⁻¹BᵀS + Q‖/‖Q‖ and that every closed-loop
    eigenvalue of A − BK has a negative real part (float64). Raises :class:`DesignError` otherwise.

    Returns
    -------
    K : ndarray, shape (2, 8)
        Gain for u = −K x [A/rad, A s/rad].
    S : ndarray, shape (8, 8)
        Riccati solution.
    E : ndarray, shape (8,)
        Closed-loop eigenvalues [1/s].
    """
    A = np.asarray(A, float)
    B = np.asarray(B, float)
    Q = np.asarray(Q, float)
    R = np.asarray(R, float)
    from scipy.linalg import solve_continuous_are

    for name, M in (("Q", Q), ("R", R)):
        if M.ndim != 2 or M.shape[0] != M.shape[1] or not np.allclose(M, M.T):
            raise DesignError(f"CARE solve failed: {name} must be a symmetric square matrix")
    try:
        with one_blas_thread():
            S = solve_continuous_are(A, B, Q, R)
    except (np.linalg.LinAlgError, ValueError) as exc:
        raise DesignError(f"CARE solve failed: {exc}") from None
    S = np.asarray(S, float)
    K = np.linalg.solve(R, B.T @ S)
    res = A.T @ S + S @ A - S @ B @ K + Q
    rel = float(np.linalg.norm(res) / np.linalg.norm(Q))
    E = np.linalg.eigvals(A - B @ K)
    if not np.all(np.isfinite(K)) or rel > residual_tol:
        raise DesignError(f"Riccati residual {rel:.2e} exceeds {residual_tol:.0e}")
    if not np.all(E.real < 0):
        raise DesignError(f"closed loop not stable: max Re(eig) = {E.real.max():.3e}")
    return K, S, E


@dataclass(frozen=True)
class LQRDesign:
    """An LQR design with its checks: gain, Riccati solution, closed-loop eigenvalues, residual."""

    K: np.ndarray
    S: np.ndarray
    E: np.ndarray
    residual: float
    A: np.ndarray
    B: np.ndarray
    point: str
    model: str


#: Named linearisation points (the paper does not say which it used).
OPERATING_POINTS = ("printed_A", "printed_A_theta2_pi2", "rest_zero", "case1_ref")


def operating_point(name: str, params: ArmParams, model: str | ModelSpec = "corrected"):
    """(x_op, u_op, include_gravity) for a named point of :data:`OPERATING_POINTS`.

    - ``printed_A``: the A matrix of Section 4 as printed: no gravity Jacobian, zero velocities,
      p_ij evaluated at θ2 = 0 (x = 0).
    - ``printed_A_theta2_pi2``: same with p_ij at θ2 = π/2 (case-1 reference).
    - ``rest_zero``: full Jacobian at x = 0 (links upright), gravity included.
    - ``case1_ref``: full Jacobian at the case-1 equilibrium (θ1 = π/3, θ2 = π/2, θM shifted by the
      static deflection), gravity included.
    """
    if name == "printed_A":
        return np.zeros(8), np.zeros(2), False
    if name == "printed_A_theta2_pi2":
        x = np.zeros(8)
        x[2] = x[6] = np.pi / 2
        return x, np.zeros(2), False
    if name == "rest_zero":
        return np.zeros(8), np.zeros(2), True
    if name == "case1_ref":
        x, u = dynamics.static_state(np.pi / 3, np.pi / 2, params, model)
        return x, u, True
    raise ParameterError(f"unknown operating point {name!r}; choose from {', '.join(OPERATING_POINTS)}")


_DESIGNS: dict = {}   # (params, model, point, Q, R) -> LQRDesign: see design_lqr
_DESIGNS_MAX = 64


def design_lqr(params: ArmParams | None = None, model: str | ModelSpec = "corrected",
               point: str = "printed_A", Q=PAPER_Q, R=PAPER_R) -> LQRDesign:
    """Design the paper's LQR for ``model`` linearised at a named ``point``; checked (see :func:`lqr`).

    The design is a pure function of its arguments and is cached in-process (~1 ms saved per
    ``simulate`` call: every controller built by name designs on Table 1 unless ``design_params`` is
    given); each call returns its own copies of the arrays.
    """
    params = params or ArmParams()
    spec = resolve_model(model)
    Q, R = np.asarray(Q, float), np.asarray(R, float)
    key = (params, spec, point, Q.shape, Q.tobytes(), R.shape, R.tobytes())
    hit = _DESIGNS.get(key)
    if hit is None:
        x_op, u_op, grav = operating_point(point, params, spec)
        A, B = linearize(params, x_op, u_op, spec, include_gravity=grav)
        K, S, E = lqr(A, B, Q, R)
        res = A.T @ S + S @ A - S @ B @ K + Q
        hit = LQRDesign(K=K, S=S, E=E, residual=float(np.linalg.norm(res) / np.linalg.norm(Q)),
                        A=A, B=B, point=point, model=spec.name)
        if len(_DESIGNS) >= _DESIGNS_MAX:
            _DESIGNS.pop(next(iter(_DESIGNS)))
        _DESIGNS[key] = hit
    return dataclasses.replace(hit, K=hit.K.copy(), S=hit.S.copy(), E=hit.E.copy(), A=hit.A.copy(), B=hit.B.copy())
