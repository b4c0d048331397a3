"""The lab log and the identification (default suite: the format, its refusals, one quick fit).

The quick fit identifies ``tests/data/ident_case2_mujoco_1s.csv``: a 1 s case-2 log of the lab
controller designed on the nominal arm (L2 = 0.05 m) run on MuJoCo with σ = 1 count, on a plant
with ks ×1.1, bs ×0.9, ka ×1.15 (:data:`QUICK_TRUTH`; written by :func:`make_quick_log`). The
seeded statistics (20 trials, σ = 0, J on case 1, the re-design) are in ``test_identify_slow.py``.
"""

import math

import numpy as np
import pytest

import flexarm_mj as fm
from flexarm_mj.model.fileio import TMP_PREFIX
from flexarm_mj.ident.log import LabLog, commanded_currents, log_from_result
from flexarm_mj.ident.result import identifiability
from flexarm_mj.cli.identify import main as identify_main

from pathlib import Path

DATA = Path(__file__).parent / "data"
QUICK_LOG = DATA / "ident_case2_mujoco_1s.csv"
NOMINAL = fm.variant("L2_0.05_M2_1")
QUICK_TRUTH = NOMINAL.replace(ks=NOMINAL.ks * 1.1, bs=NOMINAL.bs * 0.9, ka=NOMINAL.ka * 1.15)


def make_quick_log(path=QUICK_LOG):
    """Regenerate the quick test's log (a lab run: ~1 s of MuJoCo and the lab design)."""
    r = fm.simulate("case2", "lab", engine="mujoco", params=QUICK_TRUTH, duration=1.0, noise=1.0, seed=1,
                    design_params=NOMINAL)
    return fm.write_log(r, path)


def _log(n=50, cpr=2 ** 18, rate=1000.0, seed=0):
    rng = np.random.default_rng(seed)
    t = np.arange(n) / rate
    counts = np.cumsum(rng.integers(-3, 4, size=(n, 4)), axis=0).astype(np.int64)
    i_cmd = rng.normal(size=(n, 2))
    return LabLog(t, counts, i_cmd, cpr, rate, 2000.0, current=rng.normal(size=(n, 2)),
                  voltage=rng.normal(size=(n, 2)), source="test")


@pytest.mark.parametrize("suffix", [".csv", ".npz"])
def test_log_round_trip(tmp_path, suffix):
    log = _log()
    path = fm.write_log(log, tmp_path / f"a{suffix}")
    back = fm.read_log(path)
    assert np.array_equal(back.counts, log.counts) and back.counts.dtype == np.int64
    assert np.allclose(back.t, log.t, rtol=0, atol=1e-12)
    assert np.array_equal(back.i_cmd, log.i_cmd) and np.array_equal(back.current, log.current)
    assert np.array_equal(back.voltage, log.voltage)
    assert (back.counts_per_rev, back.rate, back.current_loop_hz, back.source) == (2 ** 18, 1000.0, 2000.0, "test")
    assert not [p for p in tmp_path.iterdir() if p.name.startswith(TMP_PREFIX)]


def _fake_lab_result(n=40, rate=1000.0, cpr=2 ** 12, f_c=2000.0, seed=2):
    """A SimResult shaped as a lab run's: encoder readings in ``measured``, lagged currents in ``current``."""
    rng = np.random.default_rng(seed)
    q = 2 * math.pi / cpr
    counts = np.cumsum(rng.integers(-5, 6, size=(n, 4)), axis=0)
    measured = np.zeros((n, 8))
    measured[:, 0::2] = counts * q
    c = rng.normal(size=(n, 2)) * 3
    E = math.exp(-2 * math.pi * f_c / rate)
    a = np.zeros((n, 2))
    for k in range(n - 1):
        a[k + 1] = c[k] + (a[k] - c[k]) * E
    info = {"digital": True, "rate": rate, "sensors": {"counts": cpr, "noise": 1.0, "seed": 0},
            "drive": {"mode": "current", "bandwidth": f_c, "lag": True}}
    t = np.arange(n) / rate
    r = fm.SimResult(t=t, x=np.zeros((n, 8)), x_ref=np.zeros((n, 8)), current=a, z=np.zeros((n, 0)), case="case2",
                     controller="lab", engine="mujoco", model="corrected", params=fm.ArmParams(), info=info,
                     voltage=np.zeros((n, 2)), measured=measured)
    return r, counts, c


def test_write_log_records_what_the_encoders_read_and_the_commands(tmp_path):
    r, counts, c = _fake_lab_result()
    log = fm.read_log(fm.write_log(r, tmp_path / "lab.csv"))
    assert np.array_equal(log.counts, counts)
    assert np.allclose(log.i_cmd[:-1], c[:-1], rtol=0, atol=1e-9)      # the drive's set-points, recovered
    assert log.counts_per_rev == 2 ** 12 and log.current_loop_hz == 2000.0
    assert np.allclose(commanded_currents(r.current, 1000.0, 0.0), r.current)


