"""Log-reading faults: each malformed or unusual log is read or refused with one line that names the
file (and the line) and says what was found; nothing leaks a numpy warning or a foreign error."""

import json
import os
import warnings
from pathlib import Path

import numpy as np
import pytest

import flexarm_mj as fm
from flexarm_mj.ident.fit import check_setup
from flexarm_mj.ident.log import read_log

DATA = Path(__file__).parent / "data" / "ident_case2_mujoco_1s.csv"


@pytest.fixture(scope="module")
def base():
    return DATA.read_text()


def _write(tmp_path, name, text):
    p = tmp_path / name
    p.write_text(text, encoding="utf-8")
    return p


def _refused(path, *needles, **kw):
    with warnings.catch_warnings():
        warnings.simplefilter("error")          # a leaked RuntimeWarning fails the test
        with pytest.raises(fm.ParameterError) as e:
            read_log(path, **kw)
    msg = str(e.value)
    assert "\n" not in msg and str(path) in msg, msg
    for n in needles:
        assert n in msg, msg
    return msg


def test_a_last_line_cut_inside_a_number_is_refused_naming_the_line(tmp_path, base):
    cut = _write(tmp_path, "cut.csv", base.rstrip("\n")[:-7])
    n_lines = len(base.rstrip("\n").splitlines())
    _refused(cut, f"line {n_lines}", "cut short")


def _cut_row(base, line_no, column, keep):
    """``base`` with field ``column`` of its line ``line_no`` (1-based) cut to its first ``keep`` characters."""
    lines = base.splitlines(True)
    f = lines[line_no - 1].split(",")
    f[column] = f[column][:keep]
    lines[line_no - 1] = ",".join(f)
    return "".join(lines)


def test_a_count_cut_short_inside_the_log_is_refused_naming_the_line(tmp_path, base, capsys):
    from flexarm_mj.cli import identify

    line = 601                                   # thM1_counts 2522 → 25, t = 0.594 s
    assert base.splitlines()[line - 1].split(",")[3] == "2522"
    p = _write(tmp_path, "cut.csv", _cut_row(base, line, 3, 2))
    _refused(p, f"line {line}", "thM1_counts = 25 ", "cut short")
    # the command: exit 2, one line naming the file and the line, nothing written
    out = tmp_path / "id"
    assert identify.main([str(p), "--out", str(out), "--quiet"]) == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and str(p) in err and f"line {line}" in err, err
    assert not out.exists()
    # a row with a field missing inside the log, and an emptied count
    lines = base.splitlines(True)
    lines[line - 1] = lines[line - 1].replace(",2522,", ",", 1)
    _refused(_write(tmp_path, "short.csv", "".join(lines)), f"line {line}", "10 values for 11 columns")
    _refused(_write(tmp_path, "empty.csv", _cut_row(base, line, 3, 0)), f"line {line}", "not a number")


def test_a_motion_is_not_taken_for_a_lone_reading():
    from flexarm_mj.ident.log import LONE_FACTOR, _lone_reading

    t = np.arange(200.0)
    rng = np.random.default_rng(0)
    for s in np.linspace(90, 91, 11):           # a kink of velocity (an impact) or a step of acceleration,
        for A in (1e1, 1e2, 1e3, 1e5):             # at every phase: the motions most like a lone reading
            assert _lone_reading(np.round(A * np.maximum(t - s, 0))) is None
            assert _lone_reading(np.round(0.5 * A * np.maximum(t - s, 0) ** 2 + 3e4 * t)) is None
    x = np.round(40.0 * t + 0.02 * t ** 2 + rng.normal(0, 3, t.size))
    assert _lone_reading(x, 3.0) is None
    # a lone reading just above the threshold is found, on its row; one well below it is not
    thr = LONE_FACTOR * 2.0 * (0.5 * 16 / 6)
    y = np.round(40.0 * t + 0.02 * t ** 2)
    for e, row in ((1.05 * thr, 120), (0.5 * thr, None)):
        z = y.copy()
        z[120] += e
        assert _lone_reading(z) == row


def test_a_whole_header_number_written_as_a_float_is_read(tmp_path, base):
    log = read_log(_write(tmp_path, "v.csv", base.replace("# version = 1\n", "# version = 1.0\n")))
    assert log.t.size == read_log(DATA).t.size
    _refused(_write(tmp_path, "v15.csv", base.replace("# version = 1\n", "# version = 1.5\n")),
             "'version'", "'1.5'", "not a whole number")


def test_a_utf8_byte_order_mark_is_not_content(tmp_path, base):
    log = read_log(_write(tmp_path, "bom.csv", "\ufeff" + base))
    np.testing.assert_array_equal(log.counts, read_log(DATA).counts)


def test_epoch_timestamps_pass_the_spacing_test(tmp_path, base):
    lines = base.splitlines(True)
    head = [s for s in lines if s.startswith("#")]
    rest = [s for s in lines if not s.startswith("#")]
    rows = [f"{1.7e9 + float(s.split(',', 1)[0]):.9f}," + s.split(",", 1)[1] for s in rest[1:]]
    log = read_log(_write(tmp_path, "epoch.csv", "".join(head + rest[:1] + rows)))
    assert log.t[0] == pytest.approx(1.7e9) and log.rate == 1000.0
    # a real gap is still refused
    rows[500] = f"{1.7e9 + 0.5004:.9f}," + rows[500].split(",", 1)[1]
    _refused(_write(tmp_path, "gap.csv", "".join(head + rest[:1] + rows)), "line", "not 1/rate_hz")


def test_an_absurd_noise_is_refused_before_any_fit(tmp_path, base):
    p = _write(tmp_path, "n.csv", base.replace("# source", "# noise_counts = 1e300\n# source"))
    _refused(p, "noise_counts", "1e+300", "revolution")
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        with pytest.raises(fm.ParameterError, match="noise = 1e[+]300 counts"):
            check_setup(DATA, free=("ks",), window=0.2, noise=1e300)
        with pytest.raises(fm.ParameterError, match="noise = 1e[+]300 counts"):
            fm.simulate("case1", "lab", duration=0.01, noise=1e300)


def test_too_few_windows_names_the_log():
    with pytest.raises(fm.ParameterError, match="whole windows.*ident_case2_mujoco_1s.csv"):
        check_setup(DATA, free=("ks",), window=0.5)


@pytest.mark.skipif(not hasattr(os, "mkfifo"), reason="no FIFOs here")
def test_a_fifo_or_a_device_says_what_it_is(tmp_path):
    fifo = tmp_path / "log.csv"
    os.mkfifo(fifo)
    _refused(fifo, "is a FIFO")
    if os.path.exists("/dev/null"):
        _refused(Path("/dev/null"), "is a character device")


def test_a_complex_npz_column_is_refused(tmp_path):
    log = read_log(DATA)
    cols = dict(log.columns())
    cols["i1_cmd"] = cols["i1_cmd"] + 1j
    p = tmp_path / "c.npz"
    np.savez(p, header=np.array(json.dumps(log.header())), **cols)
    _refused(p, "i1_cmd", "complex")


def test_a_replay_that_is_not_finite_names_the_log():
    import types

    from flexarm_mj.ident import fit

    prob = types.SimpleNamespace(log=types.SimpleNamespace(path="/data/run7.csv"), evaluate=lambda s, p: None)
    with pytest.raises(fm.ParameterError, match=r"replay of the log '/data/run7.csv' .*not finite"):
        fit._levenberg_marquardt(prob, np.ones(1), None, 3, 1e-3)
