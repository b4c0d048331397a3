"""Nothing lost at the last second: every command has one commit point (its outputs staged beside
the target and moved in together), a sweep's committed table survives its own clean-up, lost
points are never a success, a scheduler without workers is refused.

A signal is stood in for by ``KeyboardInterrupt`` raised at the chosen step (in-process, default
suite) or sent to a real process at a marker (``slow``); a full disk by a write raising ENOSPC.
"""

from __future__ import annotations

import errno
import contextlib
import os
import signal
import types
from pathlib import Path

import numpy as np
import pytest

import flexarm_mj as fm
from flexarm_mj.model.fileio import TMP_PREFIX, staged_output
from flexarm_mj.sweep import parse_spec

from test_faults import NOWHERE, SHORT, SPEC_A, _stored_sweep, files_in, one_line


def one_error_line(err: str) -> bool:
    """One error line once the progress lines (``identify: …``, ``analyze: …``) are set aside."""
    return one_line("\n".join(line for line in err.splitlines() if not line.startswith(("identify: ", "analyze: "))))

DATA = Path(__file__).parent / "data"
QUICK_LOG = DATA / "ident_case2_mujoco_1s.csv"
QUICK_ARGS = ["--free", "ks,bs,ka", "--window", "0.2"]


def _snapshot(folder: Path) -> dict:
    return {p.name: p.read_bytes() for p in sorted(folder.iterdir())} if folder.exists() else {}


def _no_temporaries(folder: Path) -> bool:
    return not any(TMP_PREFIX in n for n in files_in(folder))


# -- the mechanism ---------------------------------------------------------------------------------
def test_staged_output_is_all_or_none(tmp_path):
    (tmp_path / "a.txt").write_text("old a")
    (tmp_path / "b.txt").write_text("old b")
    (tmp_path / "mine.txt").write_text("earlier run")
    (tmp_path / "user.txt").write_text("not ours")
    before = _snapshot(tmp_path)
    with pytest.raises(KeyboardInterrupt):
        with staged_output(tmp_path, ("a.txt", "b.txt", "mine.txt")) as st:
            st.path("a.txt").write_text("new a")
            raise KeyboardInterrupt          # a signal between the two files
    assert _snapshot(tmp_path) == before and _no_temporaries(tmp_path)
    with staged_output(tmp_path, ("a.txt", "b.txt", "mine.txt")) as st:
        st.path("a.txt").write_text("new a")
        st.path("b.txt").write_text("new b")
    assert _snapshot(tmp_path) == {"a.txt": b"new a", "b.txt": b"new b", "user.txt": b"not ours"}
    assert sorted(st.replaced) == ["a.txt", "b.txt", "mine.txt"] and st.removed == ["mine.txt"]
    assert [p.name for p in st.files] == ["a.txt", "b.txt"] and _no_temporaries(tmp_path)


def test_a_signal_during_the_commit_takes_effect_after_it(tmp_path, monkeypatch):
    real = os.replace
    sent = []

    def replace(a, b):
        if not sent:
            sent.append(1)
            signal.raise_signal(signal.SIGINT)     # arrives between the first and the second move
        return real(a, b)

    monkeypatch.setattr(os, "replace", replace)
    with pytest.raises(KeyboardInterrupt):
        with staged_output(tmp_path) as st:
            st.path("a.txt").write_text("a")
            st.path("b.txt").write_text("b")
    assert sent and _snapshot(tmp_path) == {"a.txt": b"a", "b.txt": b"b"}     # the complete set


def test_a_full_disk_in_a_stage_names_the_folder(tmp_path):
    with pytest.raises(OSError, match=f"No space left.*{tmp_path.name}.*none of them was kept"):
        with staged_output(tmp_path):
            raise OSError(errno.ENOSPC, "No space left on device")
    assert _snapshot(tmp_path) == {}


# -- identify: a signal or a full disk between its files (causes 2 and 6) -------------------------
@pytest.fixture(scope="module")
def known(tmp_path_factory):
    path = tmp_path_factory.mktemp("known") / "known.toml"
    path.write_text('variant = "L2_0.05_M2_1"\n')          # the quick log's nominal arm
    return str(path)


def _identify(out, capsys, known):
    from flexarm_mj.cli.identify import main

    code = main([str(QUICK_LOG), *QUICK_ARGS, "--params", known, "--out", str(out)])
    return code, capsys.readouterr()


@pytest.fixture(scope="module")
def earlier_identification(tmp_path_factory, known):
    """A folder holding a complete identification, on other windows than :data:`QUICK_ARGS` (its bytes)."""
    from flexarm_mj.cli.identify import OUTPUTS, main

    out = tmp_path_factory.mktemp("id") / "earlier"
    assert main([str(QUICK_LOG), "--free", "ks,bs,ka", "--window", "0.15", "--params", known, "--out", str(out),
                 "--quiet"]) == 0
    assert sorted(p.name for p in out.iterdir()) == sorted(OUTPUTS)
    return _snapshot(out)


