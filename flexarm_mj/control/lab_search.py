"""The lab design search, one procedure for every case: the stiffest LQR that fits the drives' limits.

A lab design is a discrete LQR with Q = w·Q0, R = I on a zero-order-hold model. The search finds
the largest weight w in :data:`W_RANGE` for which the planned current plus the sensors' worst-case
share of it stays within (1 − margin) of i_max, the same for the voltage, and the sampled loop (with
the sensors' velocity filter) is stable on every checked model. What differs between the designs
is data, not procedure:

- :class:`LoopModel`: the subsystem the gain acts on (cases 1–2: the whole arm, with the held
  current when there is a one-sample delay; case 3: the link-1/motor-1 block), its weights, the
  models the loop must also be stable on (other poses, ±10 % parameters), the sensors' channels;
- :class:`Budget`: the planned current |u*| and back-EMF ke|ω*| of the designed motors over the
  horizon, the limits, the margin, the current loop's volts per ampere of command step.

:func:`search_weight` is the procedure. The rule for one weight (:meth:`LoopModel.trial`): not
feasible when the nominal design is unstable ("stability"), when planned + feedback exceeds the
current cap ("i_max") or the voltage cap ("V_max"), or when the loop is unstable on a checked
model ("stability"), in this order. The weights are scanned on half decades of log10 w from the
top down to the first that fits, then bisected to 0.02 in log10 w against the half decade above;
``limited_by`` is the reason the smallest failing weight above the design failed ("w_max" when
the top of the range fits).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from scipy.linalg import solve_discrete_are

from flexarm_mj.errors import DesignError, ParameterError
from flexarm_mj.hardware.sensors import Sensors
from flexarm_mj.names import POS, VEL
from flexarm_mj.control.digital import loop_matrix, noise_gain

__all__ = ["W_RANGE", "LabDesign", "LoopModel", "Budget", "Trial", "dlqr", "search_weight"]

#: Search range of the scalar weight w.
W_RANGE = (1e-3, 1e6)
#: Scan step and bisection tolerance, in log10 w.
SCAN_STEP, TOLERANCE = 0.5, 0.02
#: Weight of the states beyond Q0 (the held currents of a one-sample delay).
HELD_WEIGHT = 1e-6


@dataclass(frozen=True)
class LabDesign:
    """A lab design and its margins.

    Attributes
    ----------
    K : ndarray, shape (2, 8) or (2, 10)
        Gain [A/rad, A s/rad] (with delay: also on the held current [A/A]).
    w : float
        The weight found (Q = w·Q0).
    eig : ndarray
        Closed-loop eigenvalues of the discrete design (|z| < 1).
    planned_current, planned_voltage : ndarray, shape (2,)
        max over the horizon of |u*| [A] and R|u*| + ke|θ̇M*| [V].
    feedback_bound : ndarray, shape (2,)
        ℓ1 gain × ε [A]: the sensors' worst-case share of the current (:func:`noise_gain`).
    current_bound, voltage_bound : ndarray, shape (2,)
        planned + feedback [A], and its voltage [V].
    margin : float
        Required fraction of each limit left free.
    limited_by : str
        "i_max", "V_max", "stability" (a larger w is unstable on a checked model) or "w_max" (the
        upper end of the weight range).
    i_max, V_max : float or ndarray, shape (2,)
        The limits [A], [V] (per motor where the motors differ).
    """

    K: np.ndarray
    w: float
    eig: np.ndarray
    planned_current: np.ndarray
    planned_voltage: np.ndarray
    feedback_bound: np.ndarray
    current_bound: np.ndarray
    voltage_bound: np.ndarray
    margin: float
    limited_by: str
    i_max: float
    V_max: float

    def margins(self) -> dict:
        """Free fraction of each limit per motor: 1 − bound/limit."""
        return {"current": (1.0 - self.current_bound / self.i_max).tolist(),
                "voltage": (1.0 - self.voltage_bound / self.V_max).tolist()}

    def summary(self) -> dict:
        return {"w": self.w, "limited_by": self.limited_by, "margin_required": self.margin,
                "planned_current_A": self.planned_current.tolist(), "planned_voltage_V": self.planned_voltage.tolist(),
                "feedback_bound_A": self.feedback_bound.tolist(), "current_bound_A": self.current_bound.tolist(),
                "voltage_bound_V": self.voltage_bound.tolist(), "margins": self.margins(),
                "max_abs_eig": float(np.max(np.abs(self.eig)))}


def dlqr(Ad: np.ndarray, Bd: np.ndarray, Q: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Discrete LQR with R = I (scipy's DARE; python-control's ``dlqr`` gives the same K).

    Parameters
    ----------
    Ad : ndarray, shape (n, n)
    Bd : ndarray, shape (n, m)
    Q : ndarray, shape (n, n)

    Returns
    -------
    K : ndarray, shape (m, n)
    eig : ndarray, shape (n,)
        Eigenvalues of Ad − Bd K.

    Raises
    ------
    DesignError
        When the DARE has no solution.
    """
    m = Bd.shape[1]
    try:
        P = solve_discrete_are(Ad, Bd, Q, np.eye(m))
    except (np.linalg.LinAlgError, ValueError) as exc:
        raise DesignError(f"the lab DARE failed: {exc}") from None
    K = np.linalg.solve(np.eye(m) + Bd.T @ P @ Bd, Bd.T @ P @ Ad)
    return K, np.asarray(np.linalg.eigvals(Ad - Bd @ K))


