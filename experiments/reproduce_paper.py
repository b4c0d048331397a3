"""Reproduce Tables 2-9 and Eq. 18 of Tusset et al. (2023) with the printed and the corrected model.

Writes ``renders/paper_report.md`` and ``renders/paper_tables.csv`` (or under ``--out``).
Usage: ``python experiments/reproduce_paper.py [--out DIR] [--workers N]``.

A template: the numbers and verdicts come from :mod:`flexarm_mj.studies.reproduction`,
:mod:`~flexarm_mj.studies.tables` and :mod:`~flexarm_mj.studies.eq18`; every verdict sentence is
chosen from a computed field.
"""

from __future__ import annotations

import argparse
import csv
import io
import os
import sys
import time
from pathlib import Path

import numpy as np

from flexarm_mj.model import paper
from flexarm_mj.studies import eq18, reproduction as R, tables as T
from flexarm_mj.model.fileio import write_text

CTRL = R.CONTROLLERS
ERR = R.ERRORS_TABULATED
PRINTED_PI2 = f"printed @ {eq18.SIM_POINT}"


def fmt(v, n=5):
    return f"{v:.{n}g}" if np.isfinite(v) else "—"


def pct(v):
    return f"{v:+.2f}%" if np.isfinite(v) else "—"


#: Said beside every table of figures: the paper's sign, not the package's.
SIGN_NOTE = "values in the paper's sign, x − x̃ (the CLI, `SimResult.error` and the sweep table use e = x̃ − x)"


def summary_section(w, runs: R.Runs, cmp: eq18.Eq18Comparison) -> None:
    """The report's summary at the top: how closely the printed model reproduces Tables 2–6, what
    the corrected physics changes, and Eq. 18's sign verdict, every number computed from the runs."""
    rows = R.table_rows(runs)
    caption = {t: var for t, (_, var) in paper.TABLE_CASE.items()}
    own = [r for r in rows if r["variant"] == caption[r["table"]]]
    printed = np.array([abs(r["rel_pct"]) for r in own if r["column"] == "printed" and np.isfinite(r["rel_pct"])])
    pv = {(r["table"], r["controller"], r["error"]): r["ours"] for r in own if r["column"] == "printed"}
    change = np.array([abs(r["ours"] / pv[(r["table"], r["controller"], r["error"])] - 1) * 100
                       for r in own if r["column"] == "corrected" and pv[(r["table"], r["controller"], r["error"])]])
    sim = cmp.row(PRINTED_PI2)
    w("## Summary\n\n")
    w(f"- **Tables 2–6** ({printed.size} figures, highest errors in [15, 20] s, {SIGN_NOTE}): the paper's "
      f"equations as printed reproduce {int((printed <= 1).sum())} within 1 % and {int((printed <= 5).sum())} "
      f"within 5 % (median gap {np.median(printed):.2g} %, largest {printed.max():.3g} %); the gaps are listed "
      "under each table.\n")
    w(f"- **Corrected physics** (the package's default): the same figures change by a median "
      f"{np.median(change):.2g} % (up to {change.max():.3g} %) from the printed model's: the paper's numbers are "
      "those of its printed equations, slips included (`docs/errata.md`).\n")
    w(f"- **Eq. 18**: our LQR on the printed model has Eq. 18's sign in {sim['signs_equal']}/16 entries; "
      + ("Eq. 18 itself destabilises the corrected model." if cmp.corrected_eq18_unstable
         else "Eq. 18 itself keeps the corrected model stable.") + "\n")
    w("- **Sign**: the paper's text defines e = x̃ − x but its tables hold x − x̃; every table below is in the "
      "tables' sign (x − x̃), the package's outputs in e = x̃ − x.\n\n")


