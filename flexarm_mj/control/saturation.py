"""Current saturation: any control law with its currents clipped to ±limit per motor."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from flexarm_mj.errors import ParameterError
from flexarm_mj.model.forms import NUMPY, clip

__all__ = ["Saturated"]


@dataclass
class Saturated:
    """Any control law with its currents clipped to ±``limit`` [A] (per motor).

    Jacobians: the inner law's, with the rows of a saturated motor set to zero (the clip is flat
    there); the internal states are the inner law's and run unclipped. Its symbolic form (contract
    item 9) is the inner law's with the same clip (:func:`flexarm_mj.model.forms.clip`), when the inner
    law has one.
    """

    inner: object
    limit: np.ndarray

    def __post_init__(self):
        if isinstance(self.limit, (str, bytes, bool)) or (isinstance(self.limit, (list, tuple)) and any(
                isinstance(v, (str, bytes, bool)) for v in self.limit)):
            raise ParameterError(f"current limit must be a finite number > 0 [A] (or one per motor), got "
                                 f"{self.limit!r}")
        try:
            self.limit = np.broadcast_to(np.asarray(self.limit, float), (2,)).copy()
        except (TypeError, ValueError):
            raise ParameterError(f"current limit must be a finite number > 0 [A] (or one per motor), got "
                                 f"{self.limit!r}") from None
        if not np.all(np.isfinite(self.limit)) or np.any(self.limit <= 0):
            raise ParameterError(f"current limit must be a finite number > 0 [A], got {self.limit}")
        self.name = self.inner.name
        self.n_states = self.inner.n_states
        self.design = getattr(self.inner, "design", None)

    def initial_state(self):
        return self.inner.initial_state()

    def current(self, t, x, z, x_ref):
        return clip(self.inner.current(t, x, z, x_ref), -self.limit, self.limit, NUMPY)

    def currents(self, t, X, Z, X_ref):
        return clip(self.inner.currents(t, X, Z, X_ref), -self.limit, self.limit, NUMPY)

    def form_values(self) -> tuple:
        """v = [limit (2) [A], the inner law's numbers]."""
        return (*self.limit, *self.inner.form_values())

    def form(self):
        inner = getattr(self.inner, "form", None)
        if inner is None or not hasattr(self.inner, "terms"):
            return None, f"its law {self.inner.name!r} ({type(self.inner).__name__}) has none"
        key, why = inner()
        if key is None:
            return None, f"its law {self.inner.name!r}: {why}"
        return ("saturated", type(self.inner).__qualname__, key), self.form_values()

    def terms(self, t, x, z, xr, v, xp):
        """The inner law's (u, ż) with u clipped to ±limit (contract item 9)."""
        u, zd = self.inner.terms(t, x, z, xr, v[2:], xp)
        return (clip(u[0], -v[0], v[0], xp), clip(u[1], -v[1], v[1], xp)), zd

    def state_derivative(self, t, x, z, x_ref):
        return self.inner.state_derivative(t, x, z, x_ref)

    def jacobians(self, t, x, z, x_ref):
        du_dx, du_dz, dzd_dx, dzd_dz = self.inner.jacobians(t, x, z, x_ref)
        u = self.inner.current(t, x, z, x_ref)
        free = (np.abs(u) < self.limit)[:, None]
        return du_dx * free, du_dz * free, dzd_dx, dzd_dz
