"""The lab log: what a lab records from the arm, written from any lab run and read back validated.

Format version :data:`LOG_VERSION` (``docs/identification.md``). One row per control sample, at a
constant sample rate:

==========  =========  ========================================================================
column      unit       meaning
==========  =========  ========================================================================
t           s          sample time t_k = k / rate (uniform)
th1_counts  counts     encoder reading of θ1 (link 1), an integer
th2_counts  counts     encoder reading of θ2 (link 2, relative to link 1), an integer
thM1_counts counts     encoder reading of θM1 (rotor 1)
thM2_counts counts     encoder reading of θM2 (rotor 2)
i1_cmd      A          current commanded to drive 1 at t_k, held until t_k+1
i2_cmd      A          current commanded to drive 2
i1, i2      A          optional: measured motor currents at t_k
V1, V2      V          optional: measured terminal voltages at t_k
==========  =========  ========================================================================

The header carries ``version``, ``counts_per_rev`` (encoder resolution, all four encoders),
``rate_hz`` and, optionally, ``current_loop_hz`` (the drive's current-loop bandwidth from its data
sheet: the actual current then follows the command as a first-order lag; absent or 0: an ideal
current loop) and ``source`` (free text), and what the recorder knew (each optional):
``case`` (the case run), ``known_params`` (a JSON table of the arm parameters known when the log
was taken, e.g. those the controller was designed on: the identification starts from them),
``drive`` (the drive model: ``lag``, the first-order current loop above, or ``pi``, a PI current
loop of that bandwidth with the motor's back-EMF), ``delay_samples``
(computation delay: the command logged at t_k reaches the drive at t_k+d; the replay applies it)
and ``noise_counts`` (the encoder noise σ [counts] beyond quantisation: the adequacy test compares
the residuals with it). Absent ``drive`` and ``delay_samples`` mean ``lag`` and 0. CSV: ``# key = value`` lines, then one header row of
column names, then the rows. NPZ: one array per column plus a JSON string ``header``.

Why counts and commanded currents: they are what the lab's controller itself has (the encoder
registers and its own output), so a simulated and a real experiment give the same file; the
identification replays the commands through the model and compares angles in counts.
"""

from __future__ import annotations

import io
import json
import math
import os
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from flexarm_mj.errors import ParameterError
from flexarm_mj.hardware.drive import CURRENT_LOOPS
from flexarm_mj.hardware.sensors import check_noise_counts
from flexarm_mj.model.fileio import atomic_path

__all__ = ["LOG_VERSION", "COUNT_COLUMNS", "COMMAND_COLUMNS", "OPTIONAL_COLUMNS", "LabLog", "write_log", "read_log",
           "log_from_result", "commanded_currents"]

#: Version of the log format this module writes and reads.
LOG_VERSION = 1
#: Encoder columns, in the order of the state's positions θ1, θ2, θM1, θM2.
COUNT_COLUMNS = ("th1_counts", "th2_counts", "thM1_counts", "thM2_counts")
#: Commanded-current columns [A].
COMMAND_COLUMNS = ("i1_cmd", "i2_cmd")
#: Optional measured columns: currents [A], voltages [V].
OPTIONAL_COLUMNS = ("i1", "i2", "V1", "V2")
_REQUIRED = ("t",) + COUNT_COLUMNS + COMMAND_COLUMNS
#: Relative tolerance on the sample spacing (a log whose t is not uniform to this is refused).
T_TOL = 1e-6
#: Largest log read [bytes] (a 20 s log at 1 kHz in CSV is ~1.5 MB; 10 minutes fit).
MAX_LOG_BYTES = 512 * 1024 ** 2


