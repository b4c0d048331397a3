"""The cases: the paper's two (fixed points; rotating link 2) and case 3 (link 2 spun by a voltage-driven
motor); references with analytic time derivatives, the smooth start, initial state, duration, default parameters."""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass

import numpy as np

from flexarm_mj.errors import ParameterError
from flexarm_mj.model.forms import MATH, NUMPY
from flexarm_mj.model.params import ArmParams, variant

__all__ = ["Reference", "FormReference", "ConstantReference", "RotatingReference", "RegulateLink1Reference", "BlendedReference",
           "quintic_blend", "quintic_terms", "smooth_start", "Case", "CASES", "get_case"]


class Reference:
    """A reference trajectory for the four angles (θ1, θ2, θM1, θM2).

    Subclasses implement :meth:`angles` (the k-th time derivative of the four reference angles).
    :meth:`value` gives the full 8-vector x̃ of the paper (positions and their rates). A reference
    with a symbolic form (what the compiled engines need) derives from :class:`FormReference`.
    """

    #: The period [s] of what the reference asks of the arm (its motion and so its torques), or None
    #: when it has none (set-points): a controller with an internal model of it (the lab law's
    #: resonators) rejects the periodic error a model mismatch leaves.
    period = None

    def angles(self, t: float, order: int = 0) -> np.ndarray:
        """k-th time derivative of [θ̃1, θ̃2, θ̃M1, θ̃M2] at t, shape (4,) [rad/s^k]."""
        raise NotImplementedError

    def angles_at(self, t: np.ndarray, order: int = 0) -> np.ndarray:
        """:meth:`angles` at each time of ``t`` (N,), shape (N, 4)."""
        return np.array([self.angles(float(ti), order) for ti in np.atleast_1d(t)]).reshape(-1, 4)

    def value(self, t: float) -> np.ndarray:
        """x̃(t) = [θ̃1, θ̃̇1, θ̃2, θ̃̇2, θ̃M1, θ̃̇M1, θ̃M2, θ̃̇M2], shape (8,)."""
        out = np.empty(8)
        out[0::2] = self.angles(t, 0)
        out[1::2] = self.angles(t, 1)
        return out

    def values(self, t: np.ndarray) -> np.ndarray:
        """x̃ at each time of ``t`` (N,), shape (N, 8)."""
        return np.array([self.value(float(ti)) for ti in np.atleast_1d(t)]).reshape(-1, 8)

    def form_values(self) -> tuple:
        """The numbers of :meth:`angle_terms` (none: this reference is evaluated through :meth:`angles`)."""
        return ()

    def form(self):
        """``(key, values)`` of the symbolic form, or ``(None, reason)`` (see :class:`FormReference`)."""
        return None, (f"reference {type(self).__name__} has no symbolic form: it defines no "
                      "angle_terms(t, order, v, xp) (derive it from FormReference)")

    def angle_terms(self, t, order: int, v, xp):
        """The four angles' ``order``-th derivatives at t as entries; here numerically, through :meth:`angles_at`
        (numpy only: ``v`` and ``xp`` are unused). A :class:`FormReference` writes them over ``xp``."""
        a = self.angles_at(t, order)
        return tuple(a[:, i] if np.ndim(t) else a[0, i] for i in range(4))


class FormReference(Reference):
    """A reference written once over a namespace: :meth:`angle_terms` (``order``-th time derivatives
    of the four angles, from the numbers ``v`` = :meth:`form_values`, in ``xp``: numpy or
    :data:`flexarm_mj.model.symbolic.CASADI`; see :mod:`flexarm_mj.model.forms`) is the single source of
    :meth:`angles`, :meth:`angles_at`, :meth:`value`, :meth:`values` and of the compiled reference
    (:func:`flexarm_mj.model.symbolic.reference_form`, whose rates are the CasADi derivatives of order 0).

    A subclass defines ``angle_terms``, ``form_values`` and ``form_key`` (its structure, hashable).
    """

    form_key = ()

    def form(self):
        return (type(self).__name__, *self.form_key), self.form_values()

    def angles(self, t: float, order: int = 0) -> np.ndarray:
        return np.array([float(e) for e in self.angle_terms(float(t), order, list(self.form_values()), MATH)])

    def angles_at(self, t, order: int = 0) -> np.ndarray:
        t = np.atleast_1d(np.asarray(t, float))
        a = self.angle_terms(t, order, list(self.form_values()), NUMPY)
        return np.column_stack([np.broadcast_to(np.asarray(e, float), t.shape) for e in a])

    def value(self, t: float) -> np.ndarray:
        out = np.empty(8)
        out[0::2] = self.angles(t, 0)
        out[1::2] = self.angles(t, 1)
        return out

    def values(self, t) -> np.ndarray:
        t = np.atleast_1d(np.asarray(t, float))
        out = np.empty((t.size, 8))
        out[:, 0::2] = self.angles_at(t, 0)
        out[:, 1::2] = self.angles_at(t, 1)
        return out


