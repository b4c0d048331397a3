"""The digital control loop: sample rate, zero-order hold, optional one-sample delay, sensors and drives.

A *sampled law* is what the engines' sampled paths run (``is_sampled(law)``): at each sample time
t_k = k/rate the engine calls ``run.sample(k, t_k, x)`` with the true state x; the law reads its
sensors (:mod:`flexarm_mj.hardware.sensors`), computes a current command, and the drive
(:mod:`flexarm_mj.hardware.drive`) turns it into the :class:`~flexarm_mj.hardware.drive.Hold` the
engine applies until t_k+1. The engine integrates the arm between samples (analytic: exactly for
the held input; MuJoCo: ``mj_step``).

:class:`DigitalLoop` puts any :class:`~flexarm_mj.control.base.ControlLaw` in this loop (the
paper's controllers too): its internal states advance by one explicit Euler step per sample, as a
microcontroller would.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Callable

import numpy as np

from flexarm_mj.model.budgets import rate_problem, steps_problem
from flexarm_mj.errors import ParameterError, SimulationError
from flexarm_mj.names import POS, VEL
from flexarm_mj.hardware.drive import DriveParams, Hold, plain
from flexarm_mj.hardware.sensors import Sensors

__all__ = ["DigitalLoop", "SampleForm", "SampledRun", "is_sampled", "check_rate", "Schedule", "schedule", "loop_matrix",
           "noise_gain", "impulse_sum", "impulse_sums"]


def is_sampled(law) -> bool:
    """True for a law the engines run as a sampled (digital) loop."""
    return bool(getattr(law, "sampled", False))


def check_rate(rate) -> float:
    """The sample rate [Hz] as a float; :class:`ParameterError` unless finite and > 0."""
    if isinstance(rate, bool) or not isinstance(rate, (int, float, np.integer, np.floating)) \
            or not math.isfinite(rate) or rate <= 0:
        raise ParameterError(f"rate must be a finite number > 0 [Hz], got {rate!r}")
    problem = rate_problem(float(rate))
    if problem:
        raise ParameterError(problem)
    return float(rate)


@dataclass(frozen=True)
class SampleForm:
    """A sampled law's command at one sample as a formula: what a compiled loop composes.

    A sampled law that can run compiled (``loop="compiled"`` / ``loop="c"``,
    :mod:`flexarm_mj.engines.compiled_loop`, the exported C of :mod:`flexarm_mj.export`) returns one
    from ``law.sample_form()`` (:meth:`DigitalLoop.sample_form`); the loop knows nothing else of the law.
    The contract:

    1. ``formula(form, k, xs, uff, xhat, z, ns) -> (i_law, z_next)``: the command (2,) [A] computed
       at sample k and the law's own state after it, on symbols or arrays of the namespace ``ns``
       (CasADi: ``fmin``, ``fmax``, ``mtimes``, ``reshape``, ``vertcat``). Inputs: the plan x*(t_k)
       (8,) [rad, rad/s], the held feedforward ``uff`` (2,) [A], the estimate x̂ (8,) the loop's
       sensors formed, the law's state ``z`` (:attr:`n_states`,). ``k`` maps each name of
       :attr:`sizes` to its constants (a vector, matrices column-major) and holds the loop's own
       constants too (``k["i_max"]`` [A], the drive's limit).
    2. It must be the formula of the law's ``command`` (its Python loop): the two loops are then the
       same law; a law that cannot say so returns a str (why it has none) instead of a form.
    3. :attr:`gains` holds the constants' values (name → array, in :attr:`sizes`' order and lengths).
       They are *inputs* of a compiled function: equality and hash (a compiled function's cache key)
       are ``kind``, ``n_states``, ``sizes`` and ``formula``, never the numbers, so a new design or a
       Monte-Carlo draw costs no new function.
    4. The computation delay is the loop's (``law.delay``): the loop holds the form's command one
       sample. The plan comes from ``law.sample_inputs(k0, n)`` -> x* (n, 8), uff (n, 2), the values
       the law's ``command`` uses at samples k0 … k0 + n − 1.
    """

    kind: str
    n_states: int
    sizes: tuple[tuple[str, int], ...]
    formula: Callable
    gains: dict = field(default_factory=dict, compare=False, repr=False)

    def terms(self, k: dict, xs, uff, xhat, z, ns):
        """(i_law, z_next) of one sample (item 1)."""
        return self.formula(self, k, xs, uff, xhat, z, ns)

    def vectors(self) -> dict[str, np.ndarray]:
        """Each gain as a vector (matrices column-major), checked against its declared length."""
        out = {}
        for name, n in self.sizes:
            if name not in self.gains:
                raise ParameterError(f"sample form {self.kind!r}: no value for its gain {name!r}")
            v = np.asarray(self.gains[name], float).reshape(-1, order="F")
            if v.size != n:
                raise ParameterError(f"sample form {self.kind!r}: gain {name!r} has {v.size} values, declared {n}")
            out[name] = v
        return out


@dataclass
class DigitalLoop:
    """Any control law evaluated at ``rate`` Hz from sensor readings, its current held in between.

    Parameters
    ----------
    law : ControlLaw
        Evaluated as ``law.current(t_k, x̂, z, x_ref(t_k))``.
    reference : Reference
        The reference the law follows (``x_ref`` of the result).
    rate : float
        Sample rate [Hz].
    drive : DriveParams
    sensors : Sensors
    delay : bool
        One-sample computation delay: the command computed at t_k is applied at t_k+1.
    """

    law: object
    reference: object
    rate: float = 1000.0
    drive: DriveParams = field(default_factory=DriveParams)
    sensors: Sensors = field(default_factory=Sensors)
    delay: bool = False
    sampled = True

    def __post_init__(self):
        self.rate = check_rate(self.rate)
        self.name = getattr(self, "name", None) or self.law.name
        self.n_states = 0

    @property
    def period(self) -> float:
        """Sample period 1/rate [s]."""
        return 1.0 / self.rate

    def sample_form(self) -> SampleForm | str:
        """The law's one-sample formula (:class:`SampleForm`), or why it has none (a str): a law in
        this loop is a Python ``ControlLaw`` with its own states, so it has none (the Python loop runs it)."""
        return (f"controller {self.name!r} ({type(self).__name__}) has no one-sample form "
                f"(sample_form, flexarm_mj.control.digital.SampleForm)")

    def setup(self) -> dict:
        """The loop's settings for ``SimResult.info``."""
        d = self.drive
        return {"digital": True, "rate": self.rate, "delay": self.delay, "i_max": plain(d.i_max), "V_max": plain(d.V_max),
                "drive": d.as_dict(), "current_loop_lag_s": 1.0 / (2.0 * math.pi * d.bandwidth),
                "sensors": self.sensors.as_dict()}

    # -- what a law does at a sample ---------------------------------------------------------------
    def initial_state(self) -> np.ndarray:
        return self.law.initial_state()

    def command(self, k: int, t: float, xhat: np.ndarray, run: "SampledRun") -> np.ndarray:
        """Current command (2,) [A] at sample k from the measured state x̂ (8,)."""
        xr = self.reference.value(t)
        u = self.law.current(t, xhat, run.z, xr)
        if run.z.size:
            run.z = run.z + self.period * self.law.state_derivative(t, xhat, run.z, xr)
        return u

    def start(self, x0) -> "SampledRun":
        """Fresh run state (sensors, internal states, held command) from x(0) = x0."""
        return SampledRun(self, np.asarray(x0, float))


class SampledRun:
    """One run of a sampled law: its sensors, internal state, delayed command and the per-sample log.

    Attributes
    ----------
    xhat : ndarray, shape (8,)
        The last measured state [rad, rad/s].
    i_cmd : ndarray, shape (2,)
        The law's last command [A] (before the drive's limits).
    v_end : ndarray, shape (2,)
        max |V| [V] of each hold at its end (just before the next sample), over the run.

    With a current-loop lag the outputs at a sample are the actual current (the previous
    command's, nearly) and the voltage just after the new command, R i + L di/dt + ke ω, the
    largest of the interval (|di/dt| decays from there).
    """

    def __init__(self, loop, x0: np.ndarray):
        self.loop = loop
        self.sensors = loop.sensors.start(x0, loop.period)
        self.z = np.asarray(loop.initial_state(), float)
        self.pending = np.zeros(2)
        self.hold: Hold | None = None
        self.xhat = np.asarray(x0, float).copy()
        self.i_cmd = np.zeros(2)
        self._at = (None, None, None)     # (x, i, V) at the last sample, reused by outputs(x)
        self.v_end = np.zeros(2)
        #: the PI current loop's back-EMF response (:class:`~flexarm_mj.hardware.drive.PIResponse`), set by
        #: the engine that advances it (DriveParams(current_loop="pi")): added to the currents and voltages
        self.pi = None
        #: with ``pi``: the held set-point (2,) [A] of every sample (the drive's command after its limits)
        self.targets = []
        self._decay = math.exp(-2.0 * math.pi * getattr(loop.drive, "bandwidth", 0.0) * loop.period)

    def sample(self, k: int, t: float, x: np.ndarray) -> Hold:
        """Read the sensors at the true state x (8,), compute and hold the next command."""
        loop = self.loop
        drive = loop.drive
        om = x[5::2]                                   # θ̇M1, θ̇M2
        start = None
        if self.hold is not None:
            prev = self.hold
            if prev.lag is None:
                v = np.abs(drive.voltage(prev.current(om), om))
            else:                 # the current loop's state carries over: = prev.actual(om, h), prev.rate(om, h)
                e = self._decay                        # e^{−ωc h}
                start = (prev.i0 if prev.const else prev.current(om)) + prev.jump * e
                if self.pi is None:
                    v = np.abs(drive.voltage(start, om, prev.jump * (-prev.wc * e)))
                else:             # start stays the lag's part: the PI loop's δ is added to what the motor sees
                    v = np.abs(drive.voltage(start + self.pi.delta(), om,
                                             prev.jump * (-prev.wc * e) + self.pi.rate(om)))
            self.v_end = np.maximum(self.v_end, v)
        xhat = self.sensors.measure(x)
        self.xhat = xhat
        i_cmd = loop.command(k, t, xhat, self)
        if not (math.isfinite(i_cmd[0]) and math.isfinite(i_cmd[1])):
            raise SimulationError(f"the controller returned a non-finite current {i_cmd} at t = {t:.6g} s")
        if loop.delay:
            i_cmd, self.pending = self.pending, i_cmd
        self.i_cmd = i_cmd
        hold = drive.hold(i_cmd, om, xhat[5::2], start)
        self.hold = hold
        if self.pi is not None:
            self.targets.append(hold.i0.tolist())
        if hold.lag is None:
            i = hold.current(om)
            self._at = (x, i, drive.voltage(i, om))
        else:                 # just after the sample: L di/dt at its largest (= hold.actual, hold.rate at 0)
            i = (hold.i0 if hold.const else hold.current(om)) + hold.jump
            di = hold.jump * -hold.wc
            if self.pi is not None:
                i, di = i + self.pi.delta(), di + self.pi.rate(om)
            self._at = (x, i, drive.voltage(i, om, di))
        return hold

    def outputs(self, x: np.ndarray, tau: float | None = None) -> tuple[np.ndarray, np.ndarray]:
        """Current (2,) [A] and voltage (2,) [V] of the present hold at the true state x, τ [s] after
        its sample (default: the end of the hold; used with a current-loop lag)."""
        if x is self._at[0]:
            return self._at[1], self._at[2]
        om = x[5::2]
        if self.hold.lag is None:
            i = self.hold.current(om)
            return i, self.loop.drive.voltage(i, om)
        h = self.loop.period if tau is None else tau
        i, di = self.hold.actual(om, h), self.hold.rate(om, h)
        if self.pi is not None:
            i, di = i + self.pi.delta(), di + self.pi.rate(om)
        return i, self.loop.drive.voltage(i, om, di)


def loop_matrix(Ad, Bd, K, sensors: Sensors, period: float, pos=POS, vel=VEL) -> np.ndarray:
    """The sampled closed loop as one linear map, with the sensors' velocity estimate in it.

    Ideal sensors: Ad − Bd K. Encoders: the state is [x (n), θ_k−1 (p), v̂_k−1 (p)] with
    v̂_k = α v̂_k−1 + (1 − α)(θ_k − θ_k−1)/h and u_k = −K [θ_k, v̂_k, (held current)]: the half-sample
    lag of a difference quotient is in the loop, so a gain it destabilises is rejected. ``pos``,
    ``vel`` (p each) index the measured angles and their rates in x (default the arm's 8 states;
    states after them, e.g. a delayed current, are fed back exactly).
    """
    if sensors.ideal:
        return Ad - Bd @ K
    n, npos = Ad.shape[0], len(pos)
    nb = 2 * npos
    a = np.exp(-2.0 * np.pi * sensors.velocity_cutoff * period)
    P = np.eye(n)[list(pos)]           # positions of x
    Kp, Kv, Kr = K[:, list(pos)], K[:, list(vel)], K[:, nb:]
    # v̂_k = Vx x + Vp p + Vv v
    I = np.eye(npos)
    Vx, Vp, Vv = (1 - a) / period * P, -(1 - a) / period * I, a * I
    # u_k = −Kp P x − Kv v̂_k − Kr x[nb:]
    Ux = -Kp @ P - Kv @ Vx
    if n > nb:
        Ux[:, nb:] -= Kr
    Up, Uv = -Kv @ Vp, -Kv @ Vv
    M = np.zeros((n + nb, n + nb))
    M[:n, :n] = Ad + Bd @ Ux
    M[:n, n:n + npos] = Bd @ Up
    M[:n, n + npos:] = Bd @ Uv
    M[n:n + npos, :n] = P
    M[n + npos:, :n], M[n + npos:, n:n + npos], M[n + npos:, n + npos:] = Vx, Vp, Vv
    return M


def noise_gain(Ad, Bd, K, sensors: Sensors, period: float, n_steps: int = 12000, pos=POS, vel=VEL,
               increment: bool = False) -> np.ndarray:
    """ℓ1 gain (m, p) from encoder reading errors to the currents through the closed loop [A/rad].

    ``increment=True``: the ℓ1 gain to the sample-to-sample change of the current, u_k − u_k−1
    (Σₖ |hₖ − hₖ₋₁|): what a current loop must follow every sample (with inductance L and
    bandwidth ωc, a step Δi needs L ωc Δi volts at its start).

    The readings are θ + η; the velocity estimate differences them, the LQR acts on both, and the
    arm moves in response (which the controller then sees too): the worst-case current deviation
    for |ηᵢ| ≤ ε is Σₖ |hₖ| ε, with hₖ the impulse response of the linear sampled loop (summed
    over ``n_steps`` samples; the slowest mode, the deflection relaxation |z| = 0.9991, decays
    by e⁻¹⁰ in 11 000 samples at 1 kHz). ``pos``, ``vel`` as in :func:`loop_matrix`.
    """
    if sensors.ideal:
        return np.zeros((K.shape[0], len(pos)))
    n, npos = Ad.shape[0], len(pos)
    nb = 2 * npos
    a = np.exp(-2.0 * np.pi * sensors.velocity_cutoff * period)
    P = np.eye(n)[list(pos)]
    c = (1 - a) / period
    Kp, Kv = K[:, list(pos)], K[:, list(vel)]
    M = loop_matrix(Ad, Bd, K, sensors, period, pos, vel)
    # output u_k = C ξ_k + D η_k ; input to ξ_k+1 = G η_k
    C = np.zeros((K.shape[0], n + nb))
    C[:, :n] = -Kp @ P - Kv @ (c * P)
    if n > nb:
        C[:, nb:n] -= K[:, nb:]
    C[:, n:n + npos] = Kv * c
    C[:, n + npos:] = -Kv * a
    D = -Kp - Kv * c
    G = np.zeros((n + nb, npos))
    G[:n] = Bd @ D
    G[n:n + npos] = np.eye(npos)
    G[n + npos:] = c * np.eye(npos)
    with np.errstate(over="ignore", invalid="ignore"):     # an unstable loop: inf/nan, its stability check says why
        return impulse_sum(np.abs(D), D, C, G, M, n_steps, increment)


def impulse_sum(total, last, C, G, M, n_steps, increment, B=64):
    """|h₀| + Σₖ |hₖ| (or |hₖ − hₖ₋₁|) of :func:`noise_gain`, hₖ = C Mᵏ⁻¹ G, in blocks of B samples."""
    return impulse_sums(total, last, C, G, M, n_steps, (increment,), B)[0]


def impulse_sums(total, last, C, G, M, n_steps, increments=(False, True), B=64):
    """:func:`impulse_sum` for each flag of ``increments`` (a tuple), in one pass over the blocks of hₖ
    (the same products; each sum stops at its own tail): a tuple of the totals."""
    Xb = np.empty((B,) + G.shape)      # X_k = M^k G for the k of a block, advanced by M^B
    Xb[0] = G
    for k in range(1, B):
        Xb[k] = M @ Xb[k - 1]
    MB = np.linalg.matrix_power(M, B)
    totals, lasts, going = [total] * len(increments), [last] * len(increments), [True] * len(increments)
    for start in range(0, n_steps, B):
        nb_ = min(B, n_steps - start)
        H = C @ Xb[:nb_]
        for j, increment in enumerate(increments):
            if not going[j]:
                continue
            if increment:
                dH = np.abs(np.diff(np.concatenate([lasts[j][None], H]), axis=0))
            else:
                dH = np.abs(H)
            lasts[j] = H[-1]
            totals[j] = totals[j] + dH.sum(axis=0)
            # the tail: once a term is below 1e-9 of the sum, what is left (a geometric tail of the
            # slowest mode, |z| < 0.9992) adds below 1.3e-6 relative
            if dH[-1].max() < 1e-9 * totals[j].max():
                going[j] = False
        if not any(going):
            break
        Xb = MB @ Xb
    return tuple(totals)


@dataclass(frozen=True)
class Schedule:
    """Integer time base of a sampled run: ``n`` steps of ``step`` [s]; a sample every
    ``sample_every`` steps, an output every ``out_every`` steps."""

    step: float
    n: int
    sample_every: int
    out_every: int

    @property
    def n_out(self) -> int:
        return self.n // self.out_every + 1


def _ratio(a: float, b: float, message: str) -> int:
    r = int(round(a / b))
    if r < 1 or abs(r * b - a) > 1e-9 * a:
        raise ParameterError(message)
    return r


def schedule(duration: float, period: float, dt_out: float, step: float | None = None) -> Schedule:
    """The :class:`Schedule` of a run; ``step`` default min(period, dt_out).

    Raises :class:`ParameterError` when the step does not divide the control period, the output
    interval or the duration.
    """
    if step is None:
        step = min(period, dt_out)
        big = max(period, dt_out)
        _ratio(big, step, f"the output interval dt_out = {dt_out:g} s and the control period {period:g} s "
                          f"(rate {1 / period:g} Hz) must be multiples of one another")
    every = _ratio(period, step, f"the physics step {step:g} s must divide the control period {period:g} s "
                                 f"(rate {1 / period:g} Hz)")
    out = _ratio(dt_out, step, f"dt_out = {dt_out:g} s must be a multiple of the step {step:g} s "
                               f"(the control period {period:g} s or a divisor of it)")
    problem = steps_problem(duration, step, "a longer physics step or a shorter run")
    if problem:
        raise ParameterError(problem)
    n = _ratio(duration, step, f"duration = {duration:g} s must be a multiple of the step {step:g} s")
    if n % out:
        raise ParameterError(f"duration = {duration:g} s must be a multiple of dt_out = {dt_out:g} s")
    return Schedule(step, n, every, out)
