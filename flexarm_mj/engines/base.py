"""What every engine shares: the contract, declared options, the output grid, the blow-up guard,
progress reporting and the failure message.

Contract of an engine module (``flexarm_mj/engines/<name>.py``; :data:`flexarm_mj.engines.ENGINES`
maps the name to it):

1. ``NAME`` : str — the value of ``SimResult.engine``.
2. ``MODELS`` : tuple of str — the models it integrates ("corrected", "printed").
3. ``OPTIONS`` : dict[str, :class:`Option`] — every keyword option ``run`` accepts, with its
   default and its check; :func:`flexarm_mj.simulate` validates the user's options against it
   (unknown or ill-typed → :class:`~flexarm_mj.errors.ParameterError`) before any work.
4. ``run(case, law, params, spec, duration, **options)`` → :class:`~flexarm_mj.result.SimResult`
   sampled on :func:`output_grid`; ``law`` satisfies :class:`flexarm_mj.control.ControlLaw`.
   It raises :class:`~flexarm_mj.errors.SimulationError` (via :func:`failure`) with the time and
   state when the run diverges (:data:`BLOWUP`) or the solver fails, and calls ``progress(frac)``
   (frac in [0, 1]) as simulated time advances when a ``progress`` callable is given.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any, Callable

import numpy as np

from ..errors import ParameterError, SimulationError

__all__ = [
    "BLOWUP", "MAX_OUTPUT_BYTES", "Option", "check_options", "output_grid", "blowup_event", "with_progress",
    "failure", "evaluation_budget", "BudgetExceeded", "with_budget", "optional_positive_int",
    "positive_float", "one_of", "optional_callable", "law_voltages",
]

#: A state beyond this magnitude (rad, rad/s) is treated as a numerical blow-up.
BLOWUP = 1e6


@dataclass(frozen=True)
class Option:
    """A declared engine option: its default, a check that returns the normalised value or raises
    :class:`ParameterError`, and a one-line description with the unit."""

    default: Any
    check: Callable[[str, Any], Any]
    doc: str = ""


def positive_float(name: str, value) -> float:
    if isinstance(value, bool) or not isinstance(value, (int, float, np.floating, np.integer)):
        raise ParameterError(f"option {name!r} must be a finite number > 0, got {value!r}")
    v = float(value)
    if not math.isfinite(v) or v <= 0:
        raise ParameterError(f"option {name!r} must be a finite number > 0, got {value!r}")
    return v


def one_of(*choices):
    def check(name: str, value):
        if value not in choices:
            raise ParameterError(f"option {name!r} must be one of {', '.join(map(repr, choices))}, got {value!r}")
        return value

    return check


def optional_positive_int(name: str, value):
    if value is None:
        return None
    if isinstance(value, bool) or not isinstance(value, (int, np.integer)) or value < 1:
        raise ParameterError(f"option {name!r} must be an integer >= 1 or None, got {value!r}")
    return int(value)


def optional_callable(name: str, value):
    if value is not None and not callable(value):
        raise ParameterError(f"option {name!r} must be a callable or None, got {type(value).__name__}")
    return value


def check_options(engine: str, declared: dict[str, Option], options: dict) -> dict:
    """Validate ``options`` against ``declared``; return every declared option with its value."""
    unknown = sorted(set(options) - set(declared))
    if unknown:
        raise ParameterError(f"unknown option(s) {', '.join(unknown)}: not a controller option nor an option "
                             f"of engine {engine!r} ({', '.join(declared)})")
    return {k: (o.check(k, options[k]) if k in options else o.default) for k, o in declared.items()}


#: Memory the sampled outputs of one run may take [bytes] (the solver holds ~3 copies of them).
MAX_OUTPUT_BYTES = 2 * 1024 ** 3
#: Floats stored per output sample (t, x, x_ref, current, z, and working copies).
_FLOATS_PER_SAMPLE = 3 * (1 + 8 + 8 + 2 + 4)


def output_grid(duration: float, dt_out: float) -> np.ndarray:
    """Sample times 0, dt_out, …, duration [s] (the last one exactly ``duration``).

    Raises :class:`ParameterError` before any physics if the grid holds no sample after t = 0, or
    if the outputs would need more than :data:`MAX_OUTPUT_BYTES` (the message says how much).
    """
    n_float = duration / dt_out + 1
    need = n_float * _FLOATS_PER_SAMPLE * 8
    if need > MAX_OUTPUT_BYTES:
        raise ParameterError(f"a {duration:g} s run sampled every {dt_out:g} s needs ~{need / 1024 ** 3:.3g} GiB for "
                             f"its outputs (limit {MAX_OUTPUT_BYTES / 1024 ** 3:g} GiB): shorten the run or raise dt_out")
    n = int(round(duration / dt_out)) + 1
    if n < 2:
        raise ParameterError(f"duration {duration:g} s is shorter than the output interval dt_out = {dt_out:g} s: "
                             "no sample after t = 0")
    return np.linspace(0.0, duration, n)


def evaluation_budget(duration: float) -> int:
    """Default cap on right-hand-side evaluations of one run: 5e5 + 5e4 per simulated second
    (~100× what a paper case needs), so that a run that would take for ever fails clearly."""
    return int(5e5 + 5e4 * duration)


class BudgetExceeded(Exception):
    """Raised inside a solver by :func:`with_budget`; carries the time and state reached."""

    def __init__(self, t, y, n):
        super().__init__(n)
        self.t, self.y, self.n = t, y, n


def with_budget(rhs, max_evals: int):
    """Wrap ``rhs`` so that evaluation number ``max_evals + 1`` raises :class:`BudgetExceeded`."""
    count = [0]

    def wrapped(t, y):
        count[0] += 1
        if count[0] > max_evals:
            raise BudgetExceeded(t, np.array(y), max_evals)
        return rhs(t, y)

    return wrapped


def blowup_event(state_of: Callable[[np.ndarray], np.ndarray]):
    """A terminal solve_ivp event that fires when max |x| reaches :data:`BLOWUP` (x = ``state_of(y)``)."""

    def blowup(t, y):
        return BLOWUP - np.max(np.abs(state_of(y)))

    blowup.terminal = True
    return blowup


def with_progress(rhs, duration: float, progress):
    """Wrap ``rhs`` so that ``progress(t / duration)`` is called at each 1 % of simulated time."""
    if progress is None:
        return rhs
    nxt = [0.0]

    def wrapped(t, y):
        if t >= nxt[0]:
            progress(min(t / duration, 1.0))
            nxt[0] = t + 0.01 * duration
        return rhs(t, y)

    return wrapped


def failure(what: str, t: float, x) -> SimulationError:
    """The one failure message: ``what`` at t = … s; state x = [...]."""
    return SimulationError(f"{what} at t = {t:.6g} s; state x = {np.array2string(np.asarray(x), precision=4)}")


def law_voltages(law, t: np.ndarray, X: np.ndarray, Z: np.ndarray, X_ref: np.ndarray) -> np.ndarray | None:
    """The motor terminal voltages of a continuous run, for ``SimResult.voltage``.

    Parameters
    ----------
    law : ControlLaw
        The run's law; only one with the optional ``voltages`` method (contract item 8 of
        :mod:`flexarm_mj.control.base`) has voltages.
    t : ndarray, shape (N,)
        Sample times [s].
    X, Z, X_ref : ndarray, shapes (N, 8), (N, nz), (N, 8)
        States [rad, rad/s], the law's internal states and the reference, at ``t``.

    Returns
    -------
    ndarray, shape (N, 2), or None
        Terminal voltages of motors 1, 2 [V] (NaN where the law does not model a motor's
        voltage); None when the law has no ``voltages``.
    """
    voltages = getattr(law, "voltages", None)
    if voltages is None:
        return None
    t = np.atleast_1d(np.asarray(t, float))
    return np.asarray(voltages(t, X, Z, X_ref), float).reshape(t.size, 2)