@dataclass(frozen=True)
class LabLog:
    """A validated lab log.

    Attributes
    ----------
    t : ndarray, shape (N,)
        Sample times [s], uniform at ``rate``.
    counts : ndarray of int64, shape (N, 4)
        Encoder readings of θ1, θ2, θM1, θM2 [counts].
    i_cmd : ndarray, shape (N, 2)
        Commanded currents [A], each held over [t_k, t_k+1).
    counts_per_rev : int
        Encoder resolution [counts per revolution].
    rate : float
        Sample rate [Hz].
    current_loop_hz : float
        Current-loop bandwidth of the drives [Hz]; 0: an ideal current loop.
    current, voltage : ndarray, shape (N, 2), or None
        Measured currents [A] and terminal voltages [V], when logged.
    source : str
        Free text: where the log comes from.
    path : str
        The file read ("" for a log built in memory).
    """

    t: np.ndarray
    counts: np.ndarray
    i_cmd: np.ndarray
    counts_per_rev: int
    rate: float
    current_loop_hz: float = 0.0
    current: np.ndarray | None = None
    voltage: np.ndarray | None = None
    source: str = ""
    path: str = ""
    meta: dict = field(default_factory=dict)
    case: str = ""
    known_params: dict | None = None
    drive: str = "lag"
    delay_samples: int = 0
    noise_counts: float | None = None

    @property
    def quantum(self) -> float:
        """Encoder resolution q = 2π / counts_per_rev [rad]."""
        return 2.0 * math.pi / self.counts_per_rev

    @property
    def angles(self) -> np.ndarray:
        """The encoder readings as angles (N, 4) [rad]."""
        return self.counts * self.quantum

    @property
    def duration(self) -> float:
        return float(self.t[-1] - self.t[0])

    def header(self) -> dict:
        h = {"version": LOG_VERSION, "counts_per_rev": int(self.counts_per_rev), "rate_hz": float(self.rate),
             "current_loop_hz": float(self.current_loop_hz), "source": self.source}
        if self.case:
            h["case"] = self.case
        if self.known_params:
            h["known_params"] = json.dumps({k: float(v) for k, v in self.known_params.items()})
        if self.drive != "lag":                 # absent: the format's default, lag
            h["drive"] = self.drive
        if self.delay_samples:                   # absent: 0
            h["delay_samples"] = int(self.delay_samples)
        if self.noise_counts is not None:
            h["noise_counts"] = float(self.noise_counts)
        return h

    def columns(self) -> dict:
        cols = {"t": self.t}
        for j, name in enumerate(COUNT_COLUMNS):
            cols[name] = self.counts[:, j]
        for j, name in enumerate(COMMAND_COLUMNS):
            cols[name] = self.i_cmd[:, j]
        if self.current is not None:
            cols["i1"], cols["i2"] = self.current[:, 0], self.current[:, 1]
        if self.voltage is not None:
            cols["V1"], cols["V2"] = self.voltage[:, 0], self.voltage[:, 1]
        return cols

    def slice(self, t0: float, t1: float) -> "LabLog":
        """The rows with t0 ≤ t ≤ t1 [s] (a shorter log of the same experiment)."""
        m = (self.t >= t0 - 0.5 / self.rate) & (self.t <= t1 + 0.5 / self.rate)
        pick = (lambda a: None if a is None else a[m])
        return LabLog(self.t[m], self.counts[m], self.i_cmd[m], self.counts_per_rev, self.rate,
                      self.current_loop_hz, pick(self.current), pick(self.voltage), self.source, self.path, self.meta,
                      self.case, self.known_params, self.drive, self.delay_samples, self.noise_counts)


def commanded_currents(current: np.ndarray, rate: float, current_loop_hz: float) -> np.ndarray:
    """The commands c_k (N, 2) [A] of a drive whose actual current at the samples was ``current``.

    With a current loop of bandwidth f (ωc = 2πf) the current over hold k is
    i(τ) = c_k + (i_k − c_k) e^{−ωc τ}, so i_k+1 = c_k + (i_k − c_k) E with E = e^{−ωc/rate}, and
    c_k = (i_k+1 − E i_k) / (1 − E) exactly (E = 3.5e-6 at 2 kHz and 1 kHz). The last command, which
    acts after the last sample, is not determined and is repeated. f = 0: c_k = i_k.
    """
    current = np.asarray(current, float)
    if current_loop_hz <= 0:
        return current.copy()
    E = math.exp(-2.0 * math.pi * current_loop_hz / rate)
    c = np.empty_like(current)
    c[:-1] = (current[1:] - E * current[:-1]) / (1.0 - E)
    c[-1] = c[-2]
    return c


