"""Sensors of the digital loop: quantised encoders on the motor and link sides, seeded noise, velocity estimate.

Positions θ1, θ2, θM1, θM2 are read by encoders of ``counts`` per revolution: the reading is the
count ``round(θ/q + σ n)`` times q = 2π/counts, with n standard normal from a numpy Generator
seeded by ``seed`` (σ = ``noise`` in counts). ``counts=None`` gives ideal sensors: the true state,
velocities included.

Velocities are estimated by a filtered difference: v_raw = (θ_k − θ_k−1)/h, then a first-order
low-pass at ``velocity_cutoff`` Hz (exact discretisation, α = exp(−2π f_c h)).

Why a filtered difference and not an observer: it needs no model (so ±10 % plant mismatch does not
bias it), has one setting, and it is in the lab design's loop model (:func:`~flexarm_mj.control.digital.loop_matrix`,
:func:`~flexarm_mj.control.digital.noise_gain`), so its phase lag is part of every stability and
limit check. Why :data:`DEFAULT_CUTOFF` = 10 Hz: the command's sample-to-sample chatter is the
encoder quantisation seen through the velocity estimate. One count (q = 2.4e-5 rad at 2^18) in one
1 ms difference is 0.024 rad/s; at the earlier 300 Hz the filter passes 85 % of it, and the LQR's
θ̇1 gain (342 A s/rad at w = 1.5e4) turned it into current steps of RMS 8.2 A (max 13.7 A) on
case 2 — 6.7 A of the 8.2 from the θ̇1 estimate alone, 0.55 A from the position quantisation
(measured, ``renders/lab_report.md``). Through the current loop (2 mH, 2 kHz) each ampere of step
needs 25 V. The cutoff was chosen by the design it allows with the current loop simulated: the
largest weight w on case 2 (w = 1.4e3, 1.8e3, 2.2e3, 1.8e3 at 3, 5, 10, 15 Hz; 1.0 at 300 Hz),
σ = 1 count of noise still feasible on cases 1 and 2 (infeasible at 300 and 50 Hz on case 1); at
10 Hz the case-2 step RMS is 0.18 A (max 0.65 A) and the peak voltage 33.6 V. The price is the
filter's lag 1/(2π f_c) = 16 ms, which the design carries: max |e1| over a case-2 run 1.7e-4 rad
(3.9e-5 at 300 Hz), still 12× inside the lab arm's error bound. A steady-state Kalman filter on the ZOH
model would smooth further, but its model enters the estimate (a bias under the ±10 % mismatch and
the θ2-dependent inertia the design must tolerate) and the design's loop model would have to carry
it; not done.
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass

import numpy as np

from flexarm_mj.errors import ParameterError
from flexarm_mj.names import POS, VEL
from flexarm_mj.model.params import check_number

__all__ = ["Sensors", "SensorRun", "DEFAULT_COUNTS", "DEFAULT_CUTOFF", "measure_form"]

#: A 18-bit encoder (262144 counts per revolution; q = 2.4e-5 rad), typical of direct-drive axes.
DEFAULT_COUNTS = 2 ** 18
#: Cutoff of the velocity filter [Hz] (the module docstring says why 10 Hz).
DEFAULT_CUTOFF = 10.0


def check_noise_counts(name: str, sigma: float, counts_per_rev: int) -> float:
    """``sigma`` [counts], an encoder noise σ, checked below one revolution (``counts_per_rev``).

    A σ of a revolution or more leaves no angle in the reading; past that the squares and the
    counts themselves overflow (σ = 1e300). Returns ``sigma``; :class:`ParameterError` names
    ``name``, the value and the bound.
    """
    if not sigma < counts_per_rev:
        raise ParameterError(f"{name} = {sigma!r} counts σ is a revolution or more ({counts_per_rev} counts per "
                             "revolution): such a reading carries no angle")
    return sigma


@dataclass(frozen=True)
class Sensors:
    """Encoder and velocity-estimate settings.

    Parameters
    ----------
    counts : int or None
        Counts per revolution (≥ 2), or None for ideal sensors (the true state).
    noise : float
        σ of Gaussian noise in counts (≥ 0), added before quantisation.
    seed : int
        Seed of the noise generator (numpy ``default_rng``).
    velocity_cutoff : float
        Cutoff of the velocity filter [Hz], > 0 (default :data:`DEFAULT_CUTOFF`). A cutoff far above
        the sample rate gives α → 0: the plain one-sample difference, unfiltered (the design still
        checks the limits with it).
    """

    counts: int | None = DEFAULT_COUNTS
    noise: float = 0.0
    seed: int = 0
    velocity_cutoff: float = DEFAULT_CUTOFF

    def __post_init__(self):
        if self.counts is not None:
            if isinstance(self.counts, bool) or not isinstance(self.counts, (int, np.integer)) or self.counts < 2:
                raise ParameterError(f"encoder_counts must be an integer >= 2 (counts per revolution) or None, "
                                     f"got {self.counts!r}")
        object.__setattr__(self, "noise", check_number("sensor parameter", "noise", self.noise, "nonnegative"))
        if isinstance(self.seed, bool) or not isinstance(self.seed, (int, np.integer)) or self.seed < 0:
            raise ParameterError(f"seed must be an integer >= 0, got {self.seed!r}")
        object.__setattr__(self, "velocity_cutoff",
                           check_number("sensor parameter", "velocity_cutoff", self.velocity_cutoff, "positive"))
        if self.counts is None and self.noise > 0:
            raise ParameterError("noise is in encoder counts: give encoder_counts with noise > 0")
        if self.counts is not None:
            check_noise_counts("noise", self.noise, self.counts)

    def replace(self, **changes) -> "Sensors":
        return dataclasses.replace(self, **changes)

    @property
    def ideal(self) -> bool:
        return self.counts is None

    @property
    def quantum(self) -> float:
        """Encoder resolution q = 2π/counts [rad] (0 for ideal sensors)."""
        return 0.0 if self.counts is None else 2.0 * math.pi / self.counts

    def error_bound(self, period: float) -> np.ndarray:
        """Worst-case |x̂ − x| per state (8,) [rad, rad/s] from quantisation and 3σ noise.

        Positions: q/2 + 3σq; velocities: twice that over the period (the difference of two
        readings; the low-pass filter does not enlarge it).
        """
        e = np.zeros(8)
        pos = self.quantum * (0.5 + 3.0 * self.noise)
        e[POS] = pos
        e[VEL] = 2.0 * pos / period
        return e

    def velocity_filter(self, period: float) -> tuple[float, float]:
        """The velocity filter's coefficients at sample period ``period`` [s]: (α, gain), with
        v⁺ = α v + gain (pos⁺ − pos), α = e^{−2π f_c period}, gain = (1 − α)/period."""
        alpha = math.exp(-2.0 * math.pi * self.velocity_cutoff * period)
        return alpha, (1.0 - alpha) / period

    def start(self, x0, period: float) -> "SensorRun":
        """Fresh sensor state for a run starting at rest in x0 (8,)."""
        return SensorRun(self, np.asarray(x0, float), period)

    def as_dict(self) -> dict:
        return {"counts": self.counts, "noise": self.noise, "seed": int(self.seed),
                "velocity_cutoff": self.velocity_cutoff}


class SensorRun:
    """The sensors during one run: the noise generator, the last reading, the filtered velocity."""

    def __init__(self, sensors: Sensors, x0: np.ndarray, period: float):
        self.s = sensors
        self.h = period
        self.rng = np.random.default_rng(sensors.seed)
        self.alpha, self.gain = sensors.velocity_filter(period)
        self.prev = None
        self.vel = np.asarray(x0, float)[VEL].copy()
        self.q = sensors.quantum

    def read_positions(self, x: np.ndarray) -> np.ndarray:
        """Encoder readings of θ1, θ2, θM1, θM2 (4,) [rad]."""
        q = self.q
        c = x[0::2] / q                  # POS = 0, 2, 4, 6
        if self.s.noise > 0:
            c = c + self.s.noise * self.rng.standard_normal(4)
        return np.round(c) * q

    def measure(self, x: np.ndarray) -> np.ndarray:
        """The measured state x̂ (8,) for the true state x (8,) at this sample."""
        x = np.asarray(x, float)
        if self.s.ideal:
            return x.copy()
        pos = self.read_positions(x)
        if self.prev is not None:
            self.vel = self.alpha * self.vel + self.gain * (pos - self.prev)
        self.prev = pos
        out = np.empty(8)
        out[0::2] = pos                  # POS
        out[1::2] = self.vel             # VEL
        return out


def measure_form(ideal: bool, x, prev, vel, noise, first, q, alpha, gain, ns):
    """:meth:`SensorRun.measure` on symbols (the compiled loop, :mod:`flexarm_mj.engines.compiled_loop`).

    The same formula, written for a namespace ``ns`` with ``floor``, ``if_else``, ``vertcat`` (CasADi):
    reading = ⌊θ/q + σn + ½⌋ q, v̂ = α v̂ + (1 − α)/h (reading − previous reading) except at the first
    sample (``first`` = 1), where v̂ keeps its initial value. ⌊c + ½⌋ is ``np.round`` except at exact
    ties c = k + ½ (half up, not half to even; a true state lands on one with probability 0).

    Parameters
    ----------
    ideal : bool
        Ideal sensors: x̂ = x (the other arguments are unused).
    x : symbol (8,)
        True state [rad, rad/s].
    prev, vel : symbols (4,)
        Previous readings [rad] and the filtered velocities [rad/s] (θ1, θ2, θM1, θM2).
    noise : symbol (4,)
        σ n for this sample [counts] (drawn up front from the seed, in the order :class:`SensorRun` draws).
    first : symbol
        1 at the run's first sample, else 0.
    q, alpha, gain : symbols
        Quantum 2π/counts [rad], α = e^{−2π f_c h}, (1 − α)/h [1/s].

    Returns
    -------
    (xhat (8,), readings (4,), velocities (4,))
    """
    if ideal:
        return x, prev, vel
    pos = ns.vertcat(*[ns.floor(x[2 * m] / q + noise[m] + 0.5) * q for m in range(4)])
    v = ns.if_else(first, vel, alpha * vel + gain * (pos - prev))
    xhat = ns.vertcat(*[e for m in range(4) for e in (pos[m], v[m])])
    return xhat, pos, v
