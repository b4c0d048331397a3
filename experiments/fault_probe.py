"""Fault probe: bad inputs, unusual files, stuck or missing Dask workers, signals between files.

Each case gives the package (its functions, or a command in a child process) one fault and
checks the promise of the README's "Exit codes and parameter bounds": a bad input is one
:class:`flexarm_mj.ParameterError` (or exit 2 and one line on stderr) naming what is wrong, never
a traceback, a foreign error or a numpy warning; a good but unusual input is read; an interrupted
write leaves the earlier set or the complete new one. Prints one table, cause → expected → got →
kept/broken, and the count. It is not a test: it runs real Dask processes and takes a few
minutes (``--no-dask`` skips the cases that start a scheduler, ~3 min). ``docs/faults.md`` says how
each process case provokes its fault and holds the table.

Usage: ``python experiments/fault_probe.py [--no-dask] [--markdown]``.
"""

from __future__ import annotations

import argparse
import atexit
import contextlib
import io
import json
import math
import os
import shutil
import signal
import subprocess
import sys
import tempfile
import time
import warnings
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))
import flexarm_mj as fm  # noqa: E402
from flexarm_mj.ident.fit import check_setup  # noqa: E402
from flexarm_mj.ident.log import read_log, write_log  # noqa: E402

LOG = ROOT / "tests" / "data" / "ident_case2_mujoco_1s.csv"
ENV = dict(os.environ, PYTHONPATH=str(ROOT) + os.pathsep + os.environ.get("PYTHONPATH", ""),
           DASK_LOGGING__DISTRIBUTED="critical", OMP_NUM_THREADS="1", OPENBLAS_NUM_THREADS="1")
SPEC = """case = "case1"
controller = "pd"
duration = 0.5
batch = 2
[fixed]
rtol = 1e-3
atol = 1e-3
dt_out = 0.01
[grid]
L2 = [0.04, 0.05, 0.06]
M2 = [0.8, 1.0]
"""
CASES: list = []
TIMEOUT = os.environ.get("FAULT_PROBE_TIMEOUT", "10")    # the sweeps' --timeout in the scheduler-kill case


def case(cause: str, expected: str, dask: bool = False):
    def deco(fn):
        CASES.append((cause, expected, fn, dask))
        return fn
    return deco


def refused(call, *needles) -> tuple[bool, str]:
    """``call()`` raises one ParameterError holding every needle, with no warning."""
    with warnings.catch_warnings(record=True) as ws, contextlib.redirect_stderr(io.StringIO()):
        warnings.simplefilter("always")
        try:
            r = call()
            got = f"accepted ({type(r).__name__})"
            ok = False
        except fm.ParameterError as exc:
            got = f"ParameterError: {exc}"
            ok = "\n" not in str(exc) and all(n in str(exc) for n in needles)
        except Exception as exc:  # noqa: BLE001 - a foreign error is what the probe reports
            got, ok = f"{type(exc).__name__}: {exc}", False
    leaked = [w for w in ws if not issubclass(w.category, ResourceWarning)]
    if leaked:
        got += f" [+{len(leaked)} warning(s): {str(leaked[0].message)[:50]}]"
        ok = False
    return ok, got


def accepted(call, check=lambda r: True) -> tuple[bool, str]:
    """``call()`` returns, with no warning, and ``check`` holds on its result."""
    with warnings.catch_warnings(record=True) as ws, contextlib.redirect_stderr(io.StringIO()):
        warnings.simplefilter("always")
        try:
            r = call()
            ok, got = bool(check(r)), f"accepted ({type(r).__name__})"
        except Exception as exc:  # noqa: BLE001
            return False, f"{type(exc).__name__}: {exc}"
    leaked = [w for w in ws if not issubclass(w.category, ResourceWarning)]
    if leaked:
        return False, got + f" [+{len(leaked)} warning(s)]"
    return ok, got