def log_from_result(result, known=None) -> LabLog:
    """The :class:`LabLog` a lab would have recorded during a sampled run ``result`` (SimResult).

    ``known`` (ArmParams or dict, optional): the arm parameters the recorder knew (those the
    controller was designed on), written as the header's ``known_params``; never the plant's
    (a simulated log must not carry its truth). The header also gets the case, the drive model,
    delay 0 (the commands are recovered from the currents the drive delivered) and the noise σ.

    The counts are the readings the controller's encoders gave (``result.measured`` / q: noise and
    quantisation included, integers by construction); the commands are the drive's set-points
    recovered from the recorded currents (:func:`commanded_currents`), or with the PI current loop
    (``DriveParams(current_loop="pi")``, header ``drive = pi``: its current carries the back-EMF
    response) the set-points the run recorded (``info["drive_commands"]``). Raises
    :class:`ParameterError` for a run that is not a sampled lab run with encoders, or whose output
    interval is not the control period (one row per sample).
    """
    info = result.info or {}
    if result.measured is None or not info.get("digital"):
        raise ParameterError(f"write_log needs a sampled (digital) run such as controller 'lab'; "
                             f"got controller {result.controller!r}, which records no encoder readings")
    sensors = info.get("sensors") or {}
    counts = sensors.get("counts")
    if counts is None:
        raise ParameterError("write_log needs encoders: this run used ideal sensors (encoder_counts=None)")
    rate = float(info["rate"])
    dt = np.diff(result.t)
    if dt.size == 0 or abs(float(np.median(dt)) * rate - 1.0) > 1e-9:
        raise ParameterError(f"write_log needs one output per control sample (dt_out = 1/rate = {1 / rate:g} s); "
                             f"this run has dt_out = {float(np.median(dt)) if dt.size else float('nan'):g} s")
    drive = info.get("drive") or {}
    if "motor1" in drive:
        raise ParameterError("write_log: case 3's split drive (motor 2 on a voltage source) has no current "
                             "command for motor 2; log a case-1 or case-2 lab run")
    if drive.get("mode", "current") != "current":
        raise ParameterError("write_log needs current-mode drives (a voltage-mode drive has no current command)")
    f_c = float(drive.get("bandwidth", 0.0)) if drive.get("lag", False) else 0.0
    model = drive.get("current_loop", "lag")
    q = 2.0 * math.pi / counts
    c = result.measured[:, 0::2] / q
    ci = np.round(c)
    if not np.all(np.abs(c - ci) < 1e-6):
        raise ParameterError("write_log: the measured angles are not whole encoder counts (not a lab run?)")
    if model == "lag":
        i_cmd = commanded_currents(result.current, rate, f_c)
    else:                 # the PI loop's current carries its back-EMF response: the run recorded the set-points
        i_cmd = np.asarray(info["drive_commands"], float)
        i_cmd = np.vstack([i_cmd, i_cmd[-1:]])[:result.t.size]
    src = f"simulated: {result.case}, controller {result.controller}, engine {result.engine}"
    if known is not None and not isinstance(known, dict):
        known = known.as_dict()
    noise = sensors.get("noise")
    return LabLog(np.asarray(result.t, float), ci.astype(np.int64), i_cmd, int(counts), rate, f_c,
                  np.asarray(result.current, float), None if result.voltage is None else np.asarray(result.voltage, float),
                  src, "", {"params": result.params.as_dict(), "sensors": sensors}, str(result.case or ""),
                  None if known is None else {k: float(v) for k, v in known.items()}, model, 0,
                  None if noise is None else float(noise))


def write_log(result, path: str | os.PathLike, known=None) -> Path:
    """Write the lab log of ``result`` (a lab run's SimResult, or a :class:`LabLog`) to ``path``.

    ``known``: the arm parameters the recorder knew (:func:`log_from_result`; a SimResult only).

    ``.csv`` or ``.npz`` by the suffix (format in the module docstring, ``docs/identification.md``);
    written atomically (a temporary file renamed into place: never a half-written log). Returns
    the path. Raises :class:`ParameterError` for another suffix or a run that is not a lab run.
    """
    from flexarm_mj.model.result import SimResult

    if not isinstance(path, (str, os.PathLike)) or not str(path).strip():
        raise ParameterError(f"write_log: path must be a file path, got {path!r}")
    if not isinstance(result, (LabLog, SimResult)):
        raise ParameterError(f"write_log: result must be a lab run's SimResult or a LabLog, got "
                             f"{type(result).__name__}")
    path = Path(path)
    if isinstance(result, LabLog) and known is not None:
        raise ParameterError("write_log: known applies to a SimResult; a LabLog carries its own known_params")
    log = result if isinstance(result, LabLog) else log_from_result(result, known)
    suffix = path.suffix.lower()
    if suffix not in (".csv", ".npz"):
        raise ParameterError(f"log file {str(path)!r}: the name must end in .csv or .npz")
    cols = log.columns()
    if suffix == ".npz":
        with atomic_path(path) as tmp, open(tmp, "wb") as fh:
            np.savez_compressed(fh, header=np.array(json.dumps(log.header())), **cols)
        return path
    buf = io.StringIO()
    for k, v in log.header().items():
        buf.write(f"# {k} = {v}\n")
    names = list(cols)
    buf.write(",".join(names) + "\n")
    fmt = []
    for n in names:
        fmt.append("%d" if n in COUNT_COLUMNS else ("%.9f" if n == "t" else "%.17g"))
    np.savetxt(buf, np.column_stack([cols[n] for n in names]), fmt=fmt, delimiter=",")
    with atomic_path(path) as tmp:
        tmp.write_text(buf.getvalue(), encoding="utf-8")
    return path


