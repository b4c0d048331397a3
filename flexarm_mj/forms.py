"""What a formula written once over a namespace needs around it: the vector of its numbers, views into it.

A control law (contract item 9 of :mod:`flexarm_mj.control.base`) or a reference
(:class:`flexarm_mj.cases.FormReference`) writes its formula once, as a function of *entries* —
floats, numpy arrays of one batch shape, or CasADi symbols — and of ``v``, the vector of its
numbers (gains, parameters, set-points), over a namespace ``xp``:

- numeric: ``xp =`` :data:`NUMPY`, ``v`` a list of floats (:func:`numeric_values`), the entries floats (one
  sample) or arrays of shape (N,) (N samples, e.g. the columns of an (N, 8) state array);
- symbolic: ``xp = flexarm_mj.symbolic.CASADI``, ``v`` and the entries CasADi symbols; ``v`` is then
  an input of the compiled function, so a new gain or parameter set costs no new compilation.

``xp`` provides ``sin``, ``cos``, ``fmin``, ``fmax``, ``where(cond, a, b)``, ``logical_and`` and
``logical_or`` (:data:`NUMPY` maps them to numpy, with NaN-propagating ``minimum``/``maximum`` as
``np.clip`` has; the CasADi namespace to ``fmin``, ``if_else``, ``logic_and``, …).
Structure (which feedforward, whether there is an inductance, how many profile points) is read from
the object's attributes in plain Python and belongs in the form's key; numbers are read from ``v``.
"""

from __future__ import annotations

import dataclasses
from types import SimpleNamespace

import numpy as np

from .params import ArmParams

__all__ = ["NUMPY", "ARM_FIELDS", "arm_vector", "arm_view", "rows", "matvec", "clip", "numeric_values", "entries",
           "columns"]

#: The numeric namespace of the formulas (a NaN stays NaN through ``fmin``/``fmax``, as through ``np.clip``).
NUMPY = SimpleNamespace(sin=np.sin, cos=np.cos, fmin=np.minimum, fmax=np.maximum, where=np.where,
                        logical_and=np.logical_and, logical_or=np.logical_or)

#: Order of the arm parameters in a values vector (and in the compiled functions' parameter input).
ARM_FIELDS = tuple(f.name for f in dataclasses.fields(ArmParams))


def arm_vector(params) -> np.ndarray:
    """The parameters as a vector in :data:`ARM_FIELDS` order, shape (11,) [SI units]."""
    return np.array([getattr(params, k) for k in ARM_FIELDS], float)


def arm_view(v, offset: int = 0) -> SimpleNamespace:
    """An object with the attributes of :class:`ArmParams` read from ``v[offset:offset + 11]``
    (floats or symbols), as the formulas of :mod:`flexarm_mj.arm_terms` take them."""
    return SimpleNamespace(**{k: v[offset + i] for i, k in enumerate(ARM_FIELDS)})


def rows(v, offset: int, n: int, m: int) -> list:
    """An (n, m) matrix stored row-major in ``v[offset:offset + n·m]``, as n lists of m entries."""
    return [[v[offset + i * m + j] for j in range(m)] for i in range(n)]


def matvec(A, e) -> tuple:
    """A e for A given as rows of entries (:func:`rows`) and a sequence of entries e; a tuple."""
    out = []
    for row in A:
        acc = row[0] * e[0]
        for a, b in zip(row[1:], e[1:]):
            acc = acc + a * b
        out.append(acc)
    return tuple(out)


def clip(a, lo, hi, xp):
    """a clipped to [lo, hi], elementwise in ``xp`` (= ``np.clip`` on numbers)."""
    return xp.fmin(xp.fmax(a, lo), hi)


def numeric_values(values) -> list:
    """A values vector as a list of Python floats (the fast form for the numeric evaluation)."""
    return np.asarray(values, float).reshape(-1).tolist()


def entries(x, n: int) -> list:
    """The n entries of one sample ``x`` (n,) as Python floats."""
    return np.asarray(x, float).reshape(n).tolist()


def columns(X, N: int, n: int) -> np.ndarray:
    """N samples ``X`` (N, n) as n entries of shape (N,) (the transposed array, indexed by entry)."""
    return np.asarray(X, float).reshape(N, n).T