def cli(args, cwd, timeout=300, env=None, **kw) -> tuple[int, str, float]:
    t0 = time.monotonic()
    p = subprocess.run([sys.executable, *args], cwd=cwd, env=env or ENV, capture_output=True, text=True,
                       timeout=timeout, **kw)
    return p.returncode, p.stderr.strip(), time.monotonic() - t0


def one_line_exit(code, err, want=2, *needles) -> tuple[bool, str]:
    ok = code == want and len(err.splitlines()) == 1 and "Traceback" not in err and all(n in err for n in needles)
    return ok, f"exit {code}: {err.splitlines()[-1] if err else ''}"


def text_of(name: str, text: str) -> Path:
    p = WORK / name
    p.write_text(text, encoding="utf-8")
    return p


BASE = LOG.read_text()
WORK = Path(tempfile.mkdtemp(prefix="fault_probe_"))
atexit.register(shutil.rmtree, WORK, True)       # the probe's files go with it


# -- API types --------------------------------------------------------------------------------------
@case("read_log(None)", "ParameterError")
def _():
    return refused(lambda: read_log(None), "path")


@case("read_log(123)", "ParameterError")
def _():
    return refused(lambda: read_log(123), "path")


@case("write_log('abc', 'x.csv')", "ParameterError")
def _():
    return refused(lambda: write_log("abc", WORK / "x.csv"), "result")


@case("identify(123)", "ParameterError")
def _():
    return refused(lambda: fm.identify(123), "log")


@case("identify(free=5)", "ParameterError")
def _():
    return refused(lambda: fm.identify(LOG, free=5), "free")


@case("identify(free=None)", "ParameterError")
def _():
    return refused(lambda: fm.identify(LOG, free=None), "free")


@case("identify(max_iter='x')", "ParameterError")
def _():
    return refused(lambda: fm.identify(LOG, free=("ks",), window=0.2, max_iter="x"), "max_iter")


@case("identify(max_iter=-1)", "ParameterError")
def _():
    return refused(lambda: fm.identify(LOG, free=("ks",), window=0.2, max_iter=-1), "max_iter")


@case("identify(tol=nan)", "ParameterError")
def _():
    return refused(lambda: fm.identify(LOG, free=("ks",), window=0.2, tol=float("nan")), "tol")


@case("window=np.float32(0.2)", "accepted")
def _():
    return accepted(lambda: check_setup(LOG, free=("ks",), window=np.float32(0.2)))


@case("window=np.int64(1) on a 1 s log", "ParameterError on windows")
def _():
    return refused(lambda: check_setup(LOG, free=("ks",), window=np.int64(1)), "whole windows")


@case("substeps=np.int64(2)", "accepted")
def _():
    return accepted(lambda: check_setup(LOG, free=("ks",), window=0.2, substeps=np.int64(2)))


@case("analyze(at=True)", "ParameterError")
def _():
    return refused(lambda: fm.analyze("case1", "lab", at=True), "at")


@case("simulate(law='lab')", "ParameterError naming it")
def _():
    return refused(lambda: fm.simulate("case2", law="lab", duration=0.01), "'law'", "dt_out")


@case("simulate(t_end=0.01)", "ParameterError naming it")
def _():
    return refused(lambda: fm.simulate("case2", "lab", t_end=0.01), "'t_end'", "encoder_counts")


@case("simulate lab noise=1e300", "ParameterError")
def _():
    return refused(lambda: fm.simulate("case1", "lab", duration=0.01, noise=1e300), "noise", "revolution")


@case("identify noise=1e300", "ParameterError before the fit")
def _():
    return refused(lambda: check_setup(LOG, free=("ks",), window=0.2, noise=1e300), "noise", "revolution")


# -- log files --------------------------------------------------------------------------------------
@case("CSV last line cut in a number", "refused, line named")
def _():
    p = text_of("cut.csv", BASE.rstrip("\n")[:-7])
    return refused(lambda: read_log(p), str(p), "line", "cut short")


