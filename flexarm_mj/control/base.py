"""The control-law contract every controller of the package satisfies (engines rely on nothing else).

A control law maps the measured state to the motor currents, possibly with internal states of its
own (an integral, a filter, an armature current) that the engine integrates alongside the arm. It
holds no hidden time-varying state: the engine passes ``z`` in and integrates what
:meth:`ControlLaw.state_derivative` returns, so any ODE solver or a MuJoCo loop can run it.

Contract (numbered; ``tests/test_control_contract.py`` checks it for every registered law):

1. ``name`` : str — the label results carry (``SimResult.controller``).
2. ``n_states`` : int ≥ 0 — the number ``nz`` of internal states.
3. ``initial_state()`` → ndarray, shape (nz,) — z at t = 0, finite.
4. ``current(t, x, z, x_ref)`` → ndarray, shape (2,) [A] — the commanded currents u = [i1, i2]
   for time t [s], state x (8,) [rad, rad/s], internal state z (nz,) and the case reference
   x_ref (8,). Finite for every finite input. Sign convention: e = x_ref − x.
5. ``currents(t, X, Z, X_ref)`` → ndarray, shape (N, 2) [A] — item 4 for N samples at once:
   t (N,), X (N, 8), Z (N, nz), X_ref (N, 8); equal to item 4 row by row (to rounding).
6. ``state_derivative(t, x, z, x_ref)`` → ndarray, shape (nz,) — ż [unit of z per s].
7. ``jacobians(t, x, z, x_ref)`` → ``(du_dx, du_dz, dzd_dx, dzd_dz)`` with shapes (2, 8), (2, nz),
   (nz, 8), (nz, nz) — the exact partial derivatives of items 4 and 6 where they are smooth (a
   saturated output has zero derivative). Engines use them for an implicit (Newton) solve.
8. Optional: ``voltages(t, X, Z, X_ref)`` → ndarray, shape (N, 2) [V] — the motor terminal
   voltages for N samples (arguments as item 5), for a law that drives a motor by a voltage
   (:class:`~flexarm_mj.control.voltage.VoltageDrive`). NaN where a motor's voltage is not
   modelled (a motor fed by an ideal current source). The continuous engines fill
   ``SimResult.voltage`` from it (:func:`flexarm_mj.engines.base.law_voltages`); a law without
   it leaves ``SimResult.voltage`` None. Sampled (digital) laws give their voltages through the
   drive instead (:mod:`flexarm_mj.control.digital`).
9. Optional, the symbolic form — the law's formula written once, over a namespace, so that the
   numeric law and the compiled one (what the CVODES engines run) are one definition:

   - ``terms(t, x, z, xr, v, xp)`` → ``(u, ż)``, tuples of 2 entries [A] and nz entries [unit of
     z per s]; t an entry [s], x and xr sequences of 8 entries, z of nz, ``v`` the law's numbers
     (below) and ``xp`` the namespace (:data:`flexarm_mj.model.forms.MATH` on floats, :data:`~flexarm_mj.model.forms.NUMPY`
     on arrays of one batch shape; :data:`flexarm_mj.model.symbolic.CASADI` on symbols). Structure (a feedforward
     reading, an inductance, a profile's length) is read from the law's attributes, numbers from v.
   - ``form_values()`` → sequence of floats (n,): v, the numbers the formula reads (gains,
     parameters, set-points); inputs of the compiled function, so new numbers cost no compilation.
   - ``form()`` → ``(key, values)``: a hashable key of the structure (laws with equal keys of one
     class share one compiled function) and ``form_values()``; or ``(None, reason)`` when this
     instance has no symbolic form (e.g. a wrapper of a law without one).

   :class:`FormLaw` derives items 4–6 from ``terms`` on numbers; :func:`flexarm_mj.model.symbolic.law_form`
   compiles the same ``terms`` with CasADi (``tests/test_law_forms.py`` checks they agree to 1e-12).
   A law without ``form`` still runs, on the scipy (Radau) paths, with the reason in
   ``SimResult.info["fallback"]``. Item 7 (the Jacobians) stays hand-written: the contract test
   checks it against finite differences, an independent check of the single formula.

Laws depend on the arm only through :mod:`flexarm_mj.model.dynamics`' primitives, never on an engine.
"""

