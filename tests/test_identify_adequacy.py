"""The identification's adequacy test: a fit the model does not explain says so, and the header.

Foreign logs (``tests/data/foreign_*.csv``, written by ``experiments/foreign_logs.py``): 1 s of a
plant that is not the package's engines (the arm's equations under scipy's LSODA, its own
drive, friction and delay), tracking the quick log's run of ``QUICK_TRUTH``; σ = 1 count.
"""

import json
import math

import numpy as np
import pytest

import flexarm_mj as fm
from flexarm_mj.cli.identify import main as identify_main
from flexarm_mj.ident.adequacy import adequacy
from flexarm_mj.ident.log import LabLog

from test_identify import DATA, NOMINAL, QUICK_LOG, QUICK_TRUTH

FREE3 = ("ks", "bs", "ka")


def _cli(tmp_path, log, *extra):
    out = tmp_path / "id"
    code = identify_main([str(log), "--free", ",".join(FREE3), "--window", "0.2", "--out", str(out), "--quiet",
                          *extra])
    return code, out


def _known(tmp_path):
    p = tmp_path / "known.toml"
    p.write_text('variant = "L2_0.05_M2_1"\n')
    return p


def test_adequacy_passes_white_residuals_and_fails_correlated_ones():
    rng = np.random.default_rng(0)
    white = np.round(rng.normal(0, 1, (2000, 4)) + rng.uniform(-0.5, 0.5, (2000, 4)))
    a = adequacy(white - white.mean(0), 200, 1.0, True)
    assert a.ok, a.failures
    drift = white + 3.0 * np.sin(np.arange(2000) / 30.0)[:, None]
    b = adequacy(drift, 200, 1.0, True)
    assert not b.ok and any("not white" in s for s in b.failures) and any("RMS" in s for s in b.failures)
    c = adequacy(white, 200, 1.0, False)
    assert not c.ok and c.failures == ["the fit did not converge"]


def test_an_extra_sample_of_delay_is_a_misfit_exit_1_and_no_parameter_file(tmp_path, capsys):
    log = fm.read_log(QUICK_LOG)
    shifted = LabLog(log.t[:-1], log.counts[:-1], log.i_cmd[1:], log.counts_per_rev, log.rate, log.current_loop_hz,
                     source="the quick log, commands one sample early")
    path = fm.write_log(shifted, tmp_path / "delay.csv")
    code, out = _cli(tmp_path, path, "--params", str(_known(tmp_path)))
    err = capsys.readouterr().err
    assert code == 1, err
    assert sorted(p.name for p in out.iterdir()) == ["fit.png", "identification.json", "report.md"]
    report = (out / "report.md").read_text().splitlines()
    assert report[0].startswith("**The model does not explain the log:**") and "Ljung–Box" in report[0]
    res = json.loads((out / "identification.json").read_text())
    assert not res["adequate"] and not any(res["identifiable"].values())
    assert "(invalid)" in (out / "report.md").read_text()
    assert "does not explain" in err
    # told the delay, the same log is explained again
    code, out2 = _cli(tmp_path / "b", path, "--params", str(_known(tmp_path)), "--delay", "1")
    res2 = json.loads((out2 / "identification.json").read_text())
    assert code == 0 and res2["adequate"], res2["adequacy"]
    for k in FREE3:
        lo, hi = res2["ci95"][k]
        assert lo <= getattr(QUICK_TRUTH, k) <= hi, (k, lo, hi)