@case("header version = 1.0", "read")
def _():
    return accepted(lambda: read_log(text_of("v10.csv", BASE.replace("# version = 1\n", "# version = 1.0\n"))))


@case("header version = 1.5", "refused, what was found")
def _():
    p = text_of("v15.csv", BASE.replace("# version = 1\n", "# version = 1.5\n"))
    return refused(lambda: read_log(p), str(p), "'1.5'")


@case("UTF-8 byte-order mark", "read")
def _():
    return accepted(lambda: read_log(text_of("bom.csv", "\ufeff" + BASE)), lambda L: L.t.size == 1001)


@case("epoch timestamps (1.7e9 s)", "read")
def _():
    lines = BASE.splitlines(True)
    head = [s for s in lines if s.startswith("#")]
    rest = [s for s in lines if not s.startswith("#")]
    rows = [f"{1.7e9 + float(s.split(',', 1)[0]):.9f}," + s.split(",", 1)[1] for s in rest[1:]]
    return accepted(lambda: read_log(text_of("epoch.csv", "".join(head + rest[:1] + rows))))


@case("header noise_counts = 1e300", "refused, file named")
def _():
    p = text_of("n300.csv", BASE.replace("# source", "# noise_counts = 1e300\n# source"))
    return refused(lambda: read_log(p), str(p), "noise_counts")


@case("too few windows", "refused, file named")
def _():
    return refused(lambda: check_setup(LOG, free=("ks",), window=0.5), LOG.name, "whole windows")


@case("a FIFO as the log", "refused: 'a FIFO'")
def _():
    p = WORK / "fifo.csv"
    if not p.exists():
        os.mkfifo(p)
    return refused(lambda: read_log(p), "FIFO")


@case("/dev/null as the log", "refused: 'a character device'")
def _():
    return refused(lambda: read_log("/dev/null"), "character device")


@case("a folder as the log", "refused")
def _():
    (WORK / "d.csv").mkdir(exist_ok=True)
    return refused(lambda: read_log(WORK / "d.csv"), "folder")


@case("an empty log", "refused")
def _():
    return refused(lambda: read_log(text_of("empty.csv", "")), "empty")


@case("NPZ with complex columns", "refused, column named")
def _():
    L = read_log(LOG)
    cols = dict(L.columns())
    cols["i1_cmd"] = cols["i1_cmd"] + 1j
    np.savez(WORK / "c.npz", header=np.array(json.dumps(L.header())), **cols)
    return refused(lambda: read_log(WORK / "c.npz"), "i1_cmd", "complex")


@case("NPZ with a 0-d t", "refused, column named")
def _():
    L = read_log(LOG)
    cols = dict(L.columns())
    cols["t"] = np.array(0.0)
    np.savez(WORK / "t0.npz", header=np.array(json.dumps(L.header())), **cols)
    return refused(lambda: read_log(WORK / "t0.npz"), "'t'")


@case("a count cut short mid-file", "refused, line named")
def _():
    lines = BASE.splitlines(True)
    i = 600
    f = lines[i].split(",")
    f[3] = f[3][:2]
    lines[i] = ",".join(f)
    p = text_of("cutcount.csv", "".join(lines))
    return refused(lambda: read_log(p), str(p), f"line {i + 1}")


# -- outputs: the commit point ----------------------------------------------------------------------
@case("interrupt before the commit", "earlier set untouched")
def _():
    from flexarm_mj.model.fileio import staged_output

    out = WORK / "stage1"
    out.mkdir(exist_ok=True)
    (out / "a.txt").write_text("old")
    try:
        with staged_output(out, owned=("a.txt", "b.txt")) as st:
            st.path("a.txt").write_text("new")
            raise KeyboardInterrupt
    except KeyboardInterrupt:
        pass
    names = sorted(p.name for p in out.iterdir())
    return names == ["a.txt"] and (out / "a.txt").read_text() == "old", f"left {names}"


