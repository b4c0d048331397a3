"""The text of ``renders/sommerfeld.md``: a template filled from :func:`.sommerfeld_report.study` and the
numbers of :mod:`.sommerfeld_report`.

Only formatting happens here: every verdict word is picked (:func:`.report.word`) from a field
computed in :mod:`.sommerfeld_report` or :mod:`.sommerfeld`.
"""

from __future__ import annotations

import math

import numpy as np

from flexarm_mj.analysis.report import fmt, word
from flexarm_mj.studies.sommerfeld_report import MAP_BS, MAP_KA, MAP_M2, MAP_RATE, MAP_V, WIDTH, map_summary, power_rows

__all__ = ["render"]


def _verdicts(s: dict, n: dict) -> list[str]:
    light, table1, br, c, c1 = s["light"], s["table1"], s["branches"], s["capture"], s["capture1"]
    res, q, q1, cm = s["resonance"], s["quasi"], s["quasi1"], s["mujoco_capture"]
    L = ["## Verdicts", ""]
    L.append(f"- **Table 1 damping (bs = {table1.bs:g}, ka = {table1.ka:g})**: the branches "
             + word(n["t1_coincide"], "coincide", "differ")
             + f" (largest up/down difference {100 * c1['max_rel_diff']:.2f} % over the {int(c1['resolved'].sum())} "
             f"bins from {c1['lowest_resolved_V']:g} V up where a turn is short against the sweep) and the speed "
             + word(n["t1_matches"], "matches", "misses")
             + f" the friction-only prediction kt(V − keΩ)/R = (ka + bv)Ω within {100 * n['t1_friction']:.2f} %; "
             + word(c1["interval"] is None, "no capture.", f"capture at {fmt(c1['interval'])} V."))
    if n["capture_ok"]:
        L.append(f"- **Light damping (bs = {light.bs:g}, ka = {light.ka:g})**: capture over "
                 f"{fmt(c['interval'])} V ({c['width']:.1f} V wide, "
                 + word(n["capture_wide"], "meets", "misses")
                 + f" the ≥ 1 V asked) where the down branch is ≥ 10 % faster (up to "
                 f"{100 * (c['max_ratio'] - 1):.0f} %). The up branch stalls at {c['stall_speed']:.2f} rad/s "
                 f"from {fmt(c['stall_V'])} V and jumps at {c['jump_up_V']:.1f} V (+{c['jump_up']:.1f} rad/s); "
                 f"coming down the rotor stays above the resonance to {c['jump_down_V']:.1f} V, then drops "
                 f"({c['jump_down']:.1f} rad/s): hysteresis of {c['jump_up_V'] - c['jump_down_V']:.1f} V.")
    else:
        L.append(f"- **Light damping**: no capture interval ≥ 1 V was found (width {c['width']:.1f} V).")
    L.append(f"- The link-1 vibration peaks at {np.nanmax(br.up.amplitude):.3f} rad at {c['peak_amplitude_V']:g} V, "
             + word(n["peak_inside"], "inside", "outside") + " the capture interval.")
    res_err = n["resonance_error"]
    L.append(f"- **Resonance from the linearised closed loop** (`symbolic.arm_jacobian` + the controller's Jacobian at "
             f"θ1 = π/3, link 2 frozen at 16 angles over a turn): link-1 mode {res['omega_mean']:.2f} rad/s "
             f"({res['omega_min']:.2f}–{res['omega_max']:.2f} with θ2, damping ratio {res['zeta_mean']:.3f}); "
             + (f"{100 * res_err:.1f} % from the stall speed — " + word(n["resonance_within"], "within", "outside")
                + " the 10 % asked." if math.isfinite(res_err) else "no stall speed measured."))
    L.append(f"- **The regulator makes link 1 stiff**: with motor 1 clamped (no controller) the mode is at "
             f"{res['omega_clamped_mean']:.2f} rad/s (≈ √(ks/((M1+M2)L1²)) = {res['omega_rigid']:.2f}); the "
             f"paper-weighted LQR raises it by {100 * (res['omega_mean'] / res['omega_clamped_mean'] - 1):.0f} %, "
             f"so the capture sits at the closed-loop resonance, not the mechanical one.")
    if q["bistable"] is not None:
        qs_err = n["quasi_error"]
        L.append(f"- **Quasi-static construction**: two stable speeds coexist for {fmt(q['bistable'])} V "
                 f"(simulation: {fmt((c['jump_down_V'], c['jump_up_V']))} V"
                 + (f"); below the capture it predicts the up branch within {100 * qs_err:.1f} %" if
                    math.isfinite(qs_err) else ")")
                 + ". The linear drag underestimates the window's top (the jump up comes "
                 + f"{c['jump_up_V'] - q['bistable'][1]:.1f} V later in the simulation, at link-1 amplitudes of "
                 f"{np.nanmax(br.up.amplitude):.2f} rad where the linearisation no longer holds).")
    else:
        L.append("- **Quasi-static construction**: no bistability predicted for the light arm.")
    L.append("- At Table 1's damping the construction predicts " + word(
        q1["bistable"] is None, "no bistability", f"bistability at {fmt(q1['bistable'])} V") + ".")
    if n["mujoco_error"] is not None:
        mj_err = n["mujoco_error"]
        L.append(f"- **MuJoCo beside the analytic engine**: the branches agree within {100 * mj_err:.2g} % outside "
                 f"±1 V windows around the jumps ("
                 + word(n["mujoco_within"], "within", "outside")
                 + f" the 1 % asked); MuJoCo finds capture at {fmt(cm['interval'])} V and jumps at "
                 f"{fmt(cm['jump_up_V'])} / {fmt(cm['jump_down_V'])} V.")
    sw = s["sweep"]
    L.append(f"- Analytic sweep of {sw.result.t[-1]:.0f} s simulated in {sw.result.info['wall_s']:.1f} s wall "
             "(machine shared with other jobs; see `experiments/bench_sommerfeld.py`).")
    return L


