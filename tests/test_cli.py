"""Command line: options, bad input (exit 2, one line, no file), outputs, Rerun recording read back."""

import json
import subprocess
import sys

import numpy as np
import pytest

import flexarm_mj as fm
from flexarm_mj.cli import run


def cli(*args):
    return subprocess.run([sys.executable, "-m", "flexarm_mj.run", *args], capture_output=True, text=True,
                          timeout=300)


def test_help_lists_every_option():
    p = cli("--help")
    assert p.returncode == 0
    for opt in ["--variant", "--L2", "--M2", "--controller", "--engine", "--duration", "--params", "--render",
                "--rerun", "--rerun-spawn", "--out", "--model", "--quiet", "examples:"]:
        assert opt in p.stdout, opt


@pytest.mark.parametrize("args", [
    ["case9"], ["case2", "--variant", "nope"], ["case2", "--controller", "lqg"], ["case2", "--engine", "ode45"],
    ["case2", "--duration", "0"], ["case2", "--duration", "-2"], ["case2", "--duration", "abc"],
    ["case2", "--duration", "nan"], ["case2", "--L2", "-1"], ["case2", "--params", "MISSING"],
    ["case2", "--params", "MALFORMED"], ["case2", "--params", "INVALID"], ["case2", "--params", "UNKNOWN"],
    ["case2", "--params", "DIR"],
])
def test_bad_input_exit_2_one_line_no_file(tmp_path, capsys, args):
    files = {"MISSING": tmp_path / "none.toml", "MALFORMED": tmp_path / "m.toml", "INVALID": tmp_path / "i.toml",
             "UNKNOWN": tmp_path / "u.toml", "DIR": tmp_path}
    files["MALFORMED"].write_text("ks = \n")
    files["INVALID"].write_text("ks = -1\n")
    files["UNKNOWN"].write_text("stiffness = 3\n")
    args = [str(files.get(a, a)) for a in args]
    out = tmp_path / "out"
    # in-process (the subprocess path of the same boundary is exercised by test_bad_input_subprocess)
    code = run.main([*args, "--out", str(out), "--engine", "analytic"])
    err = capsys.readouterr().err
    assert code == 2, (args, err)
    lines = err.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("flexarm_mj.run: error:"), err
    assert "Traceback" not in err
    assert not out.exists()


def test_bad_input_subprocess(tmp_path):
    """The same promise through ``python -m flexarm_mj.run`` (argument error and a late ParameterError)."""
    for args in (["case9"], ["case2", "--params", str(tmp_path / "none.toml")]):
        out = tmp_path / "out"
        p = cli(*args, "--out", str(out), "--engine", "analytic")
        assert p.returncode == 2, (args, p.stderr)
        lines = p.stderr.strip().splitlines()
        assert len(lines) == 1 and lines[0].startswith("flexarm_mj.run: error:"), p.stderr
        assert not out.exists()


def test_unstable_run_exits_1_with_time_and_state(tmp_path, monkeypatch, capsys):
    def boom(*a, **k):
        raise fm.SimulationError("closed loop unstable: |x| exceeded 1e+06 at t = 0.0004 s; state x = [...]")

    monkeypatch.setattr(fm, "simulate", boom)
    code = run.main(["case1", "--engine", "analytic", "--out", str(tmp_path / "o"), "--quiet"])
    err = capsys.readouterr().err
    assert code == 1 and "t = 0.0004 s" in err and "state" in err
    assert not (tmp_path / "o").exists()


