"""The error boundary shared by the command-line tools: one line on stderr and a documented exit code.

======  ==================================================================================
code    meaning
======  ==================================================================================
0       success
1       a run went unstable or failed (the message gives the time and the state)
2       bad input or environment (one line on stderr; nothing written), or no OpenGL for
        rendering (physics results saved: the one documented exception)
130     interrupted by SIGINT (Ctrl-C); no temporary or partial file left
143     terminated by SIGTERM; no temporary or partial file left
======  ==================================================================================

A traceback is printed only with ``--debug``.
"""

from __future__ import annotations

import argparse
import os
import sys
import traceback
import uuid
from pathlib import Path

from .errors import (EXIT_CODES, CliError, DesignError, ParameterError, RenderUnavailable, SimulationError, Terminated,
                     signals_as_exceptions)
from .fileio import TMP_PREFIX

__all__ = ["OneLineParser", "guarded", "prepare_out_dir", "remove_created_dirs"]


class OneLineParser(argparse.ArgumentParser):
    """An ArgumentParser whose errors are one :class:`CliError` line (no usage dump)."""

    def error(self, message):
        raise CliError(message)


def _one_line(exc: BaseException) -> str:
    return " ".join(str(exc).split()) or type(exc).__name__


def guarded(prog: str, body, argv: list[str]) -> int:
    """Run ``body(argv)`` (returning an exit code) inside the error boundary; return the exit code.

    ``--debug`` anywhere in ``argv`` is removed and makes unexpected errors print their traceback.
    """
    debug = "--debug" in argv
    argv = [a for a in argv if a != "--debug"]

    def say(kind: str, exc: BaseException, text: str | None = None) -> None:
        print(f"{prog}: {kind}: {text or _one_line(exc)}", file=sys.stderr, flush=True)
        if debug:
            traceback.print_exception(exc)

    try:
        with signals_as_exceptions():
            return body(argv)
    except (CliError, ParameterError, DesignError) as exc:
        say("error", exc)
        return EXIT_CODES["bad_input"]
    except RenderUnavailable as exc:
        say("error", exc)
        return EXIT_CODES["bad_input"]
    except SimulationError as exc:
        say("unstable", exc)
        return EXIT_CODES["failed"]
    except KeyboardInterrupt:
        print(f"{prog}: interrupted (SIGINT); no partial output left", file=sys.stderr, flush=True)
        return EXIT_CODES["sigint"]
    except Terminated:
        print(f"{prog}: terminated (SIGTERM); no partial output left", file=sys.stderr, flush=True)
        return EXIT_CODES["sigterm"]
    except OSError as exc:       # the file system refused an output after the checks
        say("error", exc)
        return EXIT_CODES["bad_input"]
    except MemoryError as exc:
        say("error", exc, f"out of memory ({exc}); shorten the run or raise the output interval")
        return EXIT_CODES["bad_input"]
    except Exception as exc:     # a bug: still one line, the traceback with --debug
        say("internal error", exc, f"{type(exc).__name__}: {_one_line(exc)}"
            + ("" if debug else " (rerun with --debug for the traceback)"))
        return EXIT_CODES["failed"]


def prepare_out_dir(out: str) -> tuple[Path, list[Path]]:
    """Check an output folder before any work: create it (with parents), write and remove a probe.

    Returns the folder and the list of folders created (so that they can be removed again if the
    run fails: :func:`remove_created_dirs`). Raises :class:`CliError` with the reason.
    """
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
        probe = path / f"{TMP_PREFIX}probe-{uuid.uuid4().hex[:8]}"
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