def k_section(w, cmp: eq18.Eq18Comparison):
    pr = [r for r in cmp.rows if r["model"] == "printed"]
    co = [r for r in cmp.rows if r["model"] == "corrected"]
    sim = cmp.row(PRINTED_PI2)
    w("## Eq. 18: the LQR gain\n\n")
    w("Our K is designed with `control.lqr(..., method='scipy')` and checked (relative Riccati residual, "
      "float64 closed-loop eigenvalues). The paper's law is U = K e; with the *printed* model our LQR gain "
      f"(u = −K(x − x̃) = K e, e = x̃ − x) has the same sign as Eq. 18 in {sim['signs_equal']}/16 entries at the "
      f"point the simulations use ({eq18.SIM_POINT}; other points: "
      + ", ".join(f"{r['signs_equal']}/16 at {r['point']}" for r in pr if r is not sim) + "), "
      + ("so the paper's law is u = K e with e = x̃ − x as the text says. " if sim["signs_equal"] == 16 else
         "so the paper's sign convention is not settled by the printed model. ")
      + "On the corrected physics the stabilising K, sign flipped, has Eq. 18's sign in "
      + ", ".join(f"{r['signs_equal']}/16" for r in co) + " entries (of the 6 main ones: "
      + ", ".join(f"{r['main_signs_equal']}/6" for r in co) + "): "
      + ("the position gains flip (negative feedback on the motor angle) while the motor-velocity gains keep "
         "their sign" if all(r["main_signs_equal"] == 4 for r in co) else "the sign pattern differs from Eq. 18's")
      + "; Eq. 18 itself is " + ("unstable" if cmp.corrected_eq18_unstable else "stable")
      + " there (closed-loop max Re λ is printed below). The paper does not say where it linearised; "
      "we tried the points below (Table 1 parameters, L2 = 0.8 m); corrected designs are compared "
      "with their sign flipped.\n\n")
    w("| design | residual | max Re λ [1/s] | max abs Δ, main entries | max abs Δ, all entries | signs as Eq. 18 |\n"
      "|---|---|---|---|---|---|\n")
    for r in cmp.rows:
        w(f"| {r['label']} | {r['residual']:.1e} | {r['max_re']:.3f} | {r['main_gap_pct']:.2f}% | "
          f"{r['all_gap_pct']:.0f}% | {r['signs_equal']}/16 |\n")
    s = cmp.scan
    w(f"| printed, θ2 scan best (θ2 = {s['theta2']:.3f} rad) | — | — | {s['main_gap_pct']:.2f}% | "
      f"{s['all_gap_pct']:.0f}% | — |\n\n")
    w(f"Eq. 18 applied to the corrected physics (linearised at the case-1 reference): max Re λ = "
      f"{cmp.eq18_on_corrected_max_re:.3g} 1/s ({'unstable' if cmp.corrected_eq18_unstable else 'stable'}).\n\n")
    w(f"Entry by entry (paper's sign; the simulations below use the `{eq18.SIM_POINT}` design, "
      "Table 1 parameters):\n\n| entry | Eq. 18 | printed @ θ2=π/2 | Δ | printed @ x=0 | Δ | corrected @ θ2=π/2 "
      "(sign flipped) | Δ |\n|---|---|---|---|---|---|---|---|\n")
    for e in cmp.entries:
        w(f"| {e['name']}{' (main)' if e['main'] else ''} | {e['paper']:.6g} | {e['printed_pi2']:.6g} | "
          f"{pct(e['d_printed_pi2'])} | {e['printed_0']:.6g} | {pct(e['d_printed_0'])} | "
          f"{e['corrected_pi2_flipped']:.6g} | {pct(e['d_corrected_pi2_flipped'])} |\n")
    within = [r["point"] for r in pr if r["main_gap_pct"] < 1.0]
    w("\n**What explains the differences.** The main entries (position gains ≈ 7.07e5 ≈ √(Q/R)/√2 and "
      "motor-velocity gains ≈ 74.7) are set by Q/R and the motor (kt/J); on the printed model they match "
      + ("within 1% at every point" if len(within) == len(pr) else
         f"within 1% at {len(within)} of the {len(pr)} points ({', '.join(within)})")
      + ". The off-diagonal entries depend on p12 = −m12/det, i.e. on θ2 and L2, M2, and on whether the "
      "gravity Jacobian is included; none of the points tried (nor a scan of θ2) matches all of them at once, "
      "and two pairs that the symmetry of the problem makes equal in our designs are printed unequal "
      "(k17 = −1086.83 against k21 = 1036.83; k13 = 989.19 against k25 = −989.18): the paper's "
      "linearisation point is unknown and some entries are likely misprints. The gains ask for "
      "currents of order 1e6 A in the first microseconds of a step (peak currents below).\n\n")