@dataclass(frozen=True)
class ConstantReference(FormReference):
    """Fixed set-points θ̃1 = θ̃M1 = ``link1``, θ̃2 = θ̃M2 = ``link2`` [rad]."""

    link1: float
    link2: float

    def form_values(self) -> tuple:
        return (self.link1, self.link2)

    def angle_terms(self, t, order: int, v, xp):
        if order == 0:
            return v[0], v[1], v[0], v[1]
        return 0.0, 0.0, 0.0, 0.0


@dataclass(frozen=True)
class RotatingReference(FormReference):
    """Case 2: θ̃1 = θ̃M1 = ``link1`` fixed, θ̃2 = θ̃M2 = sin(t) + t (the rotating unbalanced link).

    Its period is 2π s: the rates, and every torque (gravity on the link at θ1 + θ2 = θ1 + t + sin t
    included), repeat after 2π s of time and one turn of link 2."""

    link1: float
    period = 2.0 * math.pi

    def form_values(self) -> tuple:
        return (self.link1,)

    def angle_terms(self, t, order: int, v, xp):
        if order < 0:
            raise ParameterError("derivative order must be >= 0")
        k = order % 4
        s = xp.sin(t) if k % 2 == 0 else xp.cos(t)
        s = -s if k >= 2 else s
        r = s + (t if order == 0 else 1.0 if order == 1 else 0.0)
        if order == 0:
            return v[0], r, v[0], r
        return 0.0, r, 0.0, r


@dataclass(frozen=True)
class Case:
    """A simulation case: reference, initial state, duration and default parameters."""

    name: str
    description: str
    reference: Reference
    duration: float = 20.0
    x0: tuple = (0.0,) * 8
    default_variant: str | None = None
    table: str = ""

    def default_params(self) -> ArmParams:
        """Parameters used when the user gives none (case 2: the paper's first variant)."""
        return variant(self.default_variant) if self.default_variant else ArmParams()


@dataclass(frozen=True)
class RegulateLink1Reference(FormReference):
    """Case 3: θ̃1 = θ̃M1 = ``link1`` fixed; link 2 has no reference (its entries are 0 and not errors)."""

    link1: float

    def form_values(self) -> tuple:
        return (self.link1,)

    def angle_terms(self, t, order: int, v, xp):
        if order == 0:
            return v[0], 0.0, v[0], 0.0
        return 0.0, 0.0, 0.0, 0.0


def quintic_terms(t, duration, order: int, xp):
    """:func:`quintic_blend` over the namespace ``xp`` (the clip by ``fmin``/``fmax``, the ends by ``where``)."""
    tau = xp.fmin(xp.fmax(t / duration, 0.0), 1.0)
    if order == 0:
        return tau ** 3 * (10.0 - 15.0 * tau + 6.0 * tau * tau)
    if order == 1:
        v = 30.0 * tau ** 2 * (1.0 - tau) ** 2 / duration
    elif order == 2:
        v = 60.0 * tau * (1.0 - tau) * (1.0 - 2.0 * tau) / duration ** 2
    elif order == 3:
        v = (60.0 - 360.0 * tau + 360.0 * tau * tau) / duration ** 3
    else:
        raise ParameterError(f"quintic_blend supports derivative orders 0..3, got {order}")
    return xp.where(xp.logical_and(t > 0.0, t < duration), v, 0.0)


def quintic_blend(t, duration: float, order: int = 0) -> np.ndarray:
    """k-th time derivative of the quintic blend s(t) = 10τ³ − 15τ⁴ + 6τ⁵, τ = t/duration ∈ [0, 1].

    s rises from 0 (t ≤ 0) to 1 (t ≥ duration) with zero velocity and acceleration at both ends;
    shape of ``t`` [1/s^k]. Orders 0–3 (the jerk jumps by ±60/duration³ at the ends).
    (:func:`quintic_terms` with numpy.)
    """
    return np.asarray(quintic_terms(np.asarray(t, float), duration, order, NUMPY), float)


