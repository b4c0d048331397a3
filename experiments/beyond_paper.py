"""Beyond the paper: gc and flat controllers, the energy-limited source (case 3), current saturation.

Writes ``renders/beyond_report.md``, ``renders/beyond_table.csv`` and PNG plots (or under ``--out``).
Usage: ``python experiments/beyond_paper.py [--out DIR] [--engines analytic,mujoco]``.

A template: numbers and verdicts come from :mod:`flexarm_mj.studies.beyond` and
:func:`flexarm_mj.analysis.validation.native_dcmotor_check`.
"""

from __future__ import annotations

import argparse
import csv
import io
import sys
import time
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402

import flexarm_mj as fm  # noqa: E402
from flexarm_mj.studies import beyond as B  # noqa: E402
from flexarm_mj.model.fileio import save_figure, write_text  # noqa: E402


def section_controllers(w, engines, rows_csv, t0):
    w("## 1. All controllers, cases and variants\n\n| case | variant | controller | engine | e1 [rad] | e3 [rad] "
      "| IAE e1 [rad s] | IAE e3 [rad s] | peak abs i1 [A] | peak abs i2 [A] |\n|---|---|---|---|---|---|---|---|---|---|\n")
    res = B.controller_runs(engines, progress=lambda c, v: print(f"  {c} {v or ''} done "
                                                                  f"({time.perf_counter() - t0:.0f} s)", flush=True))
    for r in B.controller_rows(res):
        w(f"| {r['case']} | {r['variant'] or '-'} | {r['controller']} | {r['engine']} | {r['e1']:.3e} | {r['e3']:.3e} | "
          f"{r['iae1']:.4f} | {r['iae3']:.4f} | {r['ipk1']:.3g} | {r['ipk2']:.3g} |\n")
        rows_csv.append([r["case"], r["variant"] or "", r["controller"], r["engine"], "", r["e1"], r["e3"], r["iae1"],
                         r["iae3"], r["ipk1"], r["ipk2"]])
    w("\n**Claims checked (also asserted by `tests/test_beyond.py`):**\n\n")
    for eng in engines:
        s = B.gc_sag(res, eng)
        w(f"- {eng}, case 1, `gc`: |e1| = {s['gc_e1']:.1e}, |e3| = {s['gc_e3']:.1e} rad (PD: {s['pd_e1']:.4f}, "
          f"{s['pd_e3']:.4f}) — " + ("the gravity sag is gone.\n" if s["gone"] else
                                     f"the gravity sag is not removed (bound {B.GC_BOUND:g} rad).\n"))
        f = B.flat_improvement(res, eng)
        w(f"- {eng}, case 2, `flat` against `pid_ff`: the smallest improvement over the five variants and "
          f"e1, e3 is {f['min_ratio']:.0f}× (required ≥ {B.FLAT_REQUIRED:.0f}×: "
          f"{'met' if f['meets'] else 'not met'}).\n")
    w("\nThe motor errors e5, e7 of `gc` and `flat` are not small, by design: they are measured against the "
      "paper's motor reference θ̃M = θ̃, and these controllers hold the motor ahead of the link by the "
      "deflection the spring needs.\n\n")