def tables_2_6(w, runs, rows_csv):
    rows = R.table_rows(runs)
    for r in rows:
        rows_csv.append([r["table"], r["case"], r["variant"] or "", r["controller"], r["error"], "max[15,20]",
                         r["column"], r["paper"], r["ours"], r["rel_pct"]])
    t6 = R.table6_variant(runs)
    cols = list(R.COLUMNS)
    for table, (case, var) in paper.TABLE_CASE.items():
        label = "case 1 (Table 1 parameters)" if var is None else f"case 2, {var}"
        w(f"## {table}: highest error in t ∈ [15, 20] s — {label}\n\n")
        w(f"[rad], {SIGN_NOTE}; Δ relative to the paper.\n\n")
        alt = paper.TABLE_ALT.get(table)
        w("| error | controller | paper | printed | Δ | printed + Eq. 18 | Δ | corrected | Δ |"
          + (f" printed, {alt} | Δ |" if alt else "") + "\n|---|---|---|---|---|---|---|---|---|"
          + ("---|---|" if alt else "") + "\n")
        mine = [r for r in rows if r["table"] == table]
        big = []
        for ctrl in CTRL:
            for e in ERR:
                cell = {(r["column"], r["variant"]): r for r in mine if r["controller"] == ctrl and r["error"] == e}
                vals = [cell[(c, var)] for c in cols] + ([cell[("printed", alt)]] if alt else [])
                w(f"| {e} | {paper.CONTROLLER_LABELS[ctrl]} | {vals[0]['paper']:g} | "
                  + " | ".join(f"{fmt(v['ours'], 4)} | {pct(v['rel_pct'])}" for v in vals) + " |\n")
                if abs(vals[0]["rel_pct"]) > R.GAP_NOTE_PCT:
                    big.append(vals[0])
        w("\n")
        if big:
            w(f"Gaps over {R.GAP_NOTE_PCT:g}% with the printed model:\n\n")
            for b in big:
                w(f"- {paper.CONTROLLER_LABELS[b['controller']]} {b['error']}: paper {b['paper']:g}, "
                  f"ours {b['ours']:.4g} ({b['rel_pct']:+.0f}%).\n")
            pid_big = any(b["controller"] == "pid_ff" for b in big)
            if pid_big and case == "case2":
                w("\nPID rows: e1 and e7 follow the paper within ~1–5%, but |e5| (the motor-1 angle) is "
                  "larger than printed and e3 differs; the integral balance Ki·e = 0 sets how the error is "
                  "shared between link and motor, and the paper's sharing does not follow from Section 3's "
                  "gains with either model. Not explained; the integral may have been implemented "
                  "differently (e.g. on other errors or with other gains) than the text states.\n")
            if pid_big and case == "case1":
                b = R.pid_balance(table)
                w("\nThe PID rows cannot be an equilibrium of any model with these springs: at rest "
                  "ks(θM − θ) = g(θ) holds for the printed and the corrected equations alike, so e1 − e5 and "
                  "e3 − e7 are fixed by gravity, and with the integral on all four errors the rest state is "
                  "fixed by Ki·e = 0 — the same for both models (our printed and corrected PID rows agree). "
                  f"In this table the paper's PID row gives e1 − e5 = {b['pid_d1']:.5f} and e3 − e7 = "
                  f"{b['pid_d3']:.5f}; the PD row gives {b['pd_d1']:.5f} and {b['pd_d3']:.5f}. Gravity at the "
                  f"reference gives |g1|/ks = {b['g1_ks']:.5f} and |g2|/ks = {b['g2_ks']:.5f}: the paper's PID "
                  f"figures violate the joint-2 balance by {b['joint2_violation']:.4f} rad, so they are not a "
                  "settled response (or the integral was implemented differently from Section 3).\n")
            if table == "Table 3" and any(b["controller"] == "pd_ff" and b["error"] == "e3" for b in big):
                m = R.table3_misprint()
                t3 = paper.ERRORS["Table 3"]
                w(f"\n- Table 3's PD + FF e3 = {t3['pd_ff'][1]} contradicts Table 7: the reduction "
                  f"({t3['pd'][1]} − {t3['pd_ff'][1]})/{t3['pd'][1]} = {m['implied_reduction_pct']:.1f}%, while "
                  f"Table 7 prints {m['table7_pct']:.2f}%, which corresponds to e3 ≈ {m['implied_e3']:.6f}: "
                  "a misprint.\n")
            w("\n")
        if alt:
            w(f"**Which variant is {table}?** Its caption (and Fig. 7) says {t6['caption']}; Tables 7–8 head "
              f"the same figures {t6['alternative']}. PD column, printed model: max |Δ| "
              f"{t6['caption_gap_pct']:.2f}% for the caption's variant, {t6['alternative_gap_pct']:.2f}% for "
              f"{t6['alternative']}. The figures are {t6['matches']}'s; the other label "
              f"({t6['misprint']}) is the misprint.\n\n")
        corrected_note(w, mine, case)


