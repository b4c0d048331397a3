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

Laws depend on the arm only through :mod:`flexarm_mj.dynamics`' primitives, never on an engine.
"""

from __future__ import annotations

from typing import Protocol, runtime_checkable

import numpy as np

__all__ = ["ControlLaw", "LawBase", "is_control_law"]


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