@case("run --out under /proc", "exit 2, one line")
def _():
    code, err, _ = cli(["-m", "flexarm_mj.run", "case1", "--duration", "0.1", "--out", "/proc/x"], WORK)
    return one_line_exit(code, err, 2, "/proc/x")


@case("identify --record --out /proc/log.csv", "exit 2 before the physics")
def _():
    code, err, wall = cli(["-m", "flexarm_mj", "identify", "--record", "case1", "--out", "/proc/log.csv"], WORK)
    ok, got = one_line_exit(code, err, 2, "/proc/log.csv")
    return ok and ".tmp-" not in err, got + f" ({wall:.1f} s)"


@case("identify a cut CSV (CLI)", "exit 2, file and line")
def _():
    p = text_of("cut2.csv", BASE.rstrip("\n")[:-7])
    code, err, _ = cli(["-m", "flexarm_mj", "identify", str(p), "--out", str(WORK / "id")], WORK)
    ok, got = one_line_exit(code, err, 2, "cut2.csv", "line")
    return ok and not (WORK / "id").exists(), got


@case("sweep --timeout -1", "exit 2, one line")
def _():
    s = text_of("spec.toml", SPEC)
    code, err, _ = cli(["-m", "flexarm_mj.sweep", str(s), "--timeout", "-1", "--out", str(WORK / "sw0")], WORK)
    return one_line_exit(code, err, 2, "--timeout")


@case("sweep --scheduler at a closed port", "exit 2, one line")
def _():
    s = text_of("spec.toml", SPEC)
    code, err, _ = cli(["-m", "flexarm_mj.sweep", str(s), "--scheduler", "tcp://127.0.0.1:9", "--timeout", "3",
                        "--out", str(WORK / "sw1"), "--quiet"], WORK)
    ok, got = one_line_exit(code, err, 2)
    return ok and not (WORK / "sw1").exists(), got


# -- a real signal between the files of a multi-file output ---------------------------------------
#: Run in the child in place of ``python -m MODULE ARGS``: the process sends itself PROBE_SIG as soon as
#: its first output file has landed under PROBE_OUT (an ``os.replace`` into it: into the command's
#: stage, or into the folder itself when it has none). A real signal through the command's own
#: handlers, at a set place between two files: no race, every try the same.
SELF_SIGNAL = """
import os, runpy, sys
out, sig = os.environ["PROBE_OUT"], int(os.environ["PROBE_SIG"])
real, seen = os.replace, []
def replace(src, dst, *a, **k):
    real(src, dst, *a, **k)
    if str(dst).startswith(out) and not os.path.basename(str(dst)).startswith(".tmp-") and not seen:
        seen.append(str(dst))
        os.kill(os.getpid(), sig)
os.replace = replace
sys.argv = sys.argv[1:]
runpy.run_module(sys.argv[0], run_name="__main__", alter_sys=True)
"""


def _earlier(out: Path, names) -> dict:
    """``out`` holding an earlier set under ``names`` (recognisable bytes); returns its snapshot."""
    out.mkdir(parents=True, exist_ok=True)
    for n in names:
        (out / n).write_bytes(f"earlier {n}\n".encode())
    return _snapshot(out)


def _snapshot(out: Path) -> dict:
    return {p.name: p.read_bytes() for p in sorted(out.iterdir())} if out.exists() else {}


def _signalled(module, args, out, names, sig, code):
    before = _earlier(out, names)
    t0 = time.monotonic()
    p = subprocess.run([sys.executable, "-c", SELF_SIGNAL, module, *args, "--out", str(out)], cwd=WORK,
                       env=dict(ENV, PROBE_OUT=str(out), PROBE_SIG=str(int(sig))), capture_output=True, text=True,
                       timeout=600)
    ok, got = one_line_exit(p.returncode, _error_lines(p.stderr), code)
    after = _snapshot(out)
    changed = sorted(n for n in set(before) | set(after) if before.get(n) != after.get(n))
    got += f" ({time.monotonic() - t0:.0f} s)"
    if not changed:
        return ok, got + "; the earlier set untouched"
    if changed == sorted(names) and set(after) == set(names):      # the signal was held back to after the commit
        return ok, got + "; the complete new set (the signal took effect after the commit)"
    return False, got + f"; a mix: changed {changed} of {sorted(names)}"


