"""Every error the package raises on purpose, in one place (all exported from :mod:`flexarm_mj`).

=====================  ======================  ==============================================
class                  base                    raised for
=====================  ======================  ==============================================
``ParameterError``     ``ValueError``          bad input: a parameter, option, file or name
``DesignError``        ``RuntimeError``        an LQR design that fails its checks
``SimulationError``    ``RuntimeError``        a run that diverges or whose solver fails
``StepBudgetExceeded`` ``SimulationError``     CVODES needed too many steps in one output interval
``SolverFailed``       ``SimulationError``     CVODES gave up on a run the plant evaluated fine
``BudgetExceeded``     ``Exception``           inside a solver only: its evaluation budget ran out
``CliError``           ``Exception``           a command-line input argparse cannot check
``RenderUnavailable``  ``RuntimeError``        no OpenGL back end for off-screen rendering
``IncompleteSweep``    ``RuntimeError``        a sweep whose table holds points lost with their workers
``Terminated``         ``BaseException``       SIGTERM received (inside :func:`signals_as_exceptions`)
=====================  ======================  ==============================================

Command-line tools map them to exit codes with :data:`EXIT_CODES`.

Signals: every SIGINT or SIGTERM the package's handlers see is recorded (:func:`signal_mark`,
:func:`raise_signalled`), so that a signal caught inside compiled code — CasADi runs Python's
signal handlers in the middle of CVODES and reports the exception as a failed right-hand side —
is raised as the interrupt it is once the compiled call returns (:func:`compiled_call`), never as
a solver failure or a fallback.
"""

from __future__ import annotations

import contextlib
import signal
import sys
import threading

__all__ = ["ParameterError", "DesignError", "SimulationError", "StepBudgetExceeded", "SolverFailed", "BudgetExceeded", "CliError", "RenderUnavailable", "IncompleteSweep", "Interrupted", "Terminated",
           "signals_as_exceptions", "signal_exception", "signal_mark", "record_signal", "raise_signalled",
           "compiled_call", "EXIT_CODES"]

#: Exit codes of the command-line tools.
EXIT_CODES = {"ok": 0, "failed": 1, "bad_input": 2, "incomplete": 3, "sigint": 130, "sigterm": 143}


class ParameterError(ValueError):
    """An invalid parameter value, an unknown parameter, option or name, or a bad input file."""


class DesignError(RuntimeError):
    """An LQR design that fails its checks (Riccati residual or closed-loop stability)."""


class SimulationError(RuntimeError):
    """The integration failed or the state left the finite range (time and state in the message)."""


class StepBudgetExceeded(SimulationError):
    """CVODES took more than its step budget within one output interval: a run BDF handles badly
    (a lightly damped fast mode outside the stability region of its higher orders); the engine
    runs it on scipy Radau instead (``SimResult.info["fallback"]``)."""


class SolverFailed(SimulationError):
    """CVODES itself gave up (error-test or Newton failures, e.g. ``CV_ERR_FAILURE``) on a run that
    the plant evaluated without complaint: a weakness of BDF on that run, not of the arm; the
    engine runs scipy Radau instead (``SimResult.info["fallback"]``)."""


class BudgetExceeded(Exception):
    """A solver's evaluation budget ran out (raised inside the solver, carrying the time ``t``, the
    state ``y`` and the budget ``n``); the stepper turns it into a :class:`SimulationError` that
    says so: it never reaches a caller of the package."""

    def __init__(self, t, y, n):
        super().__init__(n)
        self.t, self.y, self.n = t, y, n


class CliError(Exception):
    """A command-line input that is wrong in a way argparse cannot see: one line, exit code 2."""


class RenderUnavailable(RuntimeError):
    """No working OpenGL backend for off-screen rendering."""


class IncompleteSweep(RuntimeError):
    """A sweep that ended with points not computed because their worker or the scheduler was lost.

    The table is written (its lost points are ``error`` rows that a resumed sweep computes again),
    but it is not a result: exit code 3 (``EXIT_CODES["incomplete"]``), and no report is computed
    from it. ``report`` is the :class:`flexarm_mj.sweep.runner.SweepReport`, ``missing`` the count.
    """

    def __init__(self, message: str, report=None, missing: int = 0):
        super().__init__(message)
        self.report = report
        self.missing = missing


