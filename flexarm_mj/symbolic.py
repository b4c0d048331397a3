"""The compiled (CasADi) back end of the analytic model and of the closed loop.

Nothing here restates the arm: :func:`model_function` evaluates
:func:`flexarm_mj.dynamics.state_derivative_terms` (the same source as the numpy fast path
:func:`flexarm_mj.dynamics.f`) on CasADi symbols, so the two back ends are one definition;
``tests/test_fast.py`` checks that they agree to 1e-12 at random states, and that the CasADi
Jacobian (by automatic differentiation) equals the hand-written :func:`flexarm_mj.dynamics.jacobian`.

Control laws and references get a symbolic form through :func:`law_form` and
:func:`reference_form`: a structural key (what is compiled once and cached), the numbers that
fill it (gains, parameters, set-points — inputs of the compiled function, so a new gain or
parameter set costs no new compilation) and a builder. Covered: the paper's ``pd``, ``pd_ff``,
``pid_ff`` (:class:`~flexarm_mj.control.linear.Controller`, every feedforward reading) and ``gc``
(:class:`~flexarm_mj.control.gc.GravityCompensation`); the constant (case 1) and rotating (case 2)
references. Anything else returns ``None`` and a reason, and the engine falls back to scipy Radau
(``SimResult.info["fallback"]``). The builders use the gravity and mass-matrix term functions of
:mod:`flexarm_mj.dynamics`, and CasADi's automatic differentiation for every derivative
(∂g/∂θ of ``gc``, the reference rates), so no formula is written twice.

CasADi costs ~0.2 s to import; this module is imported only when the fast path is used.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass
from functools import lru_cache
from types import SimpleNamespace
from typing import Callable

import casadi as ca
import numpy as np

from . import dynamics
from .cases import ConstantReference, Reference, RotatingReference
from .control.gc import GravityCompensation
from .control.linear import Controller
from .dynamics import CORRECTED, ModelSpec
from .names import POS
from .params import ArmParams

__all__ = ["ARM_FIELDS", "arm_vector", "arm_symbols", "model_function", "Form", "law_form", "reference_form",
           "law_function", "reference_function"]

#: Order of the arm parameters in the parameter vector of the compiled functions.
ARM_FIELDS = tuple(f.name for f in dataclasses.fields(ArmParams))


def arm_vector(params: ArmParams) -> np.ndarray:
    """The parameters as a vector in :data:`ARM_FIELDS` order, shape (11,) [SI units]."""
    return np.array([getattr(params, k) for k in ARM_FIELDS], float)


def arm_symbols(p: ca.SX) -> SimpleNamespace:
    """An object with the attributes of :class:`ArmParams` read from the symbol vector ``p`` (11,)."""
    return SimpleNamespace(**{k: p[i] for i, k in enumerate(ARM_FIELDS)})


@lru_cache(maxsize=None)
def model_function(model: ModelSpec = CORRECTED) -> ca.Function:
    """CasADi function ``f(x (8), u (2), p (11)) → ẋ (8)`` of :func:`flexarm_mj.dynamics.f`.

    ``p`` is :func:`arm_vector` of the parameters. Built once per model (≈1 ms) and cached.
    """
    x, u, p = ca.SX.sym("x", 8), ca.SX.sym("u", 2), ca.SX.sym("p", len(ARM_FIELDS))
    xd = ca.vertcat(*dynamics.state_derivative_terms(x, u, arm_symbols(p), model, ca))
    return ca.Function(f"f_{model.name}", [x, u, p], [xd], ["x", "u", "p"], ["xdot"])


@dataclass(frozen=True)
class Form:
    """Symbolic form of a control law or a reference.

    Attributes
    ----------
    key : tuple
        Hashable structure: equal keys compile to the same function.
    values : ndarray, shape (n,)
        The numbers that fill the structure (gains, parameters, set-points).
    build : callable
        Law: ``build(x, z, xr, v) → (u (2,), ż (nz,))`` on CasADi symbols; reference:
        ``build(t, v) → x̃(t) (8,)``. ``v`` is the symbol vector matching ``values``.
    n_states : int
        Internal states of a law (0 for a reference).
    """

    key: tuple
    values: np.ndarray
    build: Callable
    n_states: int = 0


def _linear_form(law: Controller) -> Form:
    nz, ff = law.n_states, law.feedforward
    ff_model = CORRECTED if ff == "eq14_minv" else law.model
    values = [law.K.ravel()] + ([law.Ki.ravel()] if nz else []) + ([arm_vector(law.params)] if ff else [])

    def build(x, z, xr, v):
        K = ca.reshape(v[:16], 8, 2).T          # row-major (2, 8)
        u = ca.mtimes(K, xr - x)
        if ff is not None:
            pf = arm_symbols(v[v.numel() - len(ARM_FIELDS):])
            g = ca.vertcat(*dynamics.gravity_terms(x[0], x[2], pf, ca))
            if ff == "physical":
                u = u + g / pf.kt
            else:
                p11, p12, p21, p22 = dynamics.inverse_terms(x[2], pf, ff_model, ca)
                u = u + ca.vertcat(p11 * g[0] + p12 * g[1], p21 * g[0] + p22 * g[1])
        if not nz:
            return u, ca.SX(0, 1)
        Ki = ca.reshape(v[16:24], 4, 2).T
        return u + z, ca.mtimes(Ki, xr[POS] - x[POS])

    return Form(("linear", ff, nz, ff_model if ff in ("eq14", "eq14_minv") else None), np.concatenate(values),
                build, nz)


def _gc_form(law: GravityCompensation) -> Form:
    def build(x, z, xr, v):
        K = ca.reshape(v[:16], 8, 2).T
        p = arm_symbols(v[16:])
        g = ca.vertcat(*dynamics.gravity_terms(xr[0], xr[2], p, ca))
        gdot = ca.mtimes(ca.jacobian(g, ca.vertcat(xr[0], xr[2])), ca.vertcat(xr[1], xr[3]))
        xs = ca.vertcat(xr[0], xr[1], xr[2], xr[3], xr[0] + g[0] / p.ks, xr[1] + gdot[0] / p.ks,
                        xr[2] + g[1] / p.ks, xr[3] + gdot[1] / p.ks)
        return ca.mtimes(K, xs - x) + g / p.kt, ca.SX(0, 1)

    return Form(("gc",), np.concatenate([law.K.ravel(), arm_vector(law.params)]), build, 0)


def law_form(law) -> tuple[Form | None, str]:
    """The symbolic :class:`Form` of a control law, or ``(None, reason)`` when it has none."""
    if type(law) is Controller:
        return _linear_form(law), ""
    if type(law) is GravityCompensation:
        return _gc_form(law), ""
    return None, f"controller {getattr(law, 'name', type(law).__name__)!r} ({type(law).__name__}) has no symbolic form"


def reference_form(ref: Reference) -> tuple[Form | None, str]:
    """The symbolic :class:`Form` of a case reference x̃(t), or ``(None, reason)``."""
    if type(ref) is ConstantReference:
        def build(t, v):
            return ca.vertcat(v[0], 0, v[1], 0, v[0], 0, v[1], 0)

        return Form(("constant",), np.array([ref.link1, ref.link2], float), build), ""
    if type(ref) is RotatingReference:
        def build(t, v):
            r, dr = ca.sin(t) + t, ca.cos(t) + 1
            return ca.vertcat(v[0], 0, r, dr, v[0], 0, r, dr)

        return Form(("rotating",), np.array([ref.link1], float), build), ""
    return None, f"reference {type(ref).__name__} has no symbolic form"


_LAWS: dict = {}


def law_function(form: Form) -> ca.Function:
    """CasADi function ``law(x (8), z (nz), x̃ (8), v) → (u (2) [A], ż (nz))`` of a law's :class:`Form`.

    Cached in-process by the form's key.
    """
    key = (form.key, form.values.size, form.n_states)
    if key not in _LAWS:
        nz = form.n_states
        x, z, xr, v = ca.SX.sym("x", 8), ca.SX.sym("z", nz), ca.SX.sym("xr", 8), ca.SX.sym("v", form.values.size)
        u, zd = form.build(x, z, xr, v)
        _LAWS[key] = ca.Function("law", [x, z, xr, v], [u, zd], ["x", "z", "xr", "v"], ["u", "zdot"])
    return _LAWS[key]


def reference_function(form: Form) -> ca.Function:
    """CasADi function ``ref(t, v) → (x̃ (8), dx̃/dt (8))`` of a reference's :class:`Form` (rate by AD)."""
    t, v = ca.SX.sym("t"), ca.SX.sym("v", form.values.size)
    xr = form.build(t, v)
    return ca.Function("ref", [t, v], [xr, ca.jacobian(xr, t)], ["t", "v"], ["xr", "xrdot"])
