"""Atomic file output, used by every writer of the package: write to a temporary name in the same
folder, then rename, so that a file under its final name is always complete.

A temporary file is named ``.tmp-*<suffix>`` beside the target and is removed on any exception
(including ``KeyboardInterrupt``); the final file gets mode ``0666 & ~umask``.
"""

from __future__ import annotations

import contextlib
import json
import os
import signal
import tempfile
import threading
from pathlib import Path

__all__ = ["atomic_path", "write_text", "write_bytes", "write_json", "save_figure", "deferred_signals", "TMP_PREFIX",
           "check_input_file", "INPUT_MAX_BYTES"]

#: Prefix of the temporary files (a test checks none is left behind).
TMP_PREFIX = ".tmp-"


#: Largest text input (a parameter file, a sweep spec) read [bytes]: they are a few kB; a larger
#: file is not one of them (and ``/dev/zero`` would be read until memory ran out).
INPUT_MAX_BYTES = 1 << 20


def check_input_file(path, what: str, max_bytes: int = INPUT_MAX_BYTES) -> Path:
    """Refuse, before it is opened, an input that is not a regular file of at most ``max_bytes``.

    A FIFO would block the read forever, a device (``/dev/zero``) never end: both are refused by
    their type, from ``os.stat`` (which does not open them). Raises
    :class:`flexarm_mj.errors.ParameterError` naming ``what`` (e.g. ``"--params"``).
    """
    import stat

    from flexarm_mj.errors import ParameterError

    if not isinstance(path, (str, os.PathLike)) or not str(path).strip():
        raise ParameterError(f"{what} must be a file path, got {path!r}")
    try:
        st = os.stat(path)
    except OSError as exc:
        raise ParameterError(f"{what} {str(path)!r}: {exc.strerror or exc}") from None
    if stat.S_ISDIR(st.st_mode):
        raise ParameterError(f"{what} {str(path)!r} is a folder, not a file")
    if not stat.S_ISREG(st.st_mode):
        raise ParameterError(f"{what} {str(path)!r} is not a regular file (a FIFO, socket or device)")
    if st.st_size > max_bytes:
        raise ParameterError(f"{what} {str(path)!r} is {st.st_size} bytes; an input file is at most {max_bytes}")
    return Path(path)


def _umask() -> int:
    mask = os.umask(0)
    os.umask(mask)
    return mask


@contextlib.contextmanager
def atomic_path(path: str | os.PathLike):
    """Yield a temporary path beside ``path``; on success rename it to ``path``.

    On any exception the temporary file is removed and ``path`` is left untouched.
    """
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(prefix=TMP_PREFIX, suffix=path.suffix, dir=path.parent)
    os.close(fd)
    tmp = Path(tmp)
    try:
        yield tmp
        os.chmod(tmp, 0o666 & ~_umask())
        os.replace(tmp, path)
    except BaseException:
        tmp.unlink(missing_ok=True)
        raise


@contextlib.contextmanager
def deferred_signals():
    """Hold SIGINT and SIGTERM back for the duration of the block, then act on them.

    For steps that must not be cut in half (starting or finishing an encoder subprocess that
    writes a temporary file): a signal received inside is recorded, the previous handlers are
    restored on exit, and the signal is then re-raised so that its usual exception
    (``KeyboardInterrupt``, or :class:`flexarm_mj.errors.Terminated` under the CLI) unwinds the
    caller and its atomic writes. Outside the main thread the block runs unchanged.
    """
    if threading.current_thread() is not threading.main_thread():
        yield
        return
    got: list[int] = []
    sigs = (signal.SIGINT, signal.SIGTERM)
    previous = {s: signal.signal(s, lambda signum, frame: got.append(signum)) for s in sigs}
    try:
        yield
    finally:
        for s, h in previous.items():
            signal.signal(s, h)
        if got:
            signal.raise_signal(got[0])


def write_text(path: str | os.PathLike, text: str) -> Path:
    """Write ``text`` (UTF-8) to ``path`` atomically; return the path."""
    with atomic_path(path) as tmp:
        tmp.write_text(text, encoding="utf-8")
    return Path(path)


def write_bytes(path: str | os.PathLike, data: bytes) -> Path:
    """Write ``data`` to ``path`` atomically; return the path."""
    with atomic_path(path) as tmp:
        tmp.write_bytes(data)
    return Path(path)


def write_json(path: str | os.PathLike, obj, indent: int = 1) -> Path:
    """Write ``obj`` as JSON (numpy scalars as floats) to ``path`` atomically; return the path."""
    return write_text(path, json.dumps(obj, indent=indent, default=float, ensure_ascii=False) + "\n")


def save_figure(fig, path: str | os.PathLike, dpi: int = 110) -> Path:
    """Save a matplotlib figure as PNG at ``path`` atomically, close it, return the path."""
    import matplotlib.pyplot as plt

    with atomic_path(path) as tmp:
        fig.savefig(tmp, dpi=dpi, format="png")
    plt.close(fig)
    return Path(path)