def _error_lines(err: str) -> str:
    """stderr without the progress lines (``identify: …``, ``analyze: …``, indented run progress)."""
    return "\n".join(ln for ln in err.splitlines()
                     if ln.strip() and not ln.startswith(("identify: ", "analyze: ", "  ")))


@case("SIGINT between identify's files", "130, all or none")
def _():
    from flexarm_mj.cli.identify import OUTPUTS

    return _signalled("flexarm_mj", ["identify", str(LOG), "--free", "ks,bs,ka", "--window", "0.2"],
                      WORK / "sig_id", OUTPUTS, signal.SIGINT, 130)


@case("SIGTERM between analyze's files", "143, all or none")
def _():
    from flexarm_mj.cli.analyze import OUTPUTS

    return _signalled("flexarm_mj", ["analyze", "case1", "--controller", "pd", "--no-robustness"],
                      WORK / "sig_an", OUTPUTS, signal.SIGTERM, 143)


@case("SIGINT between run's files", "130, all or none")
def _():
    return _signalled("flexarm_mj.run", ["case1", "--controller", "pd", "--engine", "analytic", "--duration", "0.5"],
                      WORK / "sig_run", ["case1_T0.5_corrected_pd_analytic.npz",
                                         "case1_T0.5_corrected_pd_analytic_summary.json"], signal.SIGINT, 130)


@case("SIGINT between export's files", "130, all or none")
def _():
    from flexarm_mj.export.package import FILES

    return _signalled("flexarm_mj", ["export", "case1", "--controller", "lab", "--duration", "1"],
                      WORK / "sig_ex", FILES, signal.SIGINT, 130)


@case("SIGTERM between mjcf's files", "143, all or none")
def _():
    return _signalled("flexarm_mj", ["mjcf"], WORK / "sig_mj", ["flexarm.xml", "scene.xml"], signal.SIGTERM, 143)


# -- a C compiler that is missing, fails, or dies of a signal ---------------------------------------
def _compiler(kind: str) -> dict:
    """An environment whose PATH holds only a ``cc`` of this kind: "missing" (none), "failing" (exit 1
    with an error line) or "killed" (it dies of SIGINT, as a compiler does under a Ctrl-C to it)."""
    d = WORK / f"cc_{kind}"
    d.mkdir(exist_ok=True)
    body = {"failing": 'echo "probe.c:1:1: error: this compiler refuses everything" >&2\nexit 1\n',
            "killed": "kill -INT $$\nsleep 5\n"}.get(kind)
    if body:
        (d / "cc").write_text("#!/bin/sh\n" + body)
        (d / "cc").chmod(0o755)
    return dict(ENV, PATH=str(d))


def _compile_case(args, out, names, env, code, *needles, within=None):
    before = _earlier(out, names) if names else {}
    code_got, err, wall = cli(args + ["--out", str(out)], WORK, env=env)
    ok, got = one_line_exit(code_got, _error_lines(err), code, *needles)
    after = _snapshot(out)
    changed = sorted(n for n in set(before) | set(after) if before.get(n) != after.get(n))
    if changed:
        got += f"; changed {changed}"
    if within is not None and wall > within:
        got += f"; after {wall:.0f} s (not before the design)"
        ok = False
    return ok and not changed, got + f" ({wall:.0f} s)"


EXPORT = ["-m", "flexarm_mj", "export", "case1", "--controller", "lab", "--duration", "1", "--check"]
RUN_C = ["-m", "flexarm_mj.run", "case1", "--controller", "lab", "--engine", "analytic", "--duration", "0.2",
         "--loop", "c"]


@case("export --check, no C compiler", "exit 2 before the design, nothing written")
def _():
    from flexarm_mj.export.package import FILES

    return _compile_case(EXPORT, WORK / "cc_ex0", FILES, _compiler("missing"), 2, "C compiler", within=3)


