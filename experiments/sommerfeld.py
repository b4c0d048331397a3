"""The Sommerfeld effect of the voltage-driven unbalanced link: report and charts.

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
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

import flexarm_mj as fm  # noqa: E402
from flexarm_mj.studies import sommerfeld as S  # noqa: E402
from flexarm_mj.studies import sommerfeld_theory as ST  # noqa: E402
from flexarm_mj.studies import sommerfeld_report as SR  # noqa: E402
from flexarm_mj.studies.sommerfeld_report import MAP_BS, MAP_KA, MAP_M2, MAP_RATE, MAP_RATE_BSKA, WIDTH  # noqa: E402
from flexarm_mj.studies.sommerfeld_text import render  # noqa: E402
from flexarm_mj.model.cases import Case, RegulateLink1Reference  # noqa: E402
from flexarm_mj.model.fileio import save_figure, write_text  # noqa: E402


def _say(*a):
    print(*a, flush=True)


def _branch_plot(ax, br, c, label, style, color_up="C0", color_dn="C3"):
    ax.plot(br.V, c["up"], style, color=color_up, label=f"{label}: up", ms=3)
    ax.plot(br.V, c["down"], style, color=color_dn, label=f"{label}: down", ms=3, mfc="none")


def _speed_chart(s: dict, n: dict, out: Path) -> Path:
    """Speed against voltage: both dampings, both engines, the quasi-static points → PNG."""
    light, table1, motor, br, c, br1, c1 = (s[k] for k in ("light", "table1", "motor", "branches", "capture",
                                                           "branches1", "capture1"))
    res, q, q1, mj, cm = (s[k] for k in ("resonance", "quasi", "quasi1", "mujoco", "mujoco_capture"))
    cap_ok = n["capture_ok"]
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
    ax.plot(br.V, ST.friction_only_speed(light, motor, br.V), ":", color="gray", label="friction only")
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
    ax.plot(br1.V, ST.friction_only_speed(table1, motor, br1.V), ":", color="gray", label="friction only")
    ax.set(xlabel="motor-2 voltage V [V]", ylabel="mean rotor speed Ω [rad/s]",
           title=f"Table 1 damping (bs = {table1.bs:g}, ka = {table1.ka:g} N m s/rad)")
    ax.legend(fontsize=7)
    ax.grid(alpha=0.3)
    fig.suptitle(f"Speed against voltage, sweep 0 → 34 → 0 V at {br.info['rate_V_per_s']:.2f} V/s "
                 f"(bins {WIDTH:g} V / 1 V, means over whole turns)")
    fig.tight_layout()
    return save_figure(fig, out / "sommerfeld_speed.png")


def _amplitude_current_chart(s: dict, out: Path) -> Path:
    """Link-1 amplitude against speed, mean current against voltage → PNG."""
    res, q, br, br1 = s["resonance"], s["quasi"], s["branches"], s["branches1"]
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
    return save_figure(fig, out / "sommerfeld_amplitude_current.png")


def _power_chart(s: dict, out: Path) -> Path:
    """Where the power goes on both branches (light damping) → PNG."""
    br = s["branches"]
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
    return save_figure(fig, out / "sommerfeld_power.png")


def _construction_chart(s: dict, out: Path) -> Path:
    """The quasi-static construction: motor torque lines against the load curve → PNG."""
    light, motor, q = s["light"], s["motor"], s["quasi"]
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
    return save_figure(fig, out / "sommerfeld_construction.png")


def _maps_chart(s: dict, out: Path) -> Path:
    """The (bs, ka) theory and simulated maps, the (M2, rate) map → PNG."""
    light = s["light"]
    res_map, (th_bs, th_ka, theory) = s["maps"]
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
    return save_figure(fig, out / "sommerfeld_maps.png")


def _charts(s: dict, n: dict, out: Path) -> list:
    """The report's PNG charts from :func:`sommerfeld_report.study`'s result; returns their paths."""
    files = [_speed_chart(s, n, out)] + [f(s, out) for f in (_amplitude_current_chart, _power_chart,
                                                            _construction_chart)]
    return files + ([_maps_chart(s, out)] if s["maps"] is not None else [])


def _video(light, out: Path) -> dict | None:
    """MuJoCo, 29 V held on the captured branch for 6 s → ``sommerfeld_capture.mp4/.png`` (None if no renderer)."""
    _say("capture video (MuJoCo, 29 V held on the captured branch) ...")
    os.environ.setdefault("MUJOCO_GL", "egl")
    from flexarm_mj.errors import RenderUnavailable
    from flexarm_mj.visuals.render import render_run

    m29 = fm.DCMotorParams(V=29.0, ramp=0.0, V_max=34.0, i_max=40.0)
    case = Case("case3", "captured rotor at 29 V", RegulateLink1Reference(math.pi / 3),
                x0=tuple(ST.forced_state(light, m29, 25.8)))
    rv = fm.simulate(case, "voltage", engine="mujoco", params=light, motor=m29, duration=6.0)
    try:
        return render_run(rv, out / "sommerfeld_capture.mp4", out / "sommerfeld_capture.png")
    except RenderUnavailable as exc:
        _say(f"  no video: {exc}")
        return None


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--out", default="renders")
    ap.add_argument("--no-mujoco", action="store_true", help="skip the MuJoCo sweep")
    ap.add_argument("--no-maps", action="store_true", help="skip the (bs, ka) and (M2, rate) maps")
    ap.add_argument("--no-video", action="store_true", help="skip the capture video")
    ap.add_argument("--workers", type=int, default=2, help="Dask worker processes for the maps")
    args = ap.parse_args(argv)
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    t_start = time.perf_counter()
    s = SR.study(mujoco=not args.no_mujoco, maps=not args.no_maps, workers=args.workers, say=_say)
    n = SR.verdict_numbers(s)
    files = _charts(s, n, out)
    video = None
    if not args.no_video and not args.no_mujoco:
        video = _video(s["light"], out)
        files += [video["mp4"], video["png"]] if video is not None else []
    md = write_text(out / "sommerfeld.md", render(s, n, video is not None, time.perf_counter() - t_start))
    _say("files written:", *[f"  {f}" for f in [*files, md]])
    return 0


if __name__ == "__main__":
    sys.exit(main())