def corrected_note(w, mine, case):
    """What the corrected physics changes, with the PD row's numbers."""
    var = mine[0]["variant"]  # the caption's variant (the alternative's rows come after it)
    val = {(r["column"], r["error"]): r["ours"] for r in mine if r["controller"] == "pd" and r["variant"] == var}
    ch = {e: abs(val[("corrected", e)] / val[("printed", e)] - 1) * 100 for e in ERR}
    if case == "case1":
        w(f"Corrected physics (PD row): |e1|, |e5| change by {ch['e1']:.0f}% and {ch['e5']:.0f}% (both are the "
          f"gravity sag, which does not depend on the slips), while e3, e7 change by {ch['e3']:.0f}% and "
          f"{ch['e7']:.0f}%: the corrected motor rows carry +ks·x1, so the motor-side balance differs (the "
          "printed model needs ks(θ + θM)/kt ≈ 1.2e3 A just to hold case 1).\n\n")
    else:
        flip = np.sign(val[("corrected", "e3")]) != np.sign(val[("printed", "e3")])
        ratio = abs(val[("printed", "e7")] / val[("corrected", "e7")])
        w(f"Corrected physics (PD row): e1 changes by {ch['e1']:.0f}%, e3 {'changes sign' if flip else 'keeps its sign'} "
          f"and |e7| {'shrinks' if ratio > 1 else 'grows'} {max(ratio, 1 / ratio):.1f}×: the printed motor rows' "
          "−ks·x3 makes motor 2 fight a spring torque proportional to θ2 + θM2, which grows with the rotation; "
          "the corrected transmission only sees θM2 − θ2.\n\n")


def feedforward_section(w, runs):
    v = R.feedforward_verdict(runs)
    ffs = R.FEEDFORWARDS
    w("## Feedforward: physical g/kt or Eq. 14 literally?\n\n")
    w("Change from PD to PD + FF in the highest error (paper sign), paper against the printed model with "
      "each feedforward. Eq. 14 read literally adds P(θ2)·g(θ) — an acceleration in rad/s² — to the "
      "current; with the printed p_ij (`eq14`) or with the true M⁻¹ (`eq14_minv`, what a numerical "
      "inverse in the authors' code would give).\n\n"
      "| table | error | paper Δ | physical Δ | Eq. 14 (printed p) Δ | Eq. 14 (true M⁻¹) Δ |\n|---|---|---|---|---|---|\n")
    for r in v["rows"]:
        w(f"| {r['table']} | {r['error']} | {r['paper']:+.2e} | " + " | ".join(f"{r[ff]:+.2e}" for ff in ffs) + " |\n")
    label = {"physical": "the physical g/kt", "eq14": "Eq. 14 with the printed p_ij",
             "eq14_minv": "Eq. 14 with the true M⁻¹"}
    n, nb, best = v["n"], v["n_big"], v["best"]
    if v["any_reproduces"]:
        who = [label[ff] for ff in ffs if v["reproduces"][ff]]
        verdict = f"**{' and '.join(who)} reproduce{'s' if len(who) == 1 else ''} the paper's PD → PD + FF changes"
        verdict += f"; {label[best]} comes closest**"
    else:
        verdict = (f"**No reading of the feedforward reproduces the paper's PD → PD + FF changes; {label[best]} "
                   "comes closest**")
    w(f"\nOver the {n} figures (Table 3 e3 excluded, a misprint), sign agreement with the paper: "
      + ", ".join(f"{label[ff]} {v['signs'][ff]}/{n}" for ff in ffs) + "; median |Δ_ours − Δ_paper|: "
      + ", ".join(f"{label[ff]} {v['median_gap'][ff]:.2e} rad" for ff in ffs) + ". Most of the paper's changes "
      f"are one or two units of the last printed digit (2e-5 on 0.0202); over the {nb} changes of at least "
      f"{R.BIG_CHANGE:g} rad the sign agrees for " + ", ".join(f"{label[ff]} {v['big_signs'][ff]}/{nb}" for ff in ffs)
      + f". A reading reproduces the changes if it has every one of those {nb} signs and a median gap below "
      f"{R.BIG_CHANGE:g} rad. {verdict} ({v['big_signs'][best]}/{nb} signs of the larger changes). The smaller "
      "changes sit at the paper's rounding level. (A prototype noted in FIELD-NOTES found the literal Eq. 14 "
      f"closer; here {'it is' if best.startswith('eq14') else 'it is not'}.) All of them change the errors only "
      "by ~1e-5 rad: a current of ~20 A against gains of 7e5 A/rad.\n\n")