from __future__ import annotations

from typing import Protocol, runtime_checkable

import numpy as np

from flexarm_mj.model.forms import MATH, NUMPY, columns, entries, numeric_values

__all__ = ["ControlLaw", "LawBase", "FormLaw", "is_control_law"]


@runtime_checkable
class ControlLaw(Protocol):
    """Structural type of a control law (see the module docstring for the numbered contract)."""

    name: str
    n_states: int

    def initial_state(self) -> np.ndarray: ...

    def current(self, t: float, x: np.ndarray, z: np.ndarray, x_ref: np.ndarray) -> np.ndarray: ...

    def currents(self, t: np.ndarray, X: np.ndarray, Z: np.ndarray, X_ref: np.ndarray) -> np.ndarray: ...

    def state_derivative(self, t: float, x: np.ndarray, z: np.ndarray, x_ref: np.ndarray) -> np.ndarray: ...

    def jacobians(self, t: float, x: np.ndarray, z: np.ndarray, x_ref: np.ndarray): ...


def is_control_law(obj) -> bool:
    """True if ``obj`` has every member of :class:`ControlLaw` (``isinstance`` against the protocol)."""
    return isinstance(obj, ControlLaw)


class LawBase:
    """Defaults for a law: z(0) = zeros(n_states), ż = () and ``currents`` row by row.

    A subclass sets ``name`` and ``n_states`` and defines :meth:`current` and :meth:`jacobians`
    (and :meth:`state_derivative` when it has internal states).
    """

    def initial_state(self) -> np.ndarray:
        return np.zeros(self.n_states)

    def currents(self, t, X, Z, X_ref) -> np.ndarray:
        t = np.atleast_1d(np.asarray(t, float))
        Z = np.zeros((t.size, self.n_states)) if Z is None else np.asarray(Z, float).reshape(t.size, -1)
        return np.array([self.current(ti, xi, zi, xr) for ti, xi, zi, xr in zip(t, X, Z, X_ref)]).reshape(-1, 2)

    def state_derivative(self, t, x, z, x_ref) -> np.ndarray:
        return np.zeros(0)


class FormLaw(LawBase):
    """A law whose items 4–6 are its ``terms`` (item 9) evaluated with numpy.

    A subclass sets ``name`` and ``n_states`` and defines ``terms``, ``form_values``, ``form`` and
    ``jacobians``. One sample is evaluated on Python floats (the scipy right-hand side calls it;
    the last sample's (u, ż) is kept, as :meth:`current` and :meth:`state_derivative` are asked at
    the same point in turn), N samples at once on the columns of the arrays.
    """

    def _at(self, t, x, z, x_ref):
        nz = self.n_states          # a stateless law ignores whatever z it is given
        key = (float(t), entries(x, 8), entries(z, nz) if nz else [], entries(x_ref, 8),
               numeric_values(self.form_values()))
        last = getattr(self, "_last_terms", None)
        if last is not None and last[0] == key:
            return last[1]
        u, zd = self.terms(*key, MATH)
        out = (np.array([float(e) for e in u]), np.array([float(e) for e in zd]))
        self._last_terms = (key, out)
        return out

    def current(self, t, x, z, x_ref) -> np.ndarray:
        return self._at(t, x, z, x_ref)[0].copy()

    def state_derivative(self, t, x, z, x_ref) -> np.ndarray:
        return self._at(t, x, z, x_ref)[1].copy()

    def currents(self, t, X, Z, X_ref) -> np.ndarray:
        t = np.atleast_1d(np.asarray(t, float))
        n, nz = t.size, self.n_states
        Z = columns(Z, n, nz) if nz and Z is not None else np.zeros((nz, n))
        u, _ = self.terms(t, columns(X, n, 8), Z, columns(X_ref, n, 8), numeric_values(self.form_values()), NUMPY)
        return np.column_stack([np.broadcast_to(np.asarray(e, float), (n,)) for e in u])