@case("export --check, the compiler fails", "exit 2, its error, the earlier export untouched")
def _():
    from flexarm_mj.export.package import FILES

    return _compile_case(EXPORT, WORK / "cc_ex1", FILES, _compiler("failing"), 2, "refuses everything")


@case("export --check, the compiler dies of SIGINT", "130, the earlier export untouched")
def _():
    from flexarm_mj.export.package import FILES

    return _compile_case(EXPORT, WORK / "cc_ex2", FILES, _compiler("killed"), 130, "interrupted")


@case("run --loop c, no C compiler", "exit 2 before the design, nothing written")
def _():
    return _compile_case(RUN_C, WORK / "cc_run0", (), _compiler("missing"), 2, "C compiler", within=3)


@case("run --loop c, the compiler fails", "exit 2, its error, nothing written")
def _():
    return _compile_case(RUN_C, WORK / "cc_run1", (), _compiler("failing"), 2, "refuses everything")


# -- a full disk: a small tmpfs in a private mount namespace ----------------------------------------
#: Run inside the namespace: fill --out with an earlier set, run the command, print what it left.
ON_TMPFS = """
import json, os, subprocess, sys
out, names, args = sys.argv[1], json.loads(sys.argv[2]), sys.argv[3:]
os.makedirs(out, exist_ok=True)
for n in names:
    open(os.path.join(out, n), "wb").write(("earlier " + n + "\\n").encode())
p = subprocess.run([sys.executable, *args], capture_output=True, text=True)
left = {}
for root, dirs, files in os.walk(os.path.dirname(out)):
    for n in dirs + files:
        q = os.path.join(root, n)
        left[os.path.relpath(q, os.path.dirname(out))] = open(q, "rb").read().decode("latin-1") if n in files else "/"
print(json.dumps({"code": p.returncode, "err": p.stderr, "left": left}))
"""


def _full_disk(args, names, size="48k", target=None, *needles):
    """``args`` run with --out on a tmpfs of ``size`` (a private mount namespace: ``unshare``, no root
    needed where user namespaces are allowed): ENOSPC, the real error of a full disk."""
    mnt = WORK / f"disk{len(list(WORK.glob('disk*')))}"
    mnt.mkdir()
    out = mnt / "out"
    target = str(out if target is None else out / target)
    sh = (f'mount -t tmpfs -o size={size} tmpfs "{mnt}" && exec "{sys.executable}" -c "$0" "$@"')
    try:
        p = subprocess.run(["unshare", "--user", "--map-root-user", "--mount", "sh", "-c", sh, ON_TMPFS, str(out),
                            json.dumps(list(names)), *args, "--out", target], cwd=WORK, env=ENV,
                           capture_output=True, text=True, timeout=600)
    except FileNotFoundError:
        return False, "no unshare here (util-linux): no tmpfs without root"
    if p.returncode != 0:
        return False, f"no private tmpfs here: {p.stderr.strip()[:100]}"
    res = json.loads(p.stdout)
    ok, got = one_line_exit(res["code"], _error_lines(res["err"]), 2, "No space left", *needles)
    ok = ok and ".tmp-" not in res["err"]           # the folder or file named, not a temporary
    earlier = {f"out/{n}": f"earlier {n}\n" for n in names} | {"out": "/"}        # out: made by ON_TMPFS
    left = res["left"]
    extra = sorted(k for k in left if left[k] != earlier.get(k))
    missing = sorted(k for k in earlier if k not in left)
    if extra or missing:
        got += f"; left {extra} missing {missing}"
    return ok and not extra and not missing, got


@case("identify on a full disk", "exit 2 naming the folder, the earlier set untouched")
def _():
    from flexarm_mj.cli.identify import OUTPUTS

    return _full_disk(["-m", "flexarm_mj", "identify", str(LOG), "--free", "ks,bs,ka", "--window", "0.2"],
                      OUTPUTS, "48k", None, "out")


