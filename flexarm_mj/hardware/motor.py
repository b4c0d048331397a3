"""Motor 2 as an energy-limited source: a DC motor fed a voltage V(t) (a ramp or a piecewise-linear profile).

Case 3's motor 2 (controllers ``voltage`` and ``lab``): its :class:`~flexarm_mj.hardware.armature.Armature`
R, L, ke, the voltage it is given, and the drive's voltage and current limits. The speed link 2
reaches is what the motor and the arm settle to (:func:`~flexarm_mj.hardware.armature.steady_speed`
on a light load).
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass
from typing import ClassVar

import numpy as np

from flexarm_mj.errors import ParameterError
from flexarm_mj.model.forms import MATH, NUMPY
from flexarm_mj.model.params import check_number
from flexarm_mj.hardware.armature import Armature

__all__ = ["DCMotorParams", "check_profile"]


@dataclass(frozen=True)
class DCMotorParams(Armature):
    """Motor 2 on a voltage source: its :class:`Armature` (L di/dt = V − R i − ke θ̇M2, torque kt·i,
    kt from ArmParams), the voltage V(t) and the drive's limits.

    :meth:`voltage` (t) is the source's voltage at a time; the circuit's voltage for a current and
    a speed is :meth:`~flexarm_mj.hardware.armature.Armature.terminal_voltage`.

    Parameters
    ----------
    R : float
        Armature resistance [Ω], > 0.
    L : float
        Armature inductance [H], >= 0 (0: the current follows the voltage instantly).
    ke : float
        Back-EMF constant [V s/rad], > 0 (equal to kt [N m/A] for an ideal motor in SI units).
    V : float
        Supply voltage after the ramp [V].
    ramp : float
        Time to ramp the voltage from 0 to V [s], >= 0.
    V_max : float
        Voltage limit [V], > 0 (the applied voltage is clipped to ±V_max).
    i_max : float
        Current limit of the drive [A], > 0 (the armature current is clipped to ±i_max; with
        L > 0 the drive clips the voltage so that the current stays within the limit).
    profile : sequence of (t [s], V [V]) pairs, optional
        A piecewise-linear voltage profile that replaces the ramp (``V`` and ``ramp`` are then
        unused): V(t) is interpolated linearly between the points, held at the first voltage
        before the first time and at the last voltage after the last time. At least two points;
        times finite, >= 0 and strictly increasing; voltages finite with |V| <= V_max (else
        :class:`~flexarm_mj.errors.ParameterError`). Stored as a tuple of float pairs.

    Examples
    --------
    >>> m = DCMotorParams(profile=((0, 0), (100, 34), (200, 0)), V_max=34)
    >>> m.voltage(50.0), m.voltage(150.0)
    (17.0, 17.0)
    """

    V: float = 12.0
    ramp: float = 1.0
    V_max: float = 24.0
    i_max: float = 20.0
    profile: tuple | None = None

    kind: ClassVar[str] = "motor parameter"

    def __post_init__(self):
        super().__post_init__()
        for name, rule in (("V", "finite"), ("ramp", "nonnegative"), ("V_max", "positive"), ("i_max", "positive")):
            object.__setattr__(self, name, check_number(self.kind, name, getattr(self, name), rule))
        if self.profile is not None:
            object.__setattr__(self, "profile", check_profile(self.profile, self.V_max))

    def form_values(self) -> tuple:
        """The motor's numbers as a values vector (:mod:`flexarm_mj.model.forms`): (R, L, ke, V, ramp,
        V_max, i_max, then the profile's n times [s] and n voltages [V] if there is a profile)."""
        prof = self.profile or ()
        return (self.R, self.L, self.ke, self.V, self.ramp, self.V_max, self.i_max,
                *(p[0] for p in prof), *(p[1] for p in prof))

    def supply_terms(self, t, v, xp):
        """The applied voltage V(t) [V], written once over the namespace ``xp`` from the numbers
        ``v`` (:meth:`form_values`): the profile if given (linear between its points, held before
        the first and after the last), else the ramp then constant, clipped to ±V_max."""
        if self.profile is not None:
            n = len(self.profile)
            ts, vs = v[7:7 + n], v[7 + n:7 + 2 * n]
            out = vs[0]
            for k in range(n - 1):
                seg = vs[k] + (vs[k + 1] - vs[k]) / (ts[k + 1] - ts[k]) * (t - ts[k])
                out = xp.where(t >= ts[k], seg, out)
            return xp.where(t >= ts[n - 1], vs[n - 1], out)
        V, ramp, V_max = v[3], v[4], v[5]
        out = xp.where(t >= ramp, V, V * t / ramp) if self.ramp > 0 else V
        return xp.fmin(xp.fmax(out, -V_max), V_max)

    def voltage(self, t: float) -> float:
        """Applied voltage at t [s] [V] (:meth:`supply_terms` on a float)."""
        return float(self.supply_terms(float(t), self.form_values(), MATH))

    def voltages(self, t) -> np.ndarray:
        """:meth:`voltage` at each time of ``t`` (N,) [s], shape (N,) [V]."""
        t = np.atleast_1d(np.asarray(t, float))
        return np.broadcast_to(np.asarray(self.supply_terms(t, self.form_values(), NUMPY), float), t.shape).copy()

    def replace(self, **changes) -> "DCMotorParams":
        return dataclasses.replace(self, **changes)


def check_profile(profile, V_max: float = math.inf) -> tuple:
    """Validate a piecewise-linear voltage profile; return it as a tuple of (t [s], V [V]) float pairs.

    Raises
    ------
    ParameterError
        Fewer than two points, a point that is not a (t, V) pair of real numbers, a time that is
        negative, non-finite or not strictly after the previous one, or a voltage that is
        non-finite or beyond ±V_max.
    """
    try:
        pts = [tuple(p) for p in profile]
    except TypeError:
        raise ParameterError(f"voltage profile must be a sequence of (t [s], V [V]) pairs, got {profile!r}") from None
    if len(pts) < 2:
        raise ParameterError(f"voltage profile needs at least two (t, V) points, got {len(pts)}")
    out = []
    for k, p in enumerate(pts):
        if len(p) != 2 or any(isinstance(v, bool) or not isinstance(v, (int, float, np.integer, np.floating))
                              for v in p):
            raise ParameterError(f"voltage profile point {k} must be a (t [s], V [V]) pair of numbers, got {p!r}")
        t, v = float(p[0]), float(p[1])
        if not (math.isfinite(t) and math.isfinite(v)):
            raise ParameterError(f"voltage profile point {k} must be finite, got (t, V) = ({p[0]!r}, {p[1]!r})")
        if t < 0:
            raise ParameterError(f"voltage profile time {k} must be >= 0 s, got {t:g}")
        if out and t <= out[-1][0]:
            raise ParameterError(f"voltage profile times must be strictly increasing: point {k} at t = {t:g} s "
                                 f"follows t = {out[-1][0]:g} s")
        if abs(v) > V_max:
            raise ParameterError(f"voltage profile point {k}: |V| = {abs(v):g} V exceeds V_max = {V_max:g} V "
                                 "(raise V_max; --v-max on the command line)")
        out.append((t, v))
    return tuple(out)
