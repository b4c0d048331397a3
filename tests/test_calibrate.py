"""``python -m flexarm_mj calibrate``: a misfit log stops after the identification (exit 1, no
parameters, no design), bad input is one line before any output, and (slow) a whole calibration
writes its files together, the design on the estimates, runnable with ``run --design-params``.
"""

import json

import pytest

from flexarm_mj.cli.calibrate import OUTPUTS, main as calibrate_main

from test_identify import DATA, QUICK_LOG, QUICK_TRUTH

FREE3 = "ks,bs,ka"


def test_a_misfit_log_stops_after_the_identification_exit_1_no_parameters_no_design(tmp_path, capsys):
    out = tmp_path / "cal"
    out.mkdir()
    (out / "design.json").write_text("{}\n")           # an earlier calibration's file: not left to mix
    code = calibrate_main([str(DATA / "foreign_friction.csv"), "--free", FREE3, "--window", "0.2", "--out", str(out),
                           "--quiet"])
    err = capsys.readouterr().err
    assert code == 1, err
    assert sorted(p.name for p in out.iterdir()) == ["fit.png", "identification.json", "report.md"]
    assert (out / "report.md").read_text().startswith("**The model does not explain the log:**")
    res = json.loads((out / "identification.json").read_text())
    assert not res["adequate"] and not any(res["identifiable"].values())
    assert "does not explain" in err


@pytest.mark.parametrize("argv, message", [
    ([str(QUICK_LOG), "--free", FREE3], "does not name its case"),
    ([str(DATA / "foreign_lag.csv"), "--free", FREE3, "--case", "case1"], "contradicts the log's header"),
    ([str(DATA / "foreign_lag.csv"), "--free", FREE3, "--require", "e1_max=1e-4,yield=2"], "yield"),
    ([str(DATA / "foreign_lag.csv"), "--free", FREE3, "--require", "e9=1"], "unknown"),
    ([str(DATA / "foreign_lag.csv"), "--free", FREE3, "--draws", "0"], "--draws"),
])
def test_bad_input_is_one_line_exit_2_and_nothing_written(tmp_path, capsys, argv, message):
    out = tmp_path / "cal"
    code = calibrate_main([*argv, "--out", str(out)])
    err = capsys.readouterr().err
    assert code == 2 and message in err and len(err.strip().splitlines()) == 1, err
    assert not out.exists()


def test_run_design_params_is_for_the_lab_controller_only(tmp_path, capsys):
    from flexarm_mj.cli.run import main as run_main

    p = tmp_path / "d.toml"
    p.write_text("ks = 500.0\n")
    code = run_main(["case2", "--controller", "pd", "--design-params", str(p), "--out", str(tmp_path / "r")])
    err = capsys.readouterr().err
    assert code == 2 and "--design-params: for --controller lab only" in err, err


@pytest.mark.slow
def test_calibrate_writes_the_design_on_the_estimates_and_run_takes_it(tmp_path, capsys):
    known = tmp_path / "known.toml"
    known.write_text('variant = "L2_0.05_M2_1"\n')
    out = tmp_path / "cal"
    code = calibrate_main([str(QUICK_LOG), "--free", FREE3, "--window", "0.2", "--params", str(known), "--case", "case2",
                           "--draws", "2", "--out", str(out)])
    cap = capsys.readouterr()
    assert code == 0, cap.err
    assert sorted(p.name for p in out.iterdir()) == sorted(OUTPUTS)
    assert "step 4/4" in cap.err and "verdict:" in cap.out
    ident = json.loads((out / "identification.json").read_text())
    design = json.loads((out / "design.json").read_text())
    cal = json.loads((out / "calibration.json").read_text())
    for k in FREE3.split(","):      # designed on the estimates, which hold the truth
        assert design["params"][k] == ident["values"][k]
        lo, hi = ident["ci95"][k]
        assert lo <= getattr(QUICK_TRUTH, k) <= hi
    assert design["structure"] == "integral" and design["case"] == "case2"
    assert len(cal["margins"]) == 1 + 2 ** 3 and cal["monte_carlo"]["runs"] == 2
    report = (out / "report.md").read_text().splitlines()
    assert report[2].startswith("**Verdict:** " + cal["verdict"].split(":")[0])
    assert any(line.startswith("**Predicted yield:**") for line in report)
    # the design made here, run elsewhere: the same gains as a design on those parameters
    import flexarm_mj as fm
    from flexarm_mj.cli.flags import load_design_params

    p = load_design_params(out / "design.json", None)
    r = fm.simulate("case2", "lab", "analytic", params=QUICK_TRUTH, duration=1.0, noise=1.0, design_params=p)
    assert r.t[-1] == pytest.approx(1.0)


def test_run_outputs_of_a_design_made_elsewhere_carry_its_digest():
    import flexarm_mj as fm
    from flexarm_mj.cli.run import build_parser, output_name, params_digest

    case = fm.get_case("case2")
    args = build_parser().parse_args(["case2", "--controller", "lab"])
    plain = output_name(args, case, {})
    args.design = case.default_params().replace(ks=500.0)
    named = output_name(args, case, {})
    assert named != plain and f"design_{params_digest(args.design)}" in named
