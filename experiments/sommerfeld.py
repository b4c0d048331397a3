"""The Sommerfeld effect of the voltage-driven unbalanced link (issue 12): report and charts.

Writes ``renders/sommerfeld.md``, ``renders/sommerfeld_*.png`` and, with MuJoCo rendering,
``renders/sommerfeld_capture.mp4/.png`` (or under ``--out``). Every verdict sentence is chosen
from computed fields.

Usage: ``python experiments/sommerfeld.py [--out DIR] [--no-mujoco] [--no-maps] [--no-video] [--workers 2]``
"""

from __future__ import annotations

import argparse
import math
import os
import sys
import time
from concurrent.futures import ProcessPoolExecutor
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

import flexarm_mj as fm  # noqa: E402
from flexarm_mj.analysis import sommerfeld as S  # noqa: E402
from flexarm_mj.cases import Case, RegulateLink1Reference  # noqa: E402
from flexarm_mj.fileio import save_figure, write_text  # noqa: E402

WIDTH = 0.5       # voltage bin [V]
MAP_BS = (0.25, 0.5, 1.0)
MAP_KA = (0.02, 0.05, 0.2)
MAP_M2 = (0.5, 1.0, 2.0)
MAP_RATE = (0.25, 0.5, 1.0)
MAP_V = (15.0, 40.0)   # swept voltages of the map runs [V]
MAP_RATE_BSKA = 0.5    # [V/s]


def _say(*a):
    print(*a, flush=True)


def _fmt(v, f="{:.3g}"):
    if v is None or (isinstance(v, float) and not math.isfinite(v)):
        return "—"
    if isinstance(v, tuple):
        return "–".join(f.format(x) for x in v)
    return f.format(v)


def _map_job(args):
    kind, a, b = args
    if kind == "bska":
        p, m = S.light_params(bs=a, ka=b), S.sweep_motor(V_hi=MAP_V[1], V_lo=MAP_V[0], rate=MAP_RATE_BSKA)
    else:
        p, m = S.light_params(M2=a), S.sweep_motor(V_hi=MAP_V[1], V_lo=MAP_V[0], rate=b)
    t0 = time.perf_counter()
    out = S.sweep_summary(p, m, WIDTH)
    out["job_wall_s"] = time.perf_counter() - t0
    return kind, a, b, out


def run_maps(workers: int):
    jobs = [("bska", bs, ka) for bs in MAP_BS for ka in MAP_KA] + [("m2rate", M2, r) for M2 in MAP_M2
                                                                   for r in MAP_RATE]
    res = {}
    with ProcessPoolExecutor(max_workers=workers) as ex:
        for k, (kind, a, b, out) in enumerate(ex.map(_map_job, jobs)):
            res[(kind, a, b)] = out
            _say(f"  map {k + 1}/{len(jobs)} {kind} ({a:g}, {b:g}): capture {_fmt(out['capture_V'])} V, "
                 f"hysteresis {out['hysteresis_V']:.2f} V ({out['job_wall_s']:.0f} s)")
    th_bs, th_ka = np.geomspace(0.1, 3.0, 8), np.geomspace(0.01, 1.0, 8)
    m = S.sweep_motor(V_hi=60.0)
    V, W = np.arange(0.0, 60.01, 0.25), np.linspace(0.5, 70.0, 700)
    theory = np.zeros((th_bs.size, th_ka.size))
    for i, bs in enumerate(th_bs):
        for j, ka in enumerate(th_ka):
            q = S.quasi_static(S.light_params(bs=bs, ka=ka), m, V=V, W=W, n_theta=8)
            theory[i, j] = 0.0 if q["bistable"] is None else q["bistable"][1] - q["bistable"][0] + 0.25
    return res, (th_bs, th_ka, theory)


