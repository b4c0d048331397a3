"""Atomic file output, used by every writer of the package: write to a temporary name in the same
folder, then rename, so that a file under its final name is always complete.

A temporary file is named ``.tmp-*<suffix>`` beside the target and is removed on any exception
(including ``KeyboardInterrupt``); the final file gets mode ``0666 & ~umask``.

A command that writes several files has one commit point, :func:`staged_output`: its files are
written into a hidden folder beside them and moved into place together (all or none).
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
           "check_input_file", "INPUT_MAX_BYTES", "Staged", "staged_output"]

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
    tmp = None
    try:
        path.parent.mkdir(parents=True, exist_ok=True)
        fd, tmp = tempfile.mkstemp(prefix=TMP_PREFIX, suffix=path.suffix, dir=path.parent)
        os.close(fd)
        tmp = Path(tmp)
        yield tmp
        os.chmod(tmp, 0o666 & ~_umask())
        os.replace(tmp, path)
    except OSError as exc:      # a full or read-only disk: name the file meant, not the temporary one
        if tmp is not None:
            tmp.unlink(missing_ok=True)
        if exc.errno is None or (exc.filename and TMP_PREFIX not in Path(str(exc.filename)).name):
            raise
        raise type(exc)(exc.errno, exc.strerror or str(exc), str(path)) from None      # "[Errno n] …: 'path'"
    except BaseException:
        if tmp is not None:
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


class Staged:
    """A set of output files written into a hidden folder inside ``folder`` and moved into place
    together by :meth:`commit` (the command's one commit point).

    Why: a command that writes several files (a table and its report, a fit and its figure) must
    leave either the complete new set or the previous set untouched; a signal or a full disk
    between two files must not leave a mix. The files are written under :meth:`path` (in
    ``folder/.tmp-stage-*``, so on the same file system: the moves are renames, which cannot
    run out of space), and :meth:`commit` renames them all with SIGINT and SIGTERM held back
    (:func:`deferred_signals`): a signal during the commit takes effect after it, so it leaves
    the complete set.

    Parameters
    ----------
    folder : path
        The output folder (it must exist).
    owned : iterable of str
        File names this command writes into ``folder``: those of an earlier run that this one did
        not write are removed at the commit, so that the folder never mixes two runs.
    """

    def __init__(self, folder, owned=()):
        self.folder = Path(folder)
        self.owned = tuple(owned)
        self.dir = Path(tempfile.mkdtemp(prefix=TMP_PREFIX + "stage-", dir=self.folder))
        #: Names of files of an earlier run that the commit replaced or removed.
        self.replaced: list[str] = []
        #: Final paths moved into place by the commit, in name order.
        self.files: list[Path] = []

    def path(self, name: str) -> Path:
        """Where to write the output ``name`` before the commit (a path inside the stage)."""
        return self.dir / name

    def commit(self) -> list[Path]:
        """Move every staged file into ``folder`` and remove the owned files not staged; all
        with the signals deferred. Returns the final paths."""
        with deferred_signals():
            staged = sorted(p.name for p in self.dir.iterdir() if not p.name.startswith(TMP_PREFIX))
            for name in staged:
                target = self.folder / name
                if target.exists():
                    self.replaced.append(name)
                os.replace(self.dir / name, target)
                self.files.append(target)
            for name in self.owned:
                if name not in staged and (self.folder / name).is_file():
                    (self.folder / name).unlink()
                    self.replaced.append(name)
            self.discard()
        return self.files

    @property
    def removed(self) -> list[str]:
        """Names of the earlier run's files that the commit removed (this run did not write them)."""
        written = {p.name for p in self.files}
        return [n for n in self.replaced if n not in written]

    def discard(self) -> None:
        """Remove the stage and whatever is still in it."""
        import shutil

        shutil.rmtree(self.dir, ignore_errors=True)


@contextlib.contextmanager
def staged_output(folder, owned=()):
    """Yield a :class:`Staged` output set in ``folder``; commit it when the block ends normally.

    On any exception (an interrupt, a full disk) the stage is removed and ``folder`` is left as
    it was. The commit's paths are ``stage.files``; the earlier files it replaced
    ``stage.replaced``.
    """
    stage = Staged(folder, owned)
    try:
        yield stage
    except OSError as exc:      # a full disk: name the output folder, not the stage's temporary file
        stage.discard()
        if exc.errno is None or (exc.filename and not str(exc.filename).startswith(str(stage.dir))):
            raise
        what = f"{Path(str(exc.filename)).name} " if exc.filename else ""     # the output meant, not its temporary
        raise type(exc)(exc.errno, f"{exc.strerror or exc} while writing the outputs {what}into "
                                   f"{str(stage.folder)!r}; none of them was kept") from None
    except BaseException:
        stage.discard()
        raise
    try:
        stage.commit()
    finally:
        stage.discard()