@case("analyze on a full disk", "exit 2 naming the folder, the earlier set untouched")
def _():
    from flexarm_mj.cli.analyze import OUTPUTS

    return _full_disk(["-m", "flexarm_mj", "analyze", "case1", "--controller", "pd", "--no-robustness"], OUTPUTS,
                      "48k", None, "out")


@case("run on a full disk", "exit 2 naming the folder, nothing written")
def _():
    return _full_disk(["-m", "flexarm_mj.run", "case1", "--controller", "pd", "--engine", "analytic",
                       "--duration", "2"], (), "48k", None, "out")


@case("identify --record on a full disk", "exit 2 naming the file, no folder left")
def _():
    return _full_disk(["-m", "flexarm_mj", "identify", "--record", "case2", "--duration", "2"], (), "48k",
                      "new/log.csv", "log.csv")


# -- real Dask processes ----------------------------------------------------------------------------
def _dask(kind, *args):
    return subprocess.Popen([sys.executable, "-m", f"distributed.cli.dask_{kind}", *args], cwd=WORK, env=ENV,
                            stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL, start_new_session=True)


def _scheduler(name):
    sf = WORK / f"{name}.json"
    proc = _dask("scheduler", "--host", "127.0.0.1", "--port", "0", "--no-dashboard", "--scheduler-file", str(sf))
    t0 = time.monotonic()
    while time.monotonic() - t0 < 120:
        with contextlib.suppress(OSError, ValueError, KeyError):
            return proc, json.loads(sf.read_text())["address"]
        time.sleep(0.1)
    proc.kill()
    raise RuntimeError("the dask scheduler did not start")


def _stop(*procs):
    for p in procs:
        if p.poll() is None:
            with contextlib.suppress(OSError):
                os.kill(p.pid, signal.SIGCONT)
            p.kill()
        p.wait(timeout=60)


@case("a scheduler with 0 workers", "exit 2 after --timeout", dask=True)
def _():
    sched, address = _scheduler("s0")
    try:
        s = text_of("spec.toml", SPEC)
        code, err, wall = cli(["-m", "flexarm_mj.sweep", str(s), "--scheduler", address, "--timeout", "3",
                               "--out", str(WORK / "sw2"), "--quiet", "--no-figures"], WORK, timeout=120)
    finally:
        _stop(sched)
    ok, got = one_line_exit(code, err, 2, "no worker")
    return ok and not (WORK / "sw2").exists(), got + f" ({wall:.0f} s)"


@case("a worker suspended (SIGSTOP) after it registered", "exit 2 after --timeout", dask=True)
def _():
    from distributed import Client

    sched, address = _scheduler("s1")
    worker = _dask("worker", address, "--nworkers", "1", "--nthreads", "1", "--no-dashboard", "--no-nanny")
    try:
        with Client(address, timeout=60) as c:
            c.wait_for_workers(1, timeout=120)
        os.kill(worker.pid, signal.SIGSTOP)
        s = text_of("spec.toml", SPEC)
        try:
            code, err, wall = cli(["-m", "flexarm_mj.sweep", str(s), "--scheduler", address, "--timeout", "5",
                                   "--out", str(WORK / "sw3"), "--quiet", "--no-figures"], WORK, timeout=120)
        except subprocess.TimeoutExpired:
            return False, "waited 120 s with no message"
    finally:
        _stop(sched, worker)
    ok, got = one_line_exit(code, err, 2, "did not all answer")
    return ok and not (WORK / "sw3").exists(), got + f" ({wall:.0f} s)"