def test_analytic_run_outputs_and_rerun_readback(tmp_path, capsys):
    # in-process (the outputs are the point, not the process: test_bad_input_subprocess and
    # test_help_lists_every_option run ``python -m flexarm_mj.run``)
    out = tmp_path / "o"
    code = run.main(["case2", "--engine", "analytic", "--controller", "pd", "--duration", "2", "--rerun", "--out",
                     str(out)])
    cap = capsys.readouterr()
    assert code == 0, cap.err
    name = "case2_L2_0.05_M2_1_T2_corrected"
    npz = out / f"{name}_pd_analytic.npz"
    summary = json.loads((out / f"{name}_pd_analytic_summary.json").read_text())
    assert str(npz) in cap.out and summary["runs"][0]["engine"] == "analytic"
    r = fm.SimResult.load(npz)
    assert r.t[-1] == pytest.approx(2.0)
    ref = fm.simulate("case2", "pd", duration=2.0)
    assert np.allclose(r.x, ref.x, rtol=1e-9, atol=1e-12)
    # the recording, read back with rerun's own reader, holds exactly the npz data
    import rerun.chunk as rc

    store = rc.RrdReader(str(out / f"{name}_pd_analytic.rrd")).store()
    cols = {}
    for ch in store.stream():
        rb = ch.to_record_batch().to_pydict()
        cols.setdefault(ch.entity_path, []).append(rb)
    for k in range(8):
        rows = [v for b in cols[f"/errors/pd/analytic/e{k + 1}"] for v in b.get("Scalars:scalars", [])]
        vals = np.array([v[0] for v in rows])
        assert vals.size == r.t.size
        assert np.allclose(vals, r.error[:, k], rtol=0, atol=0)
    cur = np.array([v[0] for b in cols["/current/pd/analytic/i1"] for v in b.get("Scalars:scalars", [])])
    assert np.array_equal(cur, r.current[:, 0])
    assert "/params" in cols and "/arm/pd/analytic/link1" in cols
    assert not list(out.glob(".tmp-*"))


@pytest.fixture(scope="module")
def analysed(tmp_path_factory):
    """One ``analyze case1 --controller pd`` (with its robustness analyses): its folder, stdout and
    stderr, for the tests of its files and of its progress lines."""
    import contextlib
    import io

    from flexarm_mj.cli.analyze import main

    out = tmp_path_factory.mktemp("analyze") / "a" / "b"
    o, e = io.StringIO(), io.StringIO()
    with contextlib.redirect_stdout(o), contextlib.redirect_stderr(e):
        code = main(["case1", "--controller", "pd", "--out", str(out)])
    return code, out, o.getvalue(), e.getvalue()


def test_analyze_cli_writes_report_and_figures(tmp_path, capsys, analysed):
    """``python -m flexarm_mj analyze``: analysis.md, bode.png, poles.png; a case with no linear analysis is exit 2."""
    from flexarm_mj.cli.analyze import main

    code, out, _, err = analysed
    assert code == 0, err
    names = sorted(p.name for p in out.iterdir())
    assert names == ["analysis.md", "bode.png", "poles.png", "robustness.png"]
    text = (out / "analysis.md").read_text()
    assert "| motor1 |" in text and "phase margin [deg]" in text
    assert "## Robustness" in text and text.count("| ks | ") == 3 and text.count("| M2 | ") == 3
    for png in ("bode.png", "poles.png", "robustness.png"):
        assert (out / png).read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    # importing the module bound it to the package attribute; fm.analyze still analyses
    assert fm.analyze("case1", "gc").stable
    # no linear analysis: one line, exit 2, nothing written (the folder it would have made removed)
    bad = tmp_path / "c"
    capsys.readouterr()
    assert main(["case3", "--controller", "voltage", "--out", str(bad)]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "no operating point" in err[0]
    assert not bad.exists()


def test_analyze_progress_on_stderr_unless_quiet(tmp_path, monkeypatch, capsys, analysed):
    """``analyze`` says each step on stderr (the design, each robustness analysis, the files);
    stdout keeps the list of files; ``--quiet`` says nothing on stderr."""
    from test_faults_commit import _blank

    from flexarm_mj.cli.analyze import main
    from flexarm_mj.model import fileio

    code, _, out, err_text = analysed
    assert code == 0, err_text
    err = err_text.splitlines()
    assert err[0].startswith("analyze: [") and "pd on case1" in err[0]
    assert sum("robustness " in ln and "/9:" in ln for ln in err) == 9 and "writing analysis.md" in err[-1]
    assert "analyze: [" not in out and "analysis.md" in out
    # the quiet run's figures saved blank through the real save_figure (drawing them is half of the
    # run; the figures themselves are the test above's)
    real = fileio.save_figure
    monkeypatch.setattr(fileio, "save_figure", lambda fig, path, *a, **k: real(_blank(fig), path, *a, **k))
    assert main(["case1", "--controller", "pd", "--out", str(tmp_path / "b"), "--quiet"]) == 0
    assert capsys.readouterr().err == ""
