"""Closing the loop: the lab controller re-designed on identified parameters, against the one
designed on the nominal arm and the one designed on the true plant.

:func:`compare_designs` runs the three on the same plant (the truth) and returns the tracking
errors over the metric window; what it shows is decided by the caller from those numbers
(``experiments/identify_lab.py`` writes them as a report; ``tests/test_identify_slow.py`` checks
that the re-designed controller comes within 2× of the perfectly known plant's errors).
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from flexarm_mj.api import simulate
from flexarm_mj.model.cases import get_case
from flexarm_mj.model.params import ArmParams
from flexarm_mj.ident.excitation import run_experiment
from flexarm_mj.ident.fit import DEFAULT_FREE, identify
from flexarm_mj.model.metrics import PAPER_WINDOW
from flexarm_mj.ident.log import log_from_result

__all__ = ["DesignComparison", "compare_designs", "tracking_errors"]


def tracking_errors(result, window=PAPER_WINDOW) -> dict:
    """max |e1| and max |e3| over ``window`` [rad] of a run (the link errors of the tables)."""
    e = np.abs(result.max_error(window))
    return {"e1": float(e[0]), "e3": float(e[2])}


@dataclass
class DesignComparison:
    """Errors (max |e1|, |e3| over :data:`PAPER_WINDOW` [rad]) of the lab controller on one plant,
    designed on: ``nominal`` (Table 1 / the case's default), ``identified``, ``truth``."""

    truth: ArmParams
    nominal: ArmParams
    identified: ArmParams
    errors: dict
    identification: object = None
    log_seconds: float = 0.0
    extra: dict = field(default_factory=dict)

    def ratio(self, design: str = "identified") -> dict:
        """Errors of ``design`` divided by those on the perfectly known plant, per link."""
        return {k: self.errors[design][k] / self.errors["truth"][k] for k in ("e1", "e3")}


def compare_designs(truth: ArmParams, case: str = "case2", engine: str = "mujoco", free=DEFAULT_FREE,
                    log_duration: float = 20.0, noise: float = 1.0, seed: int = 0, duration: float = 20.0,
                    nominal: ArmParams | None = None) -> DesignComparison:
    """Record a log on ``truth`` with the nominal design, identify, and run the three designs.

    Parameters
    ----------
    truth : ArmParams
        The plant.
    case : {"case1", "case2"}
    engine : str
        The plant's engine (of the log and of the three runs).
    free : sequence of str
        Parameters identified (the others are taken from ``nominal``, as a lab's data sheets).
    log_duration, duration : float
        Length of the identification log and of each comparison run [s].
    noise : float
        Encoder noise σ [counts] of every run.
    seed : int
        Noise seed of the log (the comparison runs use seed + 1).
    nominal : ArmParams, optional
        The arm as designed (default: the case's default parameters).
    """
    nominal = get_case(case).default_params() if nominal is None else nominal
    log = log_from_result(run_experiment(case, engine, plant=truth, design=nominal, duration=log_duration,
                                         noise=noise, seed=seed))
    res = identify(log, free, nominal)
    errors = {}
    for name, design in (("nominal", nominal), ("identified", res.params), ("truth", truth)):
        r = simulate(case, "lab", engine=engine, params=truth, duration=duration, noise=noise, seed=seed + 1,
                     design_params=design)
        errors[name] = tracking_errors(r)
    return DesignComparison(truth, nominal, res.params, errors, res, log_duration)