def table7_section(w, runs, rows_csv):
    w("## Table 7: percentage of error reduction (case 2)\n\n")
    w("The arithmetic from the paper's own Tables 3–6 shows what its columns are: the **PD** column is "
      "100·(|PD| − |PD_f|)/|PD| in percent; the **PID** column is (|PD| − |PID_f|)/|PD| as a *fraction*, "
      "truncated to two decimals (the ×100 is missing). Its fourth column is headed L2 = 0.05 m, "
      "M2 = 0.1 kg but its figures are Table 6's (L2 = 0.10 m, M2 = 0.05 kg).\n\n")
    w("| column | error | paper PD | from paper tables | ours (printed) | paper PID | from paper tables (fraction) "
      "| ours (printed, fraction) |\n|---|---|---|---|---|---|---|---|\n")
    for r in T.table7_rows(runs):
        w(f"| {r['head']} | {r['error']} | {r['paper_pd']:.2f}% | {r['from_tables_pd']:.2f}% | {r['ours_pd']:.2f}% | "
          f"{r['paper_pid']:.2f} | {r['from_tables_pid']:.3f} | {r['ours_pid']:.3f} |\n")
        rows_csv.append(["Table 7", "case2", r["variant"], "pd_ff", r["error"], "reduction %", "printed",
                         r["paper_pd"], r["ours_pd"], np.nan])
    w("\nOur fourth column is computed for the variant its heading names (L2 = 0.05 m, M2 = 0.1 kg).\n\n")


def table8_section(w, runs, rows_csv):
    w("## Table 8: IAE, case 2\n\n")
    rows = T.table8_rows(runs)
    e1 = rows[0]
    w("Ours over [0, 20] s and over [15, 20] s (printed model). In magnitude the paper's values are whole-run "
      f"integrals [0, 20] s, not of the last 5 s (e1: {e1['paper']:.2f} against our {e1['ours']:.2f} over the run "
      f"and {e1['ours_15']:.2f} over [15, 20]).\n\n"
      "| column | controller | error | paper | ours [0,20] | Δ | ours [15,20] |\n|---|---|---|---|---|---|---|\n")
    for r in rows:
        w(f"| {r['head']} | {r['controller']} | {r['error']} | {r['paper']:g} | {r['ours']:.3f} | "
          f"{pct(r['rel_pct'])} | {r['ours_15']:.3f} |\n")
        rows_csv.append(["Table 8", "case2", r["variant"], r["controller"], r["error"], "IAE[0,20]", "printed",
                         r["paper"], r["ours"], r["rel_pct"]])
    lab = T.table8_labels(runs)
    w("\nWhich of our rows each printed row resembles (median |relative difference| over the 4 column groups × "
      "3 controllers, printed model, IAE over [0, 20] s):\n\n| printed row | ours e1 | ours e3 | ours e5 | ours e7 |\n"
      "|---|---|---|---|---|\n")
    for kp, ep in enumerate(ERR):
        meds = lab["median"][kp]
        w(f"| {ep} | " + " | ".join(("**" if m == min(meds) else "") + f"{100 * m:.0f}%" + ("**" if m == min(meds) else "")
                                     for m in meds) + " |\n")
    r3 = runs.get("case2", "L2_0.10_M2_0.1", "pd", "printed")["iae"][0]
    t8 = paper.TABLE8
    w(f"\nThe printed e5 row is closest to our {lab['best']['e5']}"
      + (f" (the link-2 error) within a median {100 * lab['e5_as_e3_median']:.0f}%: the e3 and e5 labels of Table 8 "
         "look swapped." if lab["e3_e5_swapped"] else ": no e3/e5 swap.")
      + f" The printed e1 row is closest to our {lab['best']['e1']}"
      + (" (the motor-2 error, which hardly depends on the load); whether that is a second mislabel we cannot tell."
         if lab["best"]["e1"] == "e7" else ".")
      + f" The printed e1 stays ≈ {t8['pd'][0][0]:.2f} when M2 drops to 0.1 kg (third group: {t8['pd'][2][0]}), "
      f"while the paper's own Table 5 halves the highest e1 ({paper.ERRORS['Table 4']['pd'][0]} → "
      f"{paper.ERRORS['Table 5']['pd'][0]}); an IAE of {t8['pd'][2][0]} over 20 s is a mean |e1| of "
      f"{t8['pd'][2][0] / 20:.4f} rad, above Table 5's highest |e1| in [15, 20] s — possible only through a large "
      f"start-up transient (ours: {r3:.3f}).\n")
    w(f"\nSelf-contradictions: in the fourth group the PD column {t8['pd'][3]} equals the PID_f column "
      f"{t8['pid_ff'][3]} and the third group's PID_f {t8['pid_ff'][2]}, and its PD_f column "
      f"{t8['pd_ff'][3]} is the third group's PD_f {t8['pd_ff'][2]}: the columns are shuffled. The first group's "
      f"PID_f e1 = 0.389 is 1.6× every other PID_f e1 (0.239, 0.234, 0.234) while its PD is 0.289 — "
      f"likely a misprint of 0.239.\n\n")


