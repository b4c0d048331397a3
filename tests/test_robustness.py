"""Issue 9: every bad input, fault and interrupt handled — one line, the documented exit code, no
partial file, no silent garbage. One test (at least) per cause listed in the issue."""

import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

import flexarm_mj as fm
from flexarm_mj.cli import run

ROOT = Path(__file__).resolve().parents[1]


def main(capsys, *args):
    code = run.main(list(args))
    cap = capsys.readouterr()
    return code, cap.err


def one_error_line(err, kind="error"):
    lines = err.strip().splitlines()
    assert len(lines) == 1, err
    assert lines[0].startswith(f"flexarm_mj.run: {kind}:"), err
    assert "Traceback" not in err


def files_in(folder):
    return sorted(p.name for p in Path(folder).rglob("*")) if Path(folder).exists() else []


# -- cause 1: errors raised after argument parsing --------------------------------------------
def test_cause1_parameter_error_inside_simulate_is_exit_2(tmp_path, capsys):
    pf = tmp_path / "p.toml"
    pf.write_text("bs = 0\n")
    out = tmp_path / "out"
    code, err = main(capsys, "case2", "--controller", "flat", "--engine", "analytic", "--params", str(pf),
                     "--out", str(out), "--quiet", "--duration", "0.5")
    assert code == 2
    one_error_line(err)
    assert "bs" in err
    assert files_in(out) == []


@pytest.mark.parametrize("extra", [["--L2", "1e308"], ["--L2", "1e-300"], ["--M2", "1e-20"], ["--L2", "1e-6"]])
def test_cause1_and_3_unrepresentable_numbers_are_exit_2(tmp_path, capsys, extra):
    out = tmp_path / "out"
    code, err = main(capsys, "case2", *extra, "--out", str(out), "--quiet", "--duration", "0.5")
    assert code == 2
    one_error_line(err)
    assert files_in(out) == []


def test_cause1_unexpected_exception_is_one_line_and_debug_shows_traceback(tmp_path, capsys, monkeypatch):
    def bug(*a, **k):
        raise ZeroDivisionError("planted")

    monkeypatch.setattr(fm, "simulate", bug)
    code, err = main(capsys, "case1", "--engine", "analytic", "--out", str(tmp_path / "o"), "--quiet")
    assert code == 1
    one_error_line(err, "internal error")
    assert "--debug" in err
    code, err = main(capsys, "case1", "--engine", "analytic", "--out", str(tmp_path / "o"), "--quiet", "--debug")
    assert code == 1 and "Traceback" in err and "planted" in err
    assert files_in(tmp_path / "o") == []


# -- cause 2: the output folder, checked before any work -------------------------------------
def test_cause2_output_folder_checked_before_the_physics(tmp_path, capsys, monkeypatch):
    ran = []
    monkeypatch.setattr(fm, "simulate", lambda *a, **k: ran.append(1))
    shadow = tmp_path / "afile"
    shadow.write_text("x")
    ro = tmp_path / "ro"
    ro.mkdir()
    ro.chmod(0o500)
    cases = [str(shadow), str(shadow / "sub"), "", "x" * 300, str(tmp_path / ("y" * 300) / "z")]
    if os.geteuid() != 0:          # root writes anywhere
        cases.append(str(ro / "sub"))
    for out in cases:
        code, err = main(capsys, "case1", "--engine", "analytic", "--out", out, "--quiet")
        assert code == 2, (out, err)
        one_error_line(err)
    assert ran == []
    assert files_in(tmp_path) == ["afile", "ro"]


def test_cause2_empty_params_is_an_error_not_none(tmp_path, capsys):
    code, err = main(capsys, "case1", "--params", "", "--out", str(tmp_path / "o"), "--quiet")
    assert code == 2
    one_error_line(err)


def test_cause2_created_output_folder_removed_when_the_run_fails(tmp_path, capsys, monkeypatch):
    def boom(*a, **k):
        raise fm.SimulationError("closed loop unstable at t = 0.1 s; state x = [0]")

    monkeypatch.setattr(fm, "simulate", boom)
    code, err = main(capsys, "case1", "--engine", "analytic", "--out", str(tmp_path / "a" / "b"), "--quiet")
    assert code == 1
    one_error_line(err, "unstable")
    assert files_in(tmp_path) == []