def _fail(where: str, what: str) -> ParameterError:
    return ParameterError(f"log file {where}: {what}")


def read_log(path: str | os.PathLike, counts_per_rev: int | None = None) -> LabLog:
    """Read and validate a lab log (.csv or .npz).

    Parameters
    ----------
    path : str or PathLike
    counts_per_rev : int, optional
        The resolution the caller expects; a log of another resolution is refused.

    Raises
    ------
    ParameterError
        One error naming the file (and the line, for CSV) for: a missing, empty or unreadable
        file, another format version, a missing header key or column, a NaN or non-numeric value,
        counts that are not integers, a count standing alone off its neighbours' track (cut short
        or garbled: :func:`_lone_reading`), t not increasing or not uniform at the header's rate, a
        resolution other than ``counts_per_rev``.
    """
    import stat

    if not isinstance(path, (str, os.PathLike)) or not str(path).strip():
        raise ParameterError(f"read_log: path must be a log file path, got {path!r}")
    path = Path(path)
    where = repr(str(path))
    try:
        if path.is_dir():
            raise _fail(where, "is a folder, not a file")
        st = path.stat()
        if not stat.S_ISREG(st.st_mode):
            kind = ("a FIFO (named pipe)" if stat.S_ISFIFO(st.st_mode) else "a socket" if stat.S_ISSOCK(st.st_mode)
                    else "a character device" if stat.S_ISCHR(st.st_mode) else "a block device"
                    if stat.S_ISBLK(st.st_mode) else "not a regular file")
            raise _fail(where, f"is {kind}, not a regular file")
        size = st.st_size
    except FileNotFoundError:
        raise _fail(where, "does not exist") from None
    except OSError as exc:
        raise _fail(where, f"cannot be read: {exc}") from None
    if size == 0:
        raise _fail(where, "is empty")
    if size > MAX_LOG_BYTES:
        raise _fail(where, f"is {size} bytes (more than {MAX_LOG_BYTES} bytes)")
    suffix = path.suffix.lower()
    if suffix == ".npz":
        header, cols, lines = _read_npz(path, where)
    elif suffix == ".csv":
        header, cols, lines = _read_csv(path, where)
    else:
        raise _fail(where, "the name must end in .csv or .npz")
    return _validate(header, cols, lines, where, str(path), counts_per_rev)


def _read_npz(path, where):
    try:
        with np.load(path, allow_pickle=False) as d:
            if "header" not in d:
                raise _fail(where, "has no 'header' (not a lab log)")
            header = json.loads(str(d["header"]))
            cols = {k: np.asarray(d[k]) for k in d.files if k != "header"}
    except ParameterError:
        raise
    except Exception as exc:           # zip, JSON or pickle refusal: one line
        raise _fail(where, f"is not a readable .npz lab log ({type(exc).__name__}: {exc})") from None
    if not isinstance(header, dict):
        raise _fail(where, "its header is not a table")
    for k, v in cols.items():         # real numbers in one dimension (a complex part is not dropped silently)
        if v.dtype.kind not in "iuf":
            raise _fail(where, f"column {k!r} holds {v.dtype} values; a log column holds real numbers")
        if v.ndim != 1:
            raise _fail(where, f"column {k!r} has shape {v.shape}; a log column is one-dimensional")
    return header, cols, None