def section_source(w, engines, rows_csv, out):
    m = fm.DCMotorParams()
    w("## 2. An energy-limited source (case 3)\n\n")
    w(f"Motor 2 is driven by a voltage V ramped to {m.V:g} V in {m.ramp:g} s through its armature circuit "
      f"(R = {m.R:g} Ω, L = {m.L:g} H, ke = {m.ke:g} V s/rad, |V| ≤ {m.V_max:g} V, |i| ≤ {m.i_max:g} A); link 1 is "
      "regulated at π/3 by the LQR with gravity compensation. The speed of link 2 is not prescribed: it "
      "results from the motor and the load. For a light load the steady speed is "
      f"kt V / (R(ka + bv) + kt ke) = {B.steady_speed():.4f} rad/s.\n\n")
    lo, hi = B.SPEED_WINDOW
    w(f"| L2 [m] | M2 [kg] | engine | mean θ̇2, {lo:g}–{hi:g} s [rad/s] | θ̇2 min..max, {lo:g}–{hi:g} s | "
      "max abs e1, 15–20 s [rad] | peak abs i2 [A] |\n|---|---|---|---|---|---|---|\n")
    src = B.source_runs(engines)
    fig, ax = plt.subplots(2, 1, figsize=(9, 6.5), sharex=True, layout="constrained")
    for (L2, M2, eng), s in src.items():
        r = s["result"]
        w(f"| {L2:g} | {M2:g} | {eng} | {s['mean_speed']:.4f} | {s['speed_min']:.3f}..{s['speed_max']:.3f} | "
          f"{abs(s['e1']):.2e} | {s['ipk'][1]:.2f} |\n")
        rows_csv.append(["case3", f"L2={L2:g},M2={M2:g}", "voltage", eng, s["mean_speed"], s["e1"], "", "", "",
                         s["ipk"][0], s["ipk"][1]])
        ls = "-" if eng == "analytic" else "--"
        ax[0].plot(r.t, r.x[:, 3], ls, lw=1, label=f"L2={L2:g} m, M2={M2:g} kg ({eng})")
        ax[1].plot(r.t, r.error[:, 0], ls, lw=1)
    pres = fm.simulate("case2", "gc", params=fm.variant("L2_0.05_M2_1"))
    ax[0].plot(pres.t, pres.x_ref[:, 3], "k:", lw=1, label="case 2 prescribed θ̇̃2 = cos t + 1")
    ax[1].plot(pres.t, pres.error[:, 0], "k:", lw=1)
    ax[0].set_ylabel("θ̇2 [rad/s]")
    ax[0].set_ylim(-0.5, 2.5)
    ax[1].set_ylabel("e1 = θ̃1 − θ1 [rad]")
    ax[1].set_ylim(-0.01, 0.01)
    ax[1].set_xlabel("t [s]")
    for a in ax:
        a.grid(alpha=0.3)
    ax[0].legend(fontsize=7, ncol=2)
    fig.suptitle("Energy-limited source: rotation speed and link-1 error for several loads")
    png1 = save_figure(fig, out / "beyond_case3_speed.png")
    for eng in engines:
        t = B.speed_trends(src, eng)
        byM, byL = t["by_M2"], t["by_L2"]
        w(f"\n{eng}: at L2 = 0.1 m the mean speed {'falls' if t['falls_with_M2'] else 'does not fall monotonically'} "
          f"as M2 grows (0.05 → 0.5 → 1 kg: {byM[0]:.4f} → {byM[1]:.4f} → {byM[2]:.4f} rad/s). At M2 = 1 kg and "
          f"L2 = 0.05 → 0.1 → 0.2 m it is {byL[0]:.4f} → {byL[1]:.4f} → {byL[2]:.4f} rad/s: the unbalance "
          "torque M2 g L2 grows with L2, but so does the rotor inertia M2 L2², which (a likely reason, not analysed "
          "further) filters the ripple that lowers the mean.\n")
    w(f"\n![speed]({png1.name})\n\nLink 1 feels the rotor's reaction (its error grows with M2·L2). Against the prescribed "
      "case 2 (dotted: θ̇̃2 = cos t + 1, tracked with any current it takes) the source here has a "
      "bounded current and its speed is an outcome, not an input.\n\n")
    if "mujoco" in engines:
        from flexarm_mj.analysis.validation import native_dcmotor_check

        chk = native_dcmotor_check(fm.ArmParams().replace(L2=0.10, M2=1.0))
        w("\n**MuJoCo's native `dcmotor`.** With motor 2 as MuJoCo's own `dcmotor` actuator (ctrl = voltage, "
          "τ = kt/R (V − ke θ̇M2)) instead of our co-simulated armature circuit (ctrl = current), "
          f"case 3 with L2 = 0.1 m, M2 = 1 kg: max |Δ| of θ1, θ2, θM1, θM2 = "
          f"{' / '.join(f'{v:.1e}' for v in chk['max_dtheta'])} rad over 20 s, mean speed "
          f"{chk['mean_speed'][0]:.6f} vs {chk['mean_speed'][1]:.6f} rad/s. The models match only where they "
          "are the same: L = 0 (we generate the native variant for the quasi-static circuit only) and no drive "
          "current limit (the check lifts ours; MuJoCo's dcmotor here has none), so the start-up current is "
          f"{chk['native'].peak_current()[1]:.0f} A in both.\n\n")


