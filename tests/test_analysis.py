"""The analyses inside the package, in-process on a few runs: the Eq. 18 comparison, Table 2, the Table 6
variant decision, the feedforward verdict, the Table 8 label match, the CLI summary builder, and the
report template rendered from a store of runs."""

import copy
import importlib.util
import re
from pathlib import Path

import numpy as np
import pytest

import flexarm_mj as fm
from flexarm_mj.model import paper
from flexarm_mj.studies import eq18, reproduction as R, tables as T
from flexarm_mj.analysis import summary as S
from flexarm_mj.model.metrics import metric_window
from flexarm_mj.names import POS

ROOT = Path(__file__).resolve().parents[1]


def test_metric_window_rule():
    assert metric_window(20.0) == (15.0, 20.0)
    assert metric_window(4.0) == (3.0, 4.0)
    assert metric_window(40.0) == (30.0, 40.0)


@pytest.fixture(scope="module")
def runs():
    """One store of real jobs (each run on first use) for the tests that read real runs: Table 2's
    printed PD job serves both its row and the feedforward verdict (a job is a pure function of its key)."""
    return R.Runs()


@pytest.fixture(scope="module")
def eq18_cmp():
    """eq18_comparison(n_scan=3), computed once (a pure function of n_scan)."""
    return eq18.eq18_comparison(n_scan=3)


def test_eq18_signs_and_main_entries(eq18_cmp):
    cmp = copy.deepcopy(eq18_cmp)
    sim = cmp.row(f"printed @ {eq18.SIM_POINT}")
    assert sim["signs_equal"] == 16 and sim["main_gap_pct"] < 0.5
    assert cmp.corrected_eq18_unstable
    # the corrected design, sign flipped, agrees on the position gains and not on the motor velocities
    co = cmp.row(f"corrected @ {eq18.SIM_POINT}")
    assert co["main_signs_equal"] == 4
    entry = {e["name"]: e for e in cmp.entries}
    assert np.sign(entry["k11"]["corrected_pi2_flipped"]) == np.sign(entry["k11"]["paper"])
    assert np.sign(entry["k16"]["corrected_pi2_flipped"]) != np.sign(entry["k16"]["paper"])


def test_table2_pd_row_printed_model_within_half_percent(runs):
    rows = R.table_rows(runs, tables=["Table 2"], controllers=["pd"], columns=["printed"])
    assert [r["error"] for r in rows] == ["e1", "e3", "e5", "e7"]
    assert all(abs(r["rel_pct"]) < 0.5 for r in rows), rows
    # figures in the paper's sign: e1 > 0 where gravity makes θ1 > θ̃1
    assert rows[0]["ours"] > 0 and np.isclose(rows[0]["paper"], paper.ERRORS["Table 2"]["pd"][0])


def test_table6_figures_belong_to_the_tables78_heading(runs):
    d = R.table6_variant(runs)
    assert d["matches"] == "L2_0.05_M2_0.1" and d["misprint"] == "L2_0.10_M2_0.05"
    assert d["alternative_gap_pct"] < 0.5 < d["caption_gap_pct"]


def test_feedforward_verdict_fields_on_table2(runs):
    v = R.feedforward_verdict(runs, tables=["Table 2"])
    assert v["n"] == 4 and len(v["rows"]) == 4
    t2 = paper.ERRORS["Table 2"]
    assert [r["paper"] for r in v["rows"]] == [a - b for a, b in zip(t2["pd_ff"], t2["pd"])]
    assert v["n_big"] == 1  # only e7 changes by ≥ 5e-5 rad
    pd = runs.figures("case1", None, "pd", "printed")
    for ff in R.FEEDFORWARDS:
        d = runs.figures("case1", None, "pd_ff", "printed", ff) - pd
        assert np.allclose([r[ff] for r in v["rows"]], d, rtol=0, atol=0)
        assert v["reproduces"][ff] == (v["big_signs"][ff] == v["n_big"] and v["median_gap"][ff] < R.BIG_CHANGE)
    # measured: the physical g/kt has the sign of Table 2's e7 change, the literal Eq. 14 readings do not
    assert v["big_signs"] == {"physical": 1, "eq14": 0, "eq14_minv": 0} and v["best"] == "physical"


def _fake_table8_runs(perm):
    """A store whose case-2 printed IAE rows are Table 8's printed rows, permuted: ours[perm[k]] = paper[k]."""
    runs = R.Runs()
    for c, (_, var) in enumerate(paper.TABLE8["columns"]):
        for ctrl in R.CONTROLLERS:
            iae = np.ones(8)
            iae[np.array(POS)[list(perm)]] = paper.TABLE8[ctrl][c]
            runs.results[("case2", var, ctrl, "printed", "physical", None)] = {"iae": iae}
    return runs


@pytest.mark.parametrize("perm, swapped", [((0, 1, 2, 3), False), ((0, 2, 1, 3), True)])
def test_table8_label_match(perm, swapped):
    lab = T.table8_labels(_fake_table8_runs(perm))
    assert lab["e3_e5_swapped"] is swapped
    assert lab["best"] == {e: R.ERRORS_TABULATED[perm[k]] for k, e in enumerate(R.ERRORS_TABULATED)}


