"""The exported C: the SX printer agrees with CasADi's evaluation bit for bit (random functions)."""

import ctypes

import numpy as np
import pytest

from flexarm_mj.errors import ParameterError
from flexarm_mj.export.cc import compile_shared, find_cc
from flexarm_mj.export.cprint import print_function

NEED_CC = pytest.mark.skipif(find_cc() is None, reason="no C compiler (cc, gcc, clang) on PATH: the C cannot be checked")

_UN = ("sin", "cos", "tanh", "exp", "sqrt", "floor", "fabs", "atan", "neg", "sq")
_BI = ("add", "sub", "mul", "div", "fmin", "fmax", "pow", "lt", "le", "if_else", "atan2", "eq")


def _random_function(ca, rng, n_in=3, n_ops=60):
    a, b = ca.SX.sym("a", n_in), ca.SX.sym("b", 2)
    pool = [a[i] for i in range(n_in)] + [b[0], b[1], ca.SX(float(rng.normal()))]
    for _ in range(n_ops):
        if rng.random() < 0.4:
            x = pool[rng.integers(len(pool))]
            u = _UN[rng.integers(len(_UN))]
            e = {"sqrt": lambda x: ca.sqrt(ca.fabs(x)), "exp": lambda x: ca.exp(ca.tanh(x)), "neg": lambda x: -x,
                 "sq": lambda x: x * x}.get(u, getattr(ca, u, None))(x)
        else:
            x, y = pool[rng.integers(len(pool))], pool[rng.integers(len(pool))]
            o = _BI[rng.integers(len(_BI))]
            e = {"add": x + y, "sub": x - y, "mul": x * y, "div": x / (1.5 + y * y), "fmin": ca.fmin(x, y),
                 "fmax": ca.fmax(x, y), "pow": ca.power(ca.fabs(x) + 0.5, ca.tanh(y)), "lt": x < y, "le": x <= y,
                 "if_else": ca.if_else(x > 0, y, 2.0 * x), "atan2": ca.atan2(x, y), "eq": x == y}[o]
        pool.append(e)
    outs = ca.vertcat(*pool[-6:]), ca.vertcat(pool[-7], pool[-9])
    return ca.Function("rnd", [a, b], list(outs), {"cse": True})


@NEED_CC
def test_printed_functions_agree_with_casadi_bit_for_bit(tmp_path):
    ca = pytest.importorskip("casadi")
    rng = np.random.default_rng(7)
    fs = [_random_function(ca, rng) for _ in range(8)]
    src = "#include <math.h>\n" + "".join(print_function(f, f"rnd{i}", storage="") for i, f in enumerate(fs))
    (tmp_path / "rnd.c").write_text(src)
    lib = ctypes.CDLL(str(compile_shared([tmp_path / "rnd.c"], tmp_path / "librnd.so")))
    P = ctypes.POINTER(ctypes.c_double)
    for i, f in enumerate(fs):
        c_f = getattr(lib, f"rnd{i}")
        for _ in range(20):
            a, b = rng.normal(size=3) * 3, rng.normal(size=2) * 3
            o0, o1 = np.empty(6), np.empty(2)
            c_f(a.ctypes.data_as(P), b.ctypes.data_as(P), o0.ctypes.data_as(P), o1.ctypes.data_as(P))
            r0, r1 = (np.asarray(v, float).ravel() for v in f(a, b))
            assert o0.tobytes() == r0.tobytes() and o1.tobytes() == r1.tobytes(), (i, o0 - r0, o1 - r1)


def test_unknown_operation_is_refused():
    ca = pytest.importorskip("casadi")
    x = ca.SX.sym("x")
    with pytest.raises(ParameterError, match="OP_ERFINV"):
        print_function(ca.Function("g", [x], [ca.erfinv(x)]), "g")
    with pytest.raises(ParameterError, match="SX function"):
        print_function(ca.Function("g", [ca.MX.sym("y")], [ca.MX.sym("y") * 0 + 1]), "g")


