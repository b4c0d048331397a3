"""The ROS2 step (Verwer et al. 1999), written once for numpy and CasADi alike.

(I − γhJ) k1 = f(x);  (I − γhJ) k2 = f(x + h k1) − 2 k1;  x⁺ = x + h(3 k1 + k2)/2, γ = 1 + 1/√2.
Second order for any J (a W-method, so J may be a few samples old) and L-stable with the exact J.
Used by the analytic plant's numpy loop (:func:`flexarm_mj.engines.analytic.ros2_step`), the
compiled lab loop (:mod:`flexarm_mj.engines.compiled_loop`) and the identification's replay
(:mod:`flexarm_mj.ident.model`), so the three integrate with the same stages.
"""

from __future__ import annotations

import math

__all__ = ["ROS2_GAMMA", "ros2_update"]

#: ROS2's γ: W = I − γhJ.
ROS2_GAMMA = 1.0 + 1.0 / math.sqrt(2.0)


def ros2_update(x, rhs, h: float, solve):
    """One ROS2 step from ``x``: ``rhs(y)`` is the right-hand side at y under the step's input,
    ``solve(v)`` = (I − γhJ)⁻¹ v; numpy arrays or CasADi expressions alike."""
    k1 = solve(rhs(x))
    y = x + h * k1
    k2 = solve(rhs(y) - 2.0 * k1)
    return x + h * (1.5 * k1 + 0.5 * k2)