def section_saturation(w, engines, rows_csv, out, limits=(10.0, 30.0, 100.0)):
    hold, low = B.holding_current(), min(limits)
    w("## 3. Current limits\n\nEvery controller accepts `current_limit` (A). The paper's gains (~7e5 A/rad) "
      "ask for ~1e6 A at the start; with kt = 0.8 N m/A, holding the case-1 pose needs "
      f"|g1|/kt = {hold:.1f} A on motor 1, so a ±{low:g} A limit "
      + ("cannot hold the arm at all.\n\n" if hold > low else "can hold it.\n\n")
      + "| case | controller | limit [A] | engine | e1 [rad] | e3 [rad] | IAE e1 | peak abs i1 [A] |\n"
      "|---|---|---|---|---|---|---|---|\n")
    fig, ax = plt.subplots(1, 2, figsize=(11, 3.8), layout="constrained")
    for s in B.saturation_runs(limits, engine=engines[0]):
        c, lim, eng = s["controller"], s["limit"], s["engine"]
        if "error" in s:
            w(f"| case1 | {c} | {lim:g} | {eng} | unstable: {s['error']} | | | |\n")
            continue
        w(f"| case1 | {c} | {lim:g} | {eng} | {s['e1']:.3e} | {s['e3']:.3e} | {s['iae1']:.3f} | {s['ipk'][0]:.3g} |\n")
        rows_csv.append(["case1", f"ilim={lim:g}", c, eng, "", s["e1"], s["e3"], s["iae1"], "", s["ipk"][0], s["ipk"][1]])
        ax[0 if c == "pd" else 1].plot(s["result"].t, s["result"].error[:, 0], lw=1, label=f"±{lim:g} A")
    for a, c in zip(ax, ("pd", "gc")):
        a.set_title(f"case 1, {c}, saturated currents")
        a.set_xlabel("t [s]")
        a.set_ylabel("e1 [rad]")
        a.grid(alpha=0.3)
        a.legend(fontsize=8)
    png2 = save_figure(fig, out / "beyond_saturation.png")
    w(f"\n![saturation]({png2.name})\n\n")


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--out", default="renders")
    ap.add_argument("--engines", default=",".join(fm.ENGINES), help="comma-separated (default: all available)")
    args = ap.parse_args(argv)
    engines = [e for e in args.engines.split(",") if e]
    for e in engines:
        if e not in fm.ENGINES:
            ap.error(f"engine {e!r} not available (available: {', '.join(fm.ENGINES)})")
    out = Path(args.out)
    t0 = time.perf_counter()
    buf = io.StringIO()
    w = buf.write
    rows: list = []
    w("# Beyond the paper: gravity compensation, model-based tracking, an energy-limited source, saturation\n\n")
    w(f"Generated by `python experiments/beyond_paper.py`; corrected physics; engines: {', '.join(engines)}. "
      "Errors e = x̃ − x; highest error in t ∈ [15, 20] s (signed, as the paper) and IAE over [0, 20] s. "
      "See `docs/beyond.md` for the controllers and what they assume.\n\n")
    section_controllers(w, engines, rows, t0)
    section_source(w, engines, rows, out)
    section_saturation(w, engines, rows, out)
    total = time.perf_counter() - t0
    w(f"_{total:.0f} s wall._\n")
    write_text(out / "beyond_report.md", buf.getvalue())
    s = io.StringIO()
    wr = csv.writer(s)
    wr.writerow(["case", "variant", "controller", "engine", "mean_speed", "max_e1", "max_e3", "iae_e1", "iae_e3",
                 "peak_i1", "peak_i2"])
    wr.writerows(rows)
    write_text(out / "beyond_table.csv", s.getvalue())
    print(f"wrote {out / 'beyond_report.md'} ({total:.0f} s)")
    return 0


if __name__ == "__main__":
    sys.exit(main())
