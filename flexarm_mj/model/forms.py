"""What a formula written once over a namespace needs around it: the vector of its numbers, views into it.

A control law (contract item 9 of :mod:`flexarm_mj.control.base`) or a reference
(:class:`flexarm_mj.model.cases.FormReference`) writes its formula once, as a function of *entries* —
floats, numpy arrays of one batch shape, or CasADi symbols — and of ``v``, the vector of its
numbers (gains, parameters, set-points), over a namespace ``xp``:

- numeric: ``xp =`` :data:`MATH` on floats (one sample) or :data:`NUMPY` on arrays of shape (N,)
  (N samples, e.g. the columns of an (N, 8) state array), ``v`` a list of floats
  (:func:`numeric_values`);
- symbolic: ``xp = flexarm_mj.model.symbolic.CASADI``, ``v`` and the entries CasADi symbols; ``v`` is then
  an input of the compiled function, so a new gain or parameter set costs no new compilation.

``xp`` provides ``sin``, ``cos``, ``tanh``, ``sign``, ``fmin``, ``fmax``, ``where(cond, a, b)``,
``logical_and`` and ``logical_or``; the arm's formulas (:mod:`flexarm_mj.model.arm_terms`) take the
same namespaces (:data:`NUMPY` maps them to numpy, with NaN-propagating ``minimum``/``maximum`` as
``np.clip`` has; the CasADi namespace to ``fmin``, ``if_else``, ``logic_and``, …).
Structure (which feedforward, whether there is an inductance, how many profile points) is read from
the object's attributes in plain Python and belongs in the form's key; numbers are read from ``v``.
"""

from __future__ import annotations

import dataclasses
import math
import operator
from types import SimpleNamespace

import numpy as np

from flexarm_mj.model.params import ArmParams

__all__ = ["NUMPY", "MATH", "ARM_FIELDS", "arm_vector", "arm_view", "rows", "matvec", "clip", "numeric_values", "entries",
           "columns"]

#: The numeric namespace of the formulas (a NaN stays NaN through ``fmin``/``fmax``, as through ``np.clip``).
NUMPY = SimpleNamespace(sin=np.sin, cos=np.cos, tanh=np.tanh, sign=np.sign, fmin=np.minimum, fmax=np.maximum,
                        where=np.where, logical_and=np.logical_and, logical_or=np.logical_or)


def _fmin(a, b):
    return b if b < a else a if a <= b else math.nan


def _fmax(a, b):
    return b if b > a else a if a >= b else math.nan


def _sign(a):
    return 1.0 if a > 0 else -1.0 if a < 0 else a * 0.0          # 0 → 0, NaN → NaN (as np.sign)


#: The same on Python floats only, for one sample (the scipy right-hand side evaluates a law and a
#: reference per call: numpy's ufuncs cost ~1 µs per call on a float, ``math`` ~50 ns).
MATH = SimpleNamespace(sin=math.sin, cos=math.cos, tanh=math.tanh, sign=_sign, fmin=_fmin, fmax=_fmax,
                       where=lambda c, a, b: a if c else b,
                       logical_and=lambda a, b: bool(a and b), logical_or=lambda a, b: bool(a or b))

#: Order of the arm parameters in a values vector (and in the compiled functions' parameter input).
ARM_FIELDS = tuple(f.name for f in dataclasses.fields(ArmParams))


_ARM_GET = operator.attrgetter(*ARM_FIELDS)


def arm_vector(params) -> np.ndarray:
    """The parameters as a vector in :data:`ARM_FIELDS` order, shape (len(ARM_FIELDS),) = (13,) [SI units]."""
    return np.array(_ARM_GET(params), float)


def arm_view(v, offset: int = 0) -> SimpleNamespace:
    """An object with the attributes of :class:`ArmParams` read from ``v[offset:offset + len(ARM_FIELDS)]``
    (floats or symbols), as the formulas of :mod:`flexarm_mj.model.arm_terms` take them."""
    return SimpleNamespace(**{k: v[offset + i] for i, k in enumerate(ARM_FIELDS)})


def rows(v, offset: int, n: int, m: int) -> list:
    """An (n, m) matrix stored row-major in ``v[offset:offset + n·m]``, as n lists of m entries."""
    if isinstance(v, list):
        return [v[offset + i * m:offset + (i + 1) * m] for i in range(n)]
    return [[v[offset + i * m + j] for j in range(m)] for i in range(n)]


def matvec(A, e) -> tuple:
    """A e for A given as rows of entries (:func:`rows`) and a sequence of entries e; a tuple."""
    return tuple(sum(map(operator.mul, row, e)) for row in A)


def clip(a, lo, hi, xp):
    """a clipped to [lo, hi], elementwise in ``xp`` (= ``np.clip`` on numbers)."""
    return xp.fmin(xp.fmax(a, lo), hi)


def numeric_values(values) -> list:
    """A values vector as a list of Python floats (the fast form for the numeric evaluation)."""
    return np.asarray(values, float).reshape(-1).tolist()


def entries(x, n: int) -> list:
    """The n entries of one sample ``x`` (n,) as Python floats (NaN for ``x = None``: an input the
    law does not read, e.g. the reference of ``flat``)."""
    return [float("nan")] * n if x is None else np.asarray(x, float).reshape(n).tolist()


def columns(X, N: int, n: int) -> np.ndarray:
    """N samples ``X`` (N, n) as n entries of shape (N,) (the transposed array, indexed by entry;
    NaN for ``X = None``)."""
    return np.full((n, N), np.nan) if X is None else np.asarray(X, float).reshape(N, n).T