def _refill(out: Path, snapshot: dict) -> None:
    out.mkdir(parents=True, exist_ok=True)
    for name, data in snapshot.items():
        (out / name).write_bytes(data)


@pytest.mark.parametrize("fault", ["sigint", "enospc"])
def test_identify_signal_or_full_disk_between_files_keeps_the_earlier_set(tmp_path, monkeypatch, capsys, known,
                                                                          earlier_identification, fault):
    from flexarm_mj.ident.result import IdentResult

    out = tmp_path / "id"
    _refill(out, earlier_identification)

    def figure(self, path):           # identified.toml and report.md are written by then
        if fault == "sigint":
            raise KeyboardInterrupt
        raise OSError(errno.ENOSPC, "No space left on device")

    monkeypatch.setattr(IdentResult, "figure", figure)
    code, cap = _identify(out, capsys, known)
    assert code == (130 if fault == "sigint" else 2), cap.err
    assert one_error_line(cap.err)
    if fault == "enospc":
        assert str(out) in cap.err and "No space left" in cap.err      # the folder named, not a temporary
    assert _snapshot(out) == earlier_identification and _no_temporaries(out)
    if fault == "sigint":
        fresh = tmp_path / "new" / "id"
        code, cap = _identify(fresh, capsys, known)
        assert code == 130 and not (tmp_path / "new").exists()      # a fresh folder: nothing at all


def test_identify_rerun_replaces_the_whole_set_and_says_so(tmp_path, capsys, known, earlier_identification):
    import json

    out = tmp_path / "id"
    _refill(out, earlier_identification)
    (out / "notes.txt").write_text("the user's")
    code, cap = _identify(out, capsys, known)
    assert code == 0, cap.err
    assert cap.out.count("(replaced the earlier one)") == 4
    res = json.loads((out / "identification.json").read_text())
    for name in earlier_identification:                              # every file is this run's
        assert (out / name).read_bytes() != earlier_identification[name], name
    assert fm.load_params(out / "identified.toml").ka == pytest.approx(res["values"]["ka"], rel=1e-6)
    assert (out / "notes.txt").read_text() == "the user's" and _no_temporaries(out)


# -- analyze: a signal or a full disk between its files (causes 3 and 6) ---------------------------
def _blank(fig):
    """A 1 × 1 inch empty figure in place of ``fig`` (closed): drawing analyze's Bode and pole
    figures is most of its time; what they show is test_cli's, the files' commit is these tests'."""
    import matplotlib.pyplot as plt

    plt.close(fig)
    return plt.figure(figsize=(1, 1))


@pytest.mark.parametrize("fault", ["sigint", "enospc"])
def test_analyze_signal_or_full_disk_between_files_writes_nothing(tmp_path, monkeypatch, capsys, fault):
    from flexarm_mj.cli import analyze
    from flexarm_mj.model import fileio

    out = tmp_path / "a"
    out.mkdir()
    earlier = {"analysis.md": b"earlier", "bode.png": b"earlier png"}
    _refill(out, earlier)
    real = fileio.save_figure

    def save_figure(fig, path, *a, **k):
        if Path(path).name == "poles.png":      # analysis.md and bode.png are written by then
            if fault == "sigint":
                raise KeyboardInterrupt
            raise OSError(errno.ENOSPC, "No space left on device")
        return real(_blank(fig), path, *a, **k)      # the real atomic write into the stage

    monkeypatch.setattr(fileio, "save_figure", save_figure)
    code = analyze.main(["case1", "--controller", "pd", "--no-robustness", "--out", str(out)])
    err = capsys.readouterr().err
    assert code == (130 if fault == "sigint" else 2) and one_error_line(err), err
    assert _snapshot(out) == earlier and _no_temporaries(out)


def test_analyze_rerun_removes_what_it_no_longer_writes(tmp_path, monkeypatch, capsys):
    from flexarm_mj.cli import analyze
    from flexarm_mj.model import fileio

    real = fileio.save_figure
    monkeypatch.setattr(fileio, "save_figure", lambda fig, path, *a, **k: real(_blank(fig), path, *a, **k))
    out = tmp_path / "a"
    _refill(out, {"robustness.png": b"from an earlier analysis with robustness", "analysis.md": b"old"})
    assert analyze.main(["case1", "--controller", "pd", "--no-robustness", "--out", str(out)]) == 0
    text = capsys.readouterr().out
    assert sorted(p.name for p in out.iterdir()) == ["analysis.md", "bode.png", "poles.png"]
    assert "analysis.md  (replaced the earlier one)" in text and "robustness.png" in text


# -- run: a re-run of a command removes its earlier files it no longer writes ----------------------
def test_run_rerun_without_rerun_removes_the_earlier_recording(tmp_path, capsys):
    from flexarm_mj.cli import run

    args = ["case1", "--controller", "pd", "--engine", "analytic", "--duration", "0.05", "--quiet", "--out",
            str(tmp_path)]
    assert run.main(args + ["--rerun"]) == 0
    rrd = [p.name for p in tmp_path.glob("*.rrd")]
    assert len(rrd) == 1
    (tmp_path / "other_command.npz").write_bytes(b"x")
    assert run.main(args) == 0
    assert not list(tmp_path.glob("*.rrd")) and (tmp_path / "other_command.npz").exists()
    assert _no_temporaries(tmp_path)


