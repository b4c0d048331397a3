"""The compiled (CasADi) back end of the analytic model and of the closed loop.

Nothing here restates the arm: :func:`model_function` evaluates
:func:`flexarm_mj.model.arm_terms.state_derivative_terms` (the same source as the numpy fast path
:func:`flexarm_mj.model.dynamics.f`) on CasADi symbols, so the two back ends are one definition;
``tests/test_fast.py`` checks that they agree to 1e-12 at random states. The Jacobians of the arm
(:func:`arm_jacobian`, :func:`jacobian_function`) are CasADi's
automatic differentiation of the same terms; the test keeps a hand-written form as an independent check.

Control laws and references get a symbolic form through :func:`law_form` and
:func:`reference_form`, which ask the object for it: a law's formula is written once, over a
namespace (contract item 9 of :mod:`flexarm_mj.control.base`: ``terms``, ``form_values``,
``form``), a reference's likewise (:class:`flexarm_mj.model.cases.FormReference`: ``angle_terms``), and
evaluated here on CasADi symbols in :data:`CASADI`; the numeric law and reference evaluate the same
function with numpy. A :class:`Form` holds a structural key (what is compiled once and cached), the
numbers that fill it (gains, parameters, set-points — inputs of the compiled function, so a new gain
or parameter set costs no new compilation) and a builder. A law or reference without a form gives
``None`` and a reason, and the engine falls back to scipy Radau (``SimResult.info["fallback"]``).
The reference rates are CasADi derivatives of its angles. This module imports nothing from
:mod:`flexarm_mj.control`: the laws depend on it, not it on them.

CasADi costs ~0.2 s to import; this module is imported only when the fast path is used.
"""

from __future__ import annotations

from dataclasses import dataclass
from functools import lru_cache
from types import SimpleNamespace
from typing import Callable

import casadi as ca
import numpy as np

from flexarm_mj.model import dynamics
from flexarm_mj.model import arm_terms
from flexarm_mj.model.dynamics import CORRECTED, ModelSpec
from flexarm_mj.model.forms import ARM_FIELDS, arm_vector, arm_view

__all__ = ["arm_symbols", "CASADI", "model_function", "jacobian_function", "arm_jacobian", "Form", "law_form", "reference_form", "law_function",
           "reference_function"]

#: The symbolic namespace of the formulas (:mod:`flexarm_mj.model.forms`), on CasADi SX symbols.
CASADI = SimpleNamespace(sin=ca.sin, cos=ca.cos, tanh=ca.tanh, sign=ca.sign, fmin=ca.fmin, fmax=ca.fmax, where=ca.if_else,
                         logical_and=ca.logic_and, logical_or=ca.logic_or)


def arm_symbols(p: ca.SX) -> SimpleNamespace:
    """An object with the attributes of :class:`ArmParams` read from the symbol vector ``p`` (13,)."""
    return arm_view(p)


@lru_cache(maxsize=None)
def model_function(model: ModelSpec = CORRECTED) -> ca.Function:
    """CasADi function ``f(x (8), u (2), p (13)) → ẋ (8)`` of :func:`flexarm_mj.model.dynamics.f`.

    ``p`` is :func:`arm_vector` of the parameters. Built once per model (≈1 ms) and cached.
    """
    x, u, p = ca.SX.sym("x", 8), ca.SX.sym("u", 2), ca.SX.sym("p", len(ARM_FIELDS))
    xd = ca.vertcat(*arm_terms.state_derivative_terms(x, u, arm_symbols(p), model, CASADI))
    return ca.Function(f"f_{model.name}", [x, u, p], [xd], ["x", "u", "p"], ["xdot"])


@lru_cache(maxsize=None)
def jacobian_function(model: ModelSpec = CORRECTED) -> ca.Function:
    """CasADi function ``arm_jacobian(x (8), u (2), p (11)) → (A (8, 8), B (8, 2))``: ∂ẋ/∂x and ∂ẋ/∂u of
    :func:`model_function` by automatic differentiation, dense. Built once per model and cached;
    :func:`arm_jacobian` evaluates it."""
    x, u, p = ca.SX.sym("x", 8), ca.SX.sym("u", 2), ca.SX.sym("p", len(ARM_FIELDS))
    xd = model_function(model)(x, u, p)
    return ca.Function(f"arm_jacobian_{model.name}", [x, u, p],
                       [ca.densify(ca.jacobian(xd, x)), ca.densify(ca.jacobian(xd, u))], ["x", "u", "p"], ["A", "B"])


