"""The paper reproduction as functions returning data: Tables 2-6 rows, the Table 6 variant, the
feedforward verdict and the PID balance. Tables 7-9, peaks and convergence: :mod:`.tables`.

A run is one *job* ``(case, variant, controller, column, feedforward, tol)``; ``column`` is a model
column of :data:`COLUMNS` ("printed", "printed_eq18" = printed with the paper's K, "corrected"),
``tol`` None (rtol = atol = 1e-6) or ``(rtol, atol)``. :class:`Runs` runs jobs on demand (or in
parallel beforehand with :meth:`Runs.prefetch`) and keeps a small picklable summary of each.
Figures are compared in the paper's sign (its tables hold x − x̃): ``names.PAPER_SIGN · e``.
"""

from __future__ import annotations

import time
from collections.abc import Callable, Iterable, Sequence

import numpy as np

from flexarm_mj.model import paper
from flexarm_mj.api import simulate
from flexarm_mj.model.dynamics import gravity
from flexarm_mj.errors import SimulationError
from flexarm_mj.model.metrics import PAPER_WINDOW, reduction
from flexarm_mj.names import PAPER_GROUPS, PAPER_SIGN, POS
from flexarm_mj.model.params import ArmParams, variant
from flexarm_mj.studies.eq18 import rel_pct

__all__ = ["CONTROLLERS", "COLUMNS", "FEEDFORWARDS", "TIGHT_TOL", "CONVERGENCE_RUNS", "ERRORS_TABULATED",
           "BIG_CHANGE", "GAP_NOTE_PCT", "Runs", "run_job", "all_jobs", "paper_figures", "table_rows",
           "table6_variant", "feedforward_verdict", "pid_balance", "table3_misprint"]

CONTROLLERS = ("pd", "pd_ff", "pid_ff")
ERRORS_TABULATED = ("e1", "e3", "e5", "e7")
#: Model columns: label -> simulate() keyword arguments.
COLUMNS = {"printed": {"model": "printed"}, "printed_eq18": {"model": "printed", "gain": "paper"},
           "corrected": {"model": "corrected"}}
#: Readings of Eq. 14's feedforward: physical g/kt, literal with the printed p_ij, literal with M⁻¹.
FEEDFORWARDS = ("physical", "eq14", "eq14_minv")
#: The reproduction integrates as documented in its report (scipy Radau, rtol = atol = 1e-6), so its
#: numbers do not depend on the default solver; ``experiments/check_fast_paper.py`` compares the
#: default (CVODES) path with it on every paper run.
REPRODUCTION_SOLVER = "radau"
#: The tight tolerances (rtol, atol) of the convergence check.
TIGHT_TOL = (1e-8, 1e-10)
#: (case, variant, controller, column) checked at TIGHT_TOL.
CONVERGENCE_RUNS = tuple((c, v, ctrl, col) for c, v in (("case1", None), ("case2", "L2_0.05_M2_1"))
                         for ctrl, col in (("pd", "printed"), ("pid_ff", "corrected")))
#: A PD → PD + FF change of at least this much [rad] is "large" (2–5 units of the printed last digit).
BIG_CHANGE = 5e-5
#: Gaps above this [%] on the printed model are listed under a table.
GAP_NOTE_PCT = 5.0


def run_job(job: tuple) -> dict:
    """Run one job; return ``{"job", "max" (8,), "iae" (8,), "iae15" (8,), "ipk" (2,) A, "tpk" (2,) N m,
    "wall" s}`` (errors e = x̃ − x [rad], IAE [rad s]) or ``{"job", "error": message}``."""
    case, var, ctrl, col, ff, tol = job
    params = variant(var) if var else ArmParams()
    kw = dict(COLUMNS[col], method=REPRODUCTION_SOLVER)
    if ctrl != "pd":
        kw["feedforward"] = ff
    if tol:
        kw.update(rtol=tol[0], atol=tol[1])
    t0 = time.perf_counter()
    try:
        r = simulate(case, ctrl, params=params, **kw)
    except SimulationError as exc:
        return {"job": job, "error": str(exc)}
    return {"job": job, "max": r.max_error(), "iae": r.iae(), "iae15": r.iae(PAPER_WINDOW),
            "ipk": r.peak_current(), "tpk": r.peak_torque(), "wall": time.perf_counter() - t0}


def all_jobs(groups: Sequence = PAPER_GROUPS) -> list[tuple]:
    """Every job the full report needs (76 for the paper's six groups)."""
    out = []
    for case, var in groups:
        for ctrl in CONTROLLERS:
            for col in COLUMNS:
                out.append((case, var, ctrl, col, "physical", None))
        out.append((case, var, "pd_ff", "printed", "eq14", None))
        out.append((case, var, "pd_ff", "printed", "eq14_minv", None))
        out.append((case, var, "pd_ff", "corrected", "eq14", None))
    for case, var, ctrl, col in CONVERGENCE_RUNS:
        out.append((case, var, ctrl, col, "physical", TIGHT_TOL))
    return out