# -- the sweep's final step (cause 1) --------------------------------------------------------------
def _fake_run(stored_rows, fail_at=None):
    """A ``runner._run`` whose compute stores ``stored_rows`` as chunks, then the real final step."""
    from flexarm_mj.sweep import runner
    from flexarm_mj.sweep.keys import METRICS
    from flexarm_mj.sweep.table import write_chunk

    def _run(spec, out, points, todo, reused, workers, scheduler, timeout, progress, say, t0, finish=None):
        for p, r in zip(points, stored_rows):
            write_chunk(out, [{"key": p.key, **{m: 0.5 for m in METRICS}, **r}], p.key)
        if fail_at == "before commit":
            raise KeyboardInterrupt
        n_rows, counts, lost = runner._finish(out, spec, points, say, finish)
        if fail_at == "after commit":
            raise KeyboardInterrupt          # the report, the cluster's close: the last second
        return n_rows, counts, lost

    return _run


@pytest.mark.parametrize("when", ["before commit", "after commit"])
def test_cause1_a_signal_in_the_last_second_of_a_fresh_sweep(tmp_path, monkeypatch, when):
    from flexarm_mj.sweep import runner
    from flexarm_mj.sweep.runner import SPEC_FILE
    from flexarm_mj.sweep.table import CHUNKS, RESULTS, read_table

    monkeypatch.setattr(runner, "_run", _fake_run([{"status": "ok", "message": ""}] * 2, when))
    out = tmp_path / "s"
    with pytest.raises(KeyboardInterrupt):
        runner.run(SPEC_A, out, workers=1, progress=False, log=False)
    assert _no_temporaries(out)
    if when == "after commit":     # the table is complete and kept; the chunks it consumed are gone
        assert sorted(p.name for p in out.iterdir()) == [RESULTS, SPEC_FILE]
        assert list(read_table(out)["status"]) == ["ok", "ok"]
    else:                          # the chunks are kept for --resume; no table
        assert (out / CHUNKS).is_dir() and not (out / RESULTS).exists() and (out / SPEC_FILE).exists()


def test_cause1_an_interrupted_final_step_keeps_the_earlier_table(tmp_path, monkeypatch):
    from flexarm_mj.sweep import runner
    from flexarm_mj.sweep.table import RESULTS

    out = tmp_path / "s"
    points = _stored_sweep(out, SPEC_A)
    spec = parse_spec(SPEC_A)
    runner._finish(out, spec, points, lambda m: None)
    before = (out / RESULTS).read_bytes()

    def finish(folder):
        (Path(folder) / "figure.png").write_bytes(b"half")
        raise KeyboardInterrupt

    with pytest.raises(KeyboardInterrupt):
        runner._finish(out, spec, points, lambda m: None, finish)
    assert (out / RESULTS).read_bytes() == before and not (out / "figure.png").exists() and _no_temporaries(out)


# -- lost points and a scheduler without workers (causes 4 and 7), on a stand-in client -------------
class _Client:
    """The parts of ``distributed.Client`` the driver uses, with ``n`` workers that answer at once."""

    def __init__(self, n):
        self.n = n
        self.scheduler = types.SimpleNamespace(address="tcp://127.0.0.1:0")
        self.dashboard_link = ""

    def scheduler_info(self, n_workers=-1):
        return {"workers": {f"w{k}": {} for k in range(self.n)}}

    def wait_for_workers(self, n, timeout=None):
        if self.n < n:
            raise TimeoutError("no worker")

    def run(self, fn, *a, **k):
        return {f"w{k}": {"version": fm.__version__, "point_s": 0.01} for k in range(self.n)}

    def close(self):
        pass


def _stand_in(monkeypatch, n_workers, rows):
    from flexarm_mj.sweep import runner
    from flexarm_mj.sweep.keys import METRICS
    from flexarm_mj.sweep.table import write_chunk

    def compute(client, out, todo, sizes, npz_dir, progress, timing, timeout=None):
        for p, r in zip(todo, rows):
            write_chunk(out, [{"key": p.key, **{m: 0.5 for m in METRICS}, **r}], p.key)
        return sum(r["status"] != "ok" for r in rows)

    monkeypatch.setattr(runner, "_start", lambda *a: (_Client(n_workers), None))
    monkeypatch.setattr(runner, "_compute", compute)


