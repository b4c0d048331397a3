"""The signal and error boundary shared by the command-line tools: one line on stderr and a documented exit code.

======  ==================================================================================
code    meaning
======  ==================================================================================
0       success
1       a run went unstable or failed (the message gives the time and the state)
2       bad input or environment (one line on stderr; nothing written), or no OpenGL for
        rendering (physics results saved: the one documented exception)
3       a sweep lost points with its workers or its scheduler (the table is written; the line
        says how many; ``--resume`` completes them)
130     interrupted by SIGINT (Ctrl-C); no temporary or partial file left
143     terminated by SIGTERM; no temporary or partial file left
======  ==================================================================================

A traceback is printed only with ``--debug``.

The boundary covers the whole life of the process, in three phases, so that a signal at any
moment is its exit code and one line:

1. **start-up** (:func:`install`, the first statement of a ``python -m`` entry module, before
   any import of NumPy's heavier neighbours): nothing has been written, so a signal exits at once;
2. **the body** (:func:`guarded`): a signal raises :class:`~flexarm_mj.errors.Interrupted` or
   :class:`~flexarm_mj.errors.Terminated`, so that ``finally`` blocks and atomic writes clean up
   (and is recorded: a signal swallowed inside compiled code is re-raised, see
   :func:`flexarm_mj.errors.compiled_call`);
3. **exit** (:func:`run_cli`): the body is over, its outputs complete; a signal exits at once,
   and the process leaves by ``os._exit`` after the ``atexit`` hooks, so that no signal meets
   Python's default handlers during interpreter teardown.

A command-line tool joins it in one line: ``if __name__ == "__main__": run_cli(PROG, body)``,
where ``body(argv)`` returns the exit code (and ``main(argv)`` for in-process callers is
``guarded(PROG, body, argv)``); calling :func:`install` first thing in the module also covers
its own imports.
"""

from __future__ import annotations

import os
import signal
import sys
import threading
from pathlib import Path

from flexarm_mj.errors import (EXIT_CODES, CliError, DesignError, IncompleteSweep, ParameterError, RenderUnavailable,
                               SimulationError, Terminated, record_signal)

__all__ = ["OneLineParser", "guarded", "install", "run_cli", "prepare_out_dir", "remove_created_dirs"]

_SIGNALS = {signal.SIGINT: ("interrupted (SIGINT)", "sigint"), signal.SIGTERM: ("terminated (SIGTERM)", "sigterm")}


def __getattr__(name):        # OneLineParser: argparse is imported when a parser is built, not at install()
    if name == "OneLineParser":
        import argparse

        class OneLineParser(argparse.ArgumentParser):
            """An ArgumentParser whose errors are one :class:`CliError` line (no usage dump)."""

            def error(self, message):
                raise CliError(message)

        globals()["OneLineParser"] = OneLineParser
        return OneLineParser
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")


def _one_line(exc: BaseException) -> str:
    return " ".join(str(exc).split()) or type(exc).__name__


def _flush() -> None:
    for stream in (sys.stdout, sys.stderr):
        try:
            stream.flush()
        except (OSError, ValueError):       # a closed pipe (``| head``) or stream
            pass


def _exit_now(prog: str, when: str):
    """A handler that ends the process at once: its code, one line (phases 1 and 3)."""
    def handler(signum, frame):
        what, key = _SIGNALS.get(signum, (f"signal {signum}", "sigterm"))
        try:
            os.write(2, f"{prog}: {what} {when}; no partial output left\n".encode())
        except OSError:
            pass
        _flush()
        os._exit(EXIT_CODES[key])

    return handler


def _raising(signum, frame):
    raise record_signal(signum)


def _set(handler) -> dict:
    """Install ``handler`` for SIGINT and SIGTERM (main thread only); return the previous ones."""
    if threading.current_thread() is not threading.main_thread():
        return {}
    return {s: signal.signal(s, handler) for s in _SIGNALS}


def install(prog: str) -> None:
    """Phase 1: from now until :func:`guarded` starts, SIGINT/SIGTERM end the process at once with
    130/143 and one line (nothing has been written yet). For ``python -m`` entry modules only."""
    _set(_exit_now(prog, "during start-up"))


def guarded(prog: str, body, argv: list[str] | None = None, *, keep: bool = False) -> int:
    """Run ``body(argv)`` (returning an exit code) inside the error boundary; return the exit code.

    ``argv`` defaults to ``sys.argv[1:]``. ``--debug`` anywhere in it is removed and makes
    unexpected errors print their traceback. SIGINT/SIGTERM raise inside the body; afterwards the
    previous handlers come back, or, with ``keep`` (:func:`run_cli`: this process ends next),
    handlers that exit at once with the signal's code and one line.
    """
    argv = sys.argv[1:] if argv is None else list(argv)
    debug = "--debug" in argv
    argv = [a for a in argv if a != "--debug"]
    previous = _set(_raising)
    after = (lambda: _set(_exit_now(prog, "at exit"))) if keep else (lambda: [signal.signal(s, h)
                                                                           for s, h in previous.items()])
    try:
        code = body(argv)
    except SystemExit as exc:          # argparse's --help (0)
        code = exc.code if isinstance(exc.code, int) else (0 if exc.code is None else EXIT_CODES["bad_input"])
    except BaseException as exc:       # noqa: BLE001 - every error becomes its exit code and one line
        after()
        return _report(prog, exc, debug)
    after()
    return code


