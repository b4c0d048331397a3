"""The paper-reproduction report runs end to end and states what it must."""

import csv
import subprocess
import sys
from pathlib import Path

import numpy as np

import flexarm_mj as fm

ROOT = Path(__file__).resolve().parents[1]


def test_report_script_runs(tmp_path):
    out = tmp_path / "r"
    p = subprocess.run([sys.executable, str(ROOT / "experiments" / "reproduce_paper.py"), "--out", str(out)],
                       capture_output=True, text=True, timeout=400)
    assert p.returncode == 0, p.stderr
    md = (out / "paper_report.md").read_text()
    for head in ["Eq. 18", "Table 2", "Table 3", "Table 6", "Table 7", "Table 8", "Table 9", "Feedforward",
                 "Peak currents", "convergence"]:
        assert head in md
    rows = list(csv.DictReader(open(out / "paper_tables.csv")))
    t2 = [r for r in rows if r["table"] == "Table 2" and r["controller"] == "pd" and r["model"] == "printed"]
    assert len(t2) == 4 and all(abs(float(r["rel_diff_pct"])) < 0.5 for r in t2)
    assert not list(out.glob(".tmp-*"))


def test_table6_figures_belong_to_the_tables78_heading():
    paper = np.array([0.009184, 0.01031, -0.007565, 0.02743])
    gaps = {}
    for v in ["L2_0.10_M2_0.05", "L2_0.05_M2_0.1"]:
        r = fm.simulate("case2", "pd", params=fm.variant(v), model="printed")
        gaps[v] = np.max(np.abs(-r.max_error()[[0, 2, 4, 6]] / paper - 1))
    assert gaps["L2_0.05_M2_0.1"] < 0.005 < gaps["L2_0.10_M2_0.05"]