@dataclass(frozen=True)
class Budget:
    """What the planned motion takes of the designed motors' limits, and what is left for feedback.

    Parameters
    ----------
    current : ndarray, shape (N, m)
        |u*| over the horizon [A], per designed motor.
    emf : ndarray, shape (N, m)
        The planned back-EMF ke|ω*| at the same times [V].
    R : float
        Armature resistance [Ω].
    i_max, V_max : float
        The drive's limits [A], [V].
    margin : float
        Fraction of each limit kept free, in [0, 1).
    step_volts : float
        Volts per ampere of a sample-to-sample command step (the current loop's L ωc [V/A]; 0 for
        an ideal current loop or voltage mode).
    motors : tuple of int
        The designed motors' numbers (1-based), for the messages.
    what : str
        The planned motion, for the messages.
    hint : str
        What else would help when the plan does not fit (appended to the message).
    """

    current: np.ndarray
    emf: np.ndarray
    R: float
    i_max: float
    V_max: float
    margin: float
    step_volts: float = 0.0
    motors: tuple = (1, 2)
    what: str = "the planned motion"
    hint: str = ""

    @property
    def planned_current(self) -> np.ndarray:
        """max |u*| per motor (m,) [A]."""
        return self.current.max(axis=0)

    @property
    def planned_voltage(self) -> np.ndarray:
        """max R|u*| + ke|ω*| per motor (m,) [V]."""
        return (self.R * self.current + self.emf).max(axis=0)

    @property
    def caps(self) -> tuple[float, float]:
        """(1 − margin) i_max [A], (1 − margin) V_max [V]."""
        return (1.0 - self.margin) * self.i_max, (1.0 - self.margin) * self.V_max

    def bounds(self, feedback: np.ndarray, step: np.ndarray | None = None) -> tuple[np.ndarray, np.ndarray]:
        """(current bound (m,) [A], voltage bound (m,) [V]) with a feedback share (m,) [A] and
        command step (m,) [A] of the sensors (``step`` is used only when :attr:`step_volts` > 0)."""
        i_b = self.planned_current + feedback
        v_b = (self.R * (self.current + feedback) + self.emf).max(axis=0)
        if self.step_volts:        # a simulated current loop: each sample's step Δi needs L ωc Δi more volts
            v_b = v_b + self.step_volts * step
        return i_b, v_b

    def require(self):
        """Raise :class:`ParameterError` when the planned motion alone exceeds a cap, naming the
        limit, the motor and the value the limit would need."""
        cap_i, cap_v = self.caps
        for name, need, cap, lim, unit in (("i_max", self.planned_current, cap_i, self.i_max, "A"),
                                           ("V_max", self.planned_voltage, cap_v, self.V_max, "V")):
            if np.any(need > cap):
                m = int(np.argmax(need))
                raise ParameterError(
                    f"{name} = {lim:g} {unit} cannot carry {self.what}: motor {self.motors[m]} needs "
                    f"{need[m]:.4g} {unit} before any feedback, so {name} >= {need[m] / (1.0 - self.margin):.4g} "
                    f"{unit} with the {self.margin:.0%} margin{self.hint}")

    def shortfall(self, i_b: np.ndarray, v_b: np.ndarray, reason: str) -> ParameterError:
        """The error for bounds (m,) that exceed the ``reason`` ("i_max" or "V_max") cap with every
        stable design: the motor and the value the limit would need."""
        name, need, lim, unit = (("i_max", i_b, self.i_max, "A") if reason == "i_max"
                                 else ("V_max", v_b, self.V_max, "V"))
        m = int(np.argmax(need))
        return ParameterError(
            f"{name} = {lim:g} {unit} is too small for the sensors' error with every stable design: motor "
            f"{self.motors[m]} needs {need[m]:.4g} {unit}, so {name} >= {need[m] / (1.0 - self.margin):.4g} {unit} "
            f"with the {self.margin:.0%} margin (or a finer encoder / less noise)")


@dataclass(frozen=True)
class Trial:
    """One weight's design: ``reason`` None (feasible), "stability", "i_max" or "V_max"; the gain K
    (m, n), the eigenvalues (n,), the sensors' feedback share, current and voltage bounds (m,)."""

    reason: str | None
    K: np.ndarray
    eig: np.ndarray
    feedback: np.ndarray
    current_bound: np.ndarray
    voltage_bound: np.ndarray


