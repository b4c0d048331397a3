"""The motor drives of a buildable arm: armature circuit, current and voltage limits, current or voltage mode.

A :class:`DriveParams` is an :class:`~flexarm_mj.hardware.armature.Armature` (R, L, ke and its
voltage equation) with a bridge of V_max, a current limit and a current loop.

Defaults: a direct-drive (frameless) torque motor with the paper's kt = 0.8 N m/A on a 48 V bus.

==========  ========  ==========================================================================
field       default   where the number comes from
==========  ========  ==========================================================================
kt          0.8       the paper's Table 1 [N m/A] (taken from :class:`ArmParams`, not repeated here)
ke          0.8       = kt: in SI units the back-EMF constant [V s/rad] equals kt for an ideal motor
R           1.0 Ω     a representative armature resistance for a torque motor of this kt (the same
                      value as :class:`~flexarm_mj.hardware.motor.DCMotorParams`); user-settable
L           2e-3 H    a representative armature inductance (time constant L/R = 2 ms)
i_max       30 A      must hold the case-1 pose with margin: ≥ 1.3 × 21.9 A = 28.5 A
V_max       48 V      a common industrial DC bus; R·i_max = 30 V leaves 18 V for back-EMF
bandwidth   2000 Hz   current-loop bandwidth of a typical servo amplifier
current_    "lag"     the current loop's model: ``"lag"`` (the first-order lag below) or ``"pi"``
loop                  (a PI loop with the motor's back-EMF, below); "lag" keeps the runs as they were
==========  ========  ==========================================================================

Modes (one hold interval [t_k, t_k+1) of the digital loop):

- ``"current"``: a current loop of ``bandwidth`` (a first-order lag, ωc = 2π·2000 = 12 566 1/s,
  time constant 80 µs) drives the armature towards the commanded current, i(τ) = i_c + (i(t_k) −
  i_c) e^{−ωc τ}. The drive clips the command to ±i_max and to the currents it can push against
  the back-EMF at the motor speed ω(t_k): (±V_max − ke ω)/R. The terminal voltage is
  V = R i + L di/dt + ke ω: just after a command step Δi it carries L ωc Δi (25 V per ampere at
  2 mH and 2 kHz), which is why the lab design budgets the sensors' sample-to-sample steps. This
  is the default (``lag=True``). With ``lag=False`` the current loop is ideal: i = i_c at once,
  V = R i + ke ω (a design on that assumption is stiffer, but its per-sample command steps would
  need far more than V_max through the inductance: ``renders/lab_report.md``). Over a hold V(τ)
  is a single exponential from V(0) = R i(t_k) + L ωc (i_c − i(t_k)) + ke ω to R i_c + ke ω, so the
  drive limits the target i_c so that both ends are within ±V_max: a command step its bridge
  cannot drive is cut to the step it can (a voltage-saturated current loop; the lab design stays
  inside these limits by its budget, so for it the cut never binds).
- ``"voltage"``: the controller's current command becomes a voltage V = R i_cmd + ke ω̂ (back-EMF
  compensated with the speed estimate), clipped to ±V_max and held; the armature current then
  follows the motor speed, i = (V − ke ω(t))/R (L = 0: the armature is quasi-static), clipped to
  ±i_max by the drive.

Both are expressed as a :class:`Hold`: i(t) = clip(i0 + slope·ω(t), ±i_max) over the interval.

``current_loop="pi"`` (current mode with ``lag``): the current loop is a PI controller on the
armature, V = Kp (i_c − i) + Ki ∫(i_c − i), Kp = L·ωc, Ki = R·ωc, with the back-EMF ke ω entering
the armature and not fed forward. Its closed loop is i = ωc/(s + ωc)·i_c + δ: the first-order lag
above (the same :class:`Hold`, the same limits on the command, computed on the lag's part of the
current) plus the loop's response to the back-EMF δ = −ke·s/((Ls + R)(s + ωc))·ω, two states per
motor (:func:`pi_coefficients`, :func:`pi_rates`; the identification's replay uses the same
formula). The engines advance δ with :class:`PIResponse`: the exact discretisation of its linear
ODE over each engine step with ω held at its value at the step's start (the Python loops only;
the compiled loops and the C export refuse it). That step is first order in the engine step: at
the analytic engine's default 1 ms step the response's effect on the angles is up to 25 % off the
converged one, at 0.5 ms (MuJoCo's default) up to 11 % (``docs/identification.md``). The PI loop is
linear: the bridge's V_max is not a saturation inside it (no anti-windup); the lag's command limits
still apply. The lab controller is designed on the lag (the loop's command response, which the PI
loop shares: a PI-drive run uses the lag drive's design). The run records the held set-points in
``SimResult.info["drive_commands"]`` (the current carries δ, so they cannot be recovered from it as
the lag's are): what a lab log of it holds (:func:`flexarm_mj.ident.log.log_from_result`).

:class:`SplitDrive` (case 3 of the lab): motor 1 through a :class:`DriveParams` drive, motor 2 fed
by the voltage source of a :class:`~flexarm_mj.hardware.motor.DCMotorParams` (the energy-limited
source: its own R, ke, V_max, i_max; L = 0). Its command is [i1 [A], V2 [V]].
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass
from typing import ClassVar

import numpy as np

from flexarm_mj.errors import ParameterError
from flexarm_mj.model.params import check_number
from flexarm_mj.hardware.armature import Armature

__all__ = ["DriveParams", "SplitDrive", "Hold", "DRIVE_MODES", "CURRENT_LOOPS", "plain", "lag_mean", "hold_form",
           "pi_coefficients", "pi_rates", "PIResponse", "pi_response"]

DRIVE_MODES = ("current", "voltage")
#: Models of the current loop (:attr:`DriveParams.current_loop`): the first-order lag, or a PI loop with back-EMF.
CURRENT_LOOPS = ("lag", "pi")
_ZERO2 = np.zeros(2)
_BOTH = np.array([True, True])
_BOTH.flags.writeable = False


def plain(v):
    """A float, or a list of floats for an array (for ``SimResult.info``, which is JSON)."""
    a = np.asarray(v, float)
    return float(a) if a.ndim == 0 else a.tolist()


def lag_mean(wc: float, a, b):
    """Mean of e^{−ωc τ} over τ in [a, b] [s]: (e^{−ωc a} − e^{−ωc b}) / (ωc (b − a)).

    The current loop's step response i(τ) = i_c + (i(t_k) − i_c) e^{−ωc τ} averages over [a, b]
    to i_c + (i(t_k) − i_c) · lag_mean: what an engine applies as the constant current of a step
    that spans [a, b] of a hold. Floats give a float (``math.exp``); arrays of one shape give an
    array (``numpy.exp``), elementwise.

    Parameters
    ----------
    wc : float
        Current-loop bandwidth 2π f [rad/s], > 0.
    a, b : float or ndarray
        Interval ends after the sample [s], b > a.
    """
    if isinstance(a, float) and isinstance(b, float):
        return (math.exp(-wc * a) - math.exp(-wc * b)) / (wc * (b - a))
    return (np.exp(-wc * a) - np.exp(-wc * b)) / (wc * (b - a))


def pi_coefficients(R: float, L: float, ke: float, wc: float) -> tuple:
    """(a, b, k) of the PI current loop's response to back-EMF (Kp = L·ωc, Ki = R·ωc, no feedforward).

    The loop gives i = ωc/(s + ωc)·i_c + δ with δ = −ke·s/((Ls + R)(s + ωc))·ω: the first-order lag
    of the command plus δ'' + a δ' + b δ = −k ω', a = R/L + ωc, b = R·ωc/L, k = ke/L
    (:func:`pi_rates`). R [Ω] > 0, L [H] > 0, ke [V s/rad] >= 0, ωc [rad/s] > 0.
    """
    if not (R > 0 and L > 0 and ke >= 0 and wc > 0):
        raise ParameterError("the PI current loop needs R > 0, L > 0, ke >= 0 and a current-loop bandwidth > 0")
    return (R / L + wc, R * wc / L, ke / L)


def pi_rates(delta, eta, omega, coeffs):
    """(δ', η') of the PI loop's back-EMF response: δ' = η − k ω, η' = −a η + a k ω − b δ.

    The states are δ [A] (added to the lag's current) and η = δ' + k ω [A/s] (so that ω' does not
    appear); ``coeffs`` = (a, b, k) of :func:`pi_coefficients`. Elementwise on floats, arrays or
    CasADi symbols: the one formula of the engines (:class:`PIResponse`) and the identification's
    replay (:func:`flexarm_mj.ident.model.augmented`).
    """
    a, b, k = coeffs
    return eta - k * omega, -a * eta + a * k * omega - b * delta


class PIResponse:
    """The PI loop's back-EMF response δ of both motors, advanced by engine steps of h [s].

    Over a step the motor speed ω is held at its value at the step's start, and the linear ODE of
    :func:`pi_rates` is integrated exactly for it: s⁺ = Φ s + Γ ω, and the mean of δ over the step,
    m_s·s + m_ω ω, is what the step applies on top of the lag's mean current (one 4×4 matrix
    exponential at construction, from :func:`pi_rates` itself). It starts at rest, δ = η = 0: the
    drive switched on at t = 0 with its integrator empty.

    Parameters
    ----------
    coeffs : tuple
        (a, b, k) of :func:`pi_coefficients`.
    h : float
        The engine step [s], > 0.
    """

    __slots__ = ("coeffs", "h", "Phi", "Gam", "ms", "mw", "s")

    def __init__(self, coeffs, h: float):
        from scipy.linalg import expm

        self.coeffs, self.h = coeffs, h
        M = np.zeros((4, 4))            # [δ, η, ω, ∫δ]: the ODE's columns from pi_rates on unit inputs
        for j, unit in enumerate(((1.0, 0.0, 0.0), (0.0, 1.0, 0.0), (0.0, 0.0, 1.0))):
            M[:2, j] = pi_rates(*unit, coeffs)
        M[3, 0] = 1.0
        E = expm(h * M)
        self.Phi, self.Gam = E[:2, :2].copy(), E[:2, 2].copy()
        self.ms, self.mw = E[3, :2] / h, E[3, 2] / h
        self.s = np.zeros((2, 2))       # per motor (δ, η)

    def step(self, omega) -> np.ndarray:
        """The mean δ (2,) [A] over the next step at motor speeds ω (2,) [rad/s]; advances the state."""
        s = self.s
        mean = s @ self.ms + self.mw * omega
        self.s = s @ self.Phi.T + np.outer(omega, self.Gam)
        return mean

    def applied(self, current, omega, i_max) -> np.ndarray:
        """The current (2,) [A] a step applies: the lag's mean ``current`` + the mean δ at motor speeds
        ω (2,) [rad/s] (:meth:`step`: advances the state), clipped to ±``i_max`` (the drive's limit)."""
        return np.clip(current + self.step(omega), -i_max, i_max)

    def delta(self) -> np.ndarray:
        """δ (2,) [A] now."""
        return self.s[:, 0].copy()

    def rate(self, omega) -> np.ndarray:
        """δ' = η − k ω (2,) [A/s] now, at motor speeds ω (2,)."""
        return pi_rates(self.s[:, 0], self.s[:, 1], omega, self.coeffs)[0]


def pi_response(law, h: float) -> "PIResponse | None":
    """The :class:`PIResponse` of a sampled law's drive for engine steps of h [s] (None unless its
    drive is a ``DriveParams(current_loop="pi")``): what a plant's held stepper advances."""
    get = getattr(getattr(law, "drive", None), "pi_response", None)
    return None if get is None else get(h)


class Hold:
    """The drive's output over one hold interval: i(t) = clip(i0 + slope·ω(t), ±i_max) per motor.

    With a current-loop lag (:attr:`DriveParams.lag`) the target i0 of a current-mode motor is
    reached as i(τ) = i0 + (start − i0) e^{−ωc τ}, τ = t − t_k: :meth:`over` gives the hold whose
    i0 is the exact mean of that current over a sub-interval (what the engines apply per step).

    Attributes
    ----------
    i0 : ndarray, shape (2,)
        Current at zero motor speed [A] (with a lag: the target).
    slope : ndarray, shape (2,)
        ∂i/∂ω [A s/rad] (0 in current mode, −ke/R in voltage mode).
    i_max : float or ndarray, shape (2,)
        Current limit [A] (per motor for a :class:`SplitDrive`).
    lag : ndarray of bool, shape (2,), or None
        Motors whose current follows a first-order current loop.
    start : ndarray, shape (2,)
        Actual current at the sample [A] (lagged motors).
    wc : float
        Current-loop bandwidth 2π f [rad/s].
    """

    __slots__ = ("i0", "slope", "i_max", "const", "lag", "start", "wc", "jump")

    def __init__(self, i0: np.ndarray, slope: np.ndarray, i_max, lag=None, start=None, wc: float = 0.0):
        self.i0, self.slope, self.i_max = i0, slope, i_max
        # current mode: i0 is already inside the limits and does not depend on ω
        self.const = slope is _ZERO2
        self.lag, self.start, self.wc = lag, start, wc
        # the lagged motors' start − target [A] (0 elsewhere): i(τ) = current(ω) + jump e^{−ωc τ}
        self.jump = None if lag is None else np.where(lag, start - i0, 0.0)

    def current(self, omega) -> np.ndarray:
        """Armature currents [A] at motor speeds ω (2,) [rad/s] (with a lag: the target)."""
        if self.const:
            return self.i0
        return np.minimum(np.maximum(self.i0 + self.slope * omega, -self.i_max), self.i_max)

    def current_jacobian(self, omega) -> np.ndarray:
        """∂i/∂ω per motor (2,) [A s/rad] (0 where clipped)."""
        if self.const:
            return self.slope
        i = self.i0 + self.slope * omega
        return np.where(np.abs(i) < self.i_max, self.slope, 0.0)

    def actual(self, omega, tau: float) -> np.ndarray:
        """The current (2,) [A] at τ [s] after the sample (the target where there is no lag)."""
        if self.lag is None:
            return self.current(omega)
        return self.current(omega) + self.jump * math.exp(-self.wc * tau)

    def rate(self, omega, tau: float) -> np.ndarray:
        """di/dt (2,) [A/s] at τ [s] after the sample (0 without a lag; L = 0 in voltage mode)."""
        if self.lag is None:
            return np.zeros(2)
        return self.jump * (-self.wc * math.exp(-self.wc * tau))

    def over(self, a: float, b: float) -> "Hold":
        """The hold applied over [a, b] [s] after the sample: the lagged currents' exact mean there."""
        if self.lag is None:
            return self
        return Hold(self.i0 + self.jump * lag_mean(self.wc, a, b), self.slope, self.i_max)


@dataclass(frozen=True)
class DriveParams(Armature):
    """Both motor drives (identical, as the paper's motors): the motor's :class:`Armature` and its bridge.

    Parameters
    ----------
    R : float
        Armature resistance [Ω], > 0.
    L : float
        Armature inductance [H], >= 0 (enters the current loop; see the module docstring).
    ke : float
        Back-EMF constant [V s/rad], > 0.
    i_max : float
        Current limit [A], > 0.
    V_max : float
        Voltage limit of the bridge [V], > 0.
    mode : {"current", "voltage"}
    bandwidth : float
        Current-loop bandwidth [Hz], > 0 (current mode).
    lag : bool
        Simulate the current loop (current mode) as a first-order lag of ``bandwidth``: the current
        moves from its value at the sample towards the held command as e^{−2π·bandwidth·τ}, and the
        terminal voltage includes L di/dt (default). False: the command is reached at once (an
        ideal current loop; ``renders/lab_report.md`` gives what the lag changes).
    current_loop : {"lag", "pi"}
        The current loop's model (current mode with ``lag``): ``"lag"`` the first-order lag
        (default), ``"pi"`` a PI loop (Kp = L·ωc, Ki = R·ωc) with the back-EMF entering the armature
        (the module docstring; needs L > 0; the sampled runs' Python loop only).
    """

    L: float = 2e-3
    i_max: float = 30.0
    V_max: float = 48.0
    mode: str = "current"
    bandwidth: float = 2000.0
    lag: bool = True
    current_loop: str = "lag"

    kind: ClassVar[str] = "drive parameter"

    def __post_init__(self):
        super().__post_init__()
        for name in ("i_max", "V_max", "bandwidth"):
            object.__setattr__(self, name, check_number(self.kind, name, getattr(self, name), "positive"))
        if not isinstance(self.lag, bool):
            raise ParameterError(f"drive lag must be True or False, got {self.lag!r}")
        if self.mode not in DRIVE_MODES:
            raise ParameterError(f"drive mode must be one of {', '.join(DRIVE_MODES)}, got {self.mode!r}")
        if self.current_loop not in CURRENT_LOOPS:
            raise ParameterError(f"drive current_loop must be one of {', '.join(CURRENT_LOOPS)}, "
                                 f"got {self.current_loop!r}")
        if self.current_loop == "pi" and (self.mode != "current" or not self.lag or self.L <= 0.0):
            raise ParameterError("drive current_loop='pi' is a model of the current loop: it needs mode 'current', "
                                 f"lag=True and L > 0 (got mode {self.mode!r}, lag={self.lag}, L = {self.L:g} H)")

    def replace(self, **changes) -> "DriveParams":
        return dataclasses.replace(self, **changes)

    def current_range(self, omega) -> tuple[np.ndarray, np.ndarray]:
        """(lo, hi) currents [A] the drive can deliver at motor speeds ω (2,) [rad/s] (current mode)."""
        lo = np.maximum(self.current(-self.V_max, omega), -self.i_max)
        hi = np.minimum(self.current(self.V_max, omega), self.i_max)
        return lo, np.maximum(hi, lo)

    @property
    def lag_mask(self):
        """Motors (2,) whose current lags (current mode with ``lag``), or None."""
        return _BOTH if self.lag and self.mode == "current" else None

    @property
    def wc(self) -> float:
        """The current loop's corner ωc = 2π·bandwidth [rad/s]."""
        return 2.0 * math.pi * self.bandwidth

    def pi_response(self, h: float) -> "PIResponse | None":
        """A fresh :class:`PIResponse` for engine steps of h [s] with ``current_loop="pi"``, else None."""
        if self.current_loop != "pi":
            return None
        return PIResponse(pi_coefficients(self.R, self.L, self.ke, self.wc), h)

    @property
    def step_volts(self) -> float:
        """Volts per ampere of a command step the current loop needs at once: L ωc [V/A] (0 without a lag).

        Just after a step Δi the current rises at ωc Δi, so the terminal voltage carries L ωc Δi.
        """
        return self.L * 2.0 * math.pi * self.bandwidth if self.lag_mask is not None else 0.0

    def hold(self, i_cmd, omega, omega_est=None, start=None) -> Hold:
        """The :class:`Hold` for a commanded current i_cmd (2,) [A].

        ``omega`` (2,) [rad/s] is the motor speed at the sample (the current loop sees its own
        back-EMF); ``omega_est`` the controller's estimate (voltage mode's back-EMF compensation;
        default ``omega``); ``start`` (2,) [A] the actual current at the sample (with ``lag``).
        """
        if self.mode == "current":        # = clip(i_cmd, current_range(ω)), on floats (the hot path)
            Vm, im = self.V_max, self.i_max
            om, ic = omega.tolist(), i_cmd.tolist()        # Python floats: ~10× faster than numpy scalars here
            out = [0.0, 0.0]
            if self.lag:
                wc = self.wc
                start = np.zeros(2) if start is None else start
                Lw, st = self.L * wc, start.tolist()
            for k in range(2):
                lo = max(self.current(-Vm, om[k]), -im)
                hi = min(self.current(Vm, om[k]), im)
                if self.lag and Lw > 0.0:  # the bridge's V_max at the step: V(0) = R i0 + L ωc (i_c − i0) + ke ω
                    i0 = st[k]
                    lo = max(lo, i0 + self.inductive_voltage(-Vm, i0, om[k]) / Lw)
                    hi = min(hi, i0 + self.inductive_voltage(Vm, i0, om[k]) / Lw)
                out[k] = min(max(ic[k], lo), max(hi, lo))
            if self.lag:
                return Hold(np.array(out), _ZERO2, im, self.lag_mask, start, wc)
            return Hold(np.array(out), _ZERO2, im)
        # voltage mode
        w = np.asarray(omega if omega_est is None else omega_est, float)
        V = np.clip(self.R * i_cmd + self.back_emf(w), -self.V_max, self.V_max)
        i0, slope = self.current_affine(V)
        return Hold(i0, np.full(2, slope), self.i_max)

    def voltage(self, i, omega, di=0.0) -> np.ndarray:
        """Terminal voltage R i + L di/dt + ke ω [V] for currents i [A], motor speeds ω [rad/s] and
        di/dt [A/s] (..., 2) (di/dt = 0 in a hold without a current-loop lag): the drive's
        :meth:`Armature.terminal_voltage`."""
        return self.terminal_voltage(i, omega, di)

    def actuators(self) -> tuple:
        """Per motor (mode, R [Ω], ke [V s/rad], i_max [A], V_max [V]): what MuJoCo's actuators are set from."""
        return ((self.mode, self.R, self.ke, self.i_max, self.V_max),) * 2

    def as_dict(self) -> dict:
        return dataclasses.asdict(self)


@dataclass(frozen=True)
class SplitDrive:
    """Motor 1 through ``drive`` (its current or voltage mode), motor 2 from the voltage source ``motor``.

    The command is [i1 [A], V2 [V]]: the law's current for motor 1 and the source's voltage (held
    over the interval, clipped to ±motor.V_max); motor 2's current then follows its speed,
    i2 = (V2 − ke2 ω2)/R2 clipped to ±motor.i_max (L = 0, as :class:`DriveParams`' voltage mode).

    Parameters
    ----------
    drive : DriveParams
        Motor 1's drive.
    motor : DCMotorParams
        Motor 2's armature and source (``L`` must be 0 here).
    """

    drive: DriveParams
    motor: object

    def __post_init__(self):
        if getattr(self.drive, "current_loop", "lag") != "lag":
            raise ParameterError(f"drive current_loop={self.drive.current_loop!r}: case 3's split drive simulates "
                                 "motor 1's current loop as the first-order lag only (current_loop='lag')")
        if getattr(self.motor, "L", 0.0) != 0.0:
            raise ParameterError(f"the lab's motor 2 is quasi-static (L = 0); got L = {self.motor.L:g} H "
                                 "(controller 'voltage' simulates the armature inductance)")
        d, m = self.drive, self.motor        # per-motor arrays, built once (the per-sample path reads them)
        for name, v in (("i_max", (d.i_max, m.i_max)), ("V_max", (d.V_max, m.V_max)), ("R", (d.R, m.R)),
                        ("ke", (d.ke, m.ke)), ("L", (d.L, 0.0))):
            object.__setattr__(self, "_" + name, np.array(v))

    mode = "split"

    @property
    def i_max(self) -> np.ndarray:
        """Current limits (2,) [A]."""
        return self._i_max

    @property
    def V_max(self) -> np.ndarray:
        """Voltage limits (2,) [V]."""
        return self._V_max

    @property
    def R(self) -> np.ndarray:
        """Armature resistances (2,) [Ω]."""
        return self._R

    @property
    def ke(self) -> np.ndarray:
        """Back-EMF constants (2,) [V s/rad]."""
        return self._ke

    @property
    def L(self) -> np.ndarray:
        """Armature inductances (2,) [H] (motor 2: 0)."""
        return self._L

    @property
    def bandwidth(self) -> float:
        return self.drive.bandwidth

    @property
    def lag_mask(self):
        """Motors (2,) whose current lags (motor 1 with a lagging drive), or None."""
        return None if self.drive.lag_mask is None else np.array([True, False])

    def hold(self, cmd, omega, omega_est=None, start=None) -> Hold:
        """The :class:`Hold` for the command [i1 [A], V2 [V]] at motor speeds ω (2,) [rad/s]."""
        h1 = self.drive.hold(np.array([float(cmd[0]), 0.0]), omega, omega_est, start)
        m = self.motor
        V2 = min(max(float(cmd[1]), -m.V_max), m.V_max)
        i2, slope2 = m.current_affine(V2)
        return Hold(np.array([h1.i0[0], i2]), np.array([h1.slope[0], slope2]), self._i_max,
                    self.lag_mask, h1.start, h1.wc)

    def voltage(self, i, omega, di=0.0) -> np.ndarray:
        """Terminal voltages R i + L di/dt + ke ω (..., 2) [V] (motor 2: L = 0): the
        :meth:`Armature.terminal_voltage` formula on the per-motor arrays :attr:`R`, :attr:`L`, :attr:`ke`."""
        return Armature.terminal_voltage(self, i, omega, di)

    def actuators(self) -> tuple:
        m = self.motor
        return (self.drive.actuators()[0], ("voltage", m.R, m.ke, m.i_max, m.V_max))

    def as_dict(self) -> dict:
        m = self.motor
        return {"motor1": self.drive.as_dict(),
                "motor2": {"source": "voltage", "R": m.R, "ke": m.ke, "V_max": m.V_max, "i_max": m.i_max,
                           "V": m.V, "ramp": m.ramp, "profile": m.profile}}


def hold_form(step_limit: bool, i_cmd, omega, start, R, L, ke, V_max, i_max, Lw, ns):
    """:meth:`DriveParams.hold` in current mode on symbols (the compiled loop): the target i0 (2,) [A].

    The same limits, per motor: the command clipped to ±i_max, to the currents the bridge can push
    against the back-EMF, (±V_max − ke ω)/R, and with the current loop simulated and L > 0
    (``step_limit``, L ωc = ``Lw``) to the step whose inductive voltage the bridge can drive at the sample,
    start + (±V_max − R start − ke ω)/(L ωc). ``ns`` has ``fmin``, ``fmax``, ``vertcat`` (CasADi).
    Arguments are symbols: i_cmd, omega, start (2,) [A, rad/s, A], the drive's numbers scalars.
    """
    out = []
    for k in range(2):
        om = omega[k]
        lo = ns.fmax((-V_max - ke * om) / R, -i_max)
        hi = ns.fmin((V_max - ke * om) / R, i_max)
        if step_limit:
            i0 = start[k]
            lo = ns.fmax(lo, i0 + (-V_max - R * i0 - ke * om) / Lw)
            hi = ns.fmin(hi, i0 + (V_max - R * i0 - ke * om) / Lw)
        out.append(ns.fmin(ns.fmax(i_cmd[k], lo), ns.fmax(hi, lo)))
    return ns.vertcat(*out)