class Runs:
    """Job summaries, run on first use (:meth:`get`) or beforehand in parallel (:meth:`prefetch`)."""

    def __init__(self):
        self.results: dict[tuple, dict] = {}

    def __len__(self) -> int:
        return len(self.results)

    def prefetch(self, jobs: Iterable[tuple], workers: int = 1,
                 progress: Callable[[int, int], None] | None = None) -> "Runs":
        """Run the ``jobs`` not yet run, on ``workers`` processes; ``progress(done, total)`` after each."""
        todo = [j for j in dict.fromkeys(jobs) if j not in self.results]
        if workers > 1 and len(todo) > 1:
            from concurrent.futures import ProcessPoolExecutor

            with ProcessPoolExecutor(workers) as ex:
                it = ex.map(run_job, todo)
                for k, r in enumerate(it, 1):
                    self.results[r["job"]] = r
                    if progress:
                        progress(k, len(todo))
        else:
            for k, job in enumerate(todo, 1):
                self.results[job] = run_job(job)
                if progress:
                    progress(k, len(todo))
        return self

    def get(self, case: str, var: str | None, ctrl: str, col: str, ff: str = "physical",
            tol: tuple | None = None) -> dict:
        """The summary of one job (run now if needed)."""
        job = (case, var, ctrl, col, ff, tol)
        if job not in self.results:
            self.results[job] = run_job(job)
        return self.results[job]

    def figures(self, case, var, ctrl, col, ff="physical") -> np.ndarray:
        """Highest errors e1, e3, e5, e7 in [15, 20] s in the paper's sign [rad], shape (4,)."""
        return paper_figures(self.get(case, var, ctrl, col, ff))


def paper_figures(summary: dict) -> np.ndarray:
    """``PAPER_SIGN · max_error[POS]`` of a job summary, shape (4,) [rad]; NaN if the run failed."""
    return PAPER_SIGN * summary["max"][POS] if "max" in summary else np.full(4, np.nan)


def table_rows(runs: Runs, tables: Iterable[str] = tuple(paper.TABLE_CASE), controllers: Iterable[str] = CONTROLLERS,
               columns: Iterable[str] = tuple(COLUMNS)) -> list[dict]:
    """Tables 2-6 entry by entry: our figures against ``paper.ERRORS`` per controller and model column.

    Returns
    -------
    list of dict
        In table, controller, error, column order (the alternative variant's row, if the table has
        one, after the three columns): ``table, case, variant, controller, error, column, paper, ours``
        [rad, paper's sign] and ``rel_pct`` [%].
    """
    rows = []
    for table in tables:
        case, var = paper.TABLE_CASE[table]
        alt = paper.TABLE_ALT.get(table)
        for ctrl in controllers:
            pv = np.array(paper.ERRORS[table][ctrl])
            vals = {col: runs.figures(case, var, ctrl, col) for col in columns}
            va = runs.figures(case, alt, ctrl, "printed") if alt else None
            for k, e in enumerate(ERRORS_TABULATED):
                for col in columns:
                    rows.append({"table": table, "case": case, "variant": var, "controller": ctrl, "error": e,
                                 "column": col, "paper": float(pv[k]), "ours": float(vals[col][k]),
                                 "rel_pct": float(rel_pct(vals[col][k], pv[k]))})
                if alt:
                    rows.append({"table": table, "case": case, "variant": alt, "controller": ctrl, "error": e,
                                 "column": "printed", "paper": float(pv[k]), "ours": float(va[k]),
                                 "rel_pct": float(rel_pct(va[k], pv[k]))})
    return rows


def table6_variant(runs: Runs, table: str = "Table 6") -> dict:
    """Which variant's figures the table holds: its caption's or the one Tables 7-8 name.

    Returns
    -------
    dict
        ``caption`` and ``alternative`` variant names; ``caption_gap_pct``, ``alternative_gap_pct``: max
        |relative difference| [%] of the PD row on the printed model; ``matches``: the variant with the
        smaller gap; ``misprint``: the other label.
    """
    case, cap = paper.TABLE_CASE[table]
    alt = paper.TABLE_ALT[table]
    pv = np.array(paper.ERRORS[table]["pd"])
    gaps = {v: float(np.max(np.abs(rel_pct(runs.figures(case, v, "pd", "printed"), pv)))) for v in (cap, alt)}
    match = alt if gaps[alt] < gaps[cap] else cap
    return {"table": table, "caption": cap, "alternative": alt, "caption_gap_pct": gaps[cap],
            "alternative_gap_pct": gaps[alt], "matches": match, "misprint": cap if match == alt else alt}


