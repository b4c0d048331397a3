"""The armature circuit of a DC motor: V = R i + L di/dt + ke ω, and the steady speed it drives a load to.

Every drive and source of the package is this one circuit with different limits around it: the lab
drives (:class:`~flexarm_mj.hardware.drive.DriveParams`, a bridge of V_max with a current loop) and
motor 2's voltage source (:class:`~flexarm_mj.hardware.motor.DCMotorParams`, a voltage V(t)). Both
derive from :class:`Armature`, so the voltage equation, the back-EMF and the quasi-static current
are written here only.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import ClassVar

from flexarm_mj.model.params import check_number

__all__ = ["Armature", "steady_speed"]


@dataclass(frozen=True)
class Armature:
    """An armature circuit: resistance R, inductance L, back-EMF constant ke.

    V = R i + L di/dt + ke ω, with V the terminal voltage [V], i the current [A] and ω the motor
    speed [rad/s]. The methods are elementwise: i, ω, V may be floats or arrays of one shape
    (per motor, per sample). They read only ``R``, ``L`` and ``ke``, so a class with per-motor
    arrays under those names (:class:`~flexarm_mj.hardware.drive.SplitDrive`) reuses them.

    Why a base class and not a component: a drive and a voltage source *are* described by their
    armature's three numbers plus their own limits, and the public constructors, ``replace``,
    ``dataclasses.fields`` (the sweep's ``motor.R`` keys) and ``as_dict`` keep R, L, ke as flat
    fields first, in this order. As a base the fields stay flat and validated once; a component
    would nest them (``drive.armature.R``) or repeat them.

    Parameters
    ----------
    R : float
        Armature resistance [Ω], > 0.
    L : float
        Armature inductance [H], >= 0 (0: the current follows the voltage at once).
    ke : float
        Back-EMF constant [V s/rad], > 0 (equal to the torque constant kt [N m/A] of an ideal
        motor in SI units).
    """

    R: float = 1.0
    L: float = 0.0
    ke: float = 0.8

    #: What the validation messages call a field ("<kind> R must be ...").
    kind: ClassVar[str] = "armature parameter"

    def __post_init__(self):
        for name, rule in (("R", "positive"), ("L", "nonnegative"), ("ke", "positive")):
            object.__setattr__(self, name, check_number(self.kind, name, getattr(self, name), rule))

    def back_emf(self, omega):
        """Back-EMF ke ω [V] at motor speed ω [rad/s]."""
        return self.ke * omega

    def terminal_voltage(self, i, omega, di=0.0):
        """Terminal voltage R i + L di/dt + ke ω [V] for current i [A], speed ω [rad/s], di/dt [A/s]."""
        return self.R * i + self.L * di + self.ke * omega

    def inductive_voltage(self, V, i, omega):
        """V − R i − ke ω [V]: what a terminal voltage V leaves across the inductance (= L di/dt)."""
        return V - self.R * i - self.ke * omega

    def current(self, V, omega):
        """Quasi-static current (V − ke ω)/R [A] (L di/dt = 0: L = 0, or the steady state)."""
        return (V - self.ke * omega) / self.R

    def current_affine(self, V):
        """The quasi-static current as i = i0 + slope ω: (i0 = V/R [A], slope = −ke/R [A s/rad])."""
        return V / self.R, -self.ke / self.R


def steady_speed(params, armature: Armature, V):
    """Steady speed [rad/s] of a motor loaded only by viscous friction, under a terminal voltage V [V].

    The motor torque kt (V − ke ω)/R balances the friction (ka + bv) ω of link and rotor:
    ω = kt V/R / (ka + bv + kt ke/R) (= kt V / (R (ka + bv) + kt ke)). For link 2 of the arm
    turning at constant speed the gravity and inertia torques average out over a revolution, so
    this is also its mean speed on a light load.

    Parameters
    ----------
    params : ArmParams
        kt [N m/A], ka, bv [N m s/rad].
    armature : Armature
        R [Ω], ke [V s/rad].
    V : float or ndarray, shape (N,)
        Voltage [V].

    Returns
    -------
    float or ndarray, shape (N,)
    """
    return params.kt * V / armature.R / (params.ka + params.bv + params.kt * armature.ke / armature.R)