def _read_csv(path, where):
    try:
        text = path.read_text(encoding="utf-8-sig")      # a leading byte-order mark is not content
    except UnicodeDecodeError:
        raise _fail(where, "is not UTF-8 text") from None
    except OSError as exc:
        raise _fail(where, f"cannot be read: {exc}") from None
    header: dict = {}
    names = None
    rows, lines = [], []
    for lineno, line in enumerate(text.splitlines(), start=1):
        s = line.strip()
        if not s:
            continue
        if s.startswith("#"):
            if names is not None:
                raise _fail(f"{where} line {lineno}", "a header line after the column names")
            key, sep, value = s[1:].partition("=")
            if not sep:
                raise _fail(f"{where} line {lineno}", f"header line {s!r} is not '# key = value'")
            header[key.strip()] = value.strip()
            continue
        if names is None:
            names = [n.strip() for n in s.split(",")]
            if len(set(names)) != len(names):
                raise _fail(f"{where} line {lineno}", "a column name appears twice")
            continue
        fields = s.split(",")
        if len(fields) != len(names):
            raise _fail(f"{where} line {lineno}", f"{len(fields)} values for {len(names)} columns")
        try:
            rows.append([float(v) for v in fields])
        except ValueError:
            raise _fail(f"{where} line {lineno}", f"a value is not a number: {s[:80]!r}") from None
        lines.append(lineno)
    if rows and not text.endswith(("\n", "\r")):
        # the last row has no line end: the file was cut while being written (mid-number, perhaps)
        raise _fail(f"{where} line {lines[-1]}", f"the last line {text.splitlines()[-1][:80]!r} has no line end: "
                    "the file is cut short (end the line if it is complete)")
    if names is None:
        raise _fail(where, "has no column names (not a lab log)")
    if not rows:
        raise _fail(where, "has no data rows")
    data = np.array(rows, float)
    return header, {n: data[:, j] for j, n in enumerate(names)}, np.array(lines)


def _num(header, key, where, kind=float, required=True):
    if key not in header:
        if required:
            raise _fail(where, f"its header has no {key!r}")
        return None
    try:
        v = float(header[key])
    except (TypeError, ValueError):
        raise _fail(where, f"header {key!r} = {header[key]!r} is not a number") from None
    if kind is int:                 # "1", "1.0" and 1e3 are whole; "1.5" and "inf" are not
        if not (math.isfinite(v) and v == round(v)):
            raise _fail(where, f"header {key!r} = {header[key]!r} is not a whole number")
        return int(v)
    return v