class Interrupted(KeyboardInterrupt):
    """SIGINT inside :func:`signals_as_exceptions`: a KeyboardInterrupt of its own type.

    Python's default handler raises ``KeyboardInterrupt`` itself, and when one passes through a C
    extension's embedded ``PyRun_*`` call the interpreter marks it "unhandled" and ends the process
    by SIGINT (exit −2) even though the CLI caught it; a subclass is not marked (measured: 6 of 8
    interrupted runs exited −2 before this).
    """


class Terminated(BaseException):
    """SIGTERM, raised as an exception so that ``finally`` blocks and atomic writes clean up."""

    def __init__(self, signum: int = signal.SIGTERM):
        super().__init__(f"terminated by signal {signum}")
        self.signum = signum


#: Every SIGINT/SIGTERM seen by the package's handlers, in order (signal numbers).
_RECEIVED: list[int] = []


def signal_exception(signum: int) -> BaseException:
    """The exception a signal stands for: :class:`Interrupted` for SIGINT, :class:`Terminated` else."""
    return Interrupted() if signum == signal.SIGINT else Terminated(signum)


def record_signal(signum: int) -> BaseException:
    """Record that ``signum`` arrived (see :func:`raise_signalled`); return its exception."""
    _RECEIVED.append(int(signum))
    return signal_exception(signum)


def signal_mark() -> int:
    """A mark of the signals recorded so far, for :func:`raise_signalled`."""
    return len(_RECEIVED)


def raise_signalled(mark: int) -> None:
    """Raise the first signal recorded since ``mark`` (:func:`signal_mark`) as its exception, if any."""
    if len(_RECEIVED) > mark:
        raise signal_exception(_RECEIVED[mark])


class _QuietAfterSignal:
    """sys.stderr during a compiled call: CasADi writes through it; once a signal has arrived,
    its complaints about the interrupted evaluation ("rhs failed: KeyboardInterrupt") are dropped."""

    def __init__(self, stream, mark: int):
        self._stream, self._mark = stream, mark

    def write(self, text):
        return len(text) if len(_RECEIVED) > self._mark else self._stream.write(text)

    def __getattr__(self, name):
        return getattr(self._stream, name)


@contextlib.contextmanager
def compiled_call():
    """Around a call into compiled code that evaluates Python (CasADi's CVODES, its integrator
    construction): a SIGINT or SIGTERM that arrives inside leaves as :class:`Interrupted` /
    :class:`Terminated` when the call returns — whether the solver then failed (its right-hand
    side "failed" with the interrupt), retried the step and finished, or is still fine.

    With Python's own SIGINT handler in place (a library user, not the CLI), SIGINT is recorded
    for the block's duration too. Outside the main thread only recorded signals are seen.
    """
    mark = signal_mark()
    swapped = None
    if threading.current_thread() is threading.main_thread():
        if signal.getsignal(signal.SIGINT) is signal.default_int_handler:
            def on_int(signum, frame):
                raise record_signal(signum)

            swapped = signal.signal(signal.SIGINT, on_int)
        real, sys.stderr = sys.stderr, _QuietAfterSignal(sys.stderr, mark)
    else:
        real = None
    try:
        yield
    except Exception:
        raise_signalled(mark)        # the solver's failure was the signal
        raise
    finally:
        if real is not None:
            sys.stderr = real
        if swapped is not None:
            signal.signal(signal.SIGINT, swapped)
    raise_signalled(mark)            # caught and swallowed inside (CVODES retried the step)


@contextlib.contextmanager
def signals_as_exceptions():
    """Within the block, SIGTERM raises :class:`Terminated` and SIGINT :class:`Interrupted`.

    Used by the command-line tools so that an interrupted run leaves no temporary file behind.
    Only the main thread can install a handler; elsewhere the block runs unchanged.
    """
    def on_term(signum, frame):
        raise record_signal(signum)

    on_int = on_term

    try:
        previous = {signal.SIGTERM: signal.signal(signal.SIGTERM, on_term)}
        if signal.getsignal(signal.SIGINT) is signal.default_int_handler:
            previous[signal.SIGINT] = signal.signal(signal.SIGINT, on_int)
    except ValueError:          # not the main thread
        yield
        return
    try:
        yield
    finally:
        for s, h in previous.items():
            signal.signal(s, h)