# -- the exported lab controller ----------------------------------------------------------------------
import subprocess
import sys

import flexarm_mj as fm
from flexarm_mj.hardware.drive import DriveParams


def _law(case_name="case2", **kw):
    case = fm.get_case(case_name)
    p = case.default_params()
    return case, p, fm.make_controller("lab", p, reference=case.reference, start_pose=tuple(case.x0[0::2]), **kw)


def _export(tmp_path, case_name="case2", rows=20000, **kw):
    from flexarm_mj.export.lab import counts_sample
    from flexarm_mj.export.package import write_export

    case, p, law = _law(case_name, **kw)
    sample = counts_sample(law, case.x0)
    write_export(sample, tmp_path, rows, case_name)
    return case, p, law, sample


@pytest.fixture(scope="module")
def noisy_export(tmp_path_factory):
    """Case 2's noisy lab law exported with a plan of 2 s (the default tests run at most 2 s; a longer
    table is the same code with more rows, and compiling it costs more: :func:`noisy_export_20s`)."""
    return _noisy_export(tmp_path_factory, 2000)


@pytest.fixture(scope="module")
def noisy_export_20s(tmp_path_factory):
    """:func:`noisy_export` with a plan of 20 s (the slow 20 s runs)."""
    return _noisy_export(tmp_path_factory, 20000)


def _noisy_export(tmp_path_factory, rows):
    if find_cc() is None:
        pytest.skip("no C compiler (cc, gcc, clang) on PATH: the C cannot be checked")
    from flexarm_mj.export.sil import CLab

    d = tmp_path_factory.mktemp("lab")
    case, p, law, sample = _export(d, rows=rows, noise=1.0)
    return case, p, law, sample, CLab(d), d


@NEED_CC
def test_exported_c_is_strict_c99_without_heap_or_other_symbols(noisy_export):
    """The strict line compiles it (CLab did); its only undefined symbols are <math.h>'s, its only
    defined external ones the API's."""
    d = noisy_export[-1]
    src = (d / "flexarm_lab.c").read_text()
    assert [ln for ln in src.splitlines() if ln.startswith("#include")] == ['#include "flexarm_lab.h"', "#include <math.h>"]
    obj = d / "lab.o"
    from flexarm_mj.export.cc import CFLAGS

    subprocess.run([find_cc(), *CFLAGS, "-c", str(d / "flexarm_lab.c"), "-o", str(obj)], check=True)
    nm = subprocess.run(["nm", str(obj)], capture_output=True, text=True, check=True).stdout.split("\n")
    undefined = {ln.split()[-1] for ln in nm if ln.strip().startswith("U ")}
    defined = {ln.split()[-1] for ln in nm if len(ln.split()) == 3 and ln.split()[1] in "TDBR"}
    assert undefined <= {"floor", "fmin", "fmax", "fabs"}, undefined
    assert defined == {"flexarm_lab_size", "flexarm_lab_reset", "flexarm_lab_step"}, defined


def _replay_log(noisy_export, duration):
    from flexarm_mj.export.sil import replay
    from flexarm_mj.ident.log import log_from_result

    case, p, law, sample, clab, _ = noisy_export
    r = fm.simulate("case2", "lab", engine="mujoco", duration=duration, noise=1.0)
    log = log_from_result(r)
    got = replay(clab, log.counts)
    # every row but the last is a sample; the last (t = duration) is after the run, its command repeated
    return np.abs(got[:-1] - log.i_cmd[:-1]).max()


@NEED_CC
def test_replay_of_a_logs_counts_gives_its_commands(noisy_export):
    assert _replay_log(noisy_export, 2.0) <= 1e-9


@NEED_CC
@pytest.mark.slow
def test_replay_of_a_20s_case2_log_gives_its_commands_every_sample(noisy_export_20s):
    assert _replay_log(noisy_export_20s, 20.0) <= 1e-9