def test_header_round_trip_and_identify_starts_from_its_known_parameters(tmp_path, capsys):
    log = fm.read_log(QUICK_LOG).slice(0.0, 0.5)
    known = LabLog(log.t, log.counts, log.i_cmd, log.counts_per_rev, log.rate, log.current_loop_hz,
                   source="known", case="case2", known_params=NOMINAL.as_dict(), noise_counts=1.0)
    for suffix in (".csv", ".npz"):
        back = fm.read_log(fm.write_log(known, tmp_path / f"k{suffix}"))
        assert (back.case, back.known_params, back.drive, back.delay_samples, back.noise_counts) == \
               ("case2", NOMINAL.as_dict(), "lag", 0, 1.0)
    path = tmp_path / "k.csv"
    code = identify_main([str(path), "--free", "ka", "--window", "0.1", "--out", str(tmp_path / "o")])
    cap = capsys.readouterr()
    assert code == 0, cap.err
    assert "starting from the log header's known parameters" in cap.out
    assert fm.load_params(tmp_path / "o" / "identified.toml").L2 == NOMINAL.L2
    # a --params file that contradicts the header on a fixed parameter: one warning line
    bad = tmp_path / "bad.toml"
    bad.write_text('variant = "L2_0.05_M2_1"\nM2 = 1.2\n')
    code = identify_main([str(path), "--free", "ka", "--window", "0.1", "--params", str(bad),
                             "--out", str(tmp_path / "o2"), "--quiet"])
    err = capsys.readouterr().err.strip().splitlines()
    warn = [s for s in err if s.startswith("warning:")]
    assert len(warn) == 1 and "M2" in warn[0] and "ka" not in warn[0]


def test_bad_recorder_header_is_one_line_exit_2(tmp_path, capsys):
    path = fm.write_log(fm.read_log(QUICK_LOG).slice(0, 0.05), tmp_path / "h.csv")
    text = path.read_text().replace("# version = 1", "# version = 1\n# drive = pid")
    path.write_text(text)
    code = identify_main([str(path), "--out", str(tmp_path / "o")])
    err = capsys.readouterr().err.strip().splitlines()
    assert code == 2 and len(err) == 1 and "drive = 'pid'" in err[0]
    assert not (tmp_path / "o").exists()


FOREIGN = {"lag": True, "pi": None, "friction": False, "delay": False}


@pytest.mark.parametrize("kind", sorted(FOREIGN))
def test_foreign_logs_either_hold_every_interval_or_end_with_the_misfit_verdict(tmp_path, kind):
    path = DATA / f"foreign_{kind}.csv"
    code, out = _cli(tmp_path, path, "--params", str(_known(tmp_path)))
    res = json.loads((out / "identification.json").read_text())
    held = {k: res["ci95"][k][0] <= getattr(QUICK_TRUTH, k) <= res["ci95"][k][1] for k in FREE3}
    if code == 0:
        assert res["adequate"] and all(held.values()), (held, res["values"])
        assert (out / "identified.toml").exists()
    else:
        assert code == 1 and not res["adequate"] and not (out / "identified.toml").exists()
    if FOREIGN[kind] is not None:          # lag: the package's model, must be explained; friction, delay: must not
        assert res["adequate"] is FOREIGN[kind], res["adequacy"]


def test_coulomb_friction_freed_on_the_friction_log_comes_back_and_explains_it(tmp_path):
    out = tmp_path / "fc"
    code = identify_main([str(DATA / "foreign_friction.csv"), "--free", "ks,bs,ka,fc1,fc2", "--window", "0.1",
                          "--coulomb", "0.2,0.2", "--params", str(_known(tmp_path)), "--out", str(out), "--quiet"])
    res = json.loads((out / "identification.json").read_text())
    assert code == 0 and res["adequate"], res["adequacy"]
    truth = {**QUICK_TRUTH.as_dict(), "fc1": 0.4, "fc2": 0.15}       # experiments/foreign_logs.py's friction log
    for k in ("fc1", "fc2"):
        assert abs(res["values"][k] / truth[k] - 1) < 0.15, (k, res["values"][k])
    for k in res["free"]:
        assert res["ci95"][k][0] <= truth[k] <= res["ci95"][k][1], (k, res["ci95"][k], truth[k])
    fitted = fm.load_params(out / "identified.toml")                # the friction is an arm parameter now
    assert (fitted.fc1, fitted.fc2) == (res["values"]["fc1"], res["values"]["fc2"])