def arm_jacobian(x, u, params, model: ModelSpec = CORRECTED) -> tuple[np.ndarray, np.ndarray]:
    """Jacobians of :func:`flexarm_mj.model.dynamics.f`: CasADi's automatic differentiation of the same
    terms (:func:`jacobian_function`), so no derivative of the arm is written by hand.

    ``tests/test_fast.py`` keeps a hand-written form as an independent check (they agree to ~1e-16
    relative), ``tests/test_dynamics.py`` checks them against finite differences.

    Parameters
    ----------
    x : array_like, shape (8,)
        State [rad, rad/s].
    u : array_like, shape (2,)
        Motor currents [A].
    params : ArmParams
    model : ModelSpec

    Returns
    -------
    A : ndarray, shape (8, 8)
        ∂f/∂x, gravity and Coriolis terms included.
    B : ndarray, shape (8, 2)
        ∂f/∂u [rad/(s² A)].
    """
    A, B = jacobian_function(model)(x, u, arm_vector(params))
    return A.full(), B.full()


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
        Law: ``build(t, x, z, xr, v) → (u (2,), ż (nz,))`` on CasADi symbols; reference:
        ``build(t, v) → x̃(t) (8,)``. ``v`` is the symbol vector matching ``values``.
    n_states : int
        Internal states of a law (0 for a reference).
    """

    key: tuple
    values: np.ndarray
    build: Callable
    n_states: int = 0


def _column(entries) -> ca.SX:
    """A column of entries (symbols or numbers)."""
    return ca.vertcat(*(e if isinstance(e, ca.SX) else ca.SX(float(e)) for e in entries))


def _kind(obj) -> str:
    return f"{type(obj).__module__}.{type(obj).__qualname__}"


def law_form(law) -> tuple[Form | None, str]:
    """The symbolic :class:`Form` of a control law, or ``(None, reason)`` when it has none.

    The law gives it (contract item 9 of :mod:`flexarm_mj.control.base`): its ``terms`` evaluated
    on symbols in :data:`CASADI`, its ``form()`` key (prefixed by the law's class) and numbers.
    """
    label = f"controller {getattr(law, 'name', type(law).__name__)!r} ({type(law).__name__}) has no symbolic form"
    if not callable(getattr(law, "form", None)) or not callable(getattr(law, "terms", None)):
        return None, f"{label}: it defines no form() and terms(t, x, z, xr, v, xp)"
    key, values = law.form()
    if key is None:
        return None, f"{label}: {values}"
    nz = int(law.n_states)

    def build(t, x, z, xr, v):
        u, zd = law.terms(t, x, z, xr, v, CASADI)
        return _column(u), (_column(zd) if nz else ca.SX(0, 1))

    return Form((_kind(law), key), np.asarray(values, float).reshape(-1), build, nz), ""


def reference_form(ref) -> tuple[Form | None, str]:
    """The symbolic :class:`Form` of a case reference x̃(t), or ``(None, reason)``.

    The reference gives it (:class:`flexarm_mj.model.cases.FormReference`): its ``angle_terms`` of order 0
    on symbols; the rates in x̃ are their CasADi derivatives with respect to t.
    """
    if not callable(getattr(ref, "form", None)) or not callable(getattr(ref, "angle_terms", None)):
        return None, f"reference {type(ref).__name__} has no symbolic form: it defines no form() and angle_terms()"
    key, values = ref.form()
    if key is None:
        return None, values

    def build(t, v):
        a = _column(ref.angle_terms(t, 0, v, CASADI))
        da = ca.jacobian(a, t)
        return ca.vertcat(*(e for i in range(4) for e in (a[i], da[i])))

    return Form((_kind(ref), key), np.asarray(values, float).reshape(-1), build), ""


_LAWS: dict = {}


def law_function(form: Form) -> ca.Function:
    """CasADi function ``law(t, x (8), z (nz), x̃ (8), v) → (u (2) [A], ż (nz))`` of a law's :class:`Form`.

    Cached in-process by the form's key.
    """
    key = (form.key, form.values.size, form.n_states)
    if key not in _LAWS:
        nz = form.n_states
        t, x, z, xr = ca.SX.sym("t"), ca.SX.sym("x", 8), ca.SX.sym("z", nz), ca.SX.sym("xr", 8)
        v = ca.SX.sym("v", form.values.size)
        u, zd = form.build(t, x, z, xr, v)
        _LAWS[key] = ca.Function("law", [t, x, z, xr, v], [u, zd], ["t", "x", "z", "xr", "v"], ["u", "zdot"])
    return _LAWS[key]


def reference_function(form: Form) -> ca.Function:
    """CasADi function ``ref(t, v) → (x̃ (8), dx̃/dt (8))`` of a reference's :class:`Form` (rate by AD)."""
    t, v = ca.SX.sym("t"), ca.SX.sym("v", form.values.size)
    xr = form.build(t, v)
    return ca.Function("ref", [t, v], [xr, ca.jacobian(xr, t)], ["t", "v"], ["xr", "xrdot"])
