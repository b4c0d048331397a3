"""The cases: the paper's two (fixed points; rotating link 2) and case 3 (link 2 spun by a voltage-driven
motor); references with analytic time derivatives, the smooth start, initial state, duration, default parameters."""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass

import numpy as np

from .params import ArmParams, ParameterError, variant

__all__ = ["Reference", "ConstantReference", "RotatingReference", "RegulateLink1Reference", "BlendedReference",
           "quintic_blend", "smooth_start", "Case", "CASES", "get_case"]


class Reference:
    """A reference trajectory for the four angles (θ1, θ2, θM1, θM2).

    Subclasses implement :meth:`angles` (the k-th time derivative of the four reference angles).
    :meth:`value` gives the full 8-vector x̃ of the paper (positions and their rates).
    """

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


@dataclass(frozen=True)
class ConstantReference(Reference):
    """Fixed set-points θ̃1 = θ̃M1 = ``link1``, θ̃2 = θ̃M2 = ``link2`` [rad]."""

    link1: float
    link2: float

    def angles(self, t: float, order: int = 0) -> np.ndarray:
        if order == 0:
            return np.array([self.link1, self.link2, self.link1, self.link2])
        return np.zeros(4)

    def angles_at(self, t, order: int = 0) -> np.ndarray:
        n = np.size(t)
        return np.tile(self.angles(0.0, order), (n, 1))

    def value(self, t: float) -> np.ndarray:
        return np.array([self.link1, 0.0, self.link2, 0.0, self.link1, 0.0, self.link2, 0.0])

    def values(self, t: np.ndarray) -> np.ndarray:
        return np.tile(self.value(0.0), (np.size(t), 1))


@dataclass(frozen=True)
class RotatingReference(Reference):
    """Case 2: θ̃1 = θ̃M1 = ``link1`` fixed, θ̃2 = θ̃M2 = sin(t) + t (the rotating unbalanced link)."""

    link1: float

    def angles(self, t: float, order: int = 0) -> np.ndarray:
        if order < 0:
            raise ParameterError("derivative order must be >= 0")
        k = order % 4
        s = (math.sin(t), math.cos(t), -math.sin(t), -math.cos(t))[k]
        r = s + (t if order == 0 else 1.0 if order == 1 else 0.0)
        if order == 0:
            return np.array([self.link1, r, self.link1, r])
        return np.array([0.0, r, 0.0, r])

    def angles_at(self, t: np.ndarray, order: int = 0) -> np.ndarray:
        t = np.atleast_1d(np.asarray(t, float))
        k = order % 4
        s = (np.sin(t), np.cos(t), -np.sin(t), -np.cos(t))[k]
        r = s + (t if order == 0 else 1.0 if order == 1 else 0.0)
        out = np.zeros((t.size, 4))
        out[:, 1] = out[:, 3] = r
        if order == 0:
            out[:, 0] = out[:, 2] = self.link1
        return out

    def value(self, t: float) -> np.ndarray:
        r, dr = math.sin(t) + t, math.cos(t) + 1.0
        return np.array([self.link1, 0.0, r, dr, self.link1, 0.0, r, dr])

    def values(self, t: np.ndarray) -> np.ndarray:
        t = np.atleast_1d(np.asarray(t, float))
        out = np.zeros((t.size, 8))
        out[:, 0] = out[:, 4] = self.link1
        out[:, 2] = out[:, 6] = np.sin(t) + t
        out[:, 3] = out[:, 7] = np.cos(t) + 1.0
        return out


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
class RegulateLink1Reference(Reference):
    """Case 3: θ̃1 = θ̃M1 = ``link1`` fixed; link 2 has no reference (its entries are 0 and not errors)."""

    link1: float

    def angles(self, t: float, order: int = 0) -> np.ndarray:
        if order == 0:
            return np.array([self.link1, 0.0, self.link1, 0.0])
        return np.zeros(4)


def quintic_blend(t, duration: float, order: int = 0) -> np.ndarray:
    """k-th time derivative of the quintic blend s(t) = 10τ³ − 15τ⁴ + 6τ⁵, τ = t/duration ∈ [0, 1].

    s rises from 0 (t ≤ 0) to 1 (t ≥ duration) with zero velocity and acceleration at both ends;
    shape of ``t`` [1/s^k]. Orders 0–3 (the jerk jumps by ±60/duration³ at the ends).
    """
    t = np.asarray(t, float)
    tau = np.clip(t / duration, 0.0, 1.0)
    inside = (t > 0.0) & (t < duration)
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
    return np.where(inside, v, 0.0)


@dataclass(frozen=True)
class BlendedReference(Reference):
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

    def __post_init__(self):
        if not (isinstance(self.duration, (int, float)) and math.isfinite(self.duration) and self.duration > 0):
            raise ParameterError(f"start_time must be a finite number > 0 [s], got {self.duration!r}")
        if np.shape(self.start) != (4,):
            raise ParameterError(f"start must hold 4 angles [rad], got shape {np.shape(self.start)}")

    def angles_at(self, t, order: int = 0) -> np.ndarray:
        t = np.atleast_1d(np.asarray(t, float))
        if not 0 <= order <= 3:
            raise ParameterError(f"BlendedReference supports derivative orders 0..3, got {order}")
        r0 = np.asarray(self.start, float)
        out = np.zeros((t.size, 4))
        for j in range(min(order, 3) + 1):
            base = self.base.angles_at(t, order - j)
            diff = base - r0 if order == j else base
            out += math.comb(order, j) * quintic_blend(t, self.duration, j)[:, None] * diff
        if order == 0:
            out += r0
        return out

    def angles(self, t: float, order: int = 0) -> np.ndarray:
        return self.angles_at(np.array([t]), order)[0]

    def values(self, t) -> np.ndarray:
        t = np.atleast_1d(np.asarray(t, float))
        out = np.empty((t.size, 8))
        out[:, 0::2] = self.angles_at(t, 0)
        out[:, 1::2] = self.angles_at(t, 1)
        return out

    def value(self, t: float) -> np.ndarray:
        return self.values(np.array([t]))[0]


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
    if case not in CASES:
        raise ParameterError(f"unknown case {case!r}; choose from {', '.join(CASES)}")
    return CASES[case]