def _closed_loop(noisy_export, duration, native=False):
    from flexarm_mj.export.sil import run_mujoco, run_mujoco_native

    case, p, law, sample, clab, folder = noisy_export
    r = fm.simulate("case2", "lab", engine="mujoco", duration=duration, noise=1.0)
    o = (run_mujoco_native(folder, law, p, case.x0, duration) if native else run_mujoco(clab, law, p, case.x0, duration))
    np.testing.assert_array_equal(o["t"], r.t)
    return r, o


@NEED_CC
@pytest.mark.parametrize("native", [False, True], ids=["ctypes per sample", "mujoco control callback"])
def test_closed_loop_with_the_c_is_the_built_in_law_bit_for_bit(noisy_export, native):
    r, o = _closed_loop(noisy_export, 1.0, native)
    assert o["x"].tobytes() == r.x.tobytes()
    np.testing.assert_array_equal(o["i0"], o["i_set"])      # no limit bound: the drive applied the C's set-point


@NEED_CC
@pytest.mark.slow
@pytest.mark.parametrize("native", [False, True], ids=["ctypes per sample", "mujoco control callback"])
def test_closed_loop_20s_with_the_c_has_the_built_in_laws_figures(noisy_export_20s, native):
    from flexarm_mj.model import metrics

    case, p, law = noisy_export_20s[:3]
    r, o = _closed_loop(noisy_export_20s, 20.0, native)
    e = metrics.max_error(o["t"], law.reference.values(o["t"]) - o["x"], (15.0, 20.0))
    assert e.tobytes() == r.max_error((15.0, 20.0)).tobytes()
    assert o["x"].tobytes() == r.x.tobytes()


@NEED_CC
# case 2's default structure (integral, one sample of delay) with the noisy fixture's design (cached in
# the process: the noise changes the design's numbers, not the C's structure)
@pytest.mark.parametrize("case_name, kw", [("case2", {"delay": True, "noise": 1.0}),
                                           pytest.param("case1", {}, marks=pytest.mark.slow),
                                           pytest.param("case2", {"drive": DriveParams(lag=False)}, marks=pytest.mark.slow)])
def test_variants_export_and_agree_with_casadi(tmp_path, case_name, kw):
    from flexarm_mj.export.sil import check_export

    case, p, law, sample = _export(tmp_path, case_name, rows=1000, **kw)
    assert "bit for bit" in check_export(sample, tmp_path, n=300)


@pytest.mark.slow
def test_export_command_writes_the_files_and_refuses_what_does_not_apply(tmp_path):
    cmd = [sys.executable, "-m", "flexarm_mj", "export"]
    out = tmp_path / "out"
    r = subprocess.run(cmd + ["case2", "--controller", "lab", "--duration", "0.5", "--out", str(out)],
                       capture_output=True, text=True)
    assert r.returncode == 0, r.stderr
    assert sorted(p.name for p in out.iterdir()) == ["README.md", "design.json", "flexarm_lab.c", "flexarm_lab.h"]
    assert "FLEXARM_LAB_NROWS 500" in (out / "flexarm_lab.c").read_text()
    for bad, msg in ((["case3"], "invalid choice"), (["case2", "--seed", "1"], "--seed"),
                     (["case2", "--encoder-counts", "none"], "ideal sensors")):
        r = subprocess.run(cmd + bad + ["--controller", "lab", "--out", str(tmp_path / "no")], capture_output=True, text=True)
        assert r.returncode == 2 and msg in r.stderr and len(r.stderr.strip().splitlines()) == 1, r.stderr
        assert not (tmp_path / "no").exists()


