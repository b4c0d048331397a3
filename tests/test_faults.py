"""Issue 21: a fault at any moment — a signal at start-up, inside CVODES, during render, at exit; a
worker lost in any sweep phase; a damaged or foreign sweep folder; unguarded inputs — gives the
documented exit code, one line, nothing partial, no stored row lost.

Every test names the numbered cause of the issue it covers. Signals are sent when the process
shows it reached the moment (a line on its output, its signal mask in ``/proc``), not after a
fixed sleep. The long ones (a CLI that computes, a cluster) are ``slow``.
"""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

import flexarm_mj as fm

ROOT = Path(__file__).resolve().parents[1]
ENV = dict(os.environ, PYTHONPATH=str(ROOT) + os.pathsep + os.environ.get("PYTHONPATH", ""), MUJOCO_GL="egl")
HEAVY = ("scipy", "casadi", "mujoco", "matplotlib", "distributed", "dask", "pyarrow", "rerun", "mediapy")
CLIS = ("flexarm_mj.cli.run", "flexarm_mj.sweep", "flexarm_mj.cli.mjcf", "flexarm_mj.cli.view", "flexarm_mj.cli.analyze")


def files_in(folder: Path) -> list[str]:
    return sorted(str(p.relative_to(folder)) for p in folder.rglob("*")) if folder.exists() else []


def one_line(err: str) -> bool:
    return len(err.strip().splitlines()) == 1 and "Traceback" not in err


def caught(pid: int) -> int:
    """The mask of signals the process has handlers for (``SigCgt`` in /proc), 0 if gone."""
    try:
        for line in Path(f"/proc/{pid}/status").read_text().splitlines():
            if line.startswith("SigCgt:"):
                return int(line.split()[1], 16)
    except OSError:
        pass
    return 0


def popen(args, cwd, **kw):
    return subprocess.Popen([sys.executable, *args], stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
                            env=kw.pop("env", ENV), cwd=cwd, **kw)


def wait_line(stream, marker: str, timeout: float = 120.0) -> str:
    """Read ``stream`` until a line holding ``marker`` (returns what was read)."""
    seen, t0 = [], time.monotonic()
    while time.monotonic() - t0 < timeout:
        line = stream.readline()
        if not line:
            break
        seen.append(line)
        if marker in line:
            return "".join(seen)
    raise AssertionError(f"no {marker!r} in {''.join(seen)!r}")


# -- cause 1 (and issue 22): --help and argument errors import nothing heavy ------------------------
def test_cause1_help_and_argument_errors_import_no_heavy_module():
    code = f"""
import contextlib, io, sys
for mod in {CLIS!r}:
    m = __import__(mod + ("" if mod.endswith("sweep") else ""), fromlist=["main"])
    if mod.endswith("sweep"):
        from flexarm_mj.sweep.__main__ import main
    else:
        main = m.main
    for argv in (["--help"], ["--no-such-flag"]):
        with contextlib.redirect_stdout(io.StringIO()), contextlib.redirect_stderr(io.StringIO()) as err:
            rc = main(argv)
        assert rc == (0 if argv == ["--help"] else 2), (mod, argv, rc, err.getvalue())
print(sorted({{m.split('.')[0] for m in sys.modules}} & set({HEAVY!r})))
"""
    p = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, env=ENV, timeout=120)
    assert p.returncode == 0, p.stderr
    assert p.stdout.strip() == "[]", p.stdout


def test_cause1_public_api_names_still_import():
    for name in fm.__all__:
        assert getattr(fm, name) is not None, name
    from flexarm_mj import SimResult, simulate  # noqa: F401
    assert fm.control.REGISTRY is fm.REGISTRY
    with pytest.raises(AttributeError):
        fm.no_such_name  # noqa: B018