def _report(prog: str, exc: BaseException, debug: bool) -> int:
    """Print the one line of ``exc`` and return its exit code."""
    def say(kind: str, text: str | None = None) -> None:
        print(f"{prog}: {kind}: {text or _one_line(exc)}", file=sys.stderr, flush=True)
        if debug:
            import traceback

            traceback.print_exception(exc)

    if isinstance(exc, (CliError, ParameterError, DesignError, RenderUnavailable)):
        say("error")
        return EXIT_CODES["bad_input"]
    if isinstance(exc, IncompleteSweep):
        say("incomplete")
        return EXIT_CODES["incomplete"]
    if isinstance(exc, SimulationError):
        say("unstable")
        return EXIT_CODES["failed"]
    if isinstance(exc, KeyboardInterrupt):
        print(f"{prog}: interrupted (SIGINT); no partial output left", file=sys.stderr, flush=True)
        return EXIT_CODES["sigint"]
    if isinstance(exc, Terminated):
        print(f"{prog}: terminated (SIGTERM); no partial output left", file=sys.stderr, flush=True)
        return EXIT_CODES["sigterm"]
    if isinstance(exc, OSError):       # the file system refused an output after the checks
        say("error")
        return EXIT_CODES["bad_input"]
    if isinstance(exc, MemoryError):
        say("error", f"out of memory ({exc}); shorten the run or raise the output interval")
        return EXIT_CODES["bad_input"]
    if not isinstance(exc, Exception):  # GeneratorExit and the like: a bug too
        exc = RuntimeError(f"{type(exc).__name__}: {exc}")
    say("internal error", f"{type(exc).__name__}: {_one_line(exc)}"
        + ("" if debug else " (rerun with --debug for the traceback)"))
    return EXIT_CODES["failed"]


def run_cli(prog: str, body) -> None:
    """Phases 2 and 3 for a ``python -m`` entry: run ``body`` on ``sys.argv[1:]`` in :func:`guarded`,
    then end the process with its exit code (the ``atexit`` hooks run first, under the phase-3
    handlers; the interpreter's own teardown, which restores the default signal handlers, is
    skipped: every output is complete and flushed by then). Never returns."""
    install(prog)
    code = guarded(prog, body, keep=True)
    import atexit

    try:
        atexit._run_exitfuncs()
    except BaseException:               # noqa: BLE001 - a library's hook failing at exit changes no output
        pass
    _flush()
    os._exit(code if isinstance(code, int) else EXIT_CODES["failed"])


def timed_progress(prog: str, quiet: bool, width: int = 5):
    """A progress printer for a long command: ``prog: [  t s] msg`` on stderr, t from now, silent
    when ``quiet``."""
    import time

    t0 = time.perf_counter()

    def progress(msg: str) -> None:
        if not quiet:
            print(f"{prog}: [{time.perf_counter() - t0:{width}.1f} s] {msg}", file=sys.stderr, flush=True)

    return progress


def prepare_out_dir(out: str) -> tuple[Path, list[Path]]:
    """Check an output folder before any work: create it (with parents), write and remove a probe.

    Returns the folder and the list of folders created (so that they can be removed again if the
    run fails: :func:`remove_created_dirs`). Raises :class:`CliError` with the reason.
    """
    from flexarm_mj.model.fileio import TMP_PREFIX

    if out is None or not str(out).strip():
        raise CliError("--out is empty; give a folder")
    path = Path(out)
    created = []
    try:
        for parent in reversed([path, *path.parents]):
            if parent.exists() and not parent.is_dir():
                raise CliError(f"--out {out!r}: {str(parent)!r} exists and is not a folder")
            if not parent.exists():
                parent.mkdir()
                created.append(parent)
        probe = path / f"{TMP_PREFIX}probe-{os.getpid()}-{id(created):x}"
        probe.write_bytes(b"")
        probe.unlink()
    except OSError as exc:
        remove_created_dirs(created)
        raise CliError(f"--out {out!r} is not a writable folder: {exc.strerror or exc}") from None
    except BaseException:       # CliError, or an interrupt: leave nothing behind
        remove_created_dirs(created)
        raise
    if not os.access(path, os.W_OK):
        remove_created_dirs(created)
        raise CliError(f"--out {out!r} is not writable")
    return path, created


def remove_created_dirs(created: list[Path]) -> None:
    """Remove the folders :func:`prepare_out_dir` created, deepest first, if they are empty."""
    for d in reversed(created):
        try:
            d.rmdir()
        except OSError:
            pass