def feedforward_verdict(runs: Runs, tables: Iterable[str] = tuple(paper.TABLE_CASE)) -> dict:
    """Which reading of Eq. 14 comes closest to the paper's PD → PD + FF changes, and whether any
    reproduces them (printed model; Table 3's e3, a misprint, is shown but not scored).

    A reading *reproduces* the changes if its sign agrees on every change of at least
    :data:`BIG_CHANGE` and its median |Δ_ours − Δ_paper| is below :data:`BIG_CHANGE`.

    Returns
    -------
    dict
        ``rows``: list of ``{table, error, paper, <ff>: Δ}`` [rad, paper's sign]; ``n``: figures scored;
        ``signs``, ``median_gap``, ``big_signs``: per reading; ``n_big``; ``reproduces``: per reading
        (bool); ``any_reproduces``; ``best``: closest reading (most big-change signs, then signs, then
        smallest median gap).
    """
    rows, score = [], {ff: [] for ff in FEEDFORWARDS}
    signs, big = dict.fromkeys(FEEDFORWARDS, 0), dict.fromkeys(FEEDFORWARDS, 0)
    n_big = 0
    for table in tables:
        case, var = paper.TABLE_CASE[table]
        pd_ = runs.figures(case, var, "pd", "printed")
        for k, e in enumerate(ERRORS_TABULATED):
            pdelta = paper.ERRORS[table]["pd_ff"][k] - paper.ERRORS[table]["pd"][k]
            ds = {ff: float(runs.figures(case, var, "pd_ff", "printed", ff)[k] - pd_[k]) for ff in FEEDFORWARDS}
            scored = not (table == "Table 3" and e == "e3")
            rows.append({"table": table, "error": e, "paper": pdelta, "scored": scored, **ds})
            if not scored:
                continue
            for ff in FEEDFORWARDS:
                score[ff].append(abs(ds[ff] - pdelta))
                signs[ff] += int(np.sign(ds[ff]) == np.sign(pdelta))
            if abs(pdelta) >= BIG_CHANGE:
                n_big += 1
                for ff in FEEDFORWARDS:
                    big[ff] += int(np.sign(ds[ff]) == np.sign(pdelta))
    med = {ff: float(np.median(score[ff])) for ff in FEEDFORWARDS}
    best = max(FEEDFORWARDS, key=lambda ff: (big[ff], signs[ff], -med[ff]))
    repro = {ff: bool(big[ff] == n_big and med[ff] < BIG_CHANGE) for ff in FEEDFORWARDS}
    return {"rows": rows, "n": len(score[FEEDFORWARDS[0]]), "signs": signs, "median_gap": med, "big_signs": big,
            "n_big": n_big, "reproduces": repro, "any_reproduces": any(repro.values()), "best": best}


def pid_balance(table: str = "Table 2", params: ArmParams | None = None) -> dict:
    """The paper's case-1 PID row against the spring balance at rest, ks(θM − θ) = g(θ).

    Returns
    -------
    dict
        ``pid_d1``, ``pid_d3``: the paper's e1 − e5 and e3 − e7 of the PID row [rad]; ``pd_d1``, ``pd_d3``
        of the PD row; ``g1_ks``, ``g2_ks``: |g(θ̃)|/ks at the case-1 reference [rad];
        ``joint2_violation``: g2/ks − (e3 − e7) of the PID row [rad].
    """
    p = params or ArmParams()
    t = paper.ERRORS[table]
    g = gravity(np.pi / 3, np.pi / 2, p)
    return {"pid_d1": t["pid_ff"][0] - t["pid_ff"][2], "pid_d3": t["pid_ff"][1] - t["pid_ff"][3],
            "pd_d1": t["pd"][0] - t["pd"][2], "pd_d3": t["pd"][1] - t["pd"][3],
            "g1_ks": float(abs(g[0]) / p.ks), "g2_ks": float(abs(g[1]) / p.ks),
            "joint2_violation": float(abs(g[1]) / p.ks - (t["pid_ff"][1] - t["pid_ff"][3]))}


def table3_misprint() -> dict:
    """Table 3's PD + FF e3 against Table 7: the reduction it implies [%], Table 7's, and the e3 that
    Table 7's reduction implies [rad]."""
    t3 = paper.ERRORS["Table 3"]
    printed = paper.TABLE7["PD"][0][1]
    return {"implied_reduction_pct": float(reduction(t3["pd"][1], t3["pd_ff"][1])),
            "table7_pct": printed, "implied_e3": t3["pd"][1] * (1 - printed / 100)}