def test_write_log_refuses_a_run_without_encoders(tmp_path):
    r, _, _ = _fake_lab_result()
    r.measured = None
    with pytest.raises(fm.ParameterError, match="sampled"):
        fm.write_log(r, tmp_path / "x.csv")
    r, _, _ = _fake_lab_result()
    r.info["sensors"]["counts"] = None
    with pytest.raises(fm.ParameterError, match="ideal sensors"):
        log_from_result(r)
    with pytest.raises(fm.ParameterError, match=r"\.csv or \.npz"):
        fm.write_log(_fake_lab_result()[0], tmp_path / "x.txt")
    assert not list(tmp_path.iterdir())


def _csv(tmp_path, log=None, edit=None, name="bad.csv"):
    """A CSV log whose text ``edit(lines)`` may change; returns the path."""
    path = fm.write_log(log or _log(), tmp_path / name)
    lines = path.read_text().splitlines()
    if edit:
        edit(lines)
    path.write_text("\n".join(lines) + "\n")
    return path


def _header_len(lines):
    return sum(1 for s in lines if s.startswith("#")) + 1


def _set(lines, row, col, value):
    h = _header_len(lines)
    f = lines[h + row].split(",")
    f[col] = value
    lines[h + row] = ",".join(f)


BAD = {
    "missing column": (lambda L: L.__setitem__(_header_len(L) - 1, L[_header_len(L) - 1].replace("thM2_counts", "x")),
                       r"unknown column|missing column"),
    "t not increasing": (lambda L: _set(L, 10, 0, "0.0005"), r"line 17: t = .* does not increase"),
    "t irregular": (lambda L: _set(L, 10, 0, "0.0102"), r"line 17: .*not 1/rate_hz"),
    "NaN": (lambda L: _set(L, 5, 6, "nan"), r"line 12: i2_cmd is not a finite number"),
    "counts not integer": (lambda L: _set(L, 3, 2, "7.5"), r"line 10: th2_counts = 7.5 is not a whole number"),
    "not a number": (lambda L: _set(L, 3, 2, "abc"), r"line 10: a value is not a number"),
    "another version": (lambda L: L.__setitem__(0, "# version = 99"), r"format version 99"),
}


@pytest.mark.parametrize("case", sorted(BAD))
def test_read_log_refuses_a_bad_log_naming_file_and_line(tmp_path, case):
    edit, match = BAD[case]
    path = _csv(tmp_path, edit=edit)
    with pytest.raises(fm.ParameterError, match=match) as exc:
        fm.read_log(path)
    assert str(path) in str(exc.value) and "\n" not in str(exc.value)


def test_read_log_refuses_empty_and_other_resolution(tmp_path):
    empty = tmp_path / "empty.csv"
    empty.write_text("")
    with pytest.raises(fm.ParameterError, match="is empty"):
        fm.read_log(empty)
    path = fm.write_log(_log(cpr=4096), tmp_path / "r.npz")
    with pytest.raises(fm.ParameterError, match="resolution 4096 counts per revolution; expected 262144"):
        fm.read_log(path, counts_per_rev=2 ** 18)
    log = _log()
    bad = LabLog(log.t, log.counts.astype(float) + 0.25, log.i_cmd, log.counts_per_rev, log.rate)
    path = fm.write_log(bad, tmp_path / "frac.npz")
    with pytest.raises(fm.ParameterError, match="row 0: th1_counts = .* not a whole number"):
        fm.read_log(path)


@pytest.mark.parametrize("case", ["t not increasing", "NaN", "counts not integer", "empty", "resolution"])
def test_cli_bad_log_is_one_line_exit_2_nothing_written(tmp_path, capsys, case):
    if case == "empty":
        path = tmp_path / "e.csv"
        path.write_text("")
        extra = []
    elif case == "resolution":
        path = fm.write_log(_log(cpr=4096), tmp_path / "r.csv")
        extra = ["--counts", str(2 ** 18)]
    else:
        path = _csv(tmp_path, edit=BAD[case][0])
        extra = []
    out = tmp_path / "out" / "deeper"
    code = identify_main([str(path), "--out", str(out), *extra])
    err = capsys.readouterr().err.strip().splitlines()
    assert code == 2 and len(err) == 1 and str(path) in err[0]
    assert not (tmp_path / "out").exists()


