"""Recording an identification experiment: the lab controller run on a plant, its lab log written.

The experiment is the lab controller following a case's reference (case 2's rotating link 2 is
informative for ks, bs, ka, M2 and bv; case 1's pose holding pins ks, bs, ka but neither J nor the
scale of kt·M2·L2: ``docs/identification.md`` gives the measured intervals), on a plant whose
parameters may differ from those the controller is designed on — as a real arm differs from its
drawings. A simulated log and a real one are the same file (:mod:`flexarm_mj.ident.log`).
"""

from __future__ import annotations

import math
import os
from dataclasses import dataclass, fields
from pathlib import Path

import numpy as np

from flexarm_mj.api import simulate
from flexarm_mj.model.cases import get_case
from flexarm_mj.control import make_controller
from flexarm_mj.control.lab import LabLaw
from flexarm_mj.errors import ParameterError
from flexarm_mj.model.params import ArmParams
from flexarm_mj.ident.log import write_log

__all__ = ["run_experiment", "record_log", "Multisine", "ExcitedLab", "MULTISINE_HZ"]

#: Frequencies of the multisine [Hz]: log-spaced from below the arm's slow modes to the loop's band.
MULTISINE_HZ = (0.3, 0.7, 1.3, 2.9, 6.1, 13.0)


@dataclass(frozen=True)
class Multisine:
    """A current added to both drives' commands after ``start`` [s]: Σ_f a sin(2π f t + φ_f) [A].

    ``amplitude`` [A] is twice the RMS of the sum (each of the n tones has amplitude/√(2n)); its
    Schroeder phases keep the peak low (a low crest factor; the peak of a record is in
    ``docs/identification.md``). Motor 2 gets tone j shifted by jπ/2 (the two inputs nearly
    uncorrelated: Σ cos(jπ/2)/n).
    """

    amplitude: float
    start: float = 3.0
    hz: tuple = MULTISINE_HZ

    def __call__(self, t: float) -> np.ndarray:
        if t < self.start or self.amplitude == 0.0:
            return np.zeros(2)
        n = len(self.hz)
        a = self.amplitude / math.sqrt(2.0 * n)
        tau = t - self.start
        out = np.zeros(2)
        for j, f in enumerate(self.hz):
            phase = math.pi * j * (j + 1) / n                     # Schroeder
            out[0] += a * math.sin(2 * math.pi * f * tau + phase)
            out[1] += a * math.sin(2 * math.pi * f * tau + phase + 0.5 * math.pi * j)
        ramp = min(1.0, tau / 0.5)                                # no step at the start
        return ramp * out


@dataclass
class ExcitedLab(LabLaw):
    """The lab controller with a :class:`Multisine` added to its current command (the drive's
    limits still apply): an excitation richer than the reference alone."""

    excitation: Multisine | None = None

    def __post_init__(self):
        super().__post_init__()
        self.name = "lab+multisine"

    def command(self, k, t, xhat, run):
        return super().command(k, t, xhat, run) + self.excitation(t)

    @classmethod
    def wrap(cls, law: LabLaw, excitation: Multisine) -> "ExcitedLab":
        return cls(**{f.name: getattr(law, f.name) for f in fields(law)}, excitation=excitation)


def run_experiment(case: str = "case2", engine: str = "mujoco", plant: ArmParams | None = None,
                   design: ArmParams | None = None, duration: float = 20.0, noise: float = 1.0, seed: int = 0,
                   multisine: float = 0.0, **lab_options):
    """Run the lab controller designed on ``design`` on the plant ``plant``; returns the SimResult.

    Parameters
    ----------
    case : {"case1", "case2"}
    engine : {"mujoco", "analytic"}
        The plant's engine (MuJoCo by default: engine differences then count, as a real arm's would).
    plant, design : ArmParams, optional
        The arm simulated and the arm the controller is designed on (default for both: the case's
        default parameters, Table 1 or case 2's L2 = 0.05 m variant).
    duration : float
        Length of the record [s].
    noise : float
        Encoder noise σ [counts] (quantisation always: the lab's encoders).
    seed : int
        Seed of the encoder noise.
    multisine : float
        Peak of a :class:`Multisine` added to the commands [A] (0: none).
    **lab_options
        Other options of controller ``lab`` (``rate``, ``encoder_counts``, …).
    """
    c = get_case(case)
    nominal = c.default_params()
    plant = nominal if plant is None else plant
    design = nominal if design is None else design
    if isinstance(multisine, bool) or not isinstance(multisine, (int, float)) or not math.isfinite(multisine) \
            or multisine < 0:
        raise ParameterError(f"multisine must be a finite number >= 0 [A], got {multisine!r}")
    if multisine > 0:
        law = make_controller("lab", design, reference=c.reference, start_pose=tuple(float(a) for a in c.x0[0::2]),
                              noise=noise, seed=seed, **lab_options)
        return simulate(case, ExcitedLab.wrap(law, Multisine(float(multisine))), engine=engine, params=plant,
                        duration=duration)
    return simulate(case, "lab", engine=engine, params=plant, duration=duration, noise=noise, seed=seed,
                       design_params=design, **lab_options)


def record_log(path: str | os.PathLike, case: str = "case2", **options) -> Path:
    """Run :func:`run_experiment` with ``options`` and write its lab log to ``path`` (.csv or .npz).

    The header's ``known_params`` are the arm the controller was designed on (``design``, default
    the case's nominal arm): what the recorder knew, never the plant's parameters.
    """
    design = options.get("design")
    known = get_case(case).default_params() if design is None else design
    return write_log(run_experiment(case, **options), path, known=known)
