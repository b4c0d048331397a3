"""The system C compiler, for checking an export (exporting itself needs none).

:data:`CFLAGS` is the strict line the exported code must pass; ``-ffp-contract=off`` keeps the
compiler from fusing a multiply and an add, which would round differently from CasADi's VM.
"""

from __future__ import annotations

import shutil
import subprocess
from pathlib import Path

from flexarm_mj.errors import ParameterError

__all__ = ["CFLAGS", "find_cc", "compile_shared"]

#: The strict compile line of the exported C (plus ``-fPIC -shared`` for a library).
CFLAGS = ("-std=c99", "-O2", "-Wall", "-Wextra", "-Werror", "-pedantic", "-ffp-contract=off")


def find_cc() -> str | None:
    """The system C compiler (``cc``, ``gcc`` or ``clang`` on PATH), or None."""
    for name in ("cc", "gcc", "clang"):
        p = shutil.which(name)
        if p:
            return p
    return None


def compile_shared(sources, out: str | Path, extra=()) -> Path:
    """Compile C ``sources`` into the shared library ``out`` with :data:`CFLAGS`; returns ``out``.

    Raises :class:`ParameterError` when there is no compiler or the compile fails (its first
    error line in the message); a compiler killed by SIGINT or SIGTERM raises the signal's
    exception (exit 130/143 under the CLI: an interrupt, never a compile error)."""
    cc = find_cc()
    if cc is None:
        raise ParameterError("no C compiler (cc, gcc or clang) on PATH: the export is written, but cannot be checked here")
    out = Path(out)
    cmd = [cc, *CFLAGS, "-fPIC", "-shared", *map(str, sources), "-o", str(out), "-lm", *extra]
    r = subprocess.run(cmd, capture_output=True, text=True)
    if r.returncode < 0:                 # the compiler died of a signal: an interrupt is the command's
        import signal

        from flexarm_mj.errors import signal_exception

        if -r.returncode in (signal.SIGINT, signal.SIGTERM):
            raise signal_exception(-r.returncode)
        raise ParameterError(f"the C compiler {cc} was killed by signal {-r.returncode} while compiling "
                             f"{Path(sources[0]).name}")
    if r.returncode != 0:
        first = next((ln for ln in r.stderr.splitlines() if "error" in ln), r.stderr.strip()[:300])
        raise ParameterError(f"the C compiler refused {Path(sources[0]).name}: {first}")
    return out