def _power(br) -> list[str]:
    p = power_rows(br)
    L = ["## Where the power goes (light damping, means over whole turns)", "",
         "| V [V] | branch | Ω [rad/s] | amplitude [rad] | i2 [A] | V·i2 [W] | R·i2² [W] | shaft kt·i2·θ̇M2 [W] | "
         "friction [W] | damping bs [W] | motor 1 [W] |", "|" + "---|" * 11]
    for r in p["rows"]:
        L.append(f"| {r['V']:g} | {r['branch']} | {r['speed']:.2f} | {r['amplitude']:.3f} | {r['current']:.2f} | "
                 f"{r['p_elec']:.1f} | {r['p_ohm']:.1f} | {r['p_shaft']:.1f} | {r['p_friction']:.1f} | "
                 f"{r['p_damping']:.1f} | {r['p_motor1']:.1f} |")
    L += ["", f"In the capture at {p['V']:g} V the up branch puts {p['share_up_pct']:.0f} % of motor 2's shaft power "
          f"into the transmission damping (the vibration of link 1), against {p['share_down_pct']:.0f} % "
          "on the down branch at the same voltage; the current is "
          f"{p['current_ratio']:.1f}× higher for a rotor {100 * p['slower']:.0f} % slower.", ""]
    return L


def _maps(s: dict) -> list[str]:
    res_map, light = s["maps"][0], s["light"]
    L = ["## Maps", "", f"Simulated sweeps {MAP_V[0]:g} → {MAP_V[1]:g} → {MAP_V[0]:g} V (analytic engine, "
         f"{s['workers']} processes); hysteresis = jump-up − jump-down voltage [V], 0 without capture. Theory: "
         "width of the quasi-static bistable interval.", "", "![maps](sommerfeld_maps.png)", ""]
    tables = [("bs [N m s/rad] | ka [N m s/rad]", "bska", MAP_BS, MAP_KA, 1.0),
              ("M2·L2 [kg m] | rate [V/s]", "m2rate", MAP_M2, MAP_RATE, light.L2)]
    for k, (head, kind, firsts, seconds, unit) in enumerate(tables):
        L += ([""] if k else []) + [f"| {head} | capture [V] | hysteresis [V] | stall Ω [rad/s] | "
                                     "peak amplitude [rad] |", "|---|---|---|---|---|---|"]
        for a in firsts:
            for b in seconds:
                o = res_map[(kind, a, b)]
                L.append(f"| {a * unit:g} | {b:g} | {fmt(o['capture_V'])} | {o['hysteresis_V']:.1f} | "
                         f"{fmt(o['stall_speed'], '.2f')} | {o['peak_amplitude']:.3f} |")
    m = map_summary(res_map)
    (_, wb1, wb2), hb = m["widest_bska"]
    (_, wm1, wm2), hw = m["widest_m2rate"]
    (_, nm1, nm2), hn = m["narrowest_m2rate"]
    L += ["", (f"Capture vanishes in the simulated (bs, ka) grid for bs = {', '.join(f'{v:g}' for v in m['zero_bs'])} "
               "N m s/rad at some ka" if m["zero_bs"] else "Every simulated (bs, ka) cell shows capture")
          + f"; the widest hysteresis is {hb:.1f} V at (bs, ka) = ({wb1:g}, {wb2:g}). Over the unbalance and the rate "
          f"the widest is {hw:.1f} V at M2·L2 = {wm1 * light.L2:g} kg m, {wm2:g} V/s; the narrowest {hn:.1f} V at "
          f"M2·L2 = {nm1 * light.L2:g} kg m, {nm2:g} V/s.", ""]
    return L