def test_cause4_lost_points_are_exit_3_with_no_report(tmp_path, monkeypatch, capsys):
    from flexarm_mj.sweep import __main__ as cli
    from flexarm_mj.sweep.table import LOST, RESULTS

    _stand_in(monkeypatch, 1, [{"status": "ok", "message": ""}] * 3
              + [{"status": "error", "message": LOST + "scheduler-connection-lost"}])
    spec = tmp_path / "spec.toml"
    spec.write_text('case = "case1"\ncontroller = "pd"\nduration = 0.5\n[grid]\nL2 = [0.05, 0.1]\nM2 = [1, 2]\n')
    out = tmp_path / "s"
    code = cli.main([str(spec), "--out", str(out), "--quiet", "--workers", "1"])    # the Dask path
    err = capsys.readouterr().err
    assert code == fm.errors.EXIT_CODES["incomplete"] == 3, err
    assert one_line(err) and "1 of 4 point(s) were not computed" in err and "--resume" in err
    assert sorted(p.name for p in out.iterdir()) == [RESULTS, "spec.json"]      # no figure, no report
    # resumed with every point computed: exit 0, the figures committed with the table
    _stand_in(monkeypatch, 1, [{"status": "ok", "message": ""}])
    assert cli.main([str(spec), "--out", str(out), "--quiet", "--resume", "--workers", "1"]) == 0, capsys.readouterr().err
    assert any(p.name.endswith(".png") for p in out.iterdir())


def test_cause4_the_robustness_report_is_never_computed_from_lost_rows(tmp_path, monkeypatch):
    from flexarm_mj.sweep import runner
    from flexarm_mj.sweep.robustness import REPORT_JSON, REPORT_MD
    from flexarm_mj.sweep.table import LOST

    calls = []
    monkeypatch.setattr("flexarm_mj.sweep.robustness.write_report", lambda *a: calls.append(a) or [])
    out = tmp_path / "s"
    points = _stored_sweep(out, SPEC_A, [{"status": "ok", "message": ""}, {"status": "error", "message": LOST + "x"}])
    spec = parse_spec(SPEC_A)
    monkeypatch.setattr(type(spec), "monte_carlo", property(lambda self: True))     # a report is due
    n, counts, lost = runner._finish(out, spec, points, lambda m: None)
    assert lost == 1 and calls == [] and not (out / REPORT_JSON).exists() and not (out / REPORT_MD).exists()


def test_cause7_a_scheduler_without_workers_is_exit_2_not_a_wait(tmp_path, monkeypatch):
    from flexarm_mj.sweep import runner

    _stand_in(monkeypatch, 0, [])
    out = tmp_path / "s"
    with pytest.raises(fm.ParameterError, match=f"has no worker .*within {SHORT:g} s.*dask worker"):
        runner.run(SPEC_A, out, scheduler="tcp://127.0.0.1:0", timeout=SHORT, progress=False, log=False)
    assert not out.exists()


def test_a_worker_that_never_answers_is_exit_2_not_a_wait(tmp_path, monkeypatch):
    import threading
    import time

    from flexarm_mj.sweep import runner

    _stand_in(monkeypatch, 1, [])
    never = threading.Event()
    monkeypatch.setattr(_Client, "run", lambda self, fn, *a, **k: never.wait(60))
    out = tmp_path / "s"
    t0 = time.monotonic()
    with pytest.raises(fm.ParameterError, match=f"did not all answer within {SHORT:g} s.*1 registered"):
        runner.run(SPEC_A, out, scheduler="tcp://127.0.0.1:0", timeout=SHORT, progress=False, log=False)
    never.set()
    assert time.monotonic() - t0 < 30 and not out.exists()


# -- a real `dask scheduler` + `dask worker` pair on 127.0.0.1 (causes 4 and 7) ---------------------
def _dask(kind: str, *args, tmp_path):
    import subprocess
    import sys

    from test_faults import ENV

    env = dict(ENV, DASK_LOGGING__DISTRIBUTED="critical", OMP_NUM_THREADS="1", OPENBLAS_NUM_THREADS="1")
    return subprocess.Popen([sys.executable, "-m", f"distributed.cli.dask_{kind}", *args], cwd=tmp_path, env=env,
                            stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL, start_new_session=True)


def _scheduler(tmp_path, name):
    import json
    import time

    sf = tmp_path / f"{name}.json"
    proc = _dask("scheduler", "--host", "127.0.0.1", "--port", "0", "--no-dashboard", "--scheduler-file", str(sf),
                 tmp_path=tmp_path)
    t0 = time.monotonic()
    while time.monotonic() - t0 < 120:
        try:
            return proc, json.loads(sf.read_text())["address"]
        except (OSError, ValueError, KeyError):
            time.sleep(0.1)
    proc.kill()
    raise AssertionError("the dask scheduler did not start")


def _stop(*procs):
    for p in procs:
        if p.poll() is None:
            p.kill()
        p.wait(timeout=60)


def _sweep(tmp_path, spec, out, address, *extra):
    from test_faults import popen

    return popen(["-m", "flexarm_mj.sweep", str(spec), "--scheduler", address, "--out", str(out), "--no-figures",
                  "--quiet", *extra], tmp_path, start_new_session=True)