def _validate(header, cols, lines, where, path, counts_per_rev):
    version = _num(header, "version", where, int)
    if version != LOG_VERSION:
        raise _fail(where, f"format version {version}; this package reads version {LOG_VERSION}")
    cpr = _num(header, "counts_per_rev", where, int)
    if cpr < 2:
        raise _fail(where, f"counts_per_rev = {cpr} must be an integer >= 2")
    if counts_per_rev is not None and cpr != counts_per_rev:
        raise _fail(where, f"resolution {cpr} counts per revolution; expected {counts_per_rev}")
    rate = _num(header, "rate_hz", where)
    if not (math.isfinite(rate) and rate > 0):
        raise _fail(where, f"rate_hz = {rate!r} must be a finite number > 0")
    f_c = _num(header, "current_loop_hz", where, required=False) or 0.0
    if not (math.isfinite(f_c) and f_c >= 0):
        raise _fail(where, f"current_loop_hz = {f_c!r} must be a finite number >= 0")
    extra = _recorder_header(header, where, cpr)
    missing = [c for c in _REQUIRED if c not in cols]
    if missing:
        raise _fail(where, f"missing column(s) {', '.join(missing)} (needs {', '.join(_REQUIRED)})")
    unknown = [c for c in cols if c not in _REQUIRED + OPTIONAL_COLUMNS]
    if unknown:
        raise _fail(where, f"unknown column(s) {', '.join(unknown)}")
    for pair in (("i1", "i2"), ("V1", "V2")):
        if (pair[0] in cols) != (pair[1] in cols):
            raise _fail(where, f"column {pair[0] if pair[0] in cols else pair[1]} without its pair")
    n = len(cols["t"])
    arrays = {}
    for name, a in cols.items():
        a = np.asarray(a)
        if a.ndim != 1 or a.shape[0] != n:
            raise _fail(where, f"column {name} has shape {a.shape}; expected ({n},)")
        if not np.issubdtype(a.dtype, np.number):
            raise _fail(where, f"column {name} is not numeric")
        arrays[name] = a.astype(float) if name not in COUNT_COLUMNS else a

    def at(i):      # "line L" for CSV, "row i" for NPZ
        return f"{where} line {int(lines[i])}" if lines is not None else f"{where} row {int(i)}"

    for name, a in arrays.items():
        bad = np.flatnonzero(~np.isfinite(np.asarray(a, float)))
        if bad.size:
            raise _fail(at(bad[0]), f"{name} is not a finite number")
    if n < 3:
        raise _fail(where, f"{n} rows; a log needs at least 3 samples")
    for name in COUNT_COLUMNS:
        a = np.asarray(arrays[name], float)
        bad = np.flatnonzero(a != np.round(a))
        if bad.size:
            raise _fail(at(bad[0]), f"{name} = {float(a[bad[0]])!r} is not a whole number of counts")
        if np.max(np.abs(a)) >= 2.0 ** 53:
            raise _fail(where, f"{name} beyond 2^53 counts")
    sigma = extra["noise_counts"] or 0.0
    for name in COUNT_COLUMNS:
        a = np.asarray(arrays[name], float)
        k = _lone_reading(a, sigma)
        if k is not None:
            off = float(_LOO @ a[k - 2:k + 3])          # a_k minus the cubic through its neighbours
            raise _fail(at(k), f"{name} = {a[k]:.0f} stands alone, {abs(off):.0f} counts off the track of its "
                               f"neighbours ({', '.join(f'{v:.0f}' for v in np.delete(a[k - 2:k + 3], 2))}): the "
                               "number is cut short or garbled (a shaft cannot leave its track for one sample "
                               "and come back)")
    t = arrays["t"]
    dt = np.diff(t)
    bad = np.flatnonzero(dt <= 0)
    if bad.size:
        raise _fail(at(bad[0] + 1), f"t = {float(t[bad[0] + 1])!r} s does not increase (previous {float(t[bad[0]])!r} s)")
    h = 1.0 / rate
    # the spacing of stored times carries their rounding: a few ulps of |t| (2.4e-7 s at an epoch
    # time of 1.7e9 s), which T_TOL alone would call non-uniform
    bad = np.flatnonzero(np.abs(dt - h) > T_TOL * h + 1e-9 + 4.0 * np.spacing(np.max(np.abs(t))))
    if bad.size:
        raise _fail(at(bad[0] + 1), f"t = {float(t[bad[0] + 1])!r} s: sample spacing {dt[bad[0]]:.6g} s is not "
                                    f"1/rate_hz = {h:.6g} s (the log must be uniform)")
    counts = np.column_stack([np.asarray(arrays[c], float) for c in COUNT_COLUMNS]).astype(np.int64)
    i_cmd = np.column_stack([arrays[c] for c in COMMAND_COLUMNS])
    cur = np.column_stack([arrays["i1"], arrays["i2"]]) if "i1" in arrays else None
    vol = np.column_stack([arrays["V1"], arrays["V2"]]) if "V1" in arrays else None
    return LabLog(t, counts, i_cmd, cpr, rate, f_c, cur, vol, str(header.get("source", "")), path, {}, **extra)


#: A reading is a lone one (a number cut short or garbled, :func:`_lone_reading`) when it lies more
#: than LONE_FACTOR × the rounding-and-noise allowance off the cubic through its four neighbours, and
#: those agree without it within the allowance plus 1/LONE_RATIO of its offset (the motion's own
#: residuals). A kink of velocity (an impact), the motion most like a lone reading, leaves a sixth
#: of its residual on a neighbour: above that from 25 allowances on; 32 keeps a margin.
LONE_FACTOR, LONE_RATIO = 32.0, 12.0
#: A row's reading minus the cubic through the readings 1 and 2 rows before and after it (the
#: fourth difference / 6): weights on rows k−2 … k+2.
_LOO = np.array([1.0, -4.0, 6.0, -4.0, 1.0]) / 6.0