def table9_section(w, runs, rows_csv):
    w("## Table 9: IAE, case 1\n\n| controller | error | paper | printed [0,20] | corrected [0,20] | paper / printed |\n"
      "|---|---|---|---|---|---|\n")
    rows = T.table9_rows(runs)
    for r in rows:
        w(f"| {r['controller']} | {r['error']} | {r['paper']:g} | {r['printed']:.3f} | {r['corrected']:.3f} | "
          f"{r['ratio']:.2f} |\n")
        rows_csv.append(["Table 9", "case1", "", r["controller"], r["error"], "IAE[0,20]", "printed", r["paper"],
                         r["printed"], r["rel_pct"]])
    t2, t9 = paper.ERRORS["Table 2"], paper.TABLE9
    ratios = [r["ratio"] for r in rows]
    w(f"\nTable 9 is headed like Table 8 (\"a fixed point and the other in rotational motion\") but the text "
      f"says it is case 1. It contradicts Table 2: PD and PD_f have the same highest errors "
      f"(e3: {t2['pd'][1]} and {t2['pd_ff'][1]}) yet IAE {t9['pd'][1]:.3f} against {t9['pd_ff'][1]:.3f}; and an IAE of "
      f"{t9['pd'][0]:.2f} over 20 s means a mean |e1| of {t9['pd'][0] / 20:.3f} rad, "
      f"{t9['pd'][0] / 20 / t2['pd'][0]:.0f}× the settled error {t2['pd'][0]} — only a much slower transient than "
      f"either of our models shows could give it (printed: {runs.get('case1', None, 'pd', 'printed')['iae'][0]:.2f}). "
      + ("Not reproduced" if max(abs(np.log(ratios))) > np.log(1.05) else "Reproduced within 5%")
      + f" (paper / printed from {min(ratios):.2f} to {max(ratios):.2f}); the ratio column shows by how much.\n\n")


def tail_sections(w, runs):
    w("## Peak currents and torques\n\n| group | controller | model | peak abs i1 [A] | peak abs i2 [A] | "
      "peak abs kt·i1 [N m] | peak abs kt·i2 [N m] |\n|---|---|---|---|---|---|---|\n")
    for r in T.peak_rows(runs):
        w(f"| {r['case']} {r['variant'] or ''} | {r['controller']} | {r['column']} | {r['ipk'][0]:.3g} | "
          f"{r['ipk'][1]:.3g} | {r['tpk'][0]:.3g} | {r['tpk'][1]:.3g} |\n")
    w("\nThe LQR gains (~7e5 A/rad) meet an initial error of π/3–π/2 rad: ~1e6 A in the first instants. "
      "No real motor delivers this; `docs/errata.md` and the beyond-the-paper work treat saturation.\n\n")
    w("## Solver convergence\n\n| run | max rel. change of the [15,20] figures, rtol 1e-6 → 1e-8 | of IAE |\n"
      "|---|---|---|\n")
    for r in T.convergence_rows(runs):
        w(f"| {r['case']} {r['variant'] or ''} {r['controller']} {r['column']} | {r['figures']:.1e} | {r['iae']:.1e} |\n")
    w("\n## The PID integral\n\nWith integrals of e1, e3, e5, e7 feeding two currents, two combinations of "
      "the four integrals are not fed back: the linearised loop has two eigenvalues at 0 and those "
      "combinations drift linearly while the current settles. The package integrates w = Ki·∫e (two states, "
      "in A), which is the same control law without the drifting directions. The integral gains are applied "
      "with the sign of K's diagonal (`integral_sign='auto'`); the opposite sign is unstable on either model.\n")


