"""A newcomer's first hour (issue 22): commands that leave each other's outputs in place, README
statements checked against the code and runs, the example sweep spec, the MJCF in other parsers."""

from __future__ import annotations

import hashlib
import json
import re
from pathlib import Path

import numpy as np
import pytest

import flexarm_mj as fm
from flexarm_mj import run

ROOT = Path(__file__).resolve().parents[1]
README = (ROOT / "README.md").read_text()


def _digests(folder: Path) -> dict[str, str]:
    return {p.name: hashlib.sha256(p.read_bytes()).hexdigest() for p in folder.iterdir() if p.is_file()}


def test_two_commands_into_one_folder_leave_the_first_in_place(tmp_path):
    """Two controllers, one folder: the second command adds its files and touches none of the first's."""
    common = ["case1", "--engine", "analytic", "--duration", "0.3", "--rerun", "--quiet", "--out", str(tmp_path)]
    assert run.main([*common, "--controller", "pd"]) == 0
    first = _digests(tmp_path)
    assert {"case1_T0.3_corrected_pd_analytic.npz", "case1_T0.3_corrected_pd_analytic_summary.json",
            "case1_T0.3_corrected_pd_analytic.rrd"} <= set(first)
    assert run.main([*common, "--controller", "gc"]) == 0
    second = _digests(tmp_path)
    assert {k: second[k] for k in first} == first            # every earlier file still there, byte for byte
    new = set(second) - set(first)
    assert {"case1_T0.3_corrected_gc_analytic.npz", "case1_T0.3_corrected_gc_analytic_summary.json",
            "case1_T0.3_corrected_gc_analytic.rrd"} <= new
    s1 = json.loads((tmp_path / "case1_T0.3_corrected_pd_analytic_summary.json").read_text())
    s2 = json.loads((tmp_path / "case1_T0.3_corrected_gc_analytic_summary.json").read_text())
    assert [r["controller"] for r in s1["runs"]] == ["pd"] and [r["controller"] for r in s2["runs"]] == ["gc"]


@pytest.mark.parametrize("extra", [[], ["--noise", "1"], ["--seed", "3"], ["--rate", "500"], ["--delay"],
                                   ["--duration", "5"], ["--engine", "mujoco"], ["--ideal-current-loop"],
                                   ["--encoder-counts", "none"]])
def test_output_names_differ_with_every_physics_setting(extra):
    """Each flag that changes a run changes the output stem (the default stem is the README's)."""
    def stem(argv):
        args = run.build_parser().parse_args(argv)
        changes = {k: getattr(args, k) for k in ("L2", "M2") if getattr(args, k) is not None}
        return run.run_stem(run.output_name(args, fm.get_case(args.case), changes), args)

    base = stem(["case2", "--controller", "lab"])
    assert base == "case2_L2_0.05_M2_1_corrected_lab"
    if extra:
        assert stem(["case2", "--controller", "lab", *extra]) != base


def test_readme_table_of_outputs_matches_the_names():
    """The README's command → files table names the files :func:`run.output_name` gives."""
    for argv, stem in [(["case2", "--render"], "case2_L2_0.05_M2_1_corrected_all"),
                       (["case2", "--controller", "lab", "--rerun"], "case2_L2_0.05_M2_1_corrected_lab"),
                       (["case1", "--controller", "pd", "--engine", "analytic"], "case1_corrected_pd_analytic")]:
        args = run.build_parser().parse_args(argv)
        assert run.run_stem(run.output_name(args, fm.get_case(args.case), {}), args) == stem
        assert f"{stem}_summary.json" in README, stem


def test_paper_report_opens_with_a_summary_and_states_its_sign():
    """reproduce_paper's report on a store of synthetic runs (no physics): the summary comes first,
    its counts follow the data, and every table of figures says it is in the paper's sign x − x̃."""
    import importlib.util

    from flexarm_mj import paper
    from flexarm_mj.analysis import eq18, reproduction as R
    from flexarm_mj.names import POS

    spec = importlib.util.spec_from_file_location("reproduce_paper", ROOT / "experiments" / "reproduce_paper.py")
    rp = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(rp)
    rng = np.random.default_rng(0)
    runs = R.Runs()
    for job in R.all_jobs():
        runs.results[job] = {"job": job, "max": rng.uniform(-0.03, 0.03, 8), "iae": rng.uniform(0.1, 1, 8),
                             "iae15": rng.uniform(0.01, 0.1, 8), "ipk": rng.uniform(1, 2, 2), "tpk": rng.uniform(1, 2, 2)}
    exact = 0
    for table, (case, var) in paper.TABLE_CASE.items():     # the printed PD rows reproduce the paper exactly
        runs.results[(case, var, "pd", "printed", "physical", None)]["max"][POS] = -np.array(paper.ERRORS[table]["pd"])
        exact += 4
    md, _ = rp.report(runs, eq18.eq18_comparison(n_scan=3))
    sections = re.findall(r"^## (.+)$", md, flags=re.M)
    assert sections[0] == "Summary"
    n = int(re.search(r"\*\*Tables 2–6\*\* \((\d+) figures", md).group(1))
    within1 = int(re.search(r"reproduce (\d+) within 1 %", md).group(1))
    assert n == 3 * 4 * len(paper.TABLE_CASE) and exact <= within1 < n
    for table in paper.TABLE_CASE:
        head = md.index(f"## {table}: highest error")
        assert "paper's sign, x − x̃" in md[head:head + 300]