# -- cause 1: a signal during start-up (the imports) ------------------------------------------------
@pytest.mark.parametrize("sig,code", [(signal.SIGINT, 130), (signal.SIGTERM, 143)])
def test_cause1_signal_during_start_up(tmp_path, sig, code):
    out = tmp_path / "o"
    p = popen(["-m", "flexarm_mj.run", "case2", "--engine", "analytic", "--controller", "pd", "--out", str(out)],
              tmp_path)
    t0 = time.monotonic()
    while not caught(p.pid) & (1 << (signal.SIGINT - 1)) and time.monotonic() - t0 < 30:
        time.sleep(0.002)                  # the interpreter is up (its own SIGINT handler)
    t1 = time.monotonic()
    while not caught(p.pid) & (1 << (signal.SIGTERM - 1)) and time.monotonic() - t1 < 1.0:
        time.sleep(0.002)                  # the boundary is installed (or 1 s into the imports)
    p.send_signal(sig)
    _, err = p.communicate(timeout=120)
    assert p.returncode == code, err
    assert one_line(err), err
    assert not out.exists()


# -- cause 17: a signal at the very end (atexit hooks, interpreter teardown) ------------------------
@pytest.mark.parametrize("sig,code", [(signal.SIGINT, 130), (signal.SIGTERM, 143)])
def test_cause17_signal_at_exit(tmp_path, sig, code):
    # an atexit hook (as libraries register them) that takes a moment: the signal lands in it
    script = ("import atexit, runpy, sys, time\n"
              "atexit.register(lambda: (print('ATEXIT', flush=True), time.sleep(30)))\n"
              f"sys.argv = ['mjcf', '--out', {str(tmp_path / 'm')!r}]\n"
              "runpy.run_module('flexarm_mj.mjcf', run_name='__main__')\n")
    p = popen(["-c", script], tmp_path)
    wait_line(p.stdout, "ATEXIT")
    p.send_signal(sig)
    _, err = p.communicate(timeout=60)
    assert p.returncode == code, err
    assert one_line(err), err
    assert sorted(os.listdir(tmp_path / "m")) == ["flexarm.xml", "scene.xml"]     # complete before the signal


# -- cause 2: signals inside CasADi/CVODES, on both engines -----------------------------------------
@pytest.mark.slow
@pytest.mark.parametrize("engine,args,marker", [
    ("analytic", ["--duration", "3000"], "pd / analytic: 0%"),      # ~4 s inside CVODES on 2 idle cores
    ("mujoco", ["--duration", "60"], "pd / mujoco: 2"),        # 25 %: MuJoCo's callback inside CVODES
])
@pytest.mark.parametrize("sig,code", [(signal.SIGINT, 130), (signal.SIGTERM, 143)])
def test_cause2_signal_inside_cvodes_is_the_interrupt(tmp_path, engine, args, marker, sig, code):
    out = tmp_path / "o"
    p = popen(["-m", "flexarm_mj.run", "case2", "--engine", engine, "--controller", "pd", *args, "--out", str(out)],
              tmp_path)
    wait_line(p.stderr, marker)
    if engine == "analytic":
        time.sleep(1.0)                    # past the integrator's construction, inside the 3000 s run
    p.send_signal(sig)
    _, err = p.communicate(timeout=300)
    assert p.returncode == code, err
    assert one_line(err), err
    assert "unstable" not in err and "internal error" not in err and "rhs failed" not in err
    assert files_in(out) == []


def test_cause2_a_signal_swallowed_inside_compiled_code_is_raised_after_it():
    from flexarm_mj.errors import Interrupted, compiled_call, record_signal

    with pytest.raises(Interrupted):
        with compiled_call():
            record_signal(signal.SIGINT)       # what the handler does, inside CVODES, before CVODES retries
    with pytest.raises(Interrupted):
        with compiled_call():
            record_signal(signal.SIGINT)
            raise RuntimeError("CVODES failed (CV_RHSFUNC_FAIL)")     # never reported as the solver's failure


def test_cause2_no_fallback_when_the_failure_was_a_signal(monkeypatch):
    from flexarm_mj import engines
    from flexarm_mj.errors import SolverFailed, Terminated, record_signal

    def failing(self, *a, **k):
        record_signal(signal.SIGTERM)
        raise SolverFailed("CVODES failed (CV_RHSFUNC_FAIL)")

    monkeypatch.setattr(type(engines.stepper("cvodes")), "run", failing)
    with pytest.raises(Terminated):
        fm.simulate("case1", "pd", duration=0.05)


