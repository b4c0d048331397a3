"""Current saturation: any control law with its currents clipped to ±limit per motor."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ..errors import ParameterError

__all__ = ["Saturated"]


@dataclass
class Saturated:
    """Any control law with its currents clipped to ±``limit`` [A] (per motor).

    Jacobians: the inner law's, with the rows of a saturated motor set to zero (the clip is flat
    there); the internal states are the inner law's and run unclipped.
    """

    inner: object
    limit: np.ndarray

    def __post_init__(self):
        self.limit = np.broadcast_to(np.asarray(self.limit, float), (2,)).copy()
        if not np.all(np.isfinite(self.limit)) or np.any(self.limit <= 0):
            raise ParameterError(f"current limit must be a finite number > 0 [A], got {self.limit}")
        self.name = self.inner.name
        self.n_states = self.inner.n_states
        self.design = getattr(self.inner, "design", None)

    def initial_state(self):
        return self.inner.initial_state()

    def current(self, t, x, z, x_ref):
        return np.clip(self.inner.current(t, x, z, x_ref), -self.limit, self.limit)

    def currents(self, t, X, Z, X_ref):
        return np.clip(self.inner.currents(t, X, Z, X_ref), -self.limit, self.limit)

    def state_derivative(self, t, x, z, x_ref):
        return self.inner.state_derivative(t, x, z, x_ref)

    def jacobians(self, t, x, z, x_ref):
        du_dx, du_dz, dzd_dx, dzd_dz = self.inner.jacobians(t, x, z, x_ref)
        u = self.inner.current(t, x, z, x_ref)
        free = (np.abs(u) < self.limit)[:, None]
        return du_dx * free, du_dz * free, dzd_dx, dzd_dz