def test_cli_summary_builder_short_runs():
    runs = [fm.simulate("case1", "pd", engine=e, duration=0.2) for e in ("analytic", "mujoco")]
    summary, lines = S.build_summary("case1", "case1_corrected", "corrected", 0.2, fm.ArmParams(), runs, ["a", "b"])
    assert list(summary) == ["case", "name", "model", "duration_s", "window_s", "params", "runs",
                             "engine_difference", "units"]
    assert summary["window_s"] == pytest.approx([0.15, 0.2])
    e = summary["runs"][0]
    assert e["npz"] == "a" and list(e["max_error"]) == [f"e{k}" for k in range(1, 9)]
    assert np.allclose(list(e["max_error"].values()), runs[0].max_error((0.15, 0.2)))
    d = summary["engine_difference"][0]
    assert d["controller"] == "pd" and max(d["max_abs_dtheta_rad"]) < 1e-3
    assert np.allclose(d["max_abs_dtheta_rad"], np.abs(runs[0].x[:, POS] - runs[1].x[:, POS]).max(0))
    assert "t ∈ [0.15, 0.2] s" in lines[0] and any(line.startswith("pd         max|Δθ|") for line in lines)
    # case 3: the mean link-2 speed over the window
    r3 = fm.simulate("case3", "voltage", duration=0.4)
    s3, l3 = S.build_summary("case3", "c3", "corrected", 0.4, r3.params, [r3])
    lo, hi = metric_window(0.4)
    m = (r3.t >= lo) & (r3.t <= hi)
    assert s3["runs"][0]["mean_link2_speed_rad_s"] == pytest.approx(r3.x[m, 3].mean())
    assert s3["engine_difference"] == [] and any("mean link-2 speed" in line for line in l3)


def _load_script(name):
    spec = importlib.util.spec_from_file_location(name, ROOT / "experiments" / f"{name}.py")
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    return mod


def test_report_template_renders_every_section_from_a_store(eq18_cmp):
    """The reproduce_paper template on a store of synthetic runs (no physics): every section, the CSV,
    and the verdict sentences follow the fields (here the Table 6 decision flips with the data)."""
    rp = _load_script("reproduce_paper")
    rng = np.random.default_rng(0)
    runs = R.Runs()
    for job in R.all_jobs():
        runs.results[job] = {"job": job, "max": rng.uniform(-0.03, 0.03, 8), "iae": rng.uniform(0.1, 1, 8),
                             "iae15": rng.uniform(0.01, 0.1, 8), "ipk": rng.uniform(1, 2, 2), "tpk": rng.uniform(1, 2, 2)}
    # make the caption's variant the one that matches Table 6
    case, cap = paper.TABLE_CASE["Table 6"]
    runs.results[(case, cap, "pd", "printed", "physical", None)]["max"][POS] = -np.array(paper.ERRORS["Table 6"]["pd"])
    md, rows = rp.report(runs, copy.deepcopy(eq18_cmp))
    for head in ["Eq. 18", "Table 2", "Table 3", "Table 6", "Table 7", "Table 8", "Table 9", "Feedforward",
                 "Peak currents", "convergence"]:
        assert f"## {head}" in md or head in md
    assert f"The figures are {cap}'s" in md
    t2 = [r for r in rows if r[0] == "Table 2" and r[3] == "pd" and r[6] == "printed"]
    assert len(t2) == 4
    csv = rp.csv_text(rows)
    assert csv.splitlines()[0].startswith("table,case,variant")
    assert not re.search(r"\bnan%", md)


@pytest.mark.slow
def test_errata_feedforward_row_matches_the_computed_verdict():
    """docs/errata.md row 13 must say what the package computes (20 runs on the printed model)."""
    v = R.feedforward_verdict(R.Runs())
    row = next(line for line in (ROOT / "docs" / "errata.md").read_text().splitlines() if line.startswith("| 13 |"))
    assert ("none reproduces" in row) == (not v["any_reproduces"])
    names = {"physical": "physical g/kt", "eq14": "printed p_ij", "eq14_minv": "true M⁻¹"}
    assert f"closest: {names[v['best']]}" in row


def test_validation_functions_on_short_runs():
    from flexarm_mj.analysis import validation as V

    mm = V.mass_matrix_check(n=3)
    assert len(mm) == 1 + len(fm.VARIANTS)
    assert all(r["links_rel"] < 1e-9 and r["motors_rel"] < 1e-9 and r["coupling_abs"] < 1e-9 for r in mm)
    assert all(r["body_extra"] > 1e-5 for r in mm)  # rotor 2 as a body adds J to M11: visible
    r = fm.simulate("case1", "pd", engine="mujoco", duration=0.2)
    rt = V.rotor_term(r, r.params)
    assert 0 < rt["dK_after"] <= rt["dK_max"] and rt["K_after"] <= rt["K_max"]
    ps = V.passive_swing(duration=0.05, dts=(1e-4,))
    assert ps["monotone"] and ps["dmax"][V.PASSIVE_MUJOCO] < 1e-5
    assert set(ps["dmax"]) == set(ps["runs"])


@pytest.mark.slow
def test_engine_difference_within_the_cross_validation_bounds():
    from flexarm_mj.analysis import validation as V

    d = V.engine_difference("case2", "pd")
    assert d["d_run"].max() < 1e-3 and d["figures_rel"].max() < 1e-2  # the bounds of issue 3
    assert np.all(d["d_ref_after"] <= d["d_ref_run"]) and d["d_late"].max() <= d["d_run"].max()