def _kill_mid_sweep(name: str, out: Path, kill, what: str):
    """A 24-point sweep on a scheduler ``name`` with one worker; ``kill(sched, worker)`` once its chunks
    folder appears. (ok, err, exit code, wall after the kill) — ok False with why when it could not land."""
    sched, address = _scheduler(name)
    worker = _dask("worker", address, "--nworkers", "1", "--nthreads", "1", "--no-dashboard")
    try:
        s = text_of("spec.toml", SPEC.replace("L2 = [0.04, 0.05, 0.06]", "L2 = [0.03, 0.04, 0.05, 0.06, 0.07, 0.08]")
                    .replace("M2 = [0.8, 1.0]", "M2 = [0.6, 0.8, 1.0, 1.2]"))
        p = subprocess.Popen([sys.executable, "-m", "flexarm_mj.sweep", str(s), "--scheduler", address, "--out",
                              str(out), "--quiet", "--no-figures", "--timeout", TIMEOUT], cwd=WORK, env=ENV,
                             stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, start_new_session=True)
        t0 = time.monotonic()
        while not (out / "chunks").is_dir() and p.poll() is None and time.monotonic() - t0 < 300:
            time.sleep(0.01)
        if p.poll() is not None:
            return False, f"the sweep ended (exit {p.returncode}) before the kill could land", None, 0.0
        kill(sched, worker)
        killed = time.monotonic()
        try:
            _, err = p.communicate(timeout=300)
        except subprocess.TimeoutExpired:
            p.kill()
            p.wait(timeout=60)
            return False, f"no exit 300 s after the {what} killed (a silent wait)", None, 0.0
        return True, err.strip(), p.returncode, time.monotonic() - killed
    finally:
        _stop(sched, worker)


@case("the scheduler SIGKILLed mid-sweep", "exit 3, lost points counted", dask=True)
def _():
    landed, err, code, wall = _kill_mid_sweep("s2", WORK / "sw4", lambda sched, worker: os.kill(sched.pid, signal.SIGKILL),
                                              "scheduler was")
    if not landed:
        return False, err
    ok, got = one_line_exit(code, err, 3, "--resume")
    return ok, got + f" ({wall:.0f} s after the kill)"


@case("every dask worker SIGKILLed mid-sweep, the scheduler alive", "non-zero within --timeout, lost points counted",
      dask=True)
def _():
    # the nanny and its worker: no worker is left
    landed, err, code, wall = _kill_mid_sweep("s3", WORK / "sw5",
                                              lambda sched, worker: os.killpg(worker.pid, signal.SIGKILL),
                                              "workers were")
    if not landed:
        return False, err
    ok = code in (2, 3) and len(err.splitlines()) == 1 and "Traceback" not in err
    ok = ok and wall <= float(TIMEOUT) + 30 and ("--resume" in err or "worker" in err)
    return ok, f"exit {code}: {err.splitlines()[-1] if err else ''} ({wall:.0f} s after the kill)"


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--no-dask", action="store_true", help="skip the cases that start Dask processes")
    ap.add_argument("--markdown", action="store_true", help="print the table as Markdown")
    ap.add_argument("--only", default="", help="run the cases whose cause holds this text")
    args = ap.parse_args(argv)
    rows = []
    for cause, expected, fn, dask in CASES:
        if (dask and args.no_dask) or args.only not in cause:
            continue
        t0 = time.monotonic()
        try:
            ok, got = fn()
        except Exception as exc:  # noqa: BLE001 - the probe itself failed on this case
            ok, got = False, f"probe error {type(exc).__name__}: {exc}"
        got = " ".join(str(got).split())
        rows.append((cause, expected, got[:150], "kept" if ok else "BROKEN"))
        print(f"[{time.monotonic() - t0:5.1f} s] {rows[-1][3]:6s} {cause}", file=sys.stderr, flush=True)
    if args.markdown:
        print("| cause | expected | got | |\n|---|---|---|---|")
        for r in rows:
            print("| " + " | ".join(x.replace("|", "\\|") for x in r) + " |")
    else:
        for r in rows:
            print(f"{r[0][:44]:44s}  {r[1][:30]:30s}  {r[3]:6s}  {r[2]}")
    kept = sum(r[3] == "kept" for r in rows)
    print(f"\n{kept} of {len(rows)} kept", flush=True)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