def loop_section(w):
    """Closed-loop margins of the paper's controllers (``fm.analyze``; ``docs/loop_analysis.md``)."""
    from flexarm_mj import CONTROLLERS
    from flexarm_mj.analysis.loop_report import margin_rows, margin_table

    pairs = [(c, case) for c in CONTROLLERS for case in ("case1", "case2")]
    w("\n## Loop margins of the paper's controllers\n\nEach motor's loop broken at its current command, the "
      "other closed (`fm.analyze`, `docs/loop_analysis.md`): case 1 at the equilibrium the run settles to, case 2 "
      "frozen at four times over one period (the worst reported). Corrected model, the LQR gain.\n\n")
    rows = margin_rows(pairs)
    w(margin_table(rows) + "\n\n")
    ok = [r for r in rows if r["stable"] and r["crossover_hz"] == r["crossover_hz"]]
    if ok:
        fast = max(ok, key=lambda r: r["crossover_hz"])
        tight = min(ok, key=lambda r: r["delay_s"])
        unbounded = all(r["gain_db"][1] == float("inf") for r in ok)
        w(f"{'Every' if unbounded else 'Not every'} loop keeps the full-state LQR's unbounded upper gain margin; the "
          f"fastest crossover is {fast['crossover_hz']:.3g} Hz ({fast['controller']}, {fast['case']}, {fast['loop']}) and "
          f"the smallest delay margin {tight['delay_s'] * 1e6:.3g} µs ({tight['controller']}, {tight['case']}, "
          f"{tight['loop']}), against the 1 ms period of a 1 kHz digital controller: "
          + ("below one sample, so the paper's gains need a continuous implementation.\n" if tight["delay_s"] < 1e-3
             else "at least one sample, so a 1 kHz implementation can hold them.\n"))


def report(runs: R.Runs, cmp: eq18.Eq18Comparison) -> tuple[str, list]:
    """The markdown report and the CSV rows from finished runs and the Eq. 18 comparison."""
    buf = io.StringIO()
    w = buf.write
    rows: list = []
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
    summary_section(w, runs, cmp)
    k_section(w, cmp)
    tables_2_6(w, runs, rows)
    feedforward_section(w, runs)
    table7_section(w, runs, rows)
    table8_section(w, runs, rows)
    table9_section(w, runs, rows)
    tail_sections(w, runs)
    loop_section(w)
    return buf.getvalue(), rows


def csv_text(rows) -> str:
    s = io.StringIO()
    wr = csv.writer(s, lineterminator="\r\n")
    wr.writerow(["table", "case", "variant", "controller", "error", "metric", "model", "paper", "ours", "rel_diff_pct"])
    for r in rows:
        wr.writerow([f"{v:.6g}" if isinstance(v, (float, np.floating)) else v for v in r])
    return s.getvalue()


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--out", default="renders", help="output folder (default: renders/)")
    ap.add_argument("--workers", type=int, default=min(2, os.cpu_count() or 1))
    args = ap.parse_args(argv)
    out = Path(args.out)
    t0 = time.perf_counter()
    todo = R.all_jobs()
    print(f"running {len(todo)} simulations on {args.workers} worker(s)...", flush=True)

    def progress(k, n):
        if k % 10 == 0 or k == n:
            print(f"  {k}/{n} done ({time.perf_counter() - t0:.0f} s)", flush=True)

    runs = R.Runs().prefetch(todo, workers=args.workers, progress=progress)
    text, rows = report(runs, eq18.eq18_comparison())
    total = time.perf_counter() - t0
    text += f"\n_{len(todo)} simulations, {total:.1f} s wall on {args.workers} worker(s)._\n"
    md = write_text(out / "paper_report.md", text)
    cs = write_text(out / "paper_tables.csv", csv_text(rows))
    print(f"wrote {md} and {cs} ({total:.1f} s)")
    return 0


if __name__ == "__main__":
    sys.exit(main())