@NEED_CC
def test_an_export_failing_mid_write_leaves_the_folder_as_it_was(noisy_export, tmp_path, monkeypatch):
    """``write_export`` is all or none: a full disk at its third file (of four) leaves a new folder absent and an
    earlier export byte for byte, with no temporary left; without the failure the set lands."""
    import errno
    import pathlib

    from flexarm_mj.export.package import FILES, write_export

    sample = noisy_export[3]
    old = tmp_path / "old"
    assert write_export(sample, old, 20, "case2") == [old / n for n in FILES]
    before = {n: (old / n).read_bytes() for n in FILES}
    write_text = pathlib.Path.write_text

    calls = []

    def full_disk_at_the_third_file(self, *a, **k):
        calls.append(self)
        if len(calls) % 4 == 3:
            raise OSError(errno.ENOSPC, "No space left on device", str(self))
        return write_text(self, *a, **k)

    monkeypatch.setattr(pathlib.Path, "write_text", full_disk_at_the_third_file)
    for target in (old, tmp_path / "new" / "deeper"):
        with pytest.raises(OSError, match="No space left"):
            write_export(sample, target, 40, "case2")
        calls += [None] * (-len(calls) % 4)
    assert sorted(p.name for p in old.iterdir()) == sorted(FILES)
    assert {n: (old / n).read_bytes() for n in FILES} == before
    assert not (tmp_path / "new").exists()
    monkeypatch.undo()
    write_export(sample, old, 40, "case2")
    assert (old / "design.json").read_bytes() != before["design.json"]


@NEED_CC
def test_float_export_is_strict_c99_and_close_to_the_double_one(noisy_export, tmp_path):
    """``--float``: single precision throughout (it is not the double code: the commands differ), within
    1e-2 A of the double export on a log (measured 3.0e-3 A over 20 s: docs/export.md)."""
    from flexarm_mj.export.package import write_export
    from flexarm_mj.export.sil import CLab, replay

    case, p, law, sample, clab, _ = noisy_export
    write_export(sample, tmp_path, 2000, "case2", "float")
    assert "double w[" not in (tmp_path / "flexarm_lab.c").read_text()
    q = law.sensors.quantum
    plan = sample.plan(0, 2000)
    counts = np.rint(plan[:, 0:8:2] / q) + np.random.default_rng(1).integers(-2, 3, (2000, 4))
    a, b = replay(clab, counts), replay(CLab(tmp_path), counts)
    assert 0 < np.abs(a - b).max() <= 1e-2


# -- software in the loop as a simulate option (loop="c") -----------------------------------------------
@NEED_CC
@pytest.mark.parametrize("engine", ["mujoco", "analytic"])
def test_simulate_loop_c_is_the_built_in_run_bit_for_bit(noisy_export, engine, tmp_path, monkeypatch):
    """fm.simulate(loop="c") runs the exported C once per sample in place of the law: the run is the
    built-in (compiled) one bit for bit, and the compile leaves no file in the temporary folder."""
    import tempfile

    monkeypatch.setattr(tempfile, "tempdir", str(tmp_path))
    kw = dict(engine=engine, duration=1.0, noise=1.0)
    r = fm.simulate("case2", "lab", **kw)
    c = fm.simulate("case2", "lab", loop="c", **kw)
    assert c.info["loop"] == "c" and "exported C" in c.info["solver"]
    for name in ("x", "current", "voltage", "measured"):
        assert getattr(c, name).tobytes() == getattr(r, name).tobytes(), name
    assert list(tmp_path.iterdir()) == []


@NEED_CC
@pytest.mark.slow
@pytest.mark.parametrize("engine", ["mujoco", "analytic"])
def test_simulate_loop_c_20s_has_the_built_in_figures(noisy_export, engine):
    kw = dict(engine=engine, duration=20.0, noise=1.0)
    r, c = fm.simulate("case2", "lab", **kw), fm.simulate("case2", "lab", loop="c", **kw)
    assert c.max_error((15.0, 20.0)).tobytes() == r.max_error((15.0, 20.0)).tobytes()
    assert c.x.tobytes() == r.x.tobytes()


