"""Cross-validate the MuJoCo engine against the analytic one → renders/cross_validation.md and PNG overlays.

Usage: ``python experiments/cross_validate.py [--out DIR]``. Compares, for case 1 and case 2 and the
three controllers (corrected model): the angle traces, the [15, 20] s table figures and the IAE; the
mass matrices at random states; the rotor-2 kinetic energy that Spong's model drops; a 2 s passive
swing. The reference is the analytic engine at rtol 1e-8, atol 1e-10.

A template: the numbers come from :mod:`flexarm_mj.analysis.validation`; verdicts are chosen from them.
"""

from __future__ import annotations

import argparse
import os
import time
from pathlib import Path

os.environ.setdefault("MPLBACKEND", "Agg")

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import mujoco  # noqa: E402
import numpy as np  # noqa: E402

import flexarm_mj as fm  # noqa: E402
from flexarm_mj.analysis import validation as V  # noqa: E402
from flexarm_mj.model.fileio import save_figure, write_text  # noqa: E402
from flexarm_mj.model.metrics import PAPER_WINDOW  # noqa: E402
from flexarm_mj.names import POS  # noqa: E402

ANGLES = ["θ1", "θ2", "θM1", "θM2"]
CTRL = ["pd", "pd_ff", "pid_ff"]
ROOT = Path(__file__).resolve().parent.parent
#: The bound on the relative difference of a [15, 20] figure between the engines.
FIGURE_BOUND = 1e-2
#: The residuals of the mass-matrix check come from placeholder masses of this order (mjMINVAL = 1e-15).
PLACEHOLDER = 1e-14


def _plot_case(res: dict, title: str, path: Path) -> None:
    ra, rm = res["ref"], res["mujoco"]
    fig, ax = plt.subplots(3, 1, figsize=(9, 9), sharex=True)
    for k, (i, name) in enumerate(zip(POS, ANGLES)):
        row = 0 if k in (0, 2) else 1
        ax[row].plot(ra.t, ra.x[:, i], lw=1.8, label=f"{name} analytic", alpha=0.7)
        ax[row].plot(rm.t, rm.x[:, i], "--", lw=1.0, label=f"{name} MuJoCo")
        d = np.abs(rm.x[:, i] - ra.x[:, i])
        ax[2].semilogy(rm.t, np.maximum(d, 1e-16), lw=0.8, label=f"|Δ{name}|")
    ax[0].set_ylabel("link 1 / motor 1 angle [rad]")
    ax[1].set_ylabel("link 2 / motor 2 angle [rad]")
    ax[2].set_ylabel("|MuJoCo − reference| [rad]")
    ax[2].set_xlabel("time t [s]")
    for a in ax:
        a.grid(True, alpha=0.3)
        a.legend(fontsize=8, ncol=2, loc="best")
    ax[0].set_title(title)
    fig.tight_layout()
    save_figure(fig, path)


def _plot_passive(ps: dict, path: Path) -> None:
    ref, runs = ps["ref"], ps["runs"]
    fig, ax = plt.subplots(2, 1, figsize=(9, 7), sharex=True)
    for i, name in zip(POS, ANGLES):
        ax[0].plot(ref.t, ref.x[:, i], lw=1.8, alpha=0.7, label=f"{name} analytic")
    rm = runs[V.PASSIVE_MUJOCO]
    for i, name in zip(POS, ANGLES):
        ax[0].plot(rm.t, rm.x[:, i], "--", lw=1.0, label=f"{name} MuJoCo")
    for label, r in runs.items():
        if isinstance(r, fm.SimResult):
            k = np.rint(r.t / (ref.t[1] - ref.t[0])).astype(int)
            d = np.max(np.abs(r.x[:, POS] - ref.x[k][:, POS]), axis=1)
            ax[1].semilogy(r.t, np.maximum(d, 1e-16), lw=0.9, label=label)
    ax[0].set_ylabel("angle [rad]")
    ax[1].set_ylabel("max |Δθ| vs reference [rad]")
    ax[1].set_xlabel("time t [s]")
    ax[0].set_title("Passive swing, zero current (Table 1)")
    for a in ax:
        a.grid(True, alpha=0.3)
        a.legend(fontsize=8, ncol=2)
    fig.tight_layout()
    save_figure(fig, path)


def _f(v) -> str:
    return " / ".join(f"{x:.1e}" for x in np.atleast_1d(v))