# -- cause 2 (render) and the held cases: a signal during render -----------------------------------
@pytest.mark.slow
@pytest.mark.parametrize("sig,code", [(signal.SIGINT, 130), (signal.SIGTERM, 143)])
def test_signal_during_render(tmp_path, sig, code):
    out = tmp_path / "o"
    p = popen(["-m", "flexarm_mj.run", "case2", "--engine", "mujoco", "--controller", "pd", "--duration", "5",
               "--render", "--out", str(out)], tmp_path)
    wait_line(p.stderr, "render pd")
    p.send_signal(sig)
    _, err = p.communicate(timeout=300)
    assert p.returncode == code, err
    assert "Traceback" not in err and err.strip().splitlines()[-1].startswith("flexarm_mj.run: ")
    assert files_in(out) == []


# -- causes 8, 15, 18: unchecked values and endless loops, refused before any physics ---------------
@pytest.mark.parametrize("args,match", [
    (["case2", "--controller", "lab", "--seed", "-1"], "--seed"),
    (["case2", "--controller", "lab", "--rate", "1e6"], "--rate"),
    (["case2", "--controller", "pd", "--engine", "mujoco", "--method", "mj_step", "--dt", "1e-9"], "physics steps"),
    (["case1", "--controller", "pd", "--engine", "analytic", "--dt", "1e-4"], "--dt"),
])
def test_causes_8_15_18_run_flags_refused_up_front(tmp_path, capsys, args, match):
    from flexarm_mj.cli import run

    out = tmp_path / "o"
    assert run.main([*args, "--out", str(out)]) == 2
    err = capsys.readouterr().err
    assert one_line(err) and match in err, err
    assert not out.exists()


@pytest.mark.parametrize("call,match", [
    (dict(controller="lab", rate=1e6), "at most 40000 Hz"),
    (dict(controller="pd", engine="mujoco", method="mj_step", dt=1e-9), "physics steps"),
    (dict(controller="lab", engine="mujoco", dt=1e-9 / 1e3, rate=1000.0), "physics steps"),
])
def test_cause_15_the_api_has_the_command_lines_budgets(call, match):
    """The budgets hold where the numbers are used, so fm.simulate refuses what the CLI refuses
    (at once: neither the 1 MHz design nor the 2e10 steps are started)."""
    with pytest.raises(fm.ParameterError, match=match):
        fm.simulate("case2", duration=20.0, **call)


@pytest.mark.parametrize("flag", [["--timeout", "inf"], ["--timeout", "1e300"], ["--workers", "0"], ["--out", ""]])
def test_cause_7_8_sweep_flags_refused_up_front(tmp_path, capsys, flag):
    from flexarm_mj.sweep.__main__ import main

    spec = tmp_path / "spec.toml"
    spec.write_text('case = "case1"\ncontroller = "pd"\nduration = 0.5\n[grid]\nL2 = [0.1]\n')
    assert main([str(spec), *flag, "--quiet"]) == 2
    assert one_line(capsys.readouterr().err)
    assert sorted(os.listdir(tmp_path)) == ["spec.toml"]