def test_simulate_loop_c_refuses_what_it_cannot_run(monkeypatch):
    """A continuous law (no sampled path) and no compiler: one ParameterError each (the design is the
    noisy fixture's, cached in the process)."""
    from flexarm_mj.errors import ParameterError

    with pytest.raises(ParameterError, match="option 'loop' does not apply to engine 'mujoco' with method 'cvodes'"):
        fm.simulate("case2", "pd", engine="mujoco", duration=0.01, loop="c")
    monkeypatch.setenv("PATH", "/nonexistent")
    with pytest.raises(ParameterError, match="loop='c' needs a C compiler"):
        fm.simulate("case2", "lab", engine="analytic", duration=0.01, loop="c", noise=1.0)


@NEED_CC
@pytest.mark.slow
def test_simulate_loop_c_refuses_laws_without_a_c_form():
    """Ideal sensors (no counts): one ParameterError (case 3's law: test_loop_c_refuses_case_3_everywhere)."""
    from flexarm_mj.errors import ParameterError

    with pytest.raises(ParameterError, match="ideal sensors"):
        fm.simulate("case2", "lab", engine="analytic", duration=0.01, loop="c", encoder_counts=None)


# -- loop="c" in the sweep and the live viewer -----------------------------------------------------------
# Both use case 2's σ = 1 count lab law and a 1 s plan: the source test_simulate_loop_c_is_the_built_in_run_bit_for_bit
# compiles, so that in one process the C library is compiled once (export.sil's in-process cache).

@NEED_CC
def test_sweep_point_with_loop_c_is_the_built_in_point_bit_for_bit():
    """A spec's ``loop = "c"`` (an engine option of the sampled path) runs the exported C at every point:
    the row's figures are the built-in (compiled) run's, bit for bit."""
    from flexarm_mj.sweep.spec import parse_spec
    from flexarm_mj.sweep.worker import run_point

    rows = []
    for fixed in ({"noise": 1.0}, {"noise": 1.0, "loop": "c"}):
        spec = parse_spec({"case": "case2", "controller": "lab", "duration": 1.0, "window": [0.5, 1.0],
                           "fixed": fixed, "grid": {"M2": [fm.get_case("case2").default_params().M2]}})
        (point,) = spec.points()
        rows.append(run_point(point.settings))
    assert rows[0]["status"] == rows[1]["status"] == "ok", rows[1]["message"]
    figures = [k for k in rows[0] if k not in ("status", "message", "wall_s")]
    assert len(figures) >= 20 and np.isfinite(rows[0]["e1"])
    assert [rows[1][k] for k in figures] == [rows[0][k] for k in figures]


_SPEC_LOOP_C = {"duration": 0.05, "fixed": {"loop": "c"}, "grid": {"M2": [1.0]}}


def test_sweep_spec_refuses_loop_c_for_a_continuous_law():
    """At the spec's load, before any point (case 3's law: test_loop_c_refuses_case_3_everywhere)."""
    from flexarm_mj.sweep.spec import parse_spec

    with pytest.raises(ParameterError, match="option 'loop' does not apply to engine 'analytic' with method 'cvodes'"):
        parse_spec({"case": "case2", "controller": "pd", **_SPEC_LOOP_C})


@NEED_CC
def test_live_viewer_loop_c_is_the_compiled_loop_bit_for_bit():
    """The viewer's live loop with loop="c" (the exported C in place of the law, on the viewer's scene
    arm) lands on the built-in compiled loop's state bit for bit; loop="python" runs the Python loop
    (within a count of it: the two loops round differently, tests/test_compiled_loop.py)."""
    from flexarm_mj.engines.live import LiveLoop, viewer_arm
    from flexarm_mj.names import POS

    out = {}
    for loop in ("compiled", "c", "python"):
        case, p, law = _law(noise=1.0)
        arm = viewer_arm(p, law, loop)
        live = LiveLoop(arm, case, law, frame_budget=60.0, loop=loop, horizon=1.0)
        assert live.step(0.2) == pytest.approx(0.2, abs=1e-9)
        out[loop] = (arm.x().copy(), live.label)
    assert "exported C" in out["c"][1] and "(compiled)" in out["compiled"][1] and "(python)" in out["python"][1]
    assert out["c"][0].tobytes() == out["compiled"][0].tobytes()
    assert 0 < np.abs(out["python"][0][POS] - out["c"][0][POS]).max() <= 2 * np.pi / 2 ** 18