def _lone_reading(a: np.ndarray, sigma: float = 0.0) -> int | None:
    """The first row whose reading stands alone off its neighbours' track, or None.

    r_k = a_k minus the cubic through a_k±1, a_k±2: zero for samples of any motion on a cubic
    (constant jerk), at most Δa h²/9 for a step Δa in acceleration, and exactly e on the row of a
    reading off by e (its neighbours get −2e/3 and e/6). Row k is refused when |r_k| is above
    LONE_FACTOR × the allowance (twice a residual's worst rounding, ±½ count per reading, plus 6σ of
    the header's noise) and, with a_k moved onto the neighbours' cubic, the residuals of rows k±1,
    k±2 are within the allowance plus |r_k| / LONE_RATIO. A real motion cannot do this: one sample
    off a smooth track and back needs the acceleration to reverse twice within two samples
    (+e/h², −2e/h², +e/h²); a step, a kink or a chatter leaves large residuals on the neighbours
    too. Not told from a reading: a cut by less than the threshold (≈ 85 counts without noise), two
    adjacent lone readings, one beside a step or kink of the motion, and the first and last two
    rows (a motion starting or ending there looks the same).
    """
    n = a.size
    if n < 7:
        return None
    allow = 2.0 * (0.5 * np.abs(_LOO).sum() + 6.0 * sigma * np.sqrt((_LOO ** 2).sum()))
    r = np.diff(a, 4) / 6.0                  # r[i]: the residual of row i + 2
    ks = np.flatnonzero(np.abs(r) > LONE_FACTOR * allow)
    if not ks.size:
        return None
    alone = np.ones(ks.size, bool)
    for d in (-2, -1, 1, 2):                 # the rows whose cubic holds row k
        j = ks + d
        inside = (j >= 0) & (j < r.size)
        moved = r[np.clip(j, 0, r.size - 1)] - _LOO[2 - d] * r[ks]   # row j's residual with a_k on the track
        alone &= ~inside | (np.abs(moved) <= allow + np.abs(r[ks]) / LONE_RATIO)
    return int(ks[alone][0]) + 2 if alone.any() else None


#: Drive models a log may declare (``drive``): the first-order current loop of ``current_loop_hz``
#: (``lag``), or a PI current loop of that bandwidth with the motor's back-EMF (``pi``): the
#: simulated drive's models (:data:`~flexarm_mj.hardware.drive.CURRENT_LOOPS`).
DRIVE_MODELS = CURRENT_LOOPS


def _recorder_header(header, where, cpr: int) -> dict:
    """The optional keys of what the recorder knew (module docstring), validated."""
    from flexarm_mj.model.forms import ARM_FIELDS

    out = {"case": str(header.get("case", "")).strip()}
    kp = header.get("known_params")
    if kp is not None and str(kp).strip():
        try:
            d = json.loads(kp) if isinstance(kp, str) else dict(kp)
        except (TypeError, ValueError):
            raise _fail(where, f"header 'known_params' is not a JSON table: {str(kp)[:60]!r}") from None
        if not isinstance(d, dict):
            raise _fail(where, "header 'known_params' is not a JSON table")
        bad = [k for k in d if k not in ARM_FIELDS]
        if bad:
            raise _fail(where, f"header 'known_params' names unknown parameter(s) {', '.join(map(str, bad))}")
        try:
            d = {k: float(v) for k, v in d.items()}
        except (TypeError, ValueError):
            raise _fail(where, "header 'known_params' has a value that is not a number") from None
        if not all(math.isfinite(v) for v in d.values()):
            raise _fail(where, "header 'known_params' has a value that is not finite")
        out["known_params"] = d
    drive = str(header.get("drive", "lag")).strip()
    if drive not in DRIVE_MODELS:
        raise _fail(where, f"header drive = {drive!r}: known drive models {', '.join(DRIVE_MODELS)}")
    out["drive"] = drive
    d = _num(header, "delay_samples", where, int, required=False)
    if d is not None and d < 0:
        raise _fail(where, f"delay_samples = {d} must be an integer >= 0")
    out["delay_samples"] = d or 0
    sig = _num(header, "noise_counts", where, required=False)
    if sig is not None and not (math.isfinite(sig) and sig >= 0):
        raise _fail(where, f"noise_counts = {sig!r} must be a finite number >= 0")
    if sig is not None:
        try:
            check_noise_counts("header noise_counts", sig, cpr)
        except ParameterError as exc:
            raise _fail(where, str(exc)) from None
    out["noise_counts"] = sig
    return out
