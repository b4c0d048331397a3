"""The paper's Figures 3-7 (errors against time, one panel per controller) and analytic-vs-MuJoCo overlays, as PNG.

Usage: ``python experiments/figures.py [--model corrected|printed] [--out renders/] [--no-overlay]``.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

import flexarm_mj as fm  # noqa: E402
from flexarm_mj.analysis.summary import angle_difference  # noqa: E402
from flexarm_mj.model.fileio import save_figure  # noqa: E402
from flexarm_mj.names import ERROR_NAMES, POS  # noqa: E402

FIGURES = {  # figure: (case, variant as captioned)
    "fig3": ("case1", None), "fig4": ("case2", "L2_0.05_M2_1"), "fig5": ("case2", "L2_0.10_M2_1"),
    "fig6": ("case2", "L2_0.10_M2_0.1"), "fig7": ("case2", "L2_0.10_M2_0.05"),
}
TITLES = {"pd": "(a) PD control", "pd_ff": "(b) PD + feedforward control", "pid_ff": "(c) PDI + feedforward control"}
STYLE = {k: (ERROR_NAMES[k], ls) for k, ls in zip(POS, ("-", "--", "-.", ":"))}


def error_figure(results, title: str, path: Path) -> Path:
    """One panel per controller: e1, e3, e5, e7 [rad] against t [s] (the paper's layout)."""
    fig, axes = plt.subplots(1, len(results), figsize=(5 * len(results), 3.8), sharey=True, layout="constrained")
    for ax, r in zip(np.atleast_1d(axes), results):
        for k, (lab, ls) in STYLE.items():
            ax.plot(r.t, r.error[:, k], ls, lw=1.2, label=lab)
        ax.set_title(TITLES.get(r.controller, r.controller))
        ax.set_xlabel("t [s]")
        ax.grid(alpha=0.3)
        ax.set_ylim(-0.1, 0.1)
    np.atleast_1d(axes)[0].set_ylabel(r"$e_{1,3,5,7} = \tilde{x} - x$ [rad]")
    np.atleast_1d(axes)[0].legend(loc="upper right", ncol=2, fontsize=8)
    fig.suptitle(title)
    return save_figure(fig, path)


def overlay_figure(a, m, path: Path) -> Path:
    """θ1, θ2, θM1, θM2 errors: analytic (solid) vs MuJoCo (dashed), and their difference [rad]."""
    fig, axes = plt.subplots(2, 1, figsize=(9, 6), sharex=True, layout="constrained")
    diff = angle_difference(a, m)
    for j, (k, (lab, _)) in enumerate(STYLE.items()):
        line, = axes[0].plot(a.t, a.error[:, k], lw=1.2, label=f"{lab} analytic")
        axes[0].plot(m.t, m.error[:, k], "--", lw=1.2, color=line.get_color(), label=f"{lab} MuJoCo")
        axes[1].semilogy(a.t, diff[:, j] + 1e-16, lw=1, label=lab)
    axes[0].set_ylim(-0.1, 0.1)
    axes[0].set_ylabel("e = x̃ − x [rad]")
    axes[1].set_ylabel("|analytic − MuJoCo| [rad]")
    axes[1].set_xlabel("t [s]")
    for ax in axes:
        ax.grid(alpha=0.3)
        ax.legend(fontsize=7, ncol=4)
    fig.suptitle(f"{a.case} {a.controller}: analytic vs MuJoCo")
    return save_figure(fig, path)


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--model", default="corrected", choices=["corrected", "printed"])
    ap.add_argument("--out", default="renders")
    ap.add_argument("--no-overlay", action="store_true", help="skip the analytic-vs-MuJoCo overlays")
    args = ap.parse_args(argv)
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    written = []
    for fig, (case, var) in FIGURES.items():
        params = fm.variant(var) if var else fm.ArmParams()
        rs = [fm.simulate(case, c, params=params, model=args.model) for c in fm.CONTROLLERS]
        label = "two fixed points" if var is None else f"L2 = {params.L2:g} m, M2 = {params.M2:g} kg"
        written.append(error_figure(rs, f"{fig.replace('fig', 'Figure ')} ({args.model} model): {case}, {label}",
                                    out / f"{fig}_{case}{'_' + var if var else ''}_{args.model}.png"))
        print(f"wrote {written[-1]}", flush=True)
    if not args.no_overlay and "mujoco" in fm.ENGINES and args.model == "corrected":
        for case in ("case1", "case2"):
            for c in fm.CONTROLLERS:
                a = fm.simulate(case, c)
                m = fm.simulate(case, c, engine="mujoco")
                written.append(overlay_figure(a, m, out / f"overlay_{case}_{c}.png"))
                print(f"wrote {written[-1]}", flush=True)
    return 0


if __name__ == "__main__":
    sys.exit(main())