def trajectories(lines: list) -> dict:
    results = {}
    lines += ["## Trajectories", "",
              "| case | controller | max \\|Δ\\| MuJoCo − analytic, run | same, [15, 20] s | MuJoCo − reference, run | "
              "MuJoCo − ref., after 0.1 s | analytic − ref., run | wall MuJoCo [s] | wall analytic [s] |",
              "|---|---|---|---|---|---|---|---|---|"]
    for case_name in ("case1", "case2"):
        for c in CTRL:
            r = V.engine_difference(case_name, c)
            results[(case_name, c)] = r
            lines.append(f"| {case_name} | {c} | {_f(r['d_run'])} | {_f(r['d_late'])} | {_f(r['d_ref_run'])} | "
                         f"{_f(r['d_ref_after'])} | {_f(r['d_an_ref_run'])} | {r['mujoco'].info['wall_s']:.2f} | "
                         f"{r['analytic'].info['wall_s']:.2f} |")
            print(f"{case_name} {c}: max|Δθ| run {r['d_run'].max():.2e}, [15,20] {r['d_late'].max():.2e}, "
                  f"wall {r['mujoco'].info['wall_s']:.2f} s")
    lines += ["", "## Table figures: highest error in [15, 20] s (e = x̃ − x, rad) and IAE over the run", "",
              "| case | controller | figure | analytic | MuJoCo | relative difference |", "|---|---|---|---|---|---|"]
    worst = 0.0
    for (case_name, c), r in results.items():
        fa, fmj = r["analytic"].max_error(PAPER_WINDOW), r["mujoco"].max_error(PAPER_WINDOW)
        for j, i in enumerate(POS):
            worst = max(worst, r["figures_rel"][j])
            lines.append(f"| {case_name} | {c} | e{i + 1} | {fa[i]:+.6e} | {fmj[i]:+.6e} | {r['figures_rel'][j]:.1e} |")
        lines.append(f"| {case_name} | {c} | IAE e1,e3,e5,e7 (max rel.) | {_f(r['analytic'].iae()[POS])} | "
                     f"{_f(r['mujoco'].iae()[POS])} | {r['iae_rel']:.1e} |")
    lines += ["", f"Largest relative difference of a [15, 20] figure: {worst:.1e} (bound: {FIGURE_BOUND:.0e}: "
              f"{'met' if worst <= FIGURE_BOUND else 'NOT met'}).", ""]
    return results


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--out", default=str(ROOT / "renders"), help="output directory")
    args = ap.parse_args(argv)
    out = Path(args.out)
    t_start = time.perf_counter()
    lines = []
    results = trajectories(lines)
    first = results[("case1", "pd")]
    lines[:0] = ["# Cross-validation: MuJoCo engine vs analytic engine", "",
                 f"MuJoCo {mujoco.__version__}; corrected model; generated by `experiments/cross_validate.py`. "
                 f"Each engine at its default (as the runs report it): MuJoCo {V.solver_of(first['mujoco'])}; "
                 f"analytic {V.solver_of(first['analytic'])}; reference: analytic {V.solver_of(first['ref'])}. "
                 "Case 1 uses Table 1; case 2 the variant L2 = 0.05 m, M2 = 1 kg (Table 3). Angles in rad, "
                 "Δ over θ1 / θ2 / θM1 / θM2.", ""]
    lines += ["## Every case-2 variant (MuJoCo default vs analytic default)", "",
              "| variant | controller | max \\|Δθ\\| run [rad] | max \\|Δθ\\| after 0.1 s [rad] | "
              "[15, 20] figures, max rel. diff. | wall MuJoCo [s] |", "|---|---|---|---|---|---|"]
    for r in V.variant_differences(CTRL):
        lines.append(f"| {r['variant']} | {r['controller']} | {r['d_run']:.1e} | {r['d_after']:.1e} | "
                     f"{r['figures_rel']:.1e} | {r['wall_mujoco']:.2f} |")
    lines += ["", "## Mass matrix (`mj_fullM` mapped to [θ1, θ2, θM1, θM2]) at 200 random states", "",
              "| parameters | links block vs M(θ2), max rel. | motor diagonal vs J, max rel. | link–rotor coupling, max abs [kg m²] | "
              "rotor 2 as a body: max \\|ΔM\\| / max \\|M\\| |", "|---|---|---|---|---|"]
    mm = V.mass_matrix_check()
    for r in mm:
        lines.append(f"| {r['label']} | {r['links_rel']:.1e} | {r['motors_rel']:.1e} | {r['coupling_abs']:.1e} | "
                     f"{r['body_extra']:.1e} |")
    tiny = max(max(r["links_rel"], r["motors_rel"], r["coupling_abs"]) for r in mm)
    lines += ["", (f"The residuals (at most {tiny:.1e}) come from the placeholder masses/inertias ({PLACEHOLDER:g}) MuJoCo "
                   "needs (mjMINVAL = 1e-15); the paper's model is reproduced exactly otherwise." if tiny < 1e-9 else
                   f"The residuals reach {tiny:.1e}: larger than the placeholder masses ({PLACEHOLDER:g}) explain."), ""]

    lines += ["## The rotor-2 term Spong's model drops", "",
              "A rotor mounted on link 1 has kinetic energy ½J(θ̇1 + θ̇M2)², the paper keeps ½Jθ̇M2². The "
              "difference ΔK = ½Jθ̇1² + Jθ̇1θ̇M2 adds J to M11 and J to the θ1–θM2 coupling. Measured along the "
              "MuJoCo runs (pd) and by re-running them with rotor 2 as a real body "
              "(`mjcf.arm_xml(params, rotor2=\"body\")`, same controller):", "",
              "| case | max \\|ΔK\\| run [J] | max K run [J] | max \\|ΔK\\| after 0.1 s [J] | max K after 0.1 s [J] | "
              "max \\|Δθ\\| body vs armature, run | after 0.1 s | [15, 20] figures, max rel. change |",
              "|---|---|---|---|---|---|---|---|"]
    worst_rotor = 0.0
    for case_name in ("case1", "case2"):
        rt = V.rotor2_body_check(case_name, results[(case_name, "pd")]["mujoco"])
        worst_rotor = max(worst_rotor, rt["figures_rel"])
        lines.append(f"| {case_name} | {rt['dK_max']:.3e} | {rt['K_max']:.3e} | {rt['dK_after']:.3e} | "
                     f"{rt['K_after']:.3e} | {rt['d_run']:.1e} | {rt['d_after']:.1e} | {rt['figures_rel']:.1e} |")
    p = fm.ArmParams()
    m11_min = float(np.min(fm.model.dynamics.mass_matrix(np.linspace(0, 2 * np.pi, 721), p)[:, 0, 0]))
    lines += ["", f"The term {'is negligible' if worst_rotor < FIGURE_BOUND else 'is not negligible'} for the paper's "
              f"figures (they change by at most {worst_rotor:.1e}): J = {p.J:g} kg m² against M11 ≥ {m11_min:.2f} kg m².", ""]

    ps = V.passive_swing()
    energy = ps["energy"]
    lines += ["## Passive swing (2 s, zero current, Table 1, x0 = [0.6, 0, −0.9, 0, 0.62, 0, −0.88, 0])", "",
              f"Energy (analytic reference) falls from {energy[0]:.4f} J to {energy[-1]:.4f} J "
              f"(friction ka, bv, bs); monotone: {ps['monotone']}.", "",
              "| engine | max \\|Δθ\\| vs reference | wall [s] |", "|---|---|---|"]
    for label, r in ps["runs"].items():
        if isinstance(r, fm.SimResult):
            lines.append(f"| {label} | {ps['dmax'][label]:.1e} | {r.info['wall_s']:.2f} |")
        else:
            lines.append(f"| {label} | raised: {str(r)[:90]}… | — |")
    _plot_passive(ps, out / "cross_validation_passive.png")
    for case_name in ("case1", "case2"):
        _plot_case(results[(case_name, "pd")], f"{case_name}, pd: analytic (reference) vs MuJoCo",
                   out / f"cross_validation_{case_name}.png")
    lines += ["", "## Figures", "", "- `cross_validation_case1.png`, `cross_validation_case2.png`: angle traces "
              "(analytic reference solid, MuJoCo dashed) and |Δθ| on a log scale, pd controller.",
              "- `cross_validation_passive.png`: the passive swing and each engine's deviation.", "",
              f"Total run time of this script: {time.perf_counter() - t_start:.0f} s.", ""]
    write_text(out / "cross_validation.md", "\n".join(lines))
    print(f"wrote {out / 'cross_validation.md'}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