@pytest.mark.slow
def test_cause4_7_a_real_scheduler_without_workers_then_killed_then_resumed(tmp_path):
    import time

    from test_faults import SPEC_CLI

    from flexarm_mj.sweep import read_table
    from flexarm_mj.sweep.table import CHUNKS

    spec = tmp_path / "spec.toml"
    spec.write_text(SPEC_CLI)
    sched, address = _scheduler(tmp_path, "s1")
    workers = []
    try:
        # no worker: one line, exit 2, after --timeout, nothing written
        p = _sweep(tmp_path, spec, tmp_path / "none", address, "--timeout", "3")
        _, err = p.communicate(timeout=120)
        assert p.returncode == 2 and one_line(err) and "has no worker" in err, err
        assert not (tmp_path / "none").exists()
        # a worker, then the scheduler SIGKILLed once the first chunk is stored: exit 3, the table
        # written, its missing points counted, no success
        workers.append(_dask("worker", address, "--nworkers", "1", "--nthreads", "1", "--no-dashboard",
                             tmp_path=tmp_path))
        out = tmp_path / "s"
        p = _sweep(tmp_path, spec, out, address)
        t0 = time.monotonic()
        while not (out / CHUNKS).is_dir() and p.poll() is None and time.monotonic() - t0 < 300:
            time.sleep(0.01)
        assert p.poll() is None, "the sweep ended before the scheduler could be killed"
        os.kill(sched.pid, signal.SIGKILL)
        _, err = p.communicate(timeout=300)
        assert p.returncode == 3 and one_line(err) and "--resume" in err, err
        t = read_table(out)
        lost = sum(str(m).startswith("lost worker") for m in t["message"])
        assert 0 < lost < 24 and f"{lost} of 24 point(s)" in err, (lost, err)
    finally:
        _stop(sched, *workers)
    # a fresh scheduler and worker: the resume completes it, bit-identical to an uninterrupted run
    sched, address = _scheduler(tmp_path, "s2")
    workers = [_dask("worker", address, "--nworkers", "1", "--nthreads", "1", "--no-dashboard", tmp_path=tmp_path)]
    try:
        p = _sweep(tmp_path, spec, out, address, "--resume", "--timeout", "60")
        _, err = p.communicate(timeout=600)
        assert p.returncode == 0, err
        ref = tmp_path / "ref"
        p = _sweep(tmp_path, spec, ref, address, "--timeout", "60")
        _, err = p.communicate(timeout=600)
        assert p.returncode == 0, err
    finally:
        _stop(sched, *workers)
    a, b = read_table(out), read_table(ref)
    assert sorted(a) == sorted(b)
    order_a, order_b = a["key"].argsort(), b["key"].argsort()
    for col in a:
        if col in ("wall_s",):          # a timing, not a result
            continue
        x, y = a[col][order_a], b[col][order_b]
        assert (x.tobytes() == y.tobytes()) if x.dtype != object else list(x) == list(y), col


# -- checks before physics, exact types, numpy scalars (causes 9-12) --------------------------------
def test_cause9_record_into_an_unwritable_folder_refused_before_the_physics(tmp_path, monkeypatch, capsys):
    from flexarm_mj.cli.identify import main
    from flexarm_mj.ident import excitation

    monkeypatch.setattr(excitation, "run_experiment", lambda *a, **k: pytest.fail("the physics ran"))
    for out in ("/proc/log.csv", "/proc/sub/log.csv", str(tmp_path / "f" / "log.csv")):
        (tmp_path / "f").write_text("a file")
        assert main(["--record", "case1", "--out", out]) == 2, out
        err = capsys.readouterr().err
        assert one_line(err) and f"--out {out!r}" in err and TMP_PREFIX not in err, err


def test_cause6_record_on_a_full_disk_names_the_file_and_leaves_no_folder(tmp_path, monkeypatch, capsys):
    from flexarm_mj.cli.identify import main
    from flexarm_mj.ident import excitation

    # the record's run on the static lab design (~0.3 s) rather than the integral one (~5 s): the
    # fault is in the log's write, after the physics, whichever design ran
    experiment = excitation.run_experiment
    monkeypatch.setattr(excitation, "run_experiment", lambda *a, **k: experiment(*a, structure="static", **k))
    real = Path.write_text

    def full(self, *a, **k):
        if self.name.startswith(TMP_PREFIX):
            raise OSError(errno.ENOSPC, "No space left on device")
        return real(self, *a, **k)

    monkeypatch.setattr(Path, "write_text", full)
    out = tmp_path / "new" / "deeper" / "log.csv"
    assert main(["--record", "case2", "--duration", "0.1", "--out", str(out)]) == 2
    err = capsys.readouterr().err
    assert one_error_line(err) and "No space left" in err and str(out) in err and TMP_PREFIX not in err, err
    assert not (tmp_path / "new").exists()