# -- cause 10: FIFOs, devices and huge files as inputs ----------------------------------------------
@pytest.mark.parametrize("kind", ["fifo", "device", "huge"])
def test_cause10_inputs_that_are_not_small_regular_files(tmp_path, capsys, kind):
    from flexarm_mj.cli import mjcf
    from flexarm_mj.cli import run
    from flexarm_mj.sweep.__main__ import main as sweep_main

    if kind == "fifo":
        path = tmp_path / "p.toml"
        os.mkfifo(path)
    elif kind == "device":
        path = Path("/dev/zero")
    else:
        path = tmp_path / "big.toml"
        path.write_bytes(b"#" * (2 << 20))
    assert run.main(["case1", "--controller", "pd", "--params", str(path), "--out", str(tmp_path / "o")]) == 2
    assert mjcf.main(["--params", str(path), "--out", str(tmp_path / "m")]) == 2
    assert sweep_main([str(path), "--out", str(tmp_path / "s"), "--quiet"]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 3 and not any("Traceback" in e for e in err), err
    assert not any((tmp_path / d).exists() for d in ("o", "m", "s"))


# -- cause 12: mjcf's boundary ----------------------------------------------------------------------
def test_cause12_mjcf_out_that_cannot_be_written(tmp_path, capsys):
    from flexarm_mj.cli import mjcf

    a_file = tmp_path / "f"
    a_file.write_text("x")
    for out in (a_file, a_file / "sub", "/proc/flexarm-mj-sub", ""):     # /proc: not writable, even by root
        assert mjcf.main(["--out", str(out)]) == 2, out
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 4 and all(e.startswith("flexarm_mj.mjcf: error: ") for e in err), err
    assert a_file.read_text() == "x"
    assert mjcf.main(["--out", str(tmp_path / "ok"), "--debug"]) == 0       # --debug, as every tool


def test_cause12_mjcf_writes_both_files_or_neither(tmp_path, monkeypatch, capsys):
    from flexarm_mj.cli import mjcf

    real = Path.write_text

    def full_disk(self, text, *a, **k):
        if "flexarm scene" in text:          # the second of the two files: the disk is full by then
            raise OSError(28, "No space left on device")
        return real(self, text, *a, **k)

    monkeypatch.setattr(Path, "write_text", full_disk)
    assert mjcf.main(["--out", str(tmp_path / "m")]) == 2
    assert "No space left" in capsys.readouterr().err
    assert not (tmp_path / "m").exists()


# -- cause 13: run leaves no file when a step after the physics fails -------------------------------
def test_cause13_run_leaves_no_file_when_writing_fails_after_the_physics(tmp_path, monkeypatch, capsys):
    from flexarm_mj.cli import run
    from flexarm_mj.visuals import rerun_log

    def no_room(*a, **k):
        raise OSError(28, "No space left on device")

    monkeypatch.setattr(rerun_log, "write_recording", no_room)
    out = tmp_path / "o"
    assert run.main(["case1", "--controller", "pd", "--engine", "analytic", "--duration", "0.05", "--rerun",
                     "--quiet", "--out", str(out)]) == 2
    assert one_line(capsys.readouterr().err)
    assert not out.exists()


def test_cause13_rerun_spawn_without_a_viewer_refused_before_the_physics(tmp_path, monkeypatch, capsys):
    from flexarm_mj.cli import run

    monkeypatch.delenv("DISPLAY", raising=False)
    monkeypatch.delenv("WAYLAND_DISPLAY", raising=False)
    monkeypatch.setattr(fm, "simulate", lambda *a, **k: pytest.fail("ran the physics"))
    out = tmp_path / "o"
    assert run.main(["case1", "--controller", "pd", "--engine", "analytic", "--rerun-spawn", "--out", str(out)]) == 2
    assert "--rerun-spawn" in capsys.readouterr().err
    assert not out.exists()


# -- cause 14: view with DISPLAY set but no X server -----------------------------------------------
def test_cause14_view_display_without_a_server_refused_before_computing(monkeypatch, capsys):
    from flexarm_mj.cli import view

    monkeypatch.setenv("DISPLAY", ":97")
    monkeypatch.setattr(fm, "simulate", lambda *a, **k: pytest.fail("computed the run first"))
    assert view.main(["case1", "--controller", "pd"]) == 2
    err = capsys.readouterr().err
    assert one_line(err) and "':97'" in err, err


# -- causes 4, 5, 6, 7: the sweep folder ------------------------------------------------------------
SPEC_A = {"case": "case1", "controller": "pd", "duration": 0.5, "fixed": {"rtol": 1e-3, "atol": 1e-3, "dt_out": 0.01},
          "grid": {"L2": [0.05, 0.1]}}
SPEC_B = {**SPEC_A, "grid": {"L2": [0.05, 0.2]}}
NOWHERE = "tcp://127.0.0.1:9"          # the discard port: no scheduler answers
#: The --timeout of the tests that end at a scheduler that never answers (the wait is all their time).
SHORT = 0.05


def _stored_sweep(out: Path, spec: dict, rows: list[dict] | None = None) -> list:
    """A sweep folder as a driver leaves it: spec.json, chunk files of ``rows`` (default: every point ok)."""
    from flexarm_mj.sweep import parse_spec
    from flexarm_mj.sweep.keys import METRICS
    from flexarm_mj.sweep.runner import SPEC_FILE, check_bound
    from flexarm_mj.sweep.table import write_chunk

    s = parse_spec(spec)
    points = s.points()
    out.mkdir(parents=True)
    from flexarm_mj.model.fileio import write_json
    from flexarm_mj.sweep import runner

    write_json(out / SPEC_FILE, runner._bound_spec(s, points))
    check_bound(out, s, points)
    rows = rows if rows is not None else [{"status": "ok", "message": ""} for _ in points]
    for p, r in zip(points, rows):
        write_chunk(out, [{"key": p.key, **{m: 0.5 for m in METRICS}, **r}], p.key)
    return points


def _log():
    import io

    return io.StringIO()


def test_cause6_resume_with_another_spec_is_refused_and_changes_nothing(tmp_path):
    from flexarm_mj.sweep import run

    out = tmp_path / "s"
    _stored_sweep(out, SPEC_A)
    before = {f: (out / f).read_bytes() for f in files_in(out) if (out / f).is_file()}
    with pytest.raises(fm.ParameterError, match="another spec"):
        run(SPEC_B, out, resume=True, scheduler=NOWHERE, timeout=SHORT, progress=False, log=False)
    assert {f: (out / f).read_bytes() for f in files_in(out) if (out / f).is_file()} == before


def test_cause6_sweep_cli_resume_with_another_spec_exit_2(tmp_path, capsys):
    from flexarm_mj.sweep.__main__ import main

    out = tmp_path / "s"
    _stored_sweep(out, SPEC_A)
    spec = tmp_path / "b.toml"
    spec.write_text('case = "case1"\ncontroller = "pd"\nduration = 0.5\n[fixed]\nrtol = 1e-3\natol = 1e-3\n'
                    'dt_out = 0.01\n[grid]\nL2 = [0.05, 0.2]\n')
    before = files_in(out)
    assert main([str(spec), "--out", str(out), "--resume", "--scheduler", NOWHERE, "--quiet"]) == 2
    assert "another spec" in capsys.readouterr().err
    assert files_in(out) == before


@pytest.mark.parametrize("damage", [b"{not json", b"\xff\xfe\x00", b'[{"status": "ok"}]', b'[1, 2]', b'{"a": 1}'])
def test_cause5_damaged_chunk_is_named_and_its_points_recomputed(tmp_path, damage):
    from flexarm_mj.sweep import run

    out = tmp_path / "s"
    points = _stored_sweep(out, SPEC_A)
    bad = out / "chunks" / f"{points[0].key}.json"
    bad.write_bytes(damage)
    log = _log()
    with pytest.raises(fm.ParameterError, match="did not answer"):      # only then the cluster
        run(SPEC_A, out, resume=True, scheduler=NOWHERE, timeout=SHORT, progress=False, log=log)
    text = log.getvalue()
    assert str(bad) in text and "damaged" in text, text
    assert "1 of 2 points already stored; recomputing 1" in text, text


def test_cause5_damaged_results_parquet_is_named(tmp_path):
    from flexarm_mj.sweep import run
    from flexarm_mj.sweep.table import RESULTS

    out = tmp_path / "s"
    _stored_sweep(out, SPEC_A)
    (out / RESULTS).write_bytes(b"PAR1 garbage")
    log = _log()
    with pytest.raises(fm.ParameterError, match="did not answer"):
        run(SPEC_A, out, resume=True, scheduler=NOWHERE, timeout=SHORT, progress=False, log=log)
    assert str(out / RESULTS) in log.getvalue()


def test_cause4_rows_of_lost_workers_are_recomputed_on_resume(tmp_path):
    from flexarm_mj.sweep import run
    from flexarm_mj.sweep.table import LOST, is_lost, stored_rows

    out = tmp_path / "s"
    points = _stored_sweep(out, SPEC_A, [{"status": "error", "message": LOST + "KilledWorker: gone"},
                                         {"status": "error", "message": "KilledWorker: an older driver's row"}])
    assert all(is_lost(r) for r in stored_rows(out).values())
    log = _log()
    with pytest.raises(fm.ParameterError, match="did not answer"):
        run(SPEC_A, out, resume=True, scheduler=NOWHERE, timeout=SHORT, progress=False, log=log)
    assert "0 of 2 points already stored; recomputing 2 (2 lost with their workers)" in log.getvalue()
    # a point's own outcome, stored later, wins over the lost row
    from flexarm_mj.sweep.keys import METRICS
    from flexarm_mj.sweep.table import write_chunk

    write_chunk(out, [{"key": points[0].key, "status": "ok", "message": "", **{m: 0.1 for m in METRICS}}], "zz")
    assert stored_rows(out)[points[0].key]["status"] == "ok"


@pytest.mark.parametrize("what", ["file", "read-only", "empty"])
def test_cause7_sweep_out_checked_before_the_cluster(tmp_path, what):
    from flexarm_mj.sweep import run

    if what == "file":
        out = tmp_path / "f"
        out.write_text("x")
    else:
        out = "/proc/flexarm-mj-sweep" if what == "read-only" else ""       # /proc: not writable, even by root
    with pytest.raises(fm.ParameterError, match="folder"):       # not "the scheduler did not answer"
        run(SPEC_A, out, scheduler=NOWHERE, timeout=SHORT, progress=False, log=False)


def test_cause7_a_fresh_sweep_that_fails_leaves_nothing(tmp_path):
    from flexarm_mj.sweep import run

    out = tmp_path / "new" / "s"
    with pytest.raises(fm.ParameterError):
        run(SPEC_A, out, scheduler=NOWHERE, timeout=SHORT, progress=False, log=False)
    assert not (tmp_path / "new").exists()


# -- causes 8, 9: the spec validator ----------------------------------------------------------------
@pytest.mark.parametrize("body,match", [
    ('case = "case1"\ncontroller = ["pd"]\n[grid]\nL2 = [0.1]\n', "controller must be a name"),
    ('case = "case1"\ncontroller = "pd"\nmodel = ["corrected"]\n[grid]\nL2 = [0.1]\n', "model must be a name"),
    ('case = "case1"\ncontroller = "pd"\n[random]\nn = 2\nL2 = { dist = "uniform", low = -1e308, high = 1e308 }\n',
     "overflows"),
    ('case = "case3"\ncontroller = "voltage"\n[grid]\n"motor.V" = [20.0]\nmotor.V = [30.0]\n', "twice"),
    ('case = "case1"\ncontroller = "pd"\nduration = 1e7\n[grid]\nL2 = [0.1]\n', "GiB"),
    ('case = "case1"\ncontroller = "pd"\n[fixed]\ndt_out = 1e-12\n[grid]\nL2 = [0.1]\n', "GiB"),
    ('case = "case1"\ncontroller = "pd"\n[grid]\nL2 = [' + ", ".join(f"0.{k:04d}1" for k in range(1000))
     + ']\nM2 = [' + ", ".join(f"1.{k:04d}" for k in range(1000)) + ']\n', "at most"),
])
def test_causes_8_9_spec_validator_refuses(tmp_path, body, match):
    from flexarm_mj.sweep import load_spec

    spec = tmp_path / "spec.toml"
    spec.write_text(body)
    t0 = time.monotonic()
    with pytest.raises(fm.ParameterError, match=match):
        load_spec(spec)
    assert time.monotonic() - t0 < 10


# -- causes 3, 16: a worker lost, or a signal, in each phase of a sweep (real LocalCluster) ---------
SPEC_CLI = """case = "case1"
controller = "pd"
duration = 0.5
batch = 2
[fixed]
rtol = 1e-3
atol = 1e-3
dt_out = 0.01
[grid]
L2 = [0.05, 0.1, 0.2, 0.4]
M2 = [0.05, 0.1, 0.2, 0.4, 0.6, 0.8]
"""


def _workers_of(pid: int) -> list[int]:
    """PIDs of the Dask worker processes the driver ``pid`` spawned."""
    out = []
    children = []
    for task in Path(f"/proc/{pid}/task").iterdir():       # spawned by Dask's event-loop thread, not the main one
        try:
            children += (task / "children").read_text().split()
        except OSError:
            pass
    for child in children:
        try:
            if b"spawn_main" in Path(f"/proc/{child}/cmdline").read_bytes():
                out.append(int(child))
        except OSError:
            pass
    return out


def _sweep_proc(tmp_path, *extra):
    spec = tmp_path / "spec.toml"
    spec.write_text(SPEC_CLI)
    out = tmp_path / "s"
    p = popen(["-m", "flexarm_mj.sweep", str(spec), "--workers", "2", "--out", str(out), "--no-figures", *extra],
              tmp_path, start_new_session=True)
    return p, out


def _rows(out: Path) -> dict:
    from flexarm_mj.sweep import read_table

    return read_table(out)


@pytest.mark.slow
@pytest.mark.parametrize("phase", ["cluster start", "warm-up", "compute"])
def test_cause3_a_worker_lost_in_any_phase_is_retried(tmp_path, phase):
    p, out = _sweep_proc(tmp_path, "--quiet")
    t0 = time.monotonic()
    if phase == "cluster start":
        while not _workers_of(p.pid) and time.monotonic() - t0 < 120:
            time.sleep(0.005)
    elif phase == "warm-up":
        wait_line(p.stdout, "dask: ")
    else:
        while not (out / "chunks").is_dir() and time.monotonic() - t0 < 300:
            time.sleep(0.01)
    victims = _workers_of(p.pid)
    assert victims, "no worker to kill"
    os.kill(victims[0], signal.SIGKILL)
    _, err = p.communicate(timeout=600)
    assert p.returncode == 0, err
    assert "Traceback" not in err and "distributed" not in err, err         # cause 16: Dask's logs stay off
    t = _rows(out)
    assert len(t["key"]) == 24 and set(t["status"]) == {"ok"}, t["message"]


@pytest.mark.slow
@pytest.mark.parametrize("phase", ["warm-up", "compute"])
@pytest.mark.parametrize("sig,code", [(signal.SIGINT, 130), (signal.SIGTERM, 143)])
def test_cause16_signal_to_the_process_group_in_a_sweep(tmp_path, phase, sig, code):
    p, out = _sweep_proc(tmp_path, "--quiet")
    t0 = time.monotonic()
    if phase == "warm-up":
        wait_line(p.stdout, "dask: ")
    else:
        while not (out / "chunks").is_dir() and time.monotonic() - t0 < 300:
            time.sleep(0.01)
    os.killpg(p.pid, sig)                  # Ctrl-C reaches the driver and its workers alike
    _, err = p.communicate(timeout=300)
    assert p.returncode == code, err
    assert one_line(err), err
    if phase == "warm-up":
        assert not out.exists()            # a fresh sweep with nothing stored leaves nothing
    else:
        from flexarm_mj.sweep.table import stored_rows

        assert stored_rows(out) and not any(n.startswith(".tmp-") for n in files_in(out))


# -- cause 11: the Python API raises the package's errors, accepts numpy scalars -------------------
def test_cause11_api_bad_arguments_are_parameter_errors(tmp_path):
    import numpy as np

    bad = [
        lambda: fm.simulate(["case1"], duration=0.05),
        lambda: fm.simulate({"case": 1}, duration=0.05),
        lambda: fm.simulate("case1", "pd", engine=["analytic"], duration=0.05),
        lambda: fm.simulate("case1", "pd", model=["corrected"], duration=0.05),
        lambda: fm.simulate("case1", "pd", duration=np.array([0.05])),
        lambda: fm.simulate("case1", "pd", duration=0.05, bogus=1),
        lambda: fm.simulate("case1", "lab", duration=0.05, seed=-1),
        lambda: fm.simulate("case1", "pd", duration=0.05, current_limit="10"),
        lambda: fm.ArmParams(L2=[0.1]),
        lambda: fm.make_controller(["pd"]),
        lambda: fm.variant({"x": 1}),
    ]
    for k, call in enumerate(bad):
        with pytest.raises(fm.ParameterError):
            call()
    r = fm.simulate("case1", "pd", duration=np.int64(1), params=fm.ArmParams().replace(L2=np.float32(0.1)),
                    dt_out=0.01)
    for window in ("x", {}, (1,), (0.0, float("nan"))):
        with pytest.raises(fm.ParameterError, match="window"):
            r.iae(window=window)
        with pytest.raises(fm.ParameterError, match="window"):
            r.max_error(window=window)
    garbage = tmp_path / "g.npz"
    garbage.write_bytes(b"garbage")
    for path in (garbage, tmp_path / "none.npz", tmp_path):
        with pytest.raises(fm.ParameterError, match="result file"):
            fm.SimResult.load(path)
    folder = tmp_path / "runs"
    folder.mkdir()
    with pytest.raises(fm.ParameterError, match="folder"):
        r.save(folder)
    assert sorted(os.listdir(tmp_path)) == ["g.npz", "runs"]            # nothing written beside it
    np.testing.assert_array_equal(fm.SimResult.load(r.save(tmp_path / "ok.npz")).x, r.x)


@pytest.mark.slow
def test_cause7_disk_full_mid_sweep_leaves_nothing(tmp_path, monkeypatch):
    from flexarm_mj.sweep import run, runner

    def full(*a, **k):
        raise OSError(28, "No space left on device")

    monkeypatch.setattr(runner, "write_chunk", full)
    out = tmp_path / "new" / "s"
    with pytest.raises(OSError, match="No space"):
        run(SPEC_A, out, workers=1, progress=False, log=False)
    assert not (tmp_path / "new").exists()


# -- cause 14: an interrupt with the viewer's window open (under Xvfb) -----------------------------
@pytest.mark.slow
@pytest.mark.skipif(not __import__("shutil").which("xvfb-run"), reason="needs xvfb-run (apt: xvfb)")
@pytest.mark.parametrize("controller", ["lab", "pd"])          # live, playback
@pytest.mark.parametrize("sig,code", [(signal.SIGINT, 130), (signal.SIGTERM, 143)])
def test_cause14_signal_with_the_viewer_window_open(tmp_path, controller, sig, code):
    p = subprocess.Popen(["xvfb-run", "-a", "-s", "-screen 0 1024x768x24", sys.executable, "-m", "flexarm_mj.view",
                          "case1", "--controller", controller, "--duration", "3"], stdout=subprocess.PIPE,
                         stderr=subprocess.PIPE, text=True, env=ENV, cwd=tmp_path, start_new_session=True)
    try:
        wait_line(p.stderr, "close the window to quit", timeout=300)
        time.sleep(1.0)                     # frames drawn
        viewer = [int(k) for k in subprocess.run(["pgrep", "-s", str(p.pid), "-f", "flexarm_mj.view"],
                                                 capture_output=True, text=True).stdout.split()
                  if Path(f"/proc/{k}/cmdline").read_bytes().split(b"\0")[0].endswith(b"python3")
                  or b"python" in Path(f"/proc/{k}/cmdline").read_bytes().split(b"\0")[0]]
        assert viewer
        for pid in viewer:
            os.kill(pid, sig)
        _, err = p.communicate(timeout=60)  # no hang on an X error
    finally:
        if p.poll() is None:
            os.killpg(p.pid, signal.SIGKILL)
    assert p.returncode == code, err
    assert one_line(err), err
