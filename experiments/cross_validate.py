"""Cross-validate the MuJoCo engine against the analytic one → renders/cross_validation.md and PNG overlays.

Usage: ``python experiments/cross_validate.py [--out DIR]``. Compares, for case 1 and case 2 and the
three controllers (corrected model): the angle traces, the [15, 20] s table figures and the IAE; the
mass matrices at random states; the rotor-2 kinetic energy that Spong's model drops; a 2 s passive
swing. The reference is the analytic engine at rtol 1e-8, atol 1e-10.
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

import flexarm_mj as fm
from flexarm_mj.fileio import save_figure  # noqa: E402
from flexarm_mj import dynamics, mjcf  # noqa: E402
from flexarm_mj.cases import Case, ConstantReference, get_case  # noqa: E402
from flexarm_mj.engines import analytic  # noqa: E402
from flexarm_mj.engines import mujoco as mj  # noqa: E402

ANGLES = ["θ1", "θ2", "θM1", "θM2"]
POS = [0, 2, 4, 6]
CTRL = ["pd", "pd_ff", "pid_ff"]
REF_TOL = dict(rtol=1e-8, atol=1e-10)
ROOT = Path(__file__).resolve().parent.parent


def cross_validate(case_name: str, ctrl_name: str, params: fm.ArmParams | None = None, duration: float = 20.0):
    """Run one configuration on both engines and a tight analytic reference.

    Returns
    -------
    dict
        ``ref``, ``analytic``, ``mujoco`` (SimResult); ``d_run``, ``d_late`` (4,) max |Δ| of θ1, θ2,
        θM1, θM2 [rad] MuJoCo − analytic(default) over the run and over [15, 20] s; ``d_ref_run``,
        ``d_ref_late`` the same against the reference, ``d_ref_after`` over [0.1, 20] s.
    """
    case = get_case(case_name)
    p = params or case.default_params()
    ctrl = fm.make_controller(ctrl_name, p)
    ref = analytic.run(case, ctrl, p, fm.CORRECTED, duration, **REF_TOL)
    ra = analytic.run(case, ctrl, p, fm.CORRECTED, duration)
    rm = mj.run(case, ctrl, p, "corrected", duration)
    late = rm.t >= 15.0
    after = rm.t >= 0.1
    d = np.abs(rm.x - ra.x)[:, POS]
    dr = np.abs(rm.x - ref.x)[:, POS]
    da = np.abs(ra.x - ref.x)[:, POS]
    return dict(ref=ref, analytic=ra, mujoco=rm, d_run=d.max(0), d_late=d[late].max(0),
                d_ref_run=dr.max(0), d_ref_late=dr[late].max(0), d_ref_after=dr[after].max(0),
                d_an_ref_run=da.max(0), d_an_ref_after=da[after].max(0))


def mass_matrix_check(n: int = 200, seed: int = 0):
    """Max relative difference of MuJoCo's ``mj_fullM`` (mapped to x coordinates) against M(θ2), J.

    Returns a list of ``(label, links_rel, motors_rel, coupling_abs, body_rotor_extra)`` rows.
    """
    rng = np.random.default_rng(seed)
    rows = []
    for label, p in [("Table 1", fm.ArmParams())] + [(k, fm.variant(k)) for k in fm.VARIANTS]:
        arm = mj.MujocoArm(p)
        body = mj.MujocoArm(p, xml=mjcf.arm_xml(p, rotor2="body"))
        e_l = e_m = e_c = 0.0
        extra = 0.0
        for _ in range(n):
            x = rng.uniform(-np.pi, np.pi, 8)
            for a in (arm, body):
                a.set_x(x)
                mujoco.mj_forward(a.model, a.data)
            Mx = arm.mass_matrix_x()
            M = dynamics.mass_matrix(x[2], p)
            e_l = max(e_l, np.max(np.abs(Mx[:2, :2] - M)) / np.max(np.abs(M)))
            e_m = max(e_m, np.max(np.abs(np.diag(Mx[2:, 2:]) - p.J)) / p.J)
            e_c = max(e_c, np.max(np.abs(Mx[:2, 2:])), abs(Mx[2, 3]))
            Mb = body.mass_matrix_x()
            extra = max(extra, np.max(np.abs(Mb - Mx)) / np.max(np.abs(M)))
        rows.append((label, e_l, e_m, e_c, extra))
    return rows


def rotor_term(result: fm.SimResult, params: fm.ArmParams):
    """Kinetic energy Spong's model drops along a run: ΔK = ½J(θ̇1+θ̇M2)² − ½Jθ̇M2² [J].

    Returns max |ΔK| over the run and over [0.1, end], and the same for the total kinetic energy K.
    """
    x = result.x
    J = params.J
    dK = 0.5 * J * ((x[:, 1] + x[:, 7]) ** 2 - x[:, 7] ** 2)
    K = np.array([0.5 * np.array([xi[1], xi[3]]) @ dynamics.mass_matrix(xi[2], params) @ np.array([xi[1], xi[3]])
                  for xi in x[:: 10]])
    K_t = result.t[:: 10]
    K = K + 0.5 * J * (x[:: 10, 5] ** 2 + x[:: 10, 7] ** 2)
    after = result.t >= 0.1
    return dict(dK_max=np.max(np.abs(dK)), dK_after=np.max(np.abs(dK[after])), K_max=np.max(K),
                K_after=np.max(K[K_t >= 0.1]))


def passive_swing(duration: float = 2.0):
    """Zero current from a non-zero state: analytic (tight) vs MuJoCo (Radau and mj_step)."""
    p = fm.ArmParams()
    x0 = (0.6, 0.0, -0.9, 0.0, 0.62, 0.0, -0.88, 0.0)
    case = Case("passive", "2 s passive swing, zero current", ConstantReference(0.0, 0.0), duration, x0)
    zero = fm.Controller(name="passive", K=np.zeros((2, 8)))
    ref = analytic.run(case, zero, p, fm.CORRECTED, duration, **REF_TOL)
    runs = {"analytic Radau (rtol 1e-6)": analytic.run(case, zero, p, fm.CORRECTED, duration),
            "MuJoCo Radau (default)": mj.run(case, zero, p, "corrected", duration)}
    for dt in (2e-6, 1e-5, 1e-4):
        try:
            runs[f"MuJoCo mj_step implicitfast dt={dt:g}"] = mj.run(
                case, zero, p, "corrected", duration, method="mj_step", dt=dt, dt_out=max(1e-3, dt))
        except fm.SimulationError as exc:
            runs[f"MuJoCo mj_step implicitfast dt={dt:g}"] = exc
    energy = np.array([dynamics.energy(xi, p) for xi in ref.x])
    return ref, runs, energy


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


def _plot_passive(ref, runs, path: Path) -> None:
    fig, ax = plt.subplots(2, 1, figsize=(9, 7), sharex=True)
    for i, name in zip(POS, ANGLES):
        ax[0].plot(ref.t, ref.x[:, i], lw=1.8, alpha=0.7, label=f"{name} analytic")
    rm = runs["MuJoCo Radau (default)"]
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


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--out", default=str(ROOT / "renders"), help="output directory")
    args = ap.parse_args(argv)
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    t_start = time.perf_counter()
    lines = ["# Cross-validation: MuJoCo engine vs analytic engine", "",
             f"MuJoCo {mujoco.__version__}; corrected model; generated by `experiments/cross_validate.py`. "
             "MuJoCo engine default: `method=\"radau\"` (qacc from `mj_forward` in scipy Radau, rtol 1e-6, atol 1e-6). "
             "Analytic engine default: Radau rtol 1e-6, atol 1e-6. Reference: analytic at rtol 1e-8, atol 1e-10. "
             "Case 1 uses Table 1; case 2 the variant L2 = 0.05 m, M2 = 1 kg (Table 3). Angles in rad, "
             "Δ over θ1 / θ2 / θM1 / θM2.", ""]
    results = {}
    lines += ["## Trajectories", "",
              "| case | controller | max \\|Δ\\| MuJoCo − analytic, run | same, [15, 20] s | MuJoCo − reference, run | "
              "MuJoCo − ref., after 0.1 s | analytic − ref., run | wall MuJoCo [s] | wall analytic [s] |",
              "|---|---|---|---|---|---|---|---|---|"]
    for case_name in ("case1", "case2"):
        for c in CTRL:
            r = cross_validate(case_name, c)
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
        fa, fmj = r["analytic"].max_error((15, 20)), r["mujoco"].max_error((15, 20))
        ia, im = r["analytic"].iae(), r["mujoco"].iae()
        for j, i in enumerate(POS):
            rel = abs(fmj[i] - fa[i]) / abs(fa[i])
            worst = max(worst, rel)
            lines.append(f"| {case_name} | {c} | e{i + 1} | {fa[i]:+.6e} | {fmj[i]:+.6e} | {rel:.1e} |")
        rel_iae = np.max(np.abs(im[POS] - ia[POS]) / np.abs(ia[POS]))
        lines.append(f"| {case_name} | {c} | IAE e1,e3,e5,e7 (max rel.) | {_f(ia[POS])} | {_f(im[POS])} | {rel_iae:.1e} |")
    lines += ["", f"Largest relative difference of a [15, 20] figure: {worst:.1e} (bound: 1e-2).", ""]

    lines += ["## Every case-2 variant (MuJoCo default vs analytic default)", "",
              "| variant | controller | max \\|Δθ\\| run [rad] | max \\|Δθ\\| after 0.1 s [rad] | "
              "[15, 20] figures, max rel. diff. | wall MuJoCo [s] |", "|---|---|---|---|---|---|"]
    case2 = get_case("case2")
    for var in fm.VARIANTS:
        p = fm.variant(var)
        for c in CTRL:
            ctrl = fm.make_controller(c, p)
            ra = analytic.run(case2, ctrl, p, fm.CORRECTED, 20.0)
            rm = mj.run(case2, ctrl, p, "corrected", 20.0)
            d = np.abs(rm.x - ra.x)[:, POS]
            fa, fmj = ra.max_error((15, 20))[POS], rm.max_error((15, 20))[POS]
            rel = np.max(np.abs(fmj - fa) / np.abs(fa))
            lines.append(f"| {var} | {c} | {d.max():.1e} | {d[rm.t >= 0.1].max():.1e} | {rel:.1e} | "
                         f"{rm.info['wall_s']:.2f} |")
    lines += ["", "## Mass matrix (`mj_fullM` mapped to [θ1, θ2, θM1, θM2]) at 200 random states", "",
              "| parameters | links block vs M(θ2), max rel. | motor diagonal vs J, max rel. | link–rotor coupling, max abs [kg m²] | "
              "rotor 2 as a body: max \\|ΔM\\| / max \\|M\\| |", "|---|---|---|---|---|"]
    for label, e_l, e_m, e_c, extra in mass_matrix_check():
        lines.append(f"| {label} | {e_l:.1e} | {e_m:.1e} | {e_c:.1e} | {extra:.1e} |")
    lines += ["", "The residuals come from the placeholder masses/inertias (1e-14) MuJoCo needs "
              "(mjMINVAL = 1e-15); the paper's model is reproduced exactly otherwise.", ""]

    lines += ["## The rotor-2 term Spong's model drops", "",
              "A rotor mounted on link 1 has kinetic energy ½J(θ̇1 + θ̇M2)², the paper keeps ½Jθ̇M2². The "
              "difference ΔK = ½Jθ̇1² + Jθ̇1θ̇M2 adds J to M11 and J to the θ1–θM2 coupling. Measured along the "
              "MuJoCo runs (pd) and by re-running them with rotor 2 as a real body "
              "(`mjcf.arm_xml(params, rotor2=\"body\")`, same controller):", "",
              "| case | max \\|ΔK\\| run [J] | max K run [J] | max \\|ΔK\\| after 0.1 s [J] | max K after 0.1 s [J] | "
              "max \\|Δθ\\| body vs armature, run | after 0.1 s | [15, 20] figures, max rel. change |",
              "|---|---|---|---|---|---|---|---|"]
    for case_name in ("case1", "case2"):
        r = results[(case_name, "pd")]
        p = r["mujoco"].params
        rt = rotor_term(r["mujoco"], p)
        case = get_case(case_name)
        ctrl = fm.make_controller("pd", p)
        rb = mj.run(case, ctrl, p, "corrected", 20.0, arm=mj.MujocoArm(p, xml=mjcf.arm_xml(p, rotor2="body")))
        d = np.abs(rb.x - r["mujoco"].x)[:, POS]
        fa, fb = r["mujoco"].max_error((15, 20)), rb.max_error((15, 20))
        rel = np.max(np.abs(fb[POS] - fa[POS]) / np.abs(fa[POS]))
        lines.append(f"| {case_name} | {rt['dK_max']:.3e} | {rt['K_max']:.3e} | {rt['dK_after']:.3e} | "
                     f"{rt['K_after']:.3e} | {d.max():.1e} | {d[rb.t >= 0.1].max():.1e} | {rel:.1e} |")
    lines += ["", "The term is negligible for the paper's figures: J = 2e-4 kg m² against M11 ≥ 0.64 kg m².", ""]

    ref, runs, energy = passive_swing()
    lines += ["## Passive swing (2 s, zero current, Table 1, x0 = [0.6, 0, −0.9, 0, 0.62, 0, −0.88, 0])", "",
              f"Energy (analytic reference) falls from {energy[0]:.4f} J to {energy[-1]:.4f} J "
              f"(friction ka, bv, bs); monotone: {bool(np.all(np.diff(energy) <= 1e-9))}.", "",
              "| engine | max \\|Δθ\\| vs reference | wall [s] |", "|---|---|---|"]
    for label, r in runs.items():
        if isinstance(r, fm.SimResult):
            k = np.rint(r.t / (ref.t[1] - ref.t[0])).astype(int)
            dmax = np.max(np.abs(r.x[:, POS] - ref.x[k][:, POS]))
            lines.append(f"| {label} | {dmax:.1e} | {r.info['wall_s']:.2f} |")
        else:
            lines.append(f"| {label} | raised: {str(r)[:90]}… | — |")
    _plot_passive(ref, runs, out / "cross_validation_passive.png")
    for case_name in ("case1", "case2"):
        _plot_case(results[(case_name, "pd")], f"{case_name}, pd: analytic (reference) vs MuJoCo",
                   out / f"cross_validation_{case_name}.png")
    lines += ["", "## Figures", "", "- `cross_validation_case1.png`, `cross_validation_case2.png`: angle traces "
              "(analytic reference solid, MuJoCo dashed) and |Δθ| on a log scale, pd controller.",
              "- `cross_validation_passive.png`: the passive swing and each engine's deviation.", "",
              f"Total run time of this script: {time.perf_counter() - t_start:.0f} s.", ""]
    (out / "cross_validation.md").write_text("\n".join(lines), encoding="utf-8")
    print(f"wrote {out / 'cross_validation.md'}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