@dataclass(frozen=True)
class LoopModel:
    """The sampled loop a lab gain is designed on.

    Parameters
    ----------
    Ad : ndarray, shape (n, n)
    Bd : ndarray, shape (n, m)
        The ZOH design model of the subsystem.
    Q0 : ndarray, shape (n0, n0)
        Relative state weights (n0 <= n; the states beyond n0, a delay's held currents, are
        weighted :data:`HELD_WEIGHT`, not scaled by w).
    checks : tuple of (Ad, Bd) pairs
        Models on which the loop must also be stable.
    sensors : Sensors
    period : float
        Sample period [s].
    eps : ndarray, shape (len(pos),)
        Worst-case error of the position readings [rad] (:meth:`Sensors.error_bound`).
    pos, vel : sequence of int
        The measured positions and their velocities among the subsystem's states.
    """

    Ad: np.ndarray
    Bd: np.ndarray
    Q0: np.ndarray
    checks: tuple
    sensors: Sensors
    period: float
    eps: np.ndarray
    pos: tuple = tuple(POS)
    vel: tuple = tuple(VEL)

    def weights(self, w: float) -> np.ndarray:
        """Q (n, n) for the weight w."""
        Q = w * self.Q0
        n0, n = self.Q0.shape[0], self.Ad.shape[0]
        if n > n0:
            Q = np.block([[Q, np.zeros((n0, n - n0))], [np.zeros((n - n0, n0)), HELD_WEIGHT * np.eye(n - n0)]])
        return Q

    def noise(self, K: np.ndarray, increment: bool = False) -> np.ndarray:
        """The sensors' worst-case current (m,) [A] (``increment``: sample-to-sample step) under K."""
        return noise_gain(self.Ad, self.Bd, K, self.sensors, self.period, pos=list(self.pos), vel=list(self.vel),
                          increment=increment) @ self.eps

    def robust(self, K: np.ndarray) -> bool:
        """The loop (with the sensors' filter) is stable on every model of :attr:`checks`."""
        return all(np.max(np.abs(np.linalg.eigvals(loop_matrix(A_, B_, K, self.sensors, self.period,
                                                               pos=list(self.pos), vel=list(self.vel))))) < 1.0
                   for A_, B_ in self.checks)

    def trial(self, w: float, budget: Budget) -> Trial:
        """The design at weight w and its feasibility (the rule of the module docstring)."""
        K, E = dlqr(self.Ad, self.Bd, self.weights(w))
        fb = self.noise(K)
        i_b, v_b = budget.bounds(fb, self.noise(K, increment=True) if budget.step_volts else None)
        cap_i, cap_v = budget.caps
        if not np.all(np.isfinite(K)) or not np.all(np.abs(E) < 1.0):
            reason = "stability"
        elif np.any(i_b > cap_i):
            reason = "i_max"
        elif np.any(v_b > cap_v):
            reason = "V_max"
        elif not self.robust(K):
            reason = "stability"
        else:
            reason = None
        return Trial(reason, K, E, fb, i_b, v_b)


def search_weight(loop: LoopModel, budget: Budget, rate: float) -> LabDesign:
    """The largest weight w in :data:`W_RANGE` whose design is feasible (module docstring).

    Parameters
    ----------
    loop : LoopModel
    budget : Budget
    rate : float
        Sample rate [Hz] (for the messages).

    Returns
    -------
    LabDesign
        K (m, n) on the subsystem's states, the bounds (m,) of the designed motors.

    Raises
    ------
    ParameterError
        When the planned motion alone does not fit, or no weight does: the message names the limit
        and the value it would need (or, when no weight is stable on every checked model, the rate).
    """
    budget.require()
    lo, hi = math.log10(W_RANGE[0]), math.log10(W_RANGE[1])
    grid = [hi - SCAN_STEP * n for n in range(int(round((hi - lo) / SCAN_STEP)) + 1)]
    tried = []
    for g in grid:       # from the stiffest design down to the first that fits
        tried.append(loop.trial(10 ** g, budget))
        if tried[-1].reason is None:
            break
    else:
        stable = [t for t in tried if t.reason != "stability" and loop.robust(t.K)]
        if not stable:
            raise ParameterError(f"no weight w in [{W_RANGE[0]:g}, {W_RANGE[1]:g}] gives a loop stable at every "
                                 f"checked pose at rate {rate:g} Hz (raise the rate)")
        # the limit that fails with the least demanding stable design
        cap_i = budget.caps[0]
        best = min(stable, key=lambda t: np.max(t.current_bound / cap_i))
        raise budget.shortfall(best.current_bound, best.voltage_bound, best.reason)
    found = tried[-1]
    if len(tried) == 1:
        limited = "w_max"
    else:
        a, b = g, g + SCAN_STEP
        limited = tried[-2].reason
        while b - a > TOLERANCE:
            mid = 0.5 * (a + b)
            t = loop.trial(10 ** mid, budget)
            if t.reason is None:
                a, found = mid, t
            else:
                b, limited = mid, t.reason
        g = a
    return LabDesign(K=found.K, w=float(10 ** g), eig=found.eig, planned_current=budget.planned_current,
                     planned_voltage=budget.planned_voltage, feedback_bound=found.feedback,
                     current_bound=found.current_bound, voltage_bound=found.voltage_bound, margin=budget.margin,
                     limited_by=limited, i_max=budget.i_max, V_max=budget.V_max)
