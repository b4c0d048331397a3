"""Reproduce Tables 2-9 and Eq. 18 of Tusset et al. (2023) with the printed and the corrected model.

Writes ``renders/paper_report.md`` and ``renders/paper_tables.csv`` (or under ``--out``).
Usage: ``python experiments/reproduce_paper.py [--out DIR] [--workers N]``.
"""

from __future__ import annotations

import argparse
import csv
import io
import os
import sys
import time
from concurrent.futures import ProcessPoolExecutor
from pathlib import Path

import numpy as np

import flexarm_mj as fm
from flexarm_mj import design as D
from flexarm_mj import paper
from flexarm_mj.fileio import atomic_path
from flexarm_mj.metrics import reduction

ERR = ["e1", "e3", "e5", "e7"]
POS = [0, 2, 4, 6]
CTRL = ["pd", "pd_ff", "pid_ff"]
GROUPS = [("case1", None)] + [("case2", v) for v in fm.VARIANTS]
#: model columns: label -> simulate() keyword arguments
COLUMNS = {
    "printed": dict(model="printed"),
    "printed_eq18": dict(model="printed", gain="paper"),
    "corrected": dict(model="corrected"),
}


def run_one(job):
    """Run one configuration; returns a small summary dict (picklable)."""
    case, var, ctrl, col, ff, tol = job
    params = fm.variant(var) if var else fm.ArmParams()
    kw = dict(COLUMNS[col])
    if ctrl != "pd":
        kw["feedforward"] = ff
    if tol:
        kw.update(rtol=tol[0], atol=tol[1])
    t0 = time.perf_counter()
    try:
        r = fm.simulate(case, ctrl, params=params, **kw)
    except fm.SimulationError as exc:
        return {"job": job, "error": str(exc)}
    return {"job": job, "max": r.max_error(), "iae": r.iae(), "iae15": r.iae((15, 20)),
            "ipk": r.peak_current(), "tpk": r.peak_torque(), "wall": time.perf_counter() - t0}


def jobs():
    out = []
    for case, var in GROUPS:
        for ctrl in CTRL:
            for col in COLUMNS:
                out.append((case, var, ctrl, col, "physical", None))
        out.append((case, var, "pd_ff", "printed", "eq14", None))
        out.append((case, var, "pd_ff", "printed", "eq14_minv", None))
        out.append((case, var, "pd_ff", "corrected", "eq14", None))
    # tolerance convergence check on the two paper cases, PD, printed model
    for case, var in [("case1", None), ("case2", "L2_0.05_M2_1")]:
        out.append((case, var, "pd", "printed", "physical", (1e-8, 1e-10)))
        out.append((case, var, "pid_ff", "corrected", "physical", (1e-8, 1e-10)))
    return out


def rel(ours, ref):
    return (ours - ref) / abs(ref) * 100.0


def fmt(v, n=5):
    return f"{v:.{n}g}" if np.isfinite(v) else "—"


def pct(v):
    return f"{v:+.2f}%" if np.isfinite(v) else "—"