@pytest.mark.parametrize("call,match", [
    (lambda: fm.read_log(None), "path must be"),
    (lambda: fm.read_log(123), "path must be"),
    (lambda: fm.identify(123), "log must be"),
    (lambda: fm.identify(QUICK_LOG, free=5), "free must be"),
    (lambda: fm.identify(QUICK_LOG, free=None), "free must be"),
    (lambda: fm.identify(QUICK_LOG, max_iter="x"), "max_iter"),
    (lambda: fm.identify(QUICK_LOG, max_iter=-1), "max_iter"),
    (lambda: fm.identify(QUICK_LOG, tol=float("nan")), "tol"),
    (lambda: fm.identify(QUICK_LOG, window=np.bool_(True)), "window"),
    (lambda: fm.write_log("abc", "x.csv"), "result must be"),
    (lambda: fm.analyze("case1", "pd", at=True), "at must be"),
    (lambda: fm.analyze("case1", "pd", at="1"), "at must be"),
])
def test_cause10_11_api_types_are_package_errors(call, match):
    with pytest.raises(fm.ParameterError, match=match):
        call()


def test_cause13_a_fifo_is_not_an_empty_log(tmp_path):
    fifo = tmp_path / "log.csv"
    os.mkfifo(fifo)
    with pytest.raises(fm.ParameterError, match="not a regular file"):
        fm.read_log(fifo)


def test_cause12_numpy_scalars_are_accepted():
    from flexarm_mj.ident.fit import check_setup

    log = fm.read_log(QUICK_LOG)
    _, _, _, m = check_setup(log, "ks,bs,ka", fm.variant("L2_0.05_M2_1"), window=np.float32(0.2),
                             substeps=np.int64(2))
    assert m == 200
    # the static lab design (~0.3 s) rather than the integral one (~5 s per delay setting): ``delay``
    # is read the same way for both, and the static default (False) is the opposite of np.bool_(True)
    with_np = fm.analyze("case1", "lab", structure="static", delay=np.bool_(True))
    assert np.array_equal(with_np.poles, fm.analyze("case1", "lab", structure="static", delay=True).poles)
    assert not np.array_equal(with_np.poles, fm.analyze("case1", "lab", structure="static", delay=False).poles)


# -- identify's C compile: interrupts and temporaries (causes 5 and 8) ------------------------------
def _descendants(pid: int) -> list[int]:
    out, todo = [], [pid]
    while todo:
        p = todo.pop()
        for task in Path(f"/proc/{p}/task").glob("*"):
            try:
                kids = [int(k) for k in (task / "children").read_text().split()]
            except OSError:
                continue
            out += kids
            todo += kids
    return out


def _private_tmp(tmp_path):
    """An environment whose temporary folder is the test's own (other processes' compiles stay out)."""
    from test_faults import ENV

    tmp = tmp_path / "tmp"
    tmp.mkdir()
    return tmp, dict(ENV, TMPDIR=str(tmp))


def _jit_files(tmp: Path) -> list[Path]:
    return sorted(tmp.glob("flexarm_ident_jit_*/**/*"))


@pytest.fixture(scope="module")
def long_log(tmp_path_factory):
    """A lab log over :data:`~flexarm_mj.ident.model.COMPILE_ABOVE` samples (its replay is compiled)."""
    from flexarm_mj.ident.model import COMPILE_ABOVE

    path = tmp_path_factory.mktemp("long") / "long.csv"
    log = fm.write_log(fm.simulate("case2", "lab", engine="analytic", duration=6.0, noise=1.0, seed=1), path)
    assert fm.read_log(log).t.size > COMPILE_ABOVE
    return path


@pytest.mark.slow
@pytest.mark.parametrize("to_group", [False, True])
@pytest.mark.parametrize("sig,code", [(signal.SIGINT, 130), (signal.SIGTERM, 143)])
def test_cause5_8_a_signal_during_the_compile_is_its_exit_code_and_leaves_nothing(tmp_path, long_log, to_group,
                                                                                 sig, code):
    import time

    from test_faults import popen

    out = tmp_path / "id"
    tmp, env = _private_tmp(tmp_path)
    p = popen(["-m", "flexarm_mj", "identify", str(long_log), "--free", "ks,bs,ka", "--out", str(out), "--quiet"],
              tmp_path, start_new_session=True, env=env)      # --quiet: the interrupt's line is the only one
    t0, compiler = time.monotonic(), None
    while p.poll() is None and time.monotonic() - t0 < 300 and compiler is None:
        for k in _descendants(p.pid):
            try:
                if Path(f"/proc/{k}/comm").read_text().strip() in ("cc", "cc1", "gcc", "as", "ld", "collect2"):
                    compiler = k
            except OSError:
                pass
        time.sleep(0.005)
    assert compiler is not None, "no compiler was seen"
    (os.killpg if to_group else os.kill)(p.pid, sig)
    _, err = p.communicate(timeout=120)
    assert p.returncode == code, err
    assert one_line(err) and not out.exists() and not _jit_files(tmp), err


@pytest.mark.slow
def test_cause8_a_compiled_identification_leaves_no_temporary(tmp_path, long_log):
    from test_faults import popen

    tmp, env = _private_tmp(tmp_path)
    p = popen(["-m", "flexarm_mj", "identify", str(long_log), "--free", "ks,bs,ka", "--out", str(tmp_path / "id"),
               "--quiet"], tmp_path, env=env)
    _, err = p.communicate(timeout=600)
    assert p.returncode == 0, err
    assert (tmp / f"flexarm_ident_jit_{os.getuid()}").is_dir() and not _jit_files(tmp)     # it compiled, then cleaned
    assert sorted(q.name for q in (tmp_path / "id").iterdir()) == ["fit.png", "identification.json",
                                                                  "identified.toml", "report.md"]