def _view(args, capsys, monkeypatch):
    from flexarm_mj.cli import view

    monkeypatch.setenv("DISPLAY", ":999")     # the refusals come before the display check and the window
    code = view.main(args)
    return code, capsys.readouterr().err.strip().splitlines()


def test_viewer_refuses_loop_for_a_continuous_law(capsys, monkeypatch):
    """``view --loop`` for a continuous law, live or playback: one line, exit 2, before any window."""
    for mode in ("live", "playback"):
        code, err = _view(["case2", "--controller", "pd", "--mode", mode, "--loop", "c"], capsys, monkeypatch)
        assert code == 2 and len(err) == 1 and "--loop c" in err[0] and "continuous" in err[0], err


@pytest.mark.slow
def test_loop_c_refuses_case_3_everywhere(capsys, monkeypatch):
    """Case 3's law (numpy only, motor 2 on its voltage source) with loop="c": one ParameterError line
    naming why and what runs it, from simulate, from a sweep spec's load and from the viewer (exit 2,
    before any window). Slow: each makes the case-3 design (~1-2 s)."""
    from flexarm_mj.sweep.spec import parse_spec

    why = (r"loop='c' cannot run this: controller 'lab' on case 3 \(LabCase3Law\) has no compiled sample form: .*"
           r"SplitDrive.* \(loop='python' or the default 'auto' runs the built-in law; the C export covers 'lab' "
           r"on cases 1 and 2, docs/export.md\)$")
    with pytest.raises(ParameterError, match=why):
        fm.simulate("case3", "lab", engine="analytic", duration=0.01, loop="c")
    with pytest.raises(ParameterError, match=why):
        parse_spec({"case": "case3", "controller": "lab", **_SPEC_LOOP_C})
    code, err = _view(["case3", "--controller", "lab", "--loop", "c"], capsys, monkeypatch)
    assert code == 2 and len(err) == 1 and "loop='c' cannot run this" in err[0] and "case 3" in err[0], err


@NEED_CC
def test_viewer_loop_c_reaches_the_window_with_the_exported_c(monkeypatch, capsys):
    """``view case2 --controller lab --loop c`` builds the live loop on the exported C (a plan --duration
    long) and opens the window (here a stand-in: no display is needed to check the wiring). The law is
    the σ = 1 count one of the tests above (its design and its 1 s C made once in the process)."""
    import functools

    import mujoco.viewer

    from flexarm_mj.cli import view
    from flexarm_mj.engines import live

    made = []

    class Window:
        cam = type("Cam", (), {})()

        def __enter__(self):
            return self

        def __exit__(self, *exc):
            return False

        def is_running(self):
            return False

    monkeypatch.setattr(view, "check_display", lambda: None)
    monkeypatch.setattr(mujoco.viewer, "launch_passive", lambda *a, **k: Window())
    monkeypatch.setattr(fm, "make_controller", functools.partial(fm.make_controller, noise=1.0))
    real = live.LiveLoop
    monkeypatch.setattr(live, "LiveLoop", lambda *a, **k: made.append(real(*a, **k)) or made[-1])
    assert view.main(["case2", "--controller", "lab", "--loop", "c", "--duration", "1"]) == 0, capsys.readouterr().err
    (loop,) = made
    assert "exported C" in loop.label and loop.loop.controller is not None and loop.law.sensors.noise == 1.0
    assert "live: case2 lab" in capsys.readouterr().err