# -- cause 3: plausibility, and a budget for runs that would take for ever ---------------------
def test_cause3_implausible_stiffness_refused_at_once(tmp_path, capsys):
    pf = tmp_path / "p.toml"
    pf.write_text("ks = 1e20\n")
    t0 = time.perf_counter()
    code, err = main(capsys, "case1", "--params", str(pf), "--out", str(tmp_path / "o"), "--quiet")
    assert code == 2 and time.perf_counter() - t0 < 5.0
    one_error_line(err)
    assert "plausible range" in err


def test_cause3_evaluation_budget_turns_a_endless_run_into_an_error():
    with pytest.raises(fm.SimulationError, match="budget"):
        fm.simulate("case2", "pd", duration=2.0, max_nfev=500, method="radau")
    with pytest.raises(fm.SimulationError, match="budget"):
        fm.simulate("case2", "pd", engine="mujoco", duration=2.0, max_nfev=500)


# -- cause 5: duration against a memory budget and the metric window ---------------------------
@pytest.mark.parametrize("duration,match", [("1e5", "GiB"), ("1e9", "GiB"), ("1e-4", "duration")])
def test_cause5_duration_bounds(tmp_path, capsys, duration, match):
    out = tmp_path / "o"
    t0 = time.perf_counter()
    code, err = main(capsys, "case1", "--duration", duration, "--engine", "analytic", "--out", str(out), "--quiet")
    assert code == 2 and time.perf_counter() - t0 < 5.0
    one_error_line(err)
    assert match in err
    assert files_in(out) == []


# -- cause 7: engine options validated where they are declared ---------------------------------
@pytest.mark.parametrize("opts,match", [
    (dict(dt_out=0), "dt_out"), (dict(rtol=-1), "rtol"), (dict(atol=float("nan")), "atol"),
    (dict(method="ode45"), "method"), (dict(progress=3), "progress"), (dict(max_nfev=0), "max_nfev"),
])
def test_cause7_engine_options_validated(opts, match):
    with pytest.raises(fm.ParameterError, match=match):
        fm.simulate("case1", "pd", duration=0.1, **opts)


# -- cause 6: SIGINT and SIGTERM, during physics and during rendering --------------------------
def _interrupt(tmp_path, args, sig, wait_for):
    out = tmp_path / "o"
    env = dict(os.environ, MUJOCO_GL="egl")
    p = subprocess.Popen([sys.executable, "-m", "flexarm_mj.run", *args, "--out", str(out)],
                         stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, env=env, cwd=tmp_path)
    t0 = time.perf_counter()
    while time.perf_counter() - t0 < 60:
        if wait_for(out):
            break
        time.sleep(0.05)
    p.send_signal(sig)
    _, err = p.communicate(timeout=60)
    return p.returncode, err, out


@pytest.mark.parametrize("sig,code", [(signal.SIGINT, 130), (signal.SIGTERM, 143)])
def test_cause6_signal_during_physics(tmp_path, sig, code):
    # MuJoCo's stiff path takes ~1.5 s for 60 s simulated: the signal lands in the physics
    rc, err, out = _interrupt(tmp_path, ["case2", "--engine", "mujoco", "--controller", "pd", "--duration", "60"],
                              sig, lambda out: out.exists())
    assert rc == code, err
    assert len(err.strip().splitlines()) == 1 and "Traceback" not in err, err
    assert files_in(out) == []


@pytest.mark.parametrize("sig,code", [(signal.SIGINT, 130), (signal.SIGTERM, 143)])
def test_cause6_signal_during_rendering_leaves_no_temporary_file(tmp_path, sig, code):
    rc, err, out = _interrupt(tmp_path, ["case2", "--engine", "mujoco", "--controller", "pd", "--duration", "5",
                                         "--render", "--quiet"],
                              sig, lambda out: any(n.startswith(".tmp-") and n.endswith(".mp4") for n in files_in(out)))
    assert rc == code, err
    assert "Traceback" not in err
    assert not [n for n in files_in(out) if n.startswith(".tmp-")]
    assert not [n for n in files_in(out) if n.endswith(".mp4")]


# -- cause 8: the MuJoCo engine ------------------------------------------------------------------
def test_cause8_mj_step_with_a_too_large_step_is_refused_or_flagged():
    with pytest.raises(fm.SimulationError, match="step"):
        fm.simulate("case2", "pd", engine="mujoco", method="mj_step", dt=0.05, dt_out=0.05, integrator="euler",
                    duration=1.0)
