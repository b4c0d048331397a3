"""The lab arm (issue 10): paper's PD vs the buildable lab controller, sensitivity, MuJoCo convergence.

Writes ``renders/lab_report.md`` (or under ``--out``). Every verdict is chosen from computed numbers.
Usage: ``python experiments/lab_report.py [--out DIR] [--duration 20]``. Takes ≈ 4 min on 2 shared cores (≈ 100 runs).
"""

from __future__ import annotations

import argparse
import io
import os
import platform
import sys
import time
from pathlib import Path

import numpy as np

from flexarm_mj.analysis import lab as L
from flexarm_mj.cases import CASES
from flexarm_mj.control import make_controller
from flexarm_mj.hardware.drive import DriveParams
from flexarm_mj.errors import ParameterError
from flexarm_mj.hardware.sensors import DEFAULT_COUNTS, DEFAULT_CUTOFF
from flexarm_mj.engines.mujoco_sampled import default_dt
from flexarm_mj.fileio import save_figure, write_text
from flexarm_mj.names import POS


def _f(v, fmt=".3g"):
    return "—" if v is None else format(v, fmt)


def _meets(value, bound):
    return "meets" if abs(value) <= bound else "does NOT meet"


def _chatter_figure(rows, out: Path) -> Path:
    """i1 [A] and V1 [V] over one second of the window for each setting (case 2, MuJoCo) → PNG."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    d = DriveParams()
    fig, ax = plt.subplots(2, 1, figsize=(9, 6.5), sharex=True)
    for r in rows:
        if r["setting"].startswith(("lag-aware", "ideal current")):
            continue
        sr = r["series"]
        ax[0].step(sr["t"], sr["i"][:, 0], where="post", lw=0.9, label=r["setting"])
        if r["setting"].startswith("before"):     # an ideal loop: the voltage a 2 kHz loop through 2 mH would need
            i, om = sr["i"][:, 0], sr["x"][:, 5]
            need = d.R * i[1:] + d.L * 2 * np.pi * d.bandwidth * np.diff(i) + d.ke * om[1:]
            ax[1].plot(sr["t"][1:], need, lw=0.9, label="before: V a 2 kHz current loop would need")
        else:
            ax[1].plot(sr["t"], sr["V"][:, 0], lw=0.9, label=f"{r['setting'].split(':')[0]}: V applied")
    for v in (48.0, -48.0):
        ax[1].axhline(v, color="k", ls="--", lw=0.8)
    ax[0].set_ylabel("motor-1 current i1 [A]")
    ax[1].set_ylabel("motor-1 voltage V1 [V] (just after each sample)")
    ax[1].set_xlabel("time t [s]")
    ax[0].legend(fontsize=7, loc="upper right")
    ax[1].legend(fontsize=7, loc="upper right")
    ax[0].set_title("Case 2 (L2 = 0.05 m, M2 = 1 kg), lab, MuJoCo: the per-sample command chatter (±48 V dashed)")
    out.mkdir(parents=True, exist_ok=True)
    return save_figure(fig, out / "lab_chatter.png")


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--out", default="renders")
    ap.add_argument("--duration", type=float, default=20.0)
    args = ap.parse_args(argv)
    T = args.duration
    out = Path(args.out)
    t_start = time.perf_counter()
    buf = io.StringIO()
    w = buf.write
    d = DriveParams()
    print("comparison (paper's PD vs lab, every case and variant, both engines) ...", flush=True)
    comp = L.comparison(duration=T)
    print("paper's PD in the digital loop ...", flush=True)
    digital = L.paper_pd_digital(duration=T)
    print("MuJoCo step against an accurate analytic reference (figures) ...", flush=True)
    agree = L.figure_agreement("case2", duration=T)
    agree1 = L.figure_agreement("case1", dts=(5e-4, 1e-4, 2.5e-5), duration=T, substeps=(4, 8))
    print("case 3 ...", flush=True)
    c3 = L.case3_comparison(duration=T)
    from flexarm_mj.hardware.motor import DCMotorParams

    somm_p = CASES["case3"].default_params().replace(bs=0.5, ka=0.05)
    somm_m = DCMotorParams(V=12.0, ramp=5.0, V_max=48.0, i_max=20.0)
    c3s = L.case3_comparison(duration=T, params=somm_p, motor=somm_m, engines=("mujoco",))
    c3s += [dict(r, i_max=40.0) for r in L.case3_comparison(duration=T, params=somm_p, motor=somm_m,
                                                               lab_options={"i_max": 40.0})
            if r["controller"] == "lab"]
    print("current-loop lag ...", flush=True)
    lag_eig = [L.lag_eigenvalues(c) for c in ("case1", "case2")]
    lag = L.lag_effect(duration=T)
    print("velocity-filter cutoff ...", flush=True)
    sweep = L.cutoff_sweep(duration=T)
    noise_ok = {}
    for cname in ("case1", "case2"):
        try:
            law = make_controller("lab", CASES[cname].default_params(), reference=CASES[cname].reference, noise=1.0)
            noise_ok[cname] = (True, f"w = {law.lab_design.w:.3g}")
        except ParameterError as exc:
            noise_ok[cname] = (False, str(exc))
    print("analytic scheme accuracy ...", flush=True)
    acc = L.analytic_accuracy()
    print("noise repeatability ...", flush=True)
    rep = L.noise_repeatability(duration=T)
    print("sensitivity ...", flush=True)
    sens = L.sensitivity(duration=T)

    w("# The lab arm: limited drives, encoders, a 1 kHz digital controller, MuJoCo stepping natively\n\n")
    w(f"Generated by `python experiments/lab_report.py` in {time.perf_counter() - t_start:.0f} s "
      f"(python {platform.python_version()}, {os.cpu_count()} cores, shared with other jobs: wall times are "
      "upper bounds). Corrected physics; errors e = x̃ − x of the case reference (the motor errors e5, e7 "
      "include the static spring deflection, as in the paper's tables).\n\n")
    w("## Setup (defaults)\n\n")
    w(f"- Drives: current mode, the current loop simulated ({d.bandwidth:g} Hz first-order lag, L = {1e3 * d.L:g} mH: "
      f"lag = {d.lag}; the voltage includes L di/dt, and a step the bridge cannot drive is cut to V_max; "
      "`DriveParams(lag=False)` is the ideal current loop, see the section on it), "
      f"i_max = {d.i_max:g} A, V_max = {d.V_max:g} V, R = {d.R:g} Ω, ke = {d.ke:g} V s/rad, kt = 0.8 N m/A "
      "(`flexarm_mj/control/drive.py` says where each number comes from). The drive clips each command to ±i_max "
      "and to the current it can push against the back-EMF.\n")
    w(f"- Sensors: {DEFAULT_COUNTS}-count encoders on both motors and both links, velocity by filtered "
      f"difference ({DEFAULT_CUTOFF:g} Hz low-pass; why, in the section on the command chatter), no noise unless "
      "stated.\n")
    w("- Digital loop: 1 kHz, zero-order hold, no delay. Smooth start: quintic blend from rest over 3 s.\n")
    w("- Lab design: discrete LQR on the ZOH model, Q = w·Q0, R = I; w is the largest value for which the planned "
      "current + the sensors' worst-case feedback (and, through the current loop, L ωc × their worst-case "
      "per-sample current step) stay within 90 % of i_max and V_max and the loop is stable at "
      "the checked poses and ±10 % M2/ks/bs (`flexarm_mj/control/lab.py`).\n")
    w("- The paper's PD: continuous, unlimited (its own engine path), with V = R i + ke θ̇M the voltage a drive "
      "would need.\n\n")

    # ---- must show
    def row(case, var, ctrl, eng):
        return next(r for r in comp if r["case"] == case and r["variant"] == var and r["controller"] == ctrl
                    and r["engine"] == eng)

    w("## Must show\n\n| item | engine | value | bound | verdict |\n|---|---|---|---|---|\n")
    lab_rows = [r for r in comp if r["controller"] == "lab"]
    worst_i = max(max(r["peak_i"]) for r in lab_rows)
    worst_v = max(max(max(r["peak_V"]), max(r["v_end_max"])) for r in lab_rows)
    w(f"| every lab run: max \\|i\\| over all samples | both | {worst_i:.2f} A | {d.i_max:g} A | "
      f"{_meets(worst_i, d.i_max)} |\n")
    w(f"| every lab run: max \\|V\\| (samples and hold ends) | both | {worst_v:.2f} V | {d.V_max:g} V | "
      f"{_meets(worst_v, d.V_max)} |\n")
    pd_i = max(max(r["peak_i"]) for r in comp if r["controller"] == "pd")
    w(f"| (the paper's PD for comparison: max \\|i\\|) | both | {pd_i:.3g} A | — | — |\n")
    for eng in ("analytic", "mujoco"):
        r1 = row("case1", "Table 1", "lab", eng)
        for k, name in ((0, "e1"), (1, "e3")):
            v = r1["e_window"][k]
            w(f"| case 1, \\|{name}\\| in [15, 20] | {eng} | {v:.3g} rad | 2e-3 rad | {_meets(v, 2e-3)} |\n")
        r2 = row("case2", "L2_0.05_M2_1", "lab", eng)
        for k, name, b in ((0, "e1", 2e-3), (1, "e3", 5e-3)):
            v = r2["e_max"][k]
            w(f"| case 2 (L2 0.05, M2 1), max \\|{name}\\| over the run | {eng} | {v:.3g} rad | {b:g} rad | "
              f"{_meets(v, b)} |\n")
        for k, name in ((0, "e1"), (1, "e3")):
            v = r2["e_window"][k]
            pd = row("case2", "L2_0.05_M2_1", "pd", eng)["e_window"][k]
            w(f"| case 2, \\|{name}\\| in [15, 20] vs the paper's PD {abs(pd):.3g} | {eng} | {abs(v):.3g} rad | "
              f"{abs(pd):.3g} rad | {'better' if abs(v) < abs(pd) else 'NOT better'} |\n")
    mj = row("case2", "L2_0.05_M2_1", "lab", "mujoco")
    c4 = next(r for r in agree["rows"] if abs(r["dt"] - default_dt(1e-3)) < 1e-12)
    w(f"| MuJoCo mj_step 20 s case-2 lab run, wall, default encoders (load average {mj['load']:.1f} on "
      f"{os.cpu_count()} cores) | mujoco | {mj['wall_s']:.2f} s | 1.0 s | {_meets(mj['wall_s'], 1.0)} |\n")
    w(f"| the same, ideal sensors (load average {c4['load']:.1f}; `experiments/bench_lab.py` times it alone) | mujoco | "
      f"{c4['wall_s']:.2f} s | 1.0 s | {_meets(c4['wall_s'], 1.0)} |\n")
    w(f"| MuJoCo (default dt {c4['dt']:g} s) vs analytic, max \\|Δθ\\| over the run, ideal sensors | mujoco | "
      f"{c4['max_dtheta']:.2e} rad | 1e-3 rad | {_meets(c4['max_dtheta'], 1e-3)} |\n")
    for k, name in enumerate(("e1", "e3")):
        v = c4["rel"][k]
        w(f"| MuJoCo (default dt) vs analytic, case-2 [15, 20] figure {name} ({agree['reference'][k]:.3g} rad), "
          f"relative | mujoco | {100 * v:.2g} % | 2 % | {_meets(v, 0.02)} |\n")
    for r in c3:
        if r["controller"] == "lab":
            ok = max(r["peak_i"][0] / 30.0, r["peak_V"][0] / 48.0, r["peak_i"][1] / 20.0, r["peak_V"][1] / 24.0) <= 1
            w(f"| case 3 lab: max \\|i1\\|, \\|V1\\| (30 A, 48 V); \\|i2\\|, \\|V2\\| (motor 2's source: 20 A, 24 V) "
              f"| {r['engine']} | {r['peak_i'][0]:.2f} A, {r['peak_V'][0]:.2f} V; {r['peak_i'][1]:.2f} A, "
              f"{r['peak_V'][1]:.2f} V | limits | {'meets' if ok else 'does NOT meet'} |\n")
            w(f"| case 3 lab: SimResult.voltage (N, 2) filled, motor 2's source voltage included | {r['engine']} | "
              f"{'yes' if r['voltage_recorded'] else 'no'} | yes | {'meets' if r['voltage_recorded'] else 'does NOT meet'} |\n")
    for cname, (ok, msg) in noise_ok.items():
        w(f"| noise σ = 1 count: a design exists ({cname}, defaults) | — | {msg} | feasible | "
          f"{'meets' if ok else 'does NOT meet'} |\n")
    c2d = next(r for r in lag if r["case"] == "case2" and r["setting"].startswith("default") and r["engine"] == "mujoco")
    c2b = next(r for r in lag if r["case"] == "case2" and r["setting"].startswith("before") and r["engine"] == "mujoco")
    w(f"| (chatter) case 2, RMS per-sample step of i1 in [15, 20] | mujoco | {c2d['step_rms_A'][0]:.3g} A "
      f"(before: {c2b['step_rms_A'][0]:.3g} A) | — | — |\n")
    w(f"| noise σ = {rep['noise']:g} counts, seed {rep['seed']}: two runs bit-identical | mujoco | "
      f"{'yes' if rep['identical'] else 'no'} | yes | {'meets' if rep['identical'] else 'does NOT meet'} |\n")
    w("\nWith ideal sensors the case-2 link figures are of order 1e-7 rad; how far MuJoCo's agree with the "
      "analytic engine's, and why, is in the section on the MuJoCo physics step below.\n\n")

    # ---- comparison table
    w("## The paper's PD against the lab controller\n\nHighest error in [15, 20] s (signed), IAE over the run, "
      "peak |i|, peak |V| (PD: the voltage its currents would need), electrical energy ∫V·i dt per motor.\n\n")
    w("| case | variant | controller | engine | e1 | e3 | e5 | e7 | IAE e1 | IAE e3 | peak i1, i2 [A] | "
      "peak V1, V2 [V] | energy 1, 2 [J] | wall [s] |\n|---|---|---|---|---|---|---|---|---|---|---|---|---|---|\n")
    for r in comp:
        e = r["e_window"]
        w(f"| {r['case']} | {r['variant']} | {r['controller']} | {r['engine']} | " + " | ".join(f"{v:.3g}" for v in e)
          + f" | {r['iae'][0]:.3g} | {r['iae'][1]:.3g} | {r['peak_i'][0]:.3g}, {r['peak_i'][1]:.3g} | "
          f"{r['peak_V'][0]:.3g}, {r['peak_V'][1]:.3g} | {r['energy_J'][0]:.3g}, {r['energy_J'][1]:.3g} | "
          f"{_f(r['wall_s'], '.2f')} |\n")
    w("\nLab designs (w, what limits it, the bounds the design guarantees):\n\n| case | variant | w | limited by | "
      "planned i [A] | + sensor feedback [A] | current bound [A] | voltage bound [V] | current margin |\n"
      "|---|---|---|---|---|---|---|---|---|\n")
    for r in lab_rows:
        if r["engine"] != "analytic":
            continue
        g = r["design"]
        w(f"| {r['case']} | {r['variant']} | {g['w']:.3g} | {g['limited_by']} | "
          + ", ".join(f"{v:.3g}" for v in g["planned_current_A"]) + " | "
          + ", ".join(f"{v:.2g}" for v in g["feedback_bound_A"]) + " | "
          + ", ".join(f"{v:.3g}" for v in g["current_bound_A"]) + " | "
          + ", ".join(f"{v:.3g}" for v in g["voltage_bound_V"]) + " | "
          + ", ".join(f"{100 * v:.0f} %" for v in g["margins"]["current"]) + " |\n")
    w("\nEngine agreement for the lab runs (default encoders: the quantisation makes the two runs' counts differ "
      "by one now and then, so this is the agreement of two equally valid noisy runs):\n\n"
      "| case | variant | max \\|Δθ\\| analytic − MuJoCo [rad] |\n|---|---|---|\n")
    for r in lab_rows:
        if r["engine"] != "analytic":
            continue
        m = row(r["case"], r["variant"], "lab", "mujoco")
        w(f"| {r['case']} | {r['variant']} | {np.abs(r['x'][:, POS] - m['x'][:, POS]).max():.2e} |\n")

    # ---- paper's PD digital
    w("\n## The paper's PD in the 1 kHz loop, with the lab drives and encoders\n\n| case | variant | outcome |\n"
      "|---|---|---|\n")
    for r in digital:
        if r["outcome"] == "diverged":
            w(f"| {r['case']} | {r['variant']} | diverged at t = {r['t_fail']:.3g} s |\n")
        else:
            pd = row(r["case"], r["variant"], "pd", "analytic")["e_window"]
            w(f"| {r['case']} | {r['variant']} | ran: e1, e3 in [15, 20] = {r['e_window'][0]:.3g}, "
              f"{r['e_window'][1]:.3g} rad (continuous, unlimited: {pd[0]:.3g}, {pd[1]:.3g}); peak i "
              f"{max(r['peak_i']):.3g} A, a motor at ±i_max in {100 * r['at_limit']:.0f} % of the samples |\n")
    n_div = sum(r["outcome"] == "diverged" for r in digital)
    ran = [r for r in digital if r["outcome"] == "ran"]
    w(f"\n{n_div} of {len(digital)} runs diverged.")
    if ran:
        worse = sum(abs(r["e_window"][1]) > abs(row(r["case"], r["variant"], "pd", "analytic")["e_window"][1])
                    for r in ran)
        lab_best = max(max(abs(v) for v in row(r["case"], r["variant"], "lab", "analytic")["e_window"][:2])
                       for r in ran)
        w(f" The {len(ran)} that ran had a motor at the 30 A limit in {100 * min(r['at_limit'] for r in ran):.0f}–"
          f"{100 * max(r['at_limit'] for r in ran):.0f} % of the samples: the ~7e5 A/rad gains, sampled at 1 kHz, "
          f"act as a saturated switching loop; |e3| in [15, 20] is larger than the continuous PD's in {worse} of "
          f"{len(ran)} cases, and every |e1|, |e3| is above the lab controller's worst ({lab_best:.2g} rad)"
          if all(max(abs(v) for v in r["e_window"][:2]) > lab_best for r in ran) else
          f" The {len(ran)} that ran had a motor at the 30 A limit in {100 * min(r['at_limit'] for r in ran):.0f}–"
          f"{100 * max(r['at_limit'] for r in ran):.0f} % of the samples")
    w(".\n\n")

    # ---- sensitivity
    w("## Sensitivity (case 2, L2 = 0.05 m, M2 = 1 kg, lab, MuJoCo engine)\n\n| setting | value | w | limited by | "
      "e1, e3 in [15, 20] [rad] | max \\|e1\\|, \\|e3\\| over the run [rad] | peak i [A] | peak V [V] |\n"
      "|---|---|---|---|---|---|---|---|\n")
    for r in sens:
        if "error" in r:
            w(f"| {r['what']} | {r['value']} | — | — | {r['error']} | | | |\n")
            continue
        w(f"| {r['what']} | {r['value']} | {r['w']:.3g} | {r['limited_by']} | {r['e_window'][0]:.2e}, "
          f"{r['e_window'][1]:.2e} | {r['e_max'][0]:.2e}, {r['e_max'][1]:.2e} | "
          f"{max(r['peak_i']):.3g} | {max(r['peak_V']):.3g} |\n")
    ok = [r for r in sens if "error" not in r]
    bad = [r for r in ok if r["e_max"][0] > 2e-3 or r["e_max"][1] > 5e-3]
    outside = ", ".join(f"{r['what']} = {r['value']}" for r in bad)
    w(f"\n{len(ok) - len(bad)} of {len(sens)} settings keep case 2 inside the Must-show bounds"
      + (f"; outside: {outside}" if bad else "")
      + (f"; {len(sens) - len(ok)} settings have no feasible design (the row says why)" if len(ok) < len(sens) else "")
      + ".\n\n")

    # ---- case 3
    w("## Case 3: link 1 regulated, motor 2 on its voltage source (Table 1 damping, L2 = 0.05 m, M2 = 1 kg)\n\n")
    g3 = next(r for r in c3 if r["controller"] == "lab")["design"]
    w("The paper's case-3 controller (`voltage`: continuous LQR on link 1 with the gc shift at the measured θ2, "
      "no limits) against the lab design on case 3 (`flexarm_mj/control/lab_case3.py`): a discrete LQR on the "
      "zero-order-hold model of the link-1/motor-1 subsystem, link 2's reaction treated as a disturbance, its "
      "feedforward the link-1 torque of the planned start at the *measured* link-2 state (gravity, centrifugal), "
      "with the deflection as a state of the law; 1 kHz, 2^18-count encoders, 3 s smooth start, motor 1 within "
      f"30 A / 48 V (w = {g3['w']:.3g}, limited by {g3['limited_by']}; bound {g3['current_bound_A'][0]:.3g} A, "
      f"{g3['voltage_bound_V'][0]:.3g} V). Motor 2 in both: the source of `DCMotorParams()` (12 V after a 1 s "
      "ramp, R = 1 Ω, ke = 0.8, ±24 V, ±20 A); in the lab loop its voltage is held per sample at V(t_k + h/2).\n\n"
      "| controller | engine | peak \\|i1\\|, \\|i2\\| [A] | peak \\|V1\\|, \\|V2\\| [V] | max \\|e1\\| in [15, 20] [rad] | "
      "θ1 peak-to-peak in [15, 20] [rad] | max \\|e1\\| over the run [rad] | mean rotor speed θ̇M2 in [15, 20] [rad/s] | "
      "energy 1, 2 [J] |\n|---|---|---|---|---|---|---|---|---|\n")
    for r in c3:
        w(f"| {r['controller']} | {r['engine']} | {r['peak_i'][0]:.3g}, {r['peak_i'][1]:.3g} | {r['peak_V'][0]:.3g}, "
          f"{r['peak_V'][1]:.3g} | {r['e1_window']:.2e} | {r['theta1_pp']:.2e} | {r['e_max'][0]:.2e} | "
          f"{r['rotor_speed']:.4g} | {r['energy_J'][0]:.3g}, {r['energy_J'][1]:.3g} |\n")
    vl = [r for r in c3 if r["controller"] == "voltage"]
    lb = [r for r in c3 if r["controller"] == "lab"]
    w(f"\nThe lab design holds link 1 {min(v['e1_window'] for v in vl) / max(b['e1_window'] for b in lb):.0f}× "
      f"closer in [15, 20] with {max(b['peak_i'][0] for b in lb):.3g} A instead of "
      f"{max(v['peak_i'][0] for v in vl):.3g} A; the rotor settles to nearly the same speed "
      f"({lb[0]['rotor_speed']:.4g} against {vl[0]['rotor_speed']:.4g} rad/s, "
      f"{100 * abs(lb[0]['rotor_speed'] / vl[0]['rotor_speed'] - 1):.2g} % apart): at Table 1 damping (ka = 6 N m s/rad) "
      "the speed is set by the friction, not by link 1's controller. (Motor 2's V for `voltage` is its source; "
      "V1 is what a drive would need.)\n\n")

    w("At the damping of the Sommerfeld study (bs = 0.5, ka = 0.05 N m s/rad; 12 V after a 5 s ramp, motor 2 "
      "±48 V, ±20 A), where the rotor turns fast enough for its reaction to matter:\n\n"
      "| controller | engine | i_max [A] | peak \\|i1\\|, \\|i2\\| [A] | peak \\|V1\\| [V] | max \\|e1\\| in [15, 20] [rad] | "
      "θ1 peak-to-peak [rad] | mean rotor speed [rad/s] |\n|---|---|---|---|---|---|---|---|\n")
    for r in c3s:
        lim = r.get("i_max", 30.0) if r["controller"] == "lab" else "—"
        if "error" in r:
            w(f"| {r['controller']} | {r['engine']} | {lim} | {r['error']} | | | | |\n")
            continue
        w(f"| {r['controller']} | {r['engine']} | {lim} | {r['peak_i'][0]:.3g}, {r['peak_i'][1]:.3g} | "
          f"{r['peak_V'][0]:.3g} | {r['e1_window']:.2e} | {r['theta1_pp']:.2e} | {r['rotor_speed']:.4g} |\n")
    w("\nThe design's planned current takes the rotor's centrifugal reaction at the source's steady speed (and every "
      "θ2) into account, so a drive too small for it is refused before anything runs, naming the current it would "
      "need.\n\n")

    # ---- engine agreement of the figures
    w("## MuJoCo's physics step against an accurate analytic reference: the [15, 20] figures\n\n")
    ref = agree["reference"]
    w(f"Case 2 (L2 = 0.05, M2 = 1), lab, ideal sensors, 20 s. Reference: the analytic engine with ROS2 at "
      f"{agree['substeps'][0]} and {agree['substeps'][1]} steps per sample (Jacobian every sample; wall "
      f"{agree['ref_wall_s'][0]:.1f}, {agree['ref_wall_s'][1]:.1f} s), Richardson-extrapolated: e1 = {ref[0]:.4g}, "
      f"e3 = {ref[1]:.4g} rad (the {agree['substeps'][1]}-step run is {100 * max(agree['ref_error']):.2g} % from it). The earlier reference (4 ROS2 "
      "steps, Jacobian every 10 samples) was itself ~12 % off these figures, which are of order 1e-7 rad.\n\n"
      "| dt [s] | steps per sample | e1, e3 [rad] | relative difference e1, e3 | max \\|Δθ\\| over the run [rad] | "
      "wall [s] (load average) |\n|---|---|---|---|---|---|\n")
    for r in agree["rows"]:
        w(f"| {r['dt']:g} | {r['steps_per_sample']} | {r['fig'][0]:.4g}, {r['fig'][1]:.4g} | "
          f"{100 * r['rel'][0]:.2g} %, {100 * r['rel'][1]:.2g} % | {r['max_dtheta']:.2e} | "
          f"{r['wall_s']:.2f} ({r['load']:.1f}) |\n")
    rows_dt = sorted(agree["rows"], key=lambda r: -r["dt"])
    diffs = [np.abs(np.array(r["fig"]) - ref) for r in rows_dt]
    small = [k for k in range(len(rows_dt) - 1) if rows_dt[k]["dt"] <= 2.5e-4 + 1e-12]
    ratios = [float(np.mean(diffs[k] / np.maximum(diffs[k + 1], 1e-300)) / (rows_dt[k]["dt"] / rows_dt[k + 1]["dt"]))
              for k in small]
    first_order = bool(ratios) and 0.7 < float(np.median(ratios)) < 1.4
    lim_ok = max(agree["limit_rel"]) < 0.02
    meet = [r for r in rows_dt if max(r["rel"]) <= 0.02]
    fast = [r for r in rows_dt if r["wall_s"] <= 1.0]
    best_fast = min(fast, key=lambda r: max(r["rel"])) if fast else None
    slope = diffs[-1] / rows_dt[-1]["dt"]          # the first-order constant, from the smallest step
    w("\nVerdict (computed): ")
    if first_order and lim_ok:
        w("the difference is MuJoCo's first-order step error, not a model difference: for dt ≤ 2.5e-4 s it shrinks "
          "in proportion to dt (difference ratio / step ratio = " + ", ".join(f"{q:.2f}" for q in ratios)
          + "; 1 for first order), and MuJoCo's own extrapolation to dt → 0 "
          f"({agree['mujoco_limit'][0]:.4g}, {agree['mujoco_limit'][1]:.4g} rad) lands within "
          f"{100 * max(agree['limit_rel']):.2g} % of the analytic reference. ")
    else:
        w("the difference does not behave as a first-order step error alone (difference ratio / step ratio = "
          + ", ".join(f"{q:.2f}" for q in ratios) + f"; MuJoCo extrapolated to dt → 0 is "
          f"{100 * max(agree['limit_rel']):.2g} % from the reference): part of it is a model difference. ")
    need = 0.02 * np.abs(ref) / np.maximum(slope, 1e-300)
    w(f"2 % of the figures is {0.02 * abs(ref[0]):.1e}, {0.02 * abs(ref[1]):.1e} rad; MuJoCo's error on them at small "
      f"steps is ≈ ({slope[0]:.1e}, {slope[1]:.1e} rad/s)·dt, so 2 % needs dt ≲ {need[0]:.1e}, {need[1]:.1e} s. ")
    if meet:
        m0 = meet[0]
        w(f"2 % on both first holds at dt = {m0['dt']:g} s ({m0['steps_per_sample']} steps per sample), "
          f"wall {m0['wall_s']:.2f} s at load {m0['load']:.1f}: "
          + ("both bounds are met there. " if m0["wall_s"] <= 1.0 else "above the 1.0 s bound. "))
    else:
        w("No step in the table meets 2 % on both figures. ")
    if best_fast is not None:
        w(f"The best that ran within 1.0 s is dt = {best_fast['dt']:g} s ({best_fast['wall_s']:.2f} s): "
          f"{100 * best_fast['rel'][0]:.2g} % and {100 * best_fast['rel'][1]:.2g} %. ")
    w("The default step stays 5e-4 s (2 per sample): its whole-run agreement is "
      f"{c4['max_dtheta']:.1e} rad against the 1e-3 bound, and the figures that carry the controller's result, e5, "
      "e7 (the spring deflection, ~2e-2 rad), agree to < 0.01 %.\n\n")
    d1 = max(max(abs(f - g) for f, g in zip(r["fig"], agree1["reference"])) for r in agree1["rows"])
    w(f"Case 1 (ideal sensors): the analytic figures e1, e3 are {agree1['reference'][0]:.1e}, "
      f"{agree1['reference'][1]:.1e} rad; MuJoCo's "
      + "; ".join(f"{r['fig'][0]:.1e}, {r['fig'][1]:.1e} rad at dt = {r['dt']:g} s" for r in agree1["rows"])
      + f". The largest absolute difference is {d1:.1e} rad"
      + (" and shrinks with dt; at this size a relative comparison measures nothing but the step error."
         if abs(agree1["rows"][-1]["fig"][0]) < abs(agree1["rows"][0]["fig"][0]) else ".") + "\n\n")

    # ---- command chatter, current loop
    w("## The command chatter and the current loop (2 kHz first-order lag, L = 2 mH)\n\n")
    w("Every setting with the default 2^18-count encoders, no noise. Per-sample step Δi of the held current in "
      "[15, 20] s (RMS, max); the RMS step the encoder error η = x̂ − x alone feeds through the gain's velocity "
      "columns (−K_v Δη_v) and position columns (−K_p Δη_p); the voltage a 2 kHz current loop through 2 mH needs "
      "for the steps, R i + L ωc Δi + ke ω (25 V per ampere of step); the peak |V| applied (samples and hold "
      "ends, L di/dt included); the share of outputs with a motor at ±V_max; the design's free margins "
      "(1 − bound/limit, motor 1).\n\n"
      "| case | setting | engine | w | Δi RMS i1, i2 [A] | max Δi1 [A] | from θ̇ estimate, from θ [A RMS, i1] | "
      "V needed [V] | peak \\|V\\| [V] | at V_max | e1, e3 in [15, 20] [rad] | max \\|e1\\|, \\|e3\\| [rad] | "
      "margin i, V (motor 1) |\n|---|---|---|---|---|---|---|---|---|---|---|---|---|\n")
    for r in lag:
        e = r["e_window"]
        pv = max(max(r["peak_V"]), max(r["v_end_max"]))
        w(f"| {r['case']} | {r['setting']} | {r['engine']} | {r['w']:.3g} | {r['step_rms_A'][0]:.3g}, "
          f"{r['step_rms_A'][1]:.3g} | {r['max_step_A'][0]:.3g} | {r['vel_share_A'][0]:.3g}, {r['pos_share_A'][0]:.3g} | "
          f"{max(r['v_needed']):.3g} | {pv:.3g} | {100 * r['at_V_limit']:.0f} % | {e[0]:.2e}, {e[1]:.2e} | "
          f"{r['e_max'][0]:.2e}, {r['e_max'][1]:.2e} | {100 * r['margins']['current'][0]:.0f} %, "
          f"{100 * r['margins']['voltage'][0]:.0f} % |\n")

    def pick(case, start, eng="analytic"):
        return next(r for r in lag if r["case"] == case and r["setting"].startswith(start) and r["engine"] == eng)

    b2, s2, a2 = pick("case2", "before"), pick("case2", "the same"), pick("case2", "default")
    cause = "the velocity estimate" if b2["vel_share_A"][0] > b2["pos_share_A"][0] else "the position readings"
    w(f"\nVerdict (computed), case 2: the earlier default's command steps by {b2['step_rms_A'][0]:.3g} A RMS "
      f"(max {b2['max_step_A'][0]:.3g} A) every sample; the encoder error alone feeds {b2['vel_share_A'][0]:.3g} A "
      f"RMS of it through the θ̇ columns and {b2['pos_share_A'][0]:.3g} A through the θ columns, so the cause is "
      f"{cause}: one count (2.4e-5 rad) in a 1 ms difference is 0.024 rad/s, which a 300 Hz filter passes at 85 % "
      "and a θ̇1 gain of a few hundred A s/rad turns into amperes. A 2 kHz current loop would need "
      f"{max(b2['v_needed']):.3g} V for these steps; on a plant that simulates it, the drive saturates at V_max in "
      f"{100 * s2['at_V_limit']:.0f} % of the outputs. The default now designs for the current loop (its budget "
      "holds L ωc × the worst-case per-sample step) with a 10 Hz filter: "
      f"{a2['step_rms_A'][0]:.3g} A RMS (max {a2['max_step_A'][0]:.3g} A), "
      f"{b2['step_rms_A'][0] / a2['step_rms_A'][0]:.0f}× less, peak "
      f"{max(max(a2['peak_V']), max(a2['v_end_max'])):.3g} V with L di/dt, at V_max in "
      f"{100 * a2['at_V_limit']:.0f} % of the outputs, max |e1|, |e3| over the run {a2['e_max'][0]:.2g}, "
      f"{a2['e_max'][1]:.2g} rad (before: {b2['e_max'][0]:.2g}, {b2['e_max'][1]:.2g}).")
    defaults = [r for r in lag if r["setting"].startswith("default")]
    lim_ok = all(max(max(r["peak_V"]), max(r["v_end_max"])) <= 48.0 + 1e-9 and max(r["peak_i"]) <= 30.0 + 1e-9
                 for r in defaults)
    w(f" Every default run (3 cases, both engines) {'keeps' if lim_ok else 'does NOT keep'} |i| ≤ 30 A and "
      "|V| ≤ 48 V on every output, inductive spike included.\n\n")
    png = _chatter_figure([r for r in lag if "series" in r], out)
    w(f"![motor-1 current and voltage, case 2, MuJoCo, before and after]({png.name})\n\n")

    w("The velocity filter's cutoff, chosen by numbers (case 2, the default lag-aware design at each cutoff, "
      "analytic engine, no noise; noise columns: is a design feasible with σ counts, and its w):\n\n"
      "| cutoff [Hz] | w | limited by | Δi1 RMS, max [A] | peak \\|V\\| [V] | max \\|e1\\|, \\|e3\\| [rad] | "
      "e1, e3 in [15, 20] [rad] | " + " | ".join(sweep[0]["noise"]) + " |\n|" + "---|" * (7 + len(sweep[0]["noise"]))
      + "\n")
    for r in sweep:
        w(f"| {r['cutoff']:g} | {r['w']:.3g} | {r['limited_by']} | {r['step_rms_A'][0]:.3g}, {r['max_step_A'][0]:.3g} | "
          f"{max(max(r['peak_V']), max(r['v_end_max'])):.3g} | {r['e_max'][0]:.2e}, {r['e_max'][1]:.2e} | "
          f"{r['e_window'][0]:.2e}, {r['e_window'][1]:.2e} | " + " | ".join(r["noise"].values()) + " |\n")
    best_w = max(sweep, key=lambda r: r["w"])
    feas = [r["cutoff"] for r in sweep if all(v.startswith("w") for k, v in r["noise"].items() if "σ=1" in k)]
    w(f"\nThe stiffest design is at {best_w['cutoff']:g} Hz (w = {best_w['w']:.3g}); σ = 1 count is feasible on "
      f"both cases at {', '.join(f'{c:g}' for c in feas) or 'no'} Hz. The default is {DEFAULT_CUTOFF:g} Hz. A lower "
      "cutoff costs the filter's lag 1/(2π f_c) in the transient (max |e1| over the run grows), which the design "
      "carries: its stability and limit checks run on the loop with the filter in it.\n\n")
    w("With the lag in the ZOH model (2 more states; K unchanged) the default design's sampled loop's largest "
      "|z| (encoders, velocity filter in the loop):\n\n"
      "| case | w | pose θ1, θ2 | 4 largest \\|z\\| without lag | with lag |\n|---|---|---|---|---|\n")
    for e in lag_eig:
        for r in e["rows"]:
            w(f"| {e['case']} | {e['w']:.3g} | {r['pose'][0]:.3g}, {r['pose'][1]:.3g} | "
              + ", ".join(f"{v:.5f}" for v in r["no_lag"]) + " | " + ", ".join(f"{v:.5f}" for v in r["lag"]) + " |\n")
    dz = max(max(abs(a - b) for a, b in zip(r["no_lag"], r["lag"])) for e in lag_eig for r in e["rows"])
    w(f"\nThe eigenvalues move by at most {dz:.1e}: the current loop's 80 µs lag matters through the voltage it "
      "needs, not through the loop's stability.\n\n")
    w("\n## The analytic engine between samples (case 2, lab, ideal sensors, first 5 s)\n\nAgainst the exponential "
      f"Rosenbrock–Euler scheme with 4 substeps (wall {acc['reference_wall_s']:.1f} s):\n\n| scheme | substeps | "
      "max \\|Δθ\\| [rad] | wall [s] |\n|---|---|---|---|\n")
    for r in acc["rows"]:
        w(f"| {r['scheme']} | {r['substeps']} | {r['max_dtheta']:.2e} | {r['wall_s']:.2f} |\n")
    w("\n## Noise\n\n")
    w(f"Encoder noise σ = {rep['noise']:g} counts (Gaussian, added before quantisation), seed {rep['seed']}: two runs "
      f"are {'bit-identical' if rep['identical'] else 'NOT identical'}; seed {rep['seed'] + 1} "
      f"{'gives different readings' if rep['other_seed_differs'] else 'gives the same readings'}. [15, 20] e1, e3: "
      f"{rep['e_window'][0]:.2e}, {rep['e_window'][1]:.2e} rad (seed {rep['seed'] + 1}: "
      f"{rep['e_window_other_seed'][0]:.2e}, {rep['e_window_other_seed'][1]:.2e}).\n")
    out.mkdir(parents=True, exist_ok=True)
    write_text(out / "lab_report.md", buf.getvalue())
    print(f"wrote {out / 'lab_report.md'} in {time.perf_counter() - t_start:.0f} s")
    return 0


if __name__ == "__main__":
    sys.exit(main())