@pytest.mark.slow
@pytest.mark.parametrize("sig,code", [(signal.SIGINT, 130), (signal.SIGTERM, 143)])
def test_cause1_a_real_sweep_signalled_as_its_table_appears_keeps_it(tmp_path, sig, code):
    """The signal sent the moment ``results.parquet`` exists (the report, the figures, the exit).

    A regression guard on a real process: the race is not reproduced reliably enough for it to
    fail on the earlier clean-up (``test_cause1_a_signal_in_the_last_second_of_a_fresh_sweep`` does).
    """
    import time

    from test_faults import _rows, _sweep_proc

    p, out = _sweep_proc(tmp_path, "--quiet")
    t0 = time.monotonic()
    while not (out / "results.parquet").exists() and p.poll() is None and time.monotonic() - t0 < 600:
        time.sleep(0.001)
    try:
        os.killpg(p.pid, sig)
    except ProcessLookupError:          # it had ended already: what it left is checked all the same
        pass
    _, err = p.communicate(timeout=300)
    assert p.returncode in (0, code), err
    t = _rows(out)
    assert len(t["key"]) == 24 and set(t["status"]) == {"ok"}
    assert (out / "spec.json").exists() and _no_temporaries(out)


@pytest.mark.parametrize("change,match", [
    (lambda c: {**c, "t": np.asarray(0.0)}, "'t' has shape"),
    (lambda c: {**c, "i1_cmd": c["i1_cmd"] + 0.5j}, "'i1_cmd' holds complex"),
    (lambda c: {**c, "th1_counts": c["th1_counts"] > 0}, "'th1_counts' holds bool"),
])
def test_cause10_11_npz_columns_of_another_shape_or_kind_are_refused_naming_the_file(tmp_path, change, match):
    import json

    good = fm.read_log(QUICK_LOG)
    path = tmp_path / "bad.npz"
    np.savez(path, header=np.array(json.dumps(good.header())), **change(good.columns()))
    with pytest.raises(fm.ParameterError, match=f"{path.name}.*{match}"):
        fm.read_log(path)


def test_cause13_too_few_windows_names_the_log(tmp_path, capsys):
    from flexarm_mj.cli.identify import main

    assert main([str(QUICK_LOG), "--window", "0.5", "--out", str(tmp_path / "id")]) == 2
    err = capsys.readouterr().err
    assert one_line(err) and "whole windows" in err and str(QUICK_LOG) in err, err
    assert not (tmp_path / "id").exists()


@pytest.mark.slow
def test_a_registered_worker_that_never_answers_is_exit_2_within_the_timeout(tmp_path):
    """A real worker suspended (SIGSTOP) after it registered: one line, exit 2, within --timeout
    and a margin, nothing written; never a silent wait."""
    import time

    from test_faults import SPEC_CLI

    spec = tmp_path / "spec.toml"
    spec.write_text(SPEC_CLI)
    sched, address = _scheduler(tmp_path, "s1")
    worker = _dask("worker", address, "--nworkers", "1", "--nthreads", "1", "--no-dashboard", "--no-nanny",
                   tmp_path=tmp_path)
    try:
        from distributed import Client

        with Client(address, timeout=60) as c:           # registered, then suspended
            c.wait_for_workers(1, timeout=120)
        os.kill(worker.pid, signal.SIGSTOP)
        out = tmp_path / "s"
        t0 = time.monotonic()
        p = _sweep(tmp_path, spec, out, address, "--timeout", "5")
        try:
            _, err = p.communicate(timeout=90)
        except Exception:
            p.kill()
            raise AssertionError("the sweep waited on a worker that does not answer")
        wall = time.monotonic() - t0
        assert p.returncode == 2 and one_line(err) and "did not all answer within 5 s" in err, err
        assert wall < 5 + 60, wall            # the timeout, plus start-up and imports
        assert not out.exists()
    finally:
        with contextlib.suppress(OSError):
            os.kill(worker.pid, signal.SIGCONT)
        _stop(sched, worker)


@pytest.mark.slow
def test_a_scheduler_killed_while_tasks_run_ends_the_sweep_within_the_timeout(tmp_path):
    """The scheduler SIGKILLed once the first chunk is stored: exit 3 with the lost points counted,
    within --timeout and a margin of the kill, never a wait on a scheduler that is gone."""
    import time

    from test_faults import SPEC_CLI

    from flexarm_mj.sweep.table import CHUNKS

    spec = tmp_path / "spec.toml"
    spec.write_text(SPEC_CLI)
    sched, address = _scheduler(tmp_path, "s1")
    worker = _dask("worker", address, "--nworkers", "1", "--nthreads", "1", "--no-dashboard", tmp_path=tmp_path)
    out = tmp_path / "s"
    try:
        p = _sweep(tmp_path, spec, out, address, "--timeout", "10")
        t0 = time.monotonic()
        while not (out / CHUNKS).is_dir() and p.poll() is None and time.monotonic() - t0 < 300:
            time.sleep(0.01)
        assert p.poll() is None, "the sweep ended before the scheduler could be killed"
        os.kill(sched.pid, signal.SIGKILL)
        killed = time.monotonic()
        try:
            _, err = p.communicate(timeout=150)
        except Exception:
            p.kill()
            raise AssertionError("no exit 150 s after the scheduler was killed")
        assert p.returncode == 3 and one_line(err) and "--resume" in err, err
        assert time.monotonic() - killed < 10 + 90
    finally:
        _stop(sched, worker)