def render(s: dict, numbers: dict, video: bool, elapsed_s: float) -> str:
    """The Markdown of the Sommerfeld report.

    Parameters
    ----------
    s : dict
        :func:`.sommerfeld_report.study`'s result.
    numbers : dict
        :func:`.sommerfeld_report.verdict_numbers` of ``s``.
    video : bool
        A capture video was written (``sommerfeld_capture.mp4/.png`` beside the report).
    elapsed_s : float
        Wall time of the report's runs [s] (its last line states it).
    """
    light, motor, br = s["light"], s["motor"], s["branches"]
    L = ["# The Sommerfeld effect of the voltage-driven unbalanced link", "",
         f"Case 3: link 1 regulated at π/3 by the case-3 controller (LQR + gravity compensation), motor 2 "
         f"driven by a voltage through its armature (R = {motor.R:g} Ω, ke = {motor.ke:g} V s/rad, L = 0), "
         f"L2 = {light.L2:g} m, M2 = {light.M2:g} kg (unbalance M2·L2 = {light.M2 * light.L2:g} kg m). "
         f"Voltage profile {', '.join(f'({t:g} s, {v:g} V)' for t, v in motor.profile)}: "
         f"{br.info['rate_V_per_s']:.2f} V/s up, then down. Means over "
         f"whole turns of motor 2 in {WIDTH:g} V bins (1 V at Table 1's damping, where a turn is slow).", ""]
    L += _verdicts(s, numbers)
    L += ["", "![speed](sommerfeld_speed.png)", "", "![amplitude and current](sommerfeld_amplitude_current.png)", "",
          "![construction](sommerfeld_construction.png)", "", "![power](sommerfeld_power.png)", ""]
    L += _power(br)
    if s["maps"] is not None:
        L += _maps(s)
    if video:
        L += ["## A capture on video", "", "MuJoCo, 29 V held with the rotor on the captured branch (6 s): "
              "[sommerfeld_capture.mp4](sommerfeld_capture.mp4).", "", "![capture](sommerfeld_capture.png)", ""]
    L += [f"Generated by `python experiments/sommerfeld.py` in {elapsed_s:.0f} s."]
    return "\n".join(L) + "\n"