@dataclass(frozen=True)
class BlendedReference(FormReference):
    """Smooth start: r(t) = (1 − s(t)) r0 + s(t) base(t) with the quintic blend s over [0, ``duration``].

    From the rest pose ``start`` (the four angles of x(0), held still) into the case's ``base``
    reference; after ``duration`` it is ``base`` exactly. Derivatives up to the 3rd are analytic
    (Leibniz rule), as the ``flat`` feedforward needs: r⁽ᵏ⁾ = Σⱼ C(k, j) s⁽ʲ⁾ (base − r0)⁽ᵏ⁻ʲ⁾ + r0·[k = 0].

    Parameters
    ----------
    base : Reference
    start : tuple of 4 floats
        [θ1, θ2, θM1, θM2] at rest at t = 0 [rad].
    duration : float
        Blend time [s], > 0.
    """

    base: Reference
    start: tuple
    duration: float

    @property
    def period(self):
        """The base's period (after the blend the reference is the base)."""
        return self.base.period

    def __post_init__(self):
        if not (isinstance(self.duration, (int, float)) and math.isfinite(self.duration) and self.duration > 0):
            raise ParameterError(f"start_time must be a finite number > 0 [s], got {self.duration!r}")
        if np.shape(self.start) != (4,):
            raise ParameterError(f"start must hold 4 angles [rad], got shape {np.shape(self.start)}")

    def form(self):
        key, values = self.base.form()
        if key is None:
            return None, f"its base {values}"
        return ("BlendedReference", key), self.form_values()

    def form_values(self) -> tuple:
        """v = [base's numbers, start (4) [rad], duration [s]]."""
        return (*self.base.form_values(), *self.start, self.duration)

    def angle_terms(self, t, order: int, v, xp):
        if not 0 <= order <= 3:
            raise ParameterError(f"BlendedReference supports derivative orders 0..3, got {order}")
        nb = len(self.base.form_values())
        vb, r0, duration = v[:nb], [v[nb + i] for i in range(4)], v[nb + 4]
        out = [0.0, 0.0, 0.0, 0.0]
        for j in range(order + 1):
            s = quintic_terms(t, duration, j, xp)
            base = self.base.angle_terms(t, order - j, vb, xp)
            c = math.comb(order, j)
            out = [o + c * s * (b - r if order == j else b) for o, b, r in zip(out, base, r0)]
        if order == 0:
            out = [o + r for o, r in zip(out, r0)]
        return tuple(out)


def smooth_start(case: "Case", start_time: float) -> "Case":
    """``case`` with its reference blended from the rest pose x(0) over ``start_time`` [s] (see
    :class:`BlendedReference`); the case keeps its name, x(0) and defaults."""
    x0 = np.asarray(case.x0, float)
    if np.any(x0[1::2] != 0):
        raise ParameterError("smooth_start needs a case starting at rest (zero velocities in x0)")
    ref = BlendedReference(case.reference, tuple(x0[0::2]), start_time)
    return dataclasses.replace(case, reference=ref)


CASES = {
    "case1": Case("case1", "two links at fixed points (Section 4.1)",
                  ConstantReference(math.pi / 3, math.pi / 2), table="Table 2"),
    "case2": Case("case2", "link 1 fixed, link 2 rotating: x̃3 = x̃7 = sin t + t (Section 4.2)",
                  RotatingReference(math.pi / 3), default_variant="L2_0.05_M2_1", table="Tables 3-6"),
    "case3": Case("case3", "link 1 fixed, link 2 spun by a voltage-driven motor (energy-limited source)",
                  RegulateLink1Reference(math.pi / 3), default_variant="L2_0.05_M2_1", table="beyond the paper"),
}


def get_case(case: str | Case) -> Case:
    """Look a case up by name (a key of :data:`CASES`: ``"case1"``, ``"case2"``, ``"case3"``) or pass a :class:`Case` through."""
    if isinstance(case, Case):
        return case
    if not isinstance(case, str) or case not in CASES:
        raise ParameterError(f"unknown case {case!r}; choose from {', '.join(CASES)}")
    return CASES[case]