def k_section(w):
    w("## Eq. 18: the LQR gain\n")
    w("Our K is designed with `control.lqr(..., method='scipy')` and checked (relative Riccati residual, "
      "float64 closed-loop eigenvalues). The paper's law is U = K e; with the *printed* model our LQR gain "
      "(u = −K(x − x̃) = K e, e = x̃ − x) has the same sign as Eq. 18 in all 16 entries, so the paper's law "
      "is u = K e with e = x̃ − x as the text says. On the corrected physics the stabilising K has the "
      "opposite sign (negative feedback on the motor angle), and Eq. 18 itself is unstable there "
      "(closed-loop max Re λ is printed below). The paper does not say where it linearised; "
      "we tried the points below (Table 1 parameters, L2 = 0.8 m); corrected designs are compared "
      "with their sign flipped.\n\n")
    main = [(0, 0), (0, 4), (0, 5), (1, 2), (1, 6), (1, 7)]
    names = [f"k{i + 1}{j + 1}" for i in range(2) for j in range(8)]
    designs = []
    for model in ("printed", "corrected"):
        for pt in D.OPERATING_POINTS:
            d = fm.design_lqr(model=model, point=pt)
            designs.append((f"{model} @ {pt}", d))
    # a scan of θ2 for the printed A (p_ij depend on θ2 only)
    best = None
    for th in np.linspace(0, np.pi, 361):
        x = np.zeros(8)
        x[2] = x[6] = th
        A, B = D.linearize(fm.ArmParams(), x, None, "printed", include_gravity=False)
        K, _, _ = D.lqr(A, B)
        score = np.max(np.abs(np.log(np.abs(K / D.PAPER_K))))
        if best is None or score < best[0]:
            best = (score, th, K)
    w("| design | residual | max Re λ [1/s] | max abs Δ, main entries | max abs Δ, all entries |\n|---|---|---|---|---|\n")
    for label, d in designs:
        sgn = 1.0 if label.startswith("printed") else -1.0  # corrected: compare −K (opposite sign)
        r = np.abs(sgn * d.K / D.PAPER_K - 1) * 100
        w(f"| {label} | {d.residual:.1e} | {d.E.real.max():.3f} | "
          f"{max(r[i, j] for i, j in main):.2f}% | {r.max():.0f}% |\n")
    rb = np.abs(best[2] / D.PAPER_K - 1) * 100
    w(f"| printed, θ2 scan best (θ2 = {best[1]:.3f} rad) | — | — | {max(rb[i, j] for i, j in main):.2f}% | {rb.max():.0f}% |\n\n")
    dp = dict(designs)["printed @ printed_A_theta2_pi2"]
    dc = dict(designs)["corrected @ printed_A_theta2_pi2"]
    Ac = dict(designs)["corrected @ case1_ref"].A
    Ec = np.linalg.eigvals(Ac - dc.B @ D.PAPER_K)
    w(f"Eq. 18 applied to the corrected physics (linearised at the case-1 reference): max Re λ = "
      f"{Ec.real.max():.3g} 1/s (unstable).\n\n")
    w("Entry by entry (paper's sign; the simulations below use the `printed_A_theta2_pi2` design, "
      "Table 1 parameters):\n\n| entry | Eq. 18 | printed @ θ2=π/2 | Δ | printed @ x=0 | Δ | corrected @ θ2=π/2 (sign flipped) | Δ |\n|---|---|---|---|---|---|---|---|\n")
    d0 = dict(designs)["printed @ printed_A"]
    for k, (i, j) in enumerate([(i, j) for i in range(2) for j in range(8)]):
        pk = D.PAPER_K[i, j]
        tag = " (main)" if (i, j) in main else ""
        w(f"| {names[k]}{tag} | {pk:.6g} | {dp.K[i, j]:.6g} | {pct(rel(dp.K[i, j], pk))} | {d0.K[i, j]:.6g} | "
          f"{pct(rel(d0.K[i, j], pk))} | {-dc.K[i, j]:.6g} | {pct(rel(-dc.K[i, j], pk))} |\n")
    w("\n**What explains the differences.** The main entries (position gains ≈ 7.07e5 ≈ √(Q/R)/√2 and "
      "motor-velocity gains ≈ 74.7) are set by Q/R and the motor (kt/J); they match within 1% at every "
      "point. The off-diagonal entries depend on p12 = −m12/det, i.e. on θ2 and L2, M2, and on whether the "
      "gravity Jacobian is included; none of the points tried (nor a scan of θ2) matches all of them at once, "
      "and two pairs that the symmetry of the problem makes equal in our designs are printed unequal "
      "(k17 = −1086.83 against k21 = 1036.83; k13 = 989.19 against k25 = −989.18): the paper's "
      "linearisation point is unknown and some entries are likely misprints. The gains ask for "
      "currents of order 1e6 A in the first microseconds of a step (peak currents below).\n\n")


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--out", default="renders", help="output folder (default: renders/)")
    ap.add_argument("--workers", type=int, default=min(2, os.cpu_count() or 1))
    args = ap.parse_args(argv)
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    t0 = time.perf_counter()
    todo = jobs()
    print(f"running {len(todo)} simulations on {args.workers} worker(s)...", flush=True)
    results = {}
    if args.workers > 1:
        with ProcessPoolExecutor(args.workers) as ex:
            for k, r in enumerate(ex.map(run_one, todo), 1):
                results[r["job"]] = r
                if k % 10 == 0 or k == len(todo):
                    print(f"  {k}/{len(todo)} done ({time.perf_counter() - t0:.0f} s)", flush=True)
    else:
        for k, job in enumerate(todo, 1):
            results[job] = run_one(job)
            if k % 10 == 0 or k == len(todo):
                print(f"  {k}/{len(todo)} done ({time.perf_counter() - t0:.0f} s)", flush=True)

    def get(case, var, ctrl, col, ff="physical", tol=None):
        return results[(case, var, ctrl, col, ff, tol)]

    def paper_sign_max(r):
        return -r["max"][POS] if "max" in r else np.full(4, np.nan)

    buf = io.StringIO()
    w = buf.write
    rows = []
    w("# flexarm_mj against Tusset et al. (2023): Tables 2–9 and Eq. 18\n\n")
    w("Generated by `python experiments/reproduce_paper.py`. Models: **printed** = the paper's Eqs. 12–13 "
      "with their slips (diagonal of M⁻¹ negated, −ks·x1 in the motor rows, the α…δ Coriolis terms); "
      "**printed + Eq. 18** = the same with the paper's K itself; **corrected** = the physics derived from "
      "the energies (default of the package). See `docs/errata.md` for every departure from the text.\n\n")
    w("**Sign of the tabulated errors.** The text defines e = x̃ − x, but the tables hold x − x̃: with the "
      "printed model, −(x̃ − x) reproduces Table 2's signs and values. All figures below are shown in "
      "the paper's sign (x − x̃). Feedforward: the physical one (g(θ)/kt, the current that holds the "
      "links) unless said otherwise. Integration: scipy Radau with the analytic Jacobian, rtol = atol = 1e-6 "
      "(converged: see the last section). LQR linearised at θ2 = π/2 with Table 1 parameters (one K for "
      "all runs, as the paper reports one).\n\n")
    k_section(w)

    # Tables 2-6
    notes = {
        "pid_ff": "The PID rows cannot be an equilibrium of any model with these springs: at rest "
                  "ks(θM − θ) = g(θ) holds for the printed and the corrected equations alike, so e1 − e5 and "
                  "e3 − e7 are fixed by gravity, and with the integral on all four errors the rest state is "
                  "fixed by Ki·e = 0 — the same for both models (our printed and corrected PID rows agree). ",
    }
    for table, (case, var) in paper.TABLE_CASE.items():
        label = "case 1 (Table 1 parameters)" if var is None else f"case 2, {var}"
        w(f"## {table}: highest error in t ∈ [15, 20] s — {label}\n\n")
        alt = paper.TABLE_ALT.get(table)
        w("| error | controller | paper | printed | Δ | printed + Eq. 18 | Δ | corrected | Δ |"
          + (f" printed, {alt} | Δ |" if alt else "") + "\n|---|---|---|---|---|---|---|---|---|"
          + ("---|---|" if alt else "") + "\n")
        big = []
        alt_d, cap_d = [], []
        for ctrl in CTRL:
            pv = np.array(paper.ERRORS[table][ctrl])
            vals = {col: paper_sign_max(get(case, var, ctrl, col)) for col in COLUMNS}
            for k, e in enumerate(ERR):
                cells = []
                for col in COLUMNS:
                    v = vals[col][k]
                    cells += [fmt(v, 4), pct(rel(v, pv[k]))]
                    rows.append([table, case, var or "", ctrl, e, "max[15,20]", col, pv[k], v, rel(v, pv[k])])
                if alt:
                    va = paper_sign_max(get(case, alt, ctrl, "printed"))[k]
                    cells += [fmt(va, 4), pct(rel(va, pv[k]))]
                    rows.append([table, case, alt, ctrl, e, "max[15,20]", "printed", pv[k], va, rel(va, pv[k])])
                    if ctrl == "pd":
                        alt_d.append(abs(rel(va, pv[k])))
                        cap_d.append(abs(rel(vals["printed"][k], pv[k])))
                w(f"| {e} | {paper.CONTROLLER_LABELS[ctrl]} | {pv[k]:g} | " + " | ".join(cells) + " |\n")
                d = rel(vals["printed"][k], pv[k])
                if abs(d) > 5:
                    big.append((ctrl, e, pv[k], vals["printed"][k], d))
        w("\n")
        if big:
            w("Gaps over 5% with the printed model:\n\n")
            for ctrl, e, pv_, ov, d in big:
                w(f"- {paper.CONTROLLER_LABELS[ctrl]} {e}: paper {pv_:g}, ours {ov:.4g} ({d:+.0f}%).\n")
            if any(b[0] == "pid_ff" for b in big) and case == "case2":
                w("\nPID rows: e1 and e7 follow the paper within ~1–5%, but |e5| (the motor-1 angle) is "
                  "larger than printed and e3 differs; the integral balance Ki·e = 0 sets how the error is "
                  "shared between link and motor, and the paper's sharing does not follow from Section 3's "
                  "gains with either model. Not explained; the integral may have been implemented "
                  "differently (e.g. on other errors or with other gains) than the text states.\n")
            if any(b[0] == "pid_ff" for b in big) and case == "case1":
                pv = paper.ERRORS[table]["pid_ff"]
                w(f"\n{notes['pid_ff']}In this table the paper's PID row gives e1 − e5 = {pv[0] - pv[2]:.5f} "
                  f"and e3 − e7 = {pv[1] - pv[3]:.5f}; the PD row gives "
                  f"{paper.ERRORS[table]['pd'][0] - paper.ERRORS[table]['pd'][2]:.5f} and "
                  f"{paper.ERRORS[table]['pd'][1] - paper.ERRORS[table]['pd'][3]:.5f}.")
                if case == "case1":
                    p = fm.ArmParams()
                    g = fm.dynamics.gravity(np.pi / 3, np.pi / 2, p)
                    w(f" Gravity at the reference gives |g1|/ks = {abs(g[0]) / p.ks:.5f} and |g2|/ks = "
                      f"{abs(g[1]) / p.ks:.5f}: the paper's PID figures violate the joint-2 balance by "
                      f"{abs(g[1]) / p.ks - (pv[1] - pv[3]):.4f} rad, so they are not a settled response "
                      f"(or the integral was implemented differently from Section 3).")
                w("\n")
            if table == "Table 3" and any(b[0] == "pd_ff" and b[1] == "e3" for b in big):
                t3 = paper.ERRORS["Table 3"]
                w(f"\n- Table 3's PD + FF e3 = 0.005553 contradicts Table 7: the reduction "
                  f"(0.009913 − 0.005553)/0.009913 = {reduction(t3['pd'][1], t3['pd_ff'][1]):.1f}%, while "
                  f"Table 7 prints 0.43%, which corresponds to e3 ≈ {t3['pd'][1] * (1 - 0.0043):.6f}: a misprint.\n")
            w("\n")
        if alt:
            w(f"**Which variant is Table 6?** Its caption (and Fig. 7) says {var}; Tables 7–8 head the same "
              f"figures {alt}. PD column, printed model: max |Δ| {max(cap_d):.2f}% for the caption's variant, "
              f"{max(alt_d):.2f}% for {alt}. The figures are {alt if max(alt_d) < max(cap_d) else var}'s; "
              f"the other label is the misprint.\n\n")
        if case == "case1":
            w("Corrected physics: |e1|, |e5| stay close (both are the gravity sag, which does not depend on "
              "the slips), while e3, e7 change by 20–50%: the corrected motor rows carry +ks·x1, so the "
              "motor-side balance differs (the printed model needs ks(θ + θM)/kt ≈ 1.2e3 A just to hold "
              "case 1).\n\n")
        else:
            w("Corrected physics: e1 changes by a few percent, but e3 changes sign and e7 shrinks ~2.5×: "
              "the printed motor rows' −ks·x3 makes motor 2 fight a spring torque proportional to "
              "θ2 + θM2, which grows with the rotation; the corrected transmission only sees θM2 − θ2.\n\n")

    # feedforward: which one reproduces the paper's PD -> PD+FF change
    w("## Feedforward: physical g/kt or Eq. 14 literally?\n\n")
    w("Change from PD to PD + FF in the highest error (paper sign), paper against the printed model with "
      "each feedforward. Eq. 14 read literally adds P(θ2)·g(θ) — an acceleration in rad/s² — to the "
      "current; with the printed p_ij (`eq14`) or with the true M⁻¹ (`eq14_minv`, what a numerical "
      "inverse in the authors' code would give).\n\n"
      "| table | error | paper Δ | physical Δ | Eq. 14 (printed p) Δ | Eq. 14 (true M⁻¹) Δ |\n|---|---|---|---|---|---|\n")
    FFS = ("physical", "eq14", "eq14_minv")
    score = {k: [] for k in FFS}
    signs = dict.fromkeys(FFS, 0)
    big_signs = dict.fromkeys(FFS, 0)
    big_signs["n"] = 0
    for table, (case, var) in paper.TABLE_CASE.items():
        pd_ = paper_sign_max(get(case, var, "pd", "printed"))
        for k, e in enumerate(ERR):
            pdelta = paper.ERRORS[table]["pd_ff"][k] - paper.ERRORS[table]["pd"][k]
            ds = {ff: paper_sign_max(get(case, var, "pd_ff", "printed", ff))[k] - pd_[k] for ff in FFS}
            if not (table == "Table 3" and e == "e3"):
                for ff in FFS:
                    score[ff].append(abs(ds[ff] - pdelta))
                    signs[ff] += int(np.sign(ds[ff]) == np.sign(pdelta))
                if abs(pdelta) >= 5e-5:
                    big_signs["n"] += 1
                    for ff in FFS:
                        big_signs[ff] += int(np.sign(ds[ff]) == np.sign(pdelta))
            w(f"| {table} | {e} | {pdelta:+.2e} | " + " | ".join(f"{ds[ff]:+.2e}" for ff in FFS) + " |\n")
    n = len(score["eq14"])
    med = {ff: float(np.median(score[ff])) for ff in FFS}
    label = {"physical": "the physical g/kt", "eq14": "Eq. 14 with the printed p_ij",
             "eq14_minv": "Eq. 14 with the true M⁻¹"}
    best = max(FFS, key=lambda ff: (big_signs[ff], signs[ff], -med[ff]))
    w(f"\nOver the {n} figures (Table 3 e3 excluded, a misprint), sign agreement with the paper: "
      + ", ".join(f"{label[ff]} {signs[ff]}/{n}" for ff in FFS) + "; median |Δ_ours − Δ_paper|: "
      + ", ".join(f"{label[ff]} {med[ff]:.2e} rad" for ff in FFS) + ". Most of the paper's changes are one or "
      f"two units of the last printed digit (2e-5 on 0.0202); over the {big_signs['n']} changes of at least "
      f"5e-5 rad the sign agrees for " + ", ".join(f"{label[ff]} {big_signs[ff]}/{big_signs['n']}" for ff in FFS)
      + f". **No reading of the feedforward reproduces the paper's PD → PD + FF changes; {label[best]} comes "
      f"closest** ({big_signs[best]}/{big_signs['n']} signs of the larger changes). The smaller changes sit at the "
      "paper's rounding level. (A prototype noted in FIELD-NOTES found the literal Eq. 14 closer; with the "
      "printed model as defined here we do not.) All of them change the errors only by ~1e-5 rad: a current of "
      f"~20 A against gains of 7e5 A/rad.\n\n")

    # Table 7
    w("## Table 7: percentage of error reduction (case 2)\n\n")
    w("The arithmetic from the paper's own Tables 3–6 shows what its columns are: the **PD** column is "
      "100·(|PD| − |PD_f|)/|PD| in percent; the **PID** column is (|PD| − |PID_f|)/|PD| as a *fraction*, "
      "truncated to two decimals (the ×100 is missing). Its fourth column is headed L2 = 0.05 m, "
      "M2 = 0.1 kg but its figures are Table 6's (L2 = 0.10 m, M2 = 0.05 kg).\n\n")
    w("| column | error | paper PD | from paper tables | ours (printed) | paper PID | from paper tables (fraction) | ours (printed, fraction) |\n|---|---|---|---|---|---|---|---|\n")
    src = ["Table 3", "Table 4", "Table 5", "Table 6"]
    for c, ((head, var), table) in enumerate(zip(paper.TABLE7["columns"], src)):
        t = paper.ERRORS[table]
        o_pd = paper_sign_max(get("case2", var, "pd", "printed"))
        o_pdf = paper_sign_max(get("case2", var, "pd_ff", "printed"))
        o_pid = paper_sign_max(get("case2", var, "pid_ff", "printed"))
        for k, e in enumerate(ERR):
            a = reduction(t["pd"][k], t["pd_ff"][k])
            b = reduction(t["pd"][k], t["pid_ff"][k]) / 100
            w(f"| {head} | {e} | {paper.TABLE7['PD'][c][k]:.2f}% | {a:.2f}% | {reduction(o_pd[k], o_pdf[k]):.2f}% | "
              f"{paper.TABLE7['PID'][c][k]:.2f} | {b:.3f} | {reduction(o_pd[k], o_pid[k]) / 100:.3f} |\n")
            rows.append(["Table 7", "case2", var, "pd_ff", e, "reduction %", "printed", paper.TABLE7["PD"][c][k],
                         reduction(o_pd[k], o_pdf[k]), np.nan])
    w("\nOur fourth column is computed for the variant its heading names (L2 = 0.05 m, M2 = 0.1 kg).\n\n")

    # Table 8
    w("## Table 8: IAE, case 2\n\n")
    w("Ours over [0, 20] s and over [15, 20] s (printed model). In magnitude the paper's values are whole-run "
      "integrals [0, 20] s, not of the last 5 s (e1: 0.29 against our 0.29 over the run and 0.08 over "
      "[15, 20]).\n\n"
      "| column | controller | error | paper | ours [0,20] | Δ | ours [15,20] |\n|---|---|---|---|---|---|---|\n")
    for c, (head, var) in enumerate(paper.TABLE8["columns"]):
        for ctrl in CTRL:
            r = get("case2", var, ctrl, "printed")
            for k, e in enumerate(ERR):
                pv = paper.TABLE8[ctrl][c][k]
                w(f"| {head} | {ctrl} | {e} | {pv:g} | {r['iae'][POS][k]:.3f} | {pct(rel(r['iae'][POS][k], pv))} | "
                  f"{r['iae15'][POS][k]:.3f} |\n")
                rows.append(["Table 8", "case2", var, ctrl, e, "IAE[0,20]", "printed", pv, r["iae"][POS][k],
                             rel(r["iae"][POS][k], pv)])
    # which of our rows does each printed row resemble? (medians over the column groups and controllers)
    w("\nWhich of our rows each printed row resembles (median |relative difference| over the 4 column groups × "
      "3 controllers, printed model, IAE over [0, 20] s):\n\n| printed row | ours e1 | ours e3 | ours e5 | ours e7 |\n"
      "|---|---|---|---|---|\n")
    for kp, ep in enumerate(ERR):
        meds = []
        for ko in range(4):
            rels = [abs(get("case2", var, ctrl, "printed")["iae"][POS][ko] / paper.TABLE8[ctrl][c][kp] - 1)
                    for c, (_, var) in enumerate(paper.TABLE8["columns"]) for ctrl in CTRL]
            meds.append(float(np.median(rels)))
        w(f"| {ep} | " + " | ".join(("**" if m == min(meds) else "") + f"{100 * m:.0f}%" + ("**" if m == min(meds) else "")
                                     for m in meds) + " |\n")
    r3 = get("case2", "L2_0.10_M2_0.1", "pd", "printed")["iae"][POS][0]
    w(f"\nThe printed e5 row is our e3 (the link-2 error) within a median "
      f"{100 * np.median([abs(get('case2', var, ctrl, 'printed')['iae'][2] / paper.TABLE8[ctrl][c][2] - 1) for c, (_, var) in enumerate(paper.TABLE8['columns']) for ctrl in CTRL]):.0f}%: "
      "the e3 and e5 labels of Table 8 look swapped. The printed e1 row coincides with our e7 (the motor-2 "
      "error, which hardly depends on the load); whether that is a second mislabel we cannot tell. The printed e1 stays "
      f"≈ 0.29 when M2 drops to 0.1 kg (third group: {paper.TABLE8['pd'][2][0]}), while the paper's own Table 5 "
      f"halves the highest e1 ({paper.ERRORS['Table 4']['pd'][0]} → {paper.ERRORS['Table 5']['pd'][0]}); an IAE of "
      f"{paper.TABLE8['pd'][2][0]} over 20 s is a mean |e1| of {paper.TABLE8['pd'][2][0] / 20:.4f} rad, above Table 5's "
      f"highest |e1| in [15, 20] s — possible only through a large start-up transient (ours: {r3:.3f}).\n")
    t8 = paper.TABLE8
    w(f"\nSelf-contradictions: in the fourth group the PD column {t8['pd'][3]} equals the PID_f column "
      f"{t8['pid_ff'][3]} and the third group's PID_f {t8['pid_ff'][2]}, and its PD_f column "
      f"{t8['pd_ff'][3]} is the third group's PD_f {t8['pd_ff'][2]}: the columns are shuffled. The first group's "
      f"PID_f e1 = 0.389 is 1.6× every other PID_f e1 (0.239, 0.234, 0.234) while its PD is 0.289 — "
      f"likely a misprint of 0.239.\n\n")

    # Table 9
    w("## Table 9: IAE, case 1\n\n| controller | error | paper | printed [0,20] | corrected [0,20] | paper / printed |\n|---|---|---|---|---|---|\n")
    for ctrl in CTRL:
        rp, rc = get("case1", None, ctrl, "printed"), get("case1", None, ctrl, "corrected")
        for k, e in enumerate(ERR):
            pv = paper.TABLE9[ctrl][k]
            w(f"| {ctrl} | {e} | {pv:g} | {rp['iae'][POS][k]:.3f} | {rc['iae'][POS][k]:.3f} | {pv / rp['iae'][POS][k]:.2f} |\n")
            rows.append(["Table 9", "case1", "", ctrl, e, "IAE[0,20]", "printed", pv, rp["iae"][POS][k],
                         rel(rp["iae"][POS][k], pv)])
    t2 = paper.ERRORS["Table 2"]
    w(f"\nTable 9 is headed like Table 8 (\"a fixed point and the other in rotational motion\") but the text "
      f"says it is case 1. It contradicts Table 2: PD and PD_f have the same highest errors "
      f"(e3: {t2['pd'][1]} and {t2['pd_ff'][1]}) yet IAE 8.672 against 10.680; and an IAE of 5.25 over 20 s "
      f"means a mean |e1| of {5.252 / 20:.3f} rad, 13× the settled error {t2['pd'][0]} — only a much slower "
      f"transient than either of our models shows could give it (printed: {get('case1', None, 'pd', 'printed')['iae'][0]:.2f}). "
      f"Not reproduced; the ratio column shows by how much.\n\n")

    # peaks
    w("## Peak currents and torques\n\n| group | controller | model | peak abs i1 [A] | peak abs i2 [A] | peak abs kt·i1 [N m] | peak abs kt·i2 [N m] |\n|---|---|---|---|---|---|---|\n")
    for case, var in GROUPS:
        for ctrl in CTRL:
            for col in ("printed", "corrected"):
                r = get(case, var, ctrl, col)
                w(f"| {case} {var or ''} | {ctrl} | {col} | {r['ipk'][0]:.3g} | {r['ipk'][1]:.3g} | "
                  f"{r['tpk'][0]:.3g} | {r['tpk'][1]:.3g} |\n")
    w("\nThe LQR gains (~7e5 A/rad) meet an initial error of π/3–π/2 rad: ~1e6 A in the first instants. "
      "No real motor delivers this; `docs/errata.md` and the beyond-the-paper work treat saturation.\n\n")

    # convergence
    w("## Solver convergence\n\n| run | max rel. change of the [15,20] figures, rtol 1e-6 → 1e-8 | of IAE |\n|---|---|---|\n")
    for case, var in [("case1", None), ("case2", "L2_0.05_M2_1")]:
        for ctrl, col in [("pd", "printed"), ("pid_ff", "corrected")]:
            a, b = get(case, var, ctrl, col), results[(case, var, ctrl, col, "physical", (1e-8, 1e-10))]
            dm = np.max(np.abs(a["max"][POS] - b["max"][POS]) / np.abs(b["max"][POS]))
            di = np.max(np.abs(a["iae"][POS] - b["iae"][POS]) / np.abs(b["iae"][POS]))
            w(f"| {case} {var or ''} {ctrl} {col} | {dm:.1e} | {di:.1e} |\n")
    w("\n## The PID integral\n\nWith integrals of e1, e3, e5, e7 feeding two currents, two combinations of "
      "the four integrals are not fed back: the linearised loop has two eigenvalues at 0 and those "
      "combinations drift linearly while the current settles. The package integrates w = Ki·∫e (two states, "
      "in A), which is the same control law without the drifting directions. The integral gains are applied "
      "with the sign of K's diagonal (`integral_sign='auto'`); the opposite sign is unstable on either model.\n")
    total = time.perf_counter() - t0
    w(f"\n_{len(todo)} simulations, {total:.1f} s wall on {args.workers} worker(s)._\n")

    md, cs = out / "paper_report.md", out / "paper_tables.csv"
    for path, writer in ((md, lambda fh: fh.write(buf.getvalue())), (cs, lambda fh: _csv(fh, rows))):
        with atomic_path(path) as tmp, open(tmp, "w", newline="", encoding="utf-8") as fh:
            writer(fh)
    print(f"wrote {md} and {cs} ({total:.1f} s)")
    return 0


def _csv(fh, rows):
    wr = csv.writer(fh)
    wr.writerow(["table", "case", "variant", "controller", "error", "metric", "model", "paper", "ours", "rel_diff_pct"])
    for r in rows:
        wr.writerow([f"{v:.6g}" if isinstance(v, (float, np.floating)) else v for v in r])


if __name__ == "__main__":
    sys.exit(main())