def test_known_coulomb_friction_from_params_is_the_replays():
    from flexarm_mj.ident.fit import replay_vector
    from flexarm_mj.ident.model import REPLAY_FIELDS

    known = QUICK_TRUTH.replace(fc1=0.4, fc2=0.15)
    v = dict(zip(REPLAY_FIELDS, replay_vector(known)))
    assert (v["fc1"], v["fc2"], v["ks"]) == (0.4, 0.15, known.ks)
    v = dict(zip(REPLAY_FIELDS, replay_vector(known, (0.2, 0.0))))          # coulomb= replaces them
    assert (v["fc1"], v["fc2"]) == (0.2, 0.0)
    with pytest.raises(fm.ParameterError, match="coulomb"):
        replay_vector(known, (-0.1, 0.0))


def test_coulomb_option_refusals(tmp_path, capsys):
    code = identify_main([str(QUICK_LOG), "--free", "ks,fc1", "--out", str(tmp_path / "o")])
    err = capsys.readouterr().err
    assert code == 2 and "fc1" in err and "start at 0" in err
    code = identify_main([str(QUICK_LOG), "--coulomb", "0.1", "--out", str(tmp_path / "o")])
    assert code == 2 and "coulomb" in capsys.readouterr().err
    assert not (tmp_path / "o").exists()


@pytest.mark.slow
def test_a_case2_log_without_params_or_header_parameters_ends_as_a_misfit(tmp_path, capsys):
    """The quick log carries no case and no known parameters: the fit starts from Table 1 (L2 = 0.8 m
    against the arm's 0.05 m) and must not hand back a parameter file."""
    out = tmp_path / "t1"
    code = identify_main([str(QUICK_LOG), "--free", "ks,bs,ka,bv,M2", "--window", "0.1", "--out", str(out)])
    cap = capsys.readouterr()
    assert code == 1, cap.err
    assert "no known parameters in the log header: starting from Table 1" in cap.out
    assert not (out / "identified.toml").exists() and (out / "report.md").exists()
    res = json.loads((out / "identification.json").read_text())
    assert not res["intervals_valid"] and not any(res["identifiable"].values())


def test_the_pi_drive_modelled_on_a_slow_pi_loop_log_holds_every_interval(tmp_path):
    """``foreign_pi200.csv``: the PI loop at 200 Hz (its back-EMF response 10× the 2 kHz one's).
    With ``--drive pi`` every interval holds and the fit is better than the lag model's."""
    path = DATA / "foreign_pi200.csv"
    res = {d: fm.identify(path, FREE3, NOMINAL, window=0.2, drive=d) for d in ("lag", "pi")}
    pi = res["pi"]
    assert pi.adequate and pi.drive == "pi", pi.adequacy.failures
    for k in FREE3:
        assert pi.ci95[k][0] <= getattr(QUICK_TRUTH, k) <= pi.ci95[k][1], (k, pi.ci95[k])
    assert pi.cost < res["lag"].cost
    assert abs(pi.values["ka"] / QUICK_TRUTH.ka - 1) < abs(res["lag"].values["ka"] / QUICK_TRUTH.ka - 1)


def test_drive_refusals(tmp_path, capsys):
    log = fm.read_log(QUICK_LOG)
    ideal = LabLog(log.t, log.counts, log.i_cmd, log.counts_per_rev, log.rate, 0.0)
    path = fm.write_log(ideal, tmp_path / "ideal.csv")
    code = identify_main([str(path), "--drive", "pi", "--out", str(tmp_path / "o")])
    err = capsys.readouterr().err
    assert code == 2 and "current_loop_hz > 0" in err and not (tmp_path / "o").exists()
    with pytest.raises(fm.ParameterError, match="drive must be one of lag, pi"):
        fm.identify(QUICK_LOG, FREE3, NOMINAL, drive="pid")