# -- a full disk inside a stage; a C compiler missing, failing or killed ----------------------------
def test_a_full_disk_inside_a_stage_names_the_output_not_its_temporary(tmp_path):
    from flexarm_mj.model.fileio import atomic_path

    with pytest.raises(OSError) as e:
        with staged_output(tmp_path) as st:
            with atomic_path(st.path("fit.png")) as tmp:      # what a full disk raises: the temporary's name
                raise OSError(errno.ENOSPC, "No space left on device", str(tmp))
    msg = str(e.value)
    assert "No space left" in msg and "fit.png" in msg and str(tmp_path) in msg and TMP_PREFIX not in msg, msg
    assert _snapshot(tmp_path) == {}


def _fake_cc(tmp_path, monkeypatch, body):
    d = tmp_path / "bin"
    d.mkdir()
    if body:
        (d / "cc").write_text("#!/bin/sh\n" + body)
        (d / "cc").chmod(0o755)
    monkeypatch.setenv("PATH", str(d))


@pytest.mark.skipif(not os.path.exists("/bin/sh"), reason="no /bin/sh for the stand-in compiler")
def test_a_compiler_killed_by_sigint_is_the_interrupt_and_a_failing_one_is_named(tmp_path, monkeypatch):
    from flexarm_mj.errors import ParameterError
    from flexarm_mj.export.cc import compile_shared

    src = tmp_path / "x.c"
    src.write_text("int x;\n")
    _fake_cc(tmp_path, monkeypatch, "kill -INT $$\nsleep 5\n")
    with pytest.raises(KeyboardInterrupt):
        compile_shared([src], tmp_path / "x.so")
    (tmp_path / "bin" / "cc").write_text('#!/bin/sh\necho "x.c:1:1: error: refused" >&2\nexit 1\n')
    with pytest.raises(ParameterError, match="the C compiler refused x.c: x.c:1:1: error: refused"):
        compile_shared([src], tmp_path / "x.so")


@pytest.mark.parametrize("cmd", ["export", "run"])
def test_without_a_compiler_the_c_paths_are_refused_before_the_design(tmp_path, monkeypatch, capsys, cmd):
    from flexarm_mj.cli import export, run
    from flexarm_mj.control import lab

    def no_design(*a, **k):
        raise AssertionError("the lab design ran")

    monkeypatch.setattr(lab, "planned_design", no_design)
    _fake_cc(tmp_path, monkeypatch, None)
    out = tmp_path / "out"
    if cmd == "export":
        code = export.main(["case1", "--controller", "lab", "--check", "--out", str(out)])
    else:
        code = run.main(["case1", "--controller", "lab", "--engine", "analytic", "--loop", "c", "--out", str(out)])
    err = capsys.readouterr().err
    assert code == 2 and one_line(err) and "C compiler" in err, err
    assert not out.exists()


def test_a_scheduler_left_without_workers_ends_the_wait_within_the_timeout(monkeypatch):
    """Every worker gone, the scheduler alive: after --timeout with no worker the unfinished tasks
    are lost (exit 3, --resume), not waited for; while a worker is there, nothing is given up."""
    import threading
    import time

    from flexarm_mj.sweep import runner

    class Finished:                 # as_completed with nothing finishing
        thread_condition = threading.Condition()
        empty = False

        def is_empty(self):
            return self.empty

        def has_ready(self):
            return False

        def next_batch(self, block=False):
            return []

        def clear(self):
            self.empty = True

    workers = {"w0": {}}
    client = types.SimpleNamespace(status="running", scheduler_info=lambda n_workers=-1: {"workers": dict(workers)})
    monkeypatch.setattr(runner, "WORKER_CHECK_S", 0.02)
    got, t0 = [], time.monotonic()
    th = threading.Thread(target=lambda: got.extend(runner._groups(Finished(), client, {"f1": 0, "f2": 0}, 0.1)),
                          daemon=True)
    th.start()
    time.sleep(0.25)
    assert th.is_alive()            # a worker is there: still waiting
    workers.clear()                 # the last worker dies
    th.join(3.0)
    assert not th.is_alive(), "still waiting 3 s after the last worker died (--timeout 0.1 s)"
    assert time.monotonic() - t0 >= 0.35 and len(got) == 1
    assert [f for f, _ in got[0]] == ["f1", "f2"] and all("no-worker" in str(e) for _, e in got[0])
