"""Tables 7-9 of the paper against our runs, the Table 8 label match, peak currents and solver
convergence, as functions of a :class:`~flexarm_mj.studies.reproduction.Runs` store returning data."""

from __future__ import annotations

import numpy as np

from flexarm_mj.model import paper
from flexarm_mj.model.metrics import reduction
from flexarm_mj.names import PAPER_GROUPS, POS
from flexarm_mj.studies.eq18 import rel_pct
from flexarm_mj.studies.reproduction import CONTROLLERS, CONVERGENCE_RUNS, ERRORS_TABULATED, TIGHT_TOL, Runs

__all__ = ["TABLE7_SOURCES", "table7_rows", "table8_rows", "table8_labels", "table9_rows", "peak_rows",
           "convergence_rows"]

#: The tables whose figures Table 7's four columns are computed from.
TABLE7_SOURCES = ("Table 3", "Table 4", "Table 5", "Table 6")


def table7_rows(runs: Runs) -> list[dict]:
    """Table 7 (percentage reduction, case 2): printed, from the paper's own tables, and ours.

    Returns
    -------
    list of dict
        ``head, variant, error``; ``paper_pd`` [%], ``from_tables_pd`` [%] = reduction(PD → PD_f) of the
        paper's tables, ``ours_pd`` [%] (printed model); ``paper_pid`` (as printed), ``from_tables_pid`` and
        ``ours_pid`` as fractions (reduction PD → PID_f / 100).
    """
    rows = []
    for c, ((head, var), table) in enumerate(zip(paper.TABLE7["columns"], TABLE7_SOURCES)):
        t = paper.ERRORS[table]
        o_pd, o_pdf, o_pid = (runs.figures("case2", var, ctrl, "printed") for ctrl in CONTROLLERS)
        for k, e in enumerate(ERRORS_TABULATED):
            rows.append({"head": head, "variant": var, "error": e, "paper_pd": paper.TABLE7["PD"][c][k],
                         "from_tables_pd": float(reduction(t["pd"][k], t["pd_ff"][k])),
                         "ours_pd": float(reduction(o_pd[k], o_pdf[k])), "paper_pid": paper.TABLE7["PID"][c][k],
                         "from_tables_pid": float(reduction(t["pd"][k], t["pid_ff"][k]) / 100),
                         "ours_pid": float(reduction(o_pd[k], o_pid[k]) / 100)})
    return rows


def table8_rows(runs: Runs) -> list[dict]:
    """Table 8 (IAE, case 2): ``head, variant, controller, error, paper, ours`` (IAE over [0, 20] s,
    printed model) [rad s], ``rel_pct`` [%], ``ours_15`` (IAE over [15, 20] s)."""
    rows = []
    for c, (head, var) in enumerate(paper.TABLE8["columns"]):
        for ctrl in CONTROLLERS:
            r = runs.get("case2", var, ctrl, "printed")
            for k, e in enumerate(ERRORS_TABULATED):
                pv = paper.TABLE8[ctrl][c][k]
                rows.append({"head": head, "variant": var, "controller": ctrl, "error": e, "paper": pv,
                             "ours": float(r["iae"][POS][k]), "rel_pct": float(rel_pct(r["iae"][POS][k], pv)),
                             "ours_15": float(r["iae15"][POS][k])})
    return rows


def table8_labels(runs: Runs) -> dict:
    """Which of our error rows each printed Table 8 row resembles.

    Returns
    -------
    dict
        ``median``: (4, 4) median |relative difference| (printed row × our row, over the 4 column
        groups × 3 controllers); ``best``: for each printed row, the label of our closest row;
        ``e3_e5_swapped``: the printed e5 row is closest to our e3; ``e5_as_e3_median``: that median.
    """
    med = np.zeros((4, 4))
    for kp in range(4):
        for ko in range(4):
            rels = [abs(runs.get("case2", var, ctrl, "printed")["iae"][POS][ko] / paper.TABLE8[ctrl][c][kp] - 1)
                    for c, (_, var) in enumerate(paper.TABLE8["columns"]) for ctrl in CONTROLLERS]
            med[kp, ko] = float(np.median(rels))
    best = {ERRORS_TABULATED[kp]: ERRORS_TABULATED[int(np.argmin(med[kp]))] for kp in range(4)}
    return {"median": med, "best": best, "e3_e5_swapped": best["e5"] == "e3", "e5_as_e3_median": float(med[2, 1])}


def table9_rows(runs: Runs) -> list[dict]:
    """Table 9 (IAE, case 1): ``controller, error, paper, printed, corrected`` (IAE over [0, 20] s)
    [rad s], ``ratio`` = paper / printed, ``rel_pct`` of printed [%]."""
    rows = []
    for ctrl in CONTROLLERS:
        rp, rc = runs.get("case1", None, ctrl, "printed"), runs.get("case1", None, ctrl, "corrected")
        for k, e in enumerate(ERRORS_TABULATED):
            pv = paper.TABLE9[ctrl][k]
            rows.append({"controller": ctrl, "error": e, "paper": pv, "printed": float(rp["iae"][POS][k]),
                         "corrected": float(rc["iae"][POS][k]), "ratio": float(pv / rp["iae"][POS][k]),
                         "rel_pct": float(rel_pct(rp["iae"][POS][k], pv))})
    return rows


def peak_rows(runs: Runs, groups=PAPER_GROUPS) -> list[dict]:
    """Peak |currents| [A] and |torques| kt·|i| [N m] of every group × controller × model."""
    return [{"case": case, "variant": var, "controller": ctrl, "column": col,
             "ipk": runs.get(case, var, ctrl, col)["ipk"], "tpk": runs.get(case, var, ctrl, col)["tpk"]}
            for case, var in groups for ctrl in CONTROLLERS for col in ("printed", "corrected")]


def convergence_rows(runs: Runs) -> list[dict]:
    """Max relative change of the [15, 20] figures and of the IAE (e1, e3, e5, e7) from rtol 1e-6 to
    :data:`TIGHT_TOL`, for each of :data:`CONVERGENCE_RUNS`."""
    rows = []
    for case, var, ctrl, col in CONVERGENCE_RUNS:
        a, b = runs.get(case, var, ctrl, col), runs.get(case, var, ctrl, col, "physical", TIGHT_TOL)
        rows.append({"case": case, "variant": var, "controller": ctrl, "column": col,
                     "figures": float(np.max(np.abs(a["max"][POS] - b["max"][POS]) / np.abs(b["max"][POS]))),
                     "iae": float(np.max(np.abs(a["iae"][POS] - b["iae"][POS]) / np.abs(b["iae"][POS])))})
    return rows