def test_identifiability_flags_wide_intervals_and_near_null_directions():
    free = ("kt", "M2", "ks")
    # kt and M2 enter only as their product: the information has a null direction (1, -1, 0)/√2
    v = np.array([[1, 1, 0], [0, 0, 1]], float)
    fisher = v.T @ np.diag([1e8, 1e6]) @ v
    ok, why = identifiability(free, np.ones(3), np.array([1e-4, 1e-4, 1e-3]), 2.0, fisher)
    assert ok == {"kt": False, "M2": False, "ks": True}
    assert "near-null direction" in why["kt"] and "M2" in why["kt"]
    ok, why = identifiability(("J",), np.ones(1), np.array([0.4]), 2.0, np.array([[100.0]]))
    assert not ok["J"] and "wider than the value" in why["J"]


def _quick_argv(folder):
    """The quick fit's command line (its known parameters written to ``folder``)."""
    params = folder / "known.toml"
    params.write_text('variant = "L2_0.05_M2_1"\n')
    return [str(QUICK_LOG), "--free", "ks,bs,ka", "--window", "0.2", "--params", str(params)]


@pytest.fixture(scope="module")
def quick_quiet(tmp_path_factory):
    """The quick fit through the CLI with --quiet, run once for the tests below: (exit code, out
    folder, what it printed on stdout, on stderr)."""
    import contextlib
    import io

    folder = tmp_path_factory.mktemp("quick")
    out, stdout, stderr = folder / "id", io.StringIO(), io.StringIO()
    with contextlib.redirect_stdout(stdout), contextlib.redirect_stderr(stderr):
        code = identify_main([*_quick_argv(folder), "--out", str(out), "--quiet"])
    return code, out, stdout.getvalue(), stderr.getvalue()


def test_quick_identification_of_a_short_lab_log_through_the_cli(quick_quiet):
    code, out, _, err = quick_quiet
    assert code == 0, err
    assert sorted(p.name for p in out.iterdir()) == ["fit.png", "identification.json", "identified.toml", "report.md"]
    import json

    res = json.loads((out / "identification.json").read_text())
    assert res["converged"]
    for k in ("ks", "bs", "ka"):
        truth = getattr(QUICK_TRUTH, k)
        lo, hi = res["ci95"][k]
        assert lo <= truth <= hi, (k, lo, truth, hi)
        assert abs(res["values"][k] - truth) < 3 * res["stderr"][k]
    assert abs(res["values"]["ka"] / QUICK_TRUTH.ka - 1) < 1e-3      # ka is pinned hardest by a short log
    loaded = fm.load_params(out / "identified.toml")
    assert loaded == fm.ArmParams(**res["params"]) and loaded.L2 == 0.05
    report = (out / "report.md").read_text()
    assert res["verdict"] in report and "| ks |" in report


def test_fm_identify_stays_the_function_once_the_command_line_is_imported():
    import flexarm_mj.cli.identify  # noqa: F401  (rebinds the package attribute to the module)

    with pytest.raises(fm.ParameterError, match="unknown parameter 'nope'"):
        fm.identify(QUICK_LOG, free=("nope",))


def test_multisine_excitation_starts_after_the_blend_and_stays_within_its_peak():
    from flexarm_mj.ident.excitation import Multisine, run_experiment

    ms = Multisine(2.0)
    assert np.array_equal(ms(1.0), np.zeros(2))
    t = np.linspace(3.0, 23.0, 4001)
    v = np.array([ms(x) for x in t])
    rms = np.sqrt(np.mean(v[1000:] ** 2, axis=0))
    assert np.allclose(rms, 1.0, rtol=0.05), rms                # amplitude = 2 × RMS
    assert np.abs(v).max() < 1.6 * 2.0                           # Schroeder phases: a low crest factor
    assert abs(np.corrcoef(v[1000:, 0], v[1000:, 1])[0, 1]) < 0.5
    with pytest.raises(fm.ParameterError, match="multisine must be a finite number >= 0"):
        run_experiment("case2", multisine=-1.0)


def test_identify_says_what_it_does_on_stderr_unless_quiet(tmp_path, capsys, quick_quiet):
    """Progress lines on stderr (each pass, each accepted step), stdout keeps the results; --quiet: none."""
    argv = _quick_argv(tmp_path)
    assert identify_main([*argv, "--out", str(tmp_path / "a")]) == 0
    cap = capsys.readouterr()
    lines = cap.err.splitlines()
    assert lines[0].startswith("identify: [") and "fitting ks, bs, ka" in lines[0]
    assert any("full pass:" in ln for ln in lines) and any("step 1: cost" in ln for ln in lines)
    assert "identify: [" not in cap.out and "files written:" in cap.out
    code, _, out, err = quick_quiet       # the same command line with --quiet (the quick fit's run)
    assert code == 0 and err == "" and out == ""