def _branch_plot(ax, br, c, label, style, color_up="C0", color_dn="C3"):
    ax.plot(br.V, c["up"], style, color=color_up, label=f"{label}: up", ms=3)
    ax.plot(br.V, c["down"], style, color=color_dn, label=f"{label}: down", ms=3, mfc="none")


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--out", default="renders")
    ap.add_argument("--no-mujoco", action="store_true", help="skip the MuJoCo sweep")
    ap.add_argument("--no-maps", action="store_true", help="skip the (bs, ka) and (M2, rate) maps")
    ap.add_argument("--no-video", action="store_true", help="skip the capture video")
    ap.add_argument("--workers", type=int, default=2, help="processes for the maps")
    args = ap.parse_args(argv)
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    t_start = time.perf_counter()

    light, table1 = S.light_params(), S.table1_params()
    motor = S.sweep_motor()  # 0 → 34 → 0 V at 0.34 V/s after 5 s at 0 V
    _say("light sweep (analytic) ...")
    sw = S.run_sweep(light, motor)
    br = S.bin_branches(sw, WIDTH)
    c = S.capture(br)
    _say(f"  {sw.result.info['wall_s']:.1f} s wall; capture {_fmt(c['interval'])} V")
    _say("Table-1 sweep (analytic) ...")
    sw1 = S.run_sweep(table1, motor)
    br1 = S.bin_branches(sw1, 1.0)
    c1 = S.capture(br1)
    res = S.resonance(light, motor)
    q = S.quasi_static(light, motor)
    q1 = S.quasi_static(table1, motor, V=np.arange(0.0, 34.01, 0.5))
    mj = cm = None
    if not args.no_mujoco:
        _say("light sweep (MuJoCo) ...")
        mjs = S.run_sweep(light, motor, engine="mujoco")
        mj = S.bin_branches(mjs, WIDTH)
        cm = S.capture(mj)
        _say(f"  {mjs.result.info['wall_s']:.1f} s wall")
    maps = None
    if not args.no_maps:
        _say("maps ...")
        maps = run_maps(args.workers)

    # ---------------------------------------------------------------- numbers behind the verdicts
    res_t1 = c1["resolved"]
    t1_fric = max(float(np.max(np.abs(b.speed[res_t1 & np.isfinite(b.speed)]
                                      / S.friction_only_speed(table1, motor, b.voltage[res_t1 & np.isfinite(b.speed)])
                                      - 1))) for b in (br1.up, br1.down))
    cap_ok = c["interval"] is not None and c["width"] >= 1.0
    peak_in = cap_ok and c["interval"][0] <= c["peak_amplitude_V"] <= c["interval"][1]
    res_err = abs(res["omega_mean"] / c["stall_speed"] - 1) if c["stall_speed"] else math.nan
    below = br.V < (c["interval"][0] - 2.0 if cap_ok else np.inf)
    qs_err = np.nan
    if np.any(below):
        pts = q["points"]
        pred = np.array([pts["speed"][pts["stable"] & np.isclose(pts["V"], v, atol=0.051)].min()
                         if np.any(pts["stable"] & np.isclose(pts["V"], v, atol=0.051)) else np.nan for v in br.V])
        sel = below & (br.V > 5.0) & np.isfinite(pred)
        qs_err = float(np.max(np.abs(pred[sel] / c["up"][sel] - 1)))
    mj_err = None
    if mj is not None:
        win = np.zeros(br.V.size, bool)
        for jv in (c["jump_up_V"], c["jump_down_V"]):
            if jv is not None:
                win |= np.abs(br.V - jv) <= 1.0
        errs = []
        for name in ("up", "down"):
            ok = ~win & np.isfinite(c[name]) & np.isfinite(cm[name]) & (br.V > 1.0)
            errs.append(float(np.max(np.abs(cm[name][ok] / c[name][ok] - 1))))
        mj_err = max(errs)

    # ---------------------------------------------------------------- charts
    files = []
    fig, axs = plt.subplots(1, 2, figsize=(13, 5))
    ax = axs[0]
    _branch_plot(ax, br, c, "analytic", "o-")
    if mj is not None:
        ax.plot(mj.V, cm["up"], "+", color="k", label="MuJoCo: up", ms=5)
        ax.plot(mj.V, cm["down"], "x", color="k", label="MuJoCo: down", ms=4)
    pts = q["points"]
    ax.plot(pts["V"][pts["stable"]], pts["speed"][pts["stable"]], ".", color="C2", ms=3, zorder=5,
            label="quasi-static: stable")
    ax.plot(pts["V"][~pts["stable"]], pts["speed"][~pts["stable"]], ".", color="C1", ms=3, zorder=5,
            label="quasi-static: unstable")
    ax.plot(br.V, S.friction_only_speed(light, motor, br.V), ":", color="gray", label="friction only")
    ax.axhline(res["omega_mean"], color="C4", lw=0.8, ls="--", label=f"link-1 resonance {res['omega_mean']:.1f} rad/s")
    if cap_ok:
        ax.axvspan(*c["interval"], color="C3", alpha=0.08, label="capture (down ≥ 1.1 × up)")
    ax.set(xlabel="motor-2 voltage V [V]", ylabel="mean rotor speed Ω [rad/s]",
           title=f"light damping (bs = {light.bs:g} N m s/rad, ka = {light.ka:g} N m s/rad)")
    ax.legend(fontsize=7, loc="upper left")
    ax.grid(alpha=0.3)
    ax = axs[1]
    _branch_plot(ax, br1, c1, "analytic", "o-")
    p1 = q1["points"]
    ax.plot(p1["V"], p1["speed"], ".", color="C2", ms=3, label="quasi-static")
    ax.plot(br1.V, S.friction_only_speed(table1, motor, br1.V), ":", color="gray", label="friction only")
    ax.set(xlabel="motor-2 voltage V [V]", ylabel="mean rotor speed Ω [rad/s]",
           title=f"Table 1 damping (bs = {table1.bs:g}, ka = {table1.ka:g} N m s/rad)")
    ax.legend(fontsize=7)
    ax.grid(alpha=0.3)
    fig.suptitle(f"Speed against voltage, sweep 0 → 34 → 0 V at {br.info['rate_V_per_s']:.2f} V/s "
                 f"(bins {WIDTH:g} V / 1 V, means over whole turns)")
    fig.tight_layout()
    files.append(save_figure(fig, out / "sommerfeld_speed.png"))

    fig, axs = plt.subplots(1, 2, figsize=(13, 4.8))
    ax = axs[0]
    ax.plot(br.up.speed, br.up.amplitude, "o-", ms=3, color="C0", label="up")
    ax.plot(br.down.speed, br.down.amplitude, "o-", ms=3, mfc="none", color="C3", label="down")
    k = q["W"] <= 45
    ax.plot(q["W"][k], q["amplitude"][k], "-", color="C2", lw=1, label="linearised closed loop |H| F0")
    ax.axvline(res["omega_mean"], color="C4", lw=0.8, ls="--", label="link-1 resonance")
    ax.set(xlabel="mean rotor speed Ω [rad/s]", ylabel="link-1 vibration amplitude [rad]",
           title="amplitude against speed (light damping)", ylim=(0, 1.3 * np.nanmax(br.up.amplitude)))
    ax.legend(fontsize=8)
    ax.grid(alpha=0.3)
    ax = axs[1]
    ax.plot(br.V, br.up.current, "o-", ms=3, color="C0", label="up")
    ax.plot(br.V, br.down.current, "o-", ms=3, mfc="none", color="C3", label="down")
    ax.plot(br1.up.voltage, br1.up.current, ".", color="gray", ms=4, label="Table 1 damping, up")
    ax.plot(br1.down.voltage, br1.down.current, "x", color="gray", ms=4, label="Table 1 damping, down")
    ax.set(xlabel="motor-2 voltage V [V] (Table 1: mean over the whole turn)", ylabel="mean armature current i2 [A]",
           title="current against voltage")
    ax.legend(fontsize=8)
    ax.grid(alpha=0.3)
    fig.tight_layout()
    files.append(save_figure(fig, out / "sommerfeld_amplitude_current.png"))

    fig, ax = plt.subplots(figsize=(7.5, 4.8))
    for b, name, ls in ((br.up, "up", "-"), (br.down, "down", "--")):
        ax.plot(br.V, b.p_elec, ls, color="k", label=f"electrical V·i2 ({name})")
        ax.plot(br.V, b.p_ohm, ls, color="C1", label=f"resistance R·i2² ({name})")
        ax.plot(br.V, b.p_friction, ls, color="C0", label=f"friction ka, bv ({name})")
        ax.plot(br.V, b.p_damping, ls, color="C3", label=f"transmission damping bs ({name})")
    ax.set(xlabel="motor-2 voltage V [V]", ylabel="mean power [W]", title="where the power goes (light damping)")
    ax.legend(fontsize=7, ncol=2)
    ax.grid(alpha=0.3)
    fig.tight_layout()
    files.append(save_figure(fig, out / "sommerfeld_power.png"))

    fig, ax = plt.subplots(figsize=(7.5, 4.8))
    Wq = q["W"] <= 45
    for v in (24.0, 28.0, 32.0):
        ax.plot(q["W"][Wq], light.kt * (v - motor.ke * q["W"][Wq]) / motor.R, "-", lw=1, label=f"motor, V = {v:g} V")
    ax.plot(q["W"][Wq], q["load"][Wq], "k-", lw=2, label="friction + resonance drag")
    ax.plot(q["W"][Wq], (light.ka + light.bv) * q["W"][Wq], "k:", label="friction only")
    ax.set(xlabel="rotor speed Ω [rad/s]", ylabel="torque [N m]", ylim=(0, 30),
           title="quasi-static construction: intersections are the steady speeds")
    ax.legend(fontsize=8)
    ax.grid(alpha=0.3)
    fig.tight_layout()
    files.append(save_figure(fig, out / "sommerfeld_construction.png"))

    if maps is not None:
        res_map, (th_bs, th_ka, theory) = maps
        fig, axs = plt.subplots(1, 3, figsize=(16, 4.6))
        ax = axs[0]
        im = ax.pcolormesh(th_ka, th_bs, theory, shading="nearest", cmap="viridis")
        fig.colorbar(im, ax=ax, label="quasi-static bistable width [V]")
        ax.set(xscale="log", yscale="log", xlabel="link friction ka [N m s/rad]",
               ylabel="transmission damping bs [N m s/rad]", title="theory: where two speeds coexist")
        for (kind, a, b), o in res_map.items():
            if kind == "bska":
                ax.annotate(f"{o['hysteresis_V']:.1f}", (b, a), color="w", ha="center", fontsize=8,
                            bbox={"fc": "k", "alpha": 0.5, "pad": 1})
        ax = axs[1]
        H = np.array([[res_map[("bska", bs, ka)]["hysteresis_V"] for ka in MAP_KA] for bs in MAP_BS])
        im = ax.imshow(H, origin="lower", cmap="magma", aspect="auto")
        ax.set(xticks=range(len(MAP_KA)), xticklabels=[f"{v:g}" for v in MAP_KA], yticks=range(len(MAP_BS)),
               yticklabels=[f"{v:g}" for v in MAP_BS], xlabel="ka [N m s/rad]", ylabel="bs [N m s/rad]",
               title=f"simulated hysteresis width [V] ({MAP_RATE_BSKA:g} V/s)")
        for i in range(H.shape[0]):
            for j in range(H.shape[1]):
                ax.text(j, i, f"{H[i, j]:.1f}", ha="center", va="center", color="c")
        fig.colorbar(im, ax=ax, label="jump-up − jump-down voltage [V]")
        ax = axs[2]
        H2 = np.array([[res_map[("m2rate", M2, r)]["hysteresis_V"] for r in MAP_RATE] for M2 in MAP_M2])
        im = ax.imshow(H2, origin="lower", cmap="magma", aspect="auto")
        ax.set(xticks=range(len(MAP_RATE)), xticklabels=[f"{v:g}" for v in MAP_RATE], yticks=range(len(MAP_M2)),
               yticklabels=[f"{v * light.L2:g}" for v in MAP_M2], xlabel="sweep rate [V/s]",
               ylabel="unbalance M2·L2 [kg m]", title="simulated hysteresis width [V]")
        for i in range(H2.shape[0]):
            for j in range(H2.shape[1]):
                ax.text(j, i, f"{H2[i, j]:.1f}", ha="center", va="center", color="c")
        fig.colorbar(im, ax=ax, label="jump-up − jump-down voltage [V]")
        fig.tight_layout()
        files.append(save_figure(fig, out / "sommerfeld_maps.png"))

    video = None
    if not args.no_video and not args.no_mujoco:
        _say("capture video (MuJoCo, 29 V held on the captured branch) ...")
        os.environ.setdefault("MUJOCO_GL", "egl")
        from flexarm_mj.render import RenderUnavailable, render_run

        m29 = fm.DCMotorParams(V=29.0, ramp=0.0, V_max=34.0, i_max=40.0)
        case = Case("case3", "captured rotor at 29 V", RegulateLink1Reference(math.pi / 3),
                    x0=tuple(S.forced_state(light, m29, 25.8)))
        rv = fm.simulate(case, "voltage", engine="mujoco", params=light, motor=m29, duration=6.0)
        try:
            video = render_run(rv, out / "sommerfeld_capture.mp4", out / "sommerfeld_capture.png")
            files += [video["mp4"], video["png"]]
        except RenderUnavailable as exc:
            _say(f"  no video: {exc}")

    # ---------------------------------------------------------------- report
    L = ["# The Sommerfeld effect of the voltage-driven unbalanced link (issue 12)", "",
         f"Case 3: link 1 regulated at π/3 by the case-3 controller (LQR + gravity compensation), motor 2 "
         f"driven by a voltage through its armature (R = {motor.R:g} Ω, ke = {motor.ke:g} V s/rad, L = 0), "
         f"L2 = {light.L2:g} m, M2 = {light.M2:g} kg (unbalance M2·L2 = {light.M2 * light.L2:g} kg m). "
         f"Voltage profile {', '.join(f'({t:g} s, {v:g} V)' for t, v in motor.profile)}: {br.info['rate_V_per_s']:.2f} V/s up, then down. Means over "
         f"whole turns of motor 2 in {WIDTH:g} V bins (1 V at Table 1's damping, where a turn is slow).", ""]
    L += ["## Verdicts", ""]
    L.append(f"- **Table 1 damping (bs = {table1.bs:g}, ka = {table1.ka:g})**: the branches "
             + ("coincide" if c1["max_rel_diff"] < 0.01 else "differ")
             + f" (largest up/down difference {100 * c1['max_rel_diff']:.2f} % over the {int(res_t1.sum())} bins "
             f"from {c1['lowest_resolved_V']:g} V up where a turn is short against the sweep) and the speed "
             + ("matches" if t1_fric < 0.01 else "misses")
             + f" the friction-only prediction kt(V − keΩ)/R = (ka + bv)Ω within {100 * t1_fric:.2f} %; "
             + ("no capture." if c1["interval"] is None else f"capture at {_fmt(c1['interval'])} V."))
    if cap_ok:
        L.append(f"- **Light damping (bs = {light.bs:g}, ka = {light.ka:g})**: capture over "
                 f"{_fmt(c['interval'])} V ({c['width']:.1f} V wide, "
                 + ("meets" if c["width"] >= 1.0 else "misses")
                 + f" the ≥ 1 V asked) where the down branch is ≥ 10 % faster (up to "
                 f"{100 * (c['max_ratio'] - 1):.0f} %). The up branch stalls at {c['stall_speed']:.2f} rad/s "
                 f"from {_fmt(c['stall_V'])} V and jumps at {c['jump_up_V']:.1f} V (+{c['jump_up']:.1f} rad/s); "
                 f"coming down the rotor stays above the resonance to {c['jump_down_V']:.1f} V, then drops "
                 f"({c['jump_down']:.1f} rad/s): hysteresis of {c['jump_up_V'] - c['jump_down_V']:.1f} V.")
    else:
        L.append(f"- **Light damping**: no capture interval ≥ 1 V was found (width {c['width']:.1f} V).")
    L.append(f"- The link-1 vibration peaks at {np.nanmax(br.up.amplitude):.3f} rad at {c['peak_amplitude_V']:g} V, "
             + ("inside" if peak_in else "outside") + " the capture interval.")
    L.append(f"- **Resonance from the linearised closed loop** (`dynamics.jacobian` + the controller's Jacobian at "
             f"θ1 = π/3, link 2 frozen at 16 angles over a turn): link-1 mode {res['omega_mean']:.2f} rad/s "
             f"({res['omega_min']:.2f}–{res['omega_max']:.2f} with θ2, damping ratio {res['zeta_mean']:.3f}); "
             + (f"{100 * res_err:.1f} % from the stall speed — " + ("within" if res_err < 0.1 else "outside")
                + " the 10 % asked." if math.isfinite(res_err) else "no stall speed measured."))
    L.append(f"- **The regulator makes link 1 stiff**: with motor 1 clamped (no controller) the mode is at "
             f"{res['omega_clamped_mean']:.2f} rad/s (≈ √(ks/((M1+M2)L1²)) = {res['omega_rigid']:.2f}); the "
             f"paper-weighted LQR raises it by {100 * (res['omega_mean'] / res['omega_clamped_mean'] - 1):.0f} %, "
             f"so the capture sits at the closed-loop resonance, not the mechanical one.")
    if q["bistable"] is not None:
        L.append(f"- **Quasi-static construction**: two stable speeds coexist for {_fmt(q['bistable'])} V "
                 f"(simulation: {_fmt((c['jump_down_V'], c['jump_up_V']))} V"
                 + (f"); below the capture it predicts the up branch within {100 * qs_err:.1f} %" if
                    math.isfinite(qs_err) else ")")
                 + ". The linear drag underestimates the window's top (the jump up comes "
                 + f"{c['jump_up_V'] - q['bistable'][1]:.1f} V later in the simulation, at link-1 amplitudes of "
                 f"{np.nanmax(br.up.amplitude):.2f} rad where the linearisation no longer holds).")
    else:
        L.append("- **Quasi-static construction**: no bistability predicted for the light arm.")
    L.append("- At Table 1's damping the construction predicts " + (
        "no bistability" if q1["bistable"] is None else f"bistability at {_fmt(q1['bistable'])} V") + ".")
    if mj_err is not None:
        L.append(f"- **MuJoCo beside the analytic engine**: the branches agree within {100 * mj_err:.2g} % outside "
                 f"±1 V windows around the jumps ("
                 + ("within" if mj_err < 0.01 else "outside")
                 + f" the 1 % asked); MuJoCo finds capture at {_fmt(cm['interval'])} V and jumps at "
                 f"{_fmt(cm['jump_up_V'])} / {_fmt(cm['jump_down_V'])} V.")
    L.append(f"- Analytic sweep of {sw.result.t[-1]:.0f} s simulated in {sw.result.info['wall_s']:.1f} s wall "
             "(machine shared with other jobs; see `experiments/bench_sommerfeld.py`).")
    L += ["", "![speed](sommerfeld_speed.png)", "", "![amplitude and current](sommerfeld_amplitude_current.png)", "",
          "![construction](sommerfeld_construction.png)", "", "![power](sommerfeld_power.png)", ""]
    L += ["## Where the power goes (light damping, means over whole turns)", "",
          "| V [V] | branch | Ω [rad/s] | amplitude [rad] | i2 [A] | V·i2 [W] | R·i2² [W] | shaft kt·i2·θ̇M2 [W] | "
          "friction [W] | damping bs [W] | motor 1 [W] |", "|" + "---|" * 11]
    for v in (15.25, 22.25, 26.25, 29.25, 31.25, 33.25):
        k = int(np.argmin(np.abs(br.V - v)))
        for name, b in (("up", br.up), ("down", br.down)):
            L.append(f"| {br.V[k]:g} | {name} | {b.speed[k]:.2f} | {b.amplitude[k]:.3f} | {b.current[k]:.2f} | "
                     f"{b.p_elec[k]:.1f} | {b.p_ohm[k]:.1f} | {b.p_shaft[k]:.1f} | {b.p_friction[k]:.1f} | "
                     f"{b.p_damping[k]:.1f} | {b.p_motor1[k]:.1f} |")
    k = int(np.argmin(np.abs(br.V - 29.25)))
    share = br.up.p_damping[k] / br.up.p_shaft[k]
    L += ["", f"In the capture at {br.V[k]:g} V the up branch puts {100 * share:.0f} % of motor 2's shaft power into "
          f"the transmission damping (the vibration of link 1), against {100 * br.down.p_damping[k] / br.down.p_shaft[k]:.0f} % "
          "on the down branch at the same voltage; the current is "
          f"{br.up.current[k] / br.down.current[k]:.1f}× higher for a rotor {100 * (1 - br.up.speed[k] / br.down.speed[k]):.0f} % slower.",
          ""]
    if maps is not None:
        res_map, (th_bs, th_ka, theory) = maps
        L += ["## Maps", "", f"Simulated sweeps {MAP_V[0]:g} → {MAP_V[1]:g} → {MAP_V[0]:g} V (analytic engine, "
              f"{args.workers} processes); hysteresis = jump-up − jump-down voltage [V], 0 without capture. Theory: "
              "width of the quasi-static bistable interval.", "", "![maps](sommerfeld_maps.png)", ""]
        tables = [("bs [N m s/rad] | ka [N m s/rad]", "bska", MAP_BS, MAP_KA, 1.0),
                  ("M2·L2 [kg m] | rate [V/s]", "m2rate", MAP_M2, MAP_RATE, light.L2)]
        for n, (head, kind, firsts, seconds, unit) in enumerate(tables):
            L += ([""] if n else []) + [f"| {head} | capture [V] | hysteresis [V] | stall Ω [rad/s] | "
                                         "peak amplitude [rad] |", "|---|---|---|---|---|---|"]
            for a in firsts:
                for b in seconds:
                    o = res_map[(kind, a, b)]
                    L.append(f"| {a * unit:g} | {b:g} | {_fmt(o['capture_V'])} | {o['hysteresis_V']:.1f} | "
                             f"{_fmt(o['stall_speed'], '{:.2f}')} | {o['peak_amplitude']:.3f} |")
        hb = {k: v["hysteresis_V"] for k, v in res_map.items() if k[0] == "bska"}
        hm = {k: v["hysteresis_V"] for k, v in res_map.items() if k[0] == "m2rate"}
        zero_bs = sorted({k[1] for k, v in hb.items() if v == 0.0})
        L += ["", (f"Capture vanishes in the simulated (bs, ka) grid for bs = {', '.join(f'{v:g}' for v in zero_bs)} "
                   "N m s/rad at some ka" if zero_bs else "Every simulated (bs, ka) cell shows capture")
              + f"; the widest hysteresis is {max(hb.values()):.1f} V at (bs, ka) = "
              f"({max(hb, key=hb.get)[1]:g}, {max(hb, key=hb.get)[2]:g}). Over the unbalance and the rate the widest is "
              f"{max(hm.values()):.1f} V at M2·L2 = {max(hm, key=hm.get)[1] * light.L2:g} kg m, "
              f"{max(hm, key=hm.get)[2]:g} V/s; the narrowest {min(hm.values()):.1f} V at M2·L2 = "
              f"{min(hm, key=hm.get)[1] * light.L2:g} kg m, {min(hm, key=hm.get)[2]:g} V/s.", ""]
    if video is not None:
        L += ["## A capture on video", "", "MuJoCo, 29 V held with the rotor on the captured branch (6 s): "
              "[sommerfeld_capture.mp4](sommerfeld_capture.mp4).", "", "![capture](sommerfeld_capture.png)", ""]
    L += [f"Generated by `python experiments/sommerfeld.py` in {time.perf_counter() - t_start:.0f} s."]
    md = write_text(out / "sommerfeld.md", "\n".join(L) + "\n")
    _say("files written:", *[f"  {f}" for f in [*files, md]])
    return 0


if __name__ == "__main__":
    sys.exit(main())
