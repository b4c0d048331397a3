"""Benchmark the MuJoCo engine's stiff paths on the 20 s case-2 closed loop (target: ≤ 100 ms per
run at ≤ 1e-7 rad).

Usage: ``python experiments/bench_mujoco_fast.py [--repeat 5] [--study]``.

Case 2, L2 = 0.05 m, M2 = 1 kg, ``pd`` with the package's K, 20 s, 1 ms output. Every row is
measured in this one process, wall time the median of ``--repeat`` runs (``engines.run`` as a user calls
it: post-processing included), CPU time of the process beside it; accuracy = max |Δθ| of θ1, θ2,
θM1, θM2 on the 1 ms grid against the analytic engine's CVODES at rtol = atol = 1e-12 (error
coordinates). The load average of the machine is printed beside the table (other jobs share the
cores: compare the rows of one run, not runs).

Rows:

- ``radau`` — the former default: scipy Radau on mj_forward, rtol = atol = 1e-6, MuJoCo finite-
  difference Newton matrix (central differences since this branch).
- ``cvodes`` — the new default (:mod:`flexarm_mj.engines.mujoco_forward`) at its default tolerance
  and at neighbouring ones.
- ``radau, error coordinates`` — idea (b) of the brief: scipy Radau on mj_forward in y = x − x̃(t)
  with the analytic model's Jacobian as Newton matrix (built here only, to measure it).
- the scipy floor of the Radau path — idea (c): the old path's wall time minus the time its
  MuJoCo evaluations and Jacobians take when called alone, i.e. what scipy itself costs; no
  cheaper evaluation can bring the run below it (and Radau at 1e-6 is already at ~1e-7 rad:
  2.7e-7 at worst over the study's 24 runs, so it cannot loosen its tolerances either).

Also printed: the cost of one call of the MuJoCo callback (from CasADi, and the Python body alone
inside a run), and the bare ``mj_forward``.

``--study`` adds the tolerance study behind the default: cases 1 and 2 × pd, pd_ff, pid_ff × the
four parameter points of ``tests/test_mujoco.py``, worst accuracy and mean MuJoCo calls per
tolerance.
"""

from __future__ import annotations

import argparse
import os
import time

import mujoco
import numpy as np
from scipy.integrate import solve_ivp

import flexarm_mj as fm
from flexarm_mj.model import symbolic
from flexarm_mj.model.forms import arm_vector
from flexarm_mj.model.cases import get_case
from flexarm_mj import engines
from flexarm_mj.engines import mujoco_forward
from flexarm_mj.engines.analytic import AnalyticPlant
from flexarm_mj.engines.mujoco import MujocoPlant
from flexarm_mj.engines.mujoco_arm import MujocoArm

POS = [0, 2, 4, 6]
DURATION = 20.0


def _accuracy(x, ref):
    return float(np.abs(x - ref.x)[:, POS].max())


def _timed(fn, repeat):
    walls, cpus, out = [], [], None
    for _ in range(repeat):
        c0, t0 = time.process_time(), time.perf_counter()
        out = fn()
        walls.append(time.perf_counter() - t0)
        cpus.append(time.process_time() - c0)
    return float(np.median(walls)), float(np.median(cpus)), out


def _radau_error_coordinates(arm, case, law, p, rtol, atol):
    """Idea (b): Radau on mj_forward in y = [qpos, qvel] − S⁻¹x̃(t), analytic Newton matrix (pd: nz = 0)."""
    _, rhs_q, _, _ = MujocoPlant(p, fm.CORRECTED, arm=arm).ivp_system(case, law)
    _, _, jac_x, _ = AnalyticPlant(p, fm.CORRECTED).ivp_system(case, law)
    S, Si, ref = arm.S, arm.S_inv, case.reference

    def yref(t):
        return Si @ ref.value(t)

    def yref_dot(t):
        xd = np.empty(8)
        xd[0::2], xd[1::2] = ref.angles(t, 1), ref.angles(t, 2)
        return Si @ xd

    def rhs(t, e):
        return rhs_q(t, e + yref(t)) - yref_dot(t)

    def jac(t, e):
        return Si @ jac_x(t, S @ (e + yref(t))) @ S

    q0 = Si @ np.asarray(case.x0, float) - yref(0.0)
    grid = np.linspace(0.0, DURATION, int(round(DURATION / 1e-3)) + 1)
    mujoco.mj_resetData(arm.model, arm.data)
    sol = solve_ivp(rhs, (0.0, DURATION), q0, method="Radau", jac=jac, t_eval=grid, rtol=rtol, atol=atol)
    Y = sol.y.T + np.array([yref(t) for t in sol.t])
    return Y @ S.T, sol.nfev


def _per_call_us(arm, case, law, p, r_radau):
    """µs per call: bare mj_forward, the Radau path's RHS and Jacobian alone, the CasADi callback."""
    _, rhs, jac, _ = MujocoPlant(p, fm.CORRECTED, arm=arm).ivp_system(case, law)
    y = np.concatenate(arm.statemap.qpos_qvel(np.asarray(case.x0, float) + 0.01))
    n = 20000
    t0 = time.perf_counter()
    for _ in range(n):
        mujoco.mj_forward(arm.model, arm.data)
    fwd = (time.perf_counter() - t0) / n * 1e6
    t0 = time.perf_counter()
    for i in range(n):
        rhs(1e-3 * i, y)
    rhs_us = (time.perf_counter() - t0) / n * 1e6
    t0 = time.perf_counter()
    for i in range(n // 20):
        jac(1e-3 * i, y)
    jac_us = (time.perf_counter() - t0) / (n // 20) * 1e6
    cb = mujoco_forward.MujocoForward(arm.S)
    cb.bind(arm, DURATION)
    a = np.concatenate([y, [1.0, 2.0, 0.5]])
    pv = arm_vector(p)
    t0 = time.perf_counter()
    for _ in range(n // 4):
        cb(a, pv)
    cb_dm = (time.perf_counter() - t0) / (n // 4) * 1e6
    scipy_floor = r_radau.info["wall_s"] - r_radau.info["nfev"] * rhs_us * 1e-6 - r_radau.info["njev"] * jac_us * 1e-6
    return fwd, rhs_us, jac_us, cb_dm, scipy_floor


def _callback_body_us(arm, case, law, p):
    """The Python body of the callback inside a default run [µs per call], and the run's calls."""
    orig = mujoco_forward.MujocoForward.eval_buffer
    spent = [0.0]

    def timed(self, arg, res):
        t0 = time.perf_counter()
        rc = orig(self, arg, res)
        spent[0] += time.perf_counter() - t0
        return rc

    mujoco_forward.MujocoForward.eval_buffer = timed
    try:
        r = engines.run(case, law, "mujoco", p, "corrected", DURATION, arm=arm)
    finally:
        mujoco_forward.MujocoForward.eval_buffer = orig
    return spent[0] / r.info["nfev"] * 1e6, r.info["nfev"], r.info["wall_s"], spent[0]


def study() -> None:
    tols = [1e-8, 3e-9, 1e-9, 3e-10, 1e-10]
    worst = {t: 0.0 for t in tols}
    calls = {t: [] for t in tols}
    print("\nTolerance study: 24 runs (cases 1, 2 × pd, pd_ff, pid_ff × 4 parameter points), 20 s each")
    for cn in ("case1", "case2"):
        case = get_case(cn)
        for pt in ("paper", "L2_0.05_M2_1", "L2_0.10_M2_0.05", "L2_0.05_M2_0.1"):
            p = fm.ArmParams() if pt == "paper" else fm.variant(pt)
            arm = MujocoArm(p)
            for ln in ("pd", "pd_ff", "pid_ff"):
                law = fm.make_controller(ln, p)
                ref = engines.run(case, law, "analytic", p, fm.CORRECTED, DURATION, rtol=1e-12, atol=1e-12, method="cvodes")
                for tol in tols:
                    r = engines.run(case, law, "mujoco", p, "corrected", DURATION, rtol=tol, atol=tol, arm=arm)
                    worst[tol] = max(worst[tol], _accuracy(r.x, ref))
                    calls[tol].append(r.info["nfev"])
    print("| rtol = atol | worst max abs dθ [rad] | mean MuJoCo calls per run |")
    print("|---|---|---|")
    for tol in tols:
        mark = " (default)" if tol == MujocoPlant.CVODES_TOL else ""
        print(f"| {tol:g}{mark} | {worst[tol]:.2g} | {np.mean(calls[tol]):.0f} |")
    print(f"load average after the study: {os.getloadavg()}")


def main(argv=None) -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeat", type=int, default=5)
    ap.add_argument("--study", action="store_true", help="add the tolerance study (24 runs × 5 tolerances)")
    args = ap.parse_args(argv)
    case = get_case("case2")
    p = case.default_params()
    law = fm.make_controller("pd", p)
    arm = MujocoArm(p)
    load0 = os.getloadavg()
    ref = engines.run(case, law, "analytic", p, fm.CORRECTED, DURATION, rtol=1e-12, atol=1e-12, method="cvodes")
    engines.run(case, law, "mujoco", p, "corrected", 0.1, arm=arm)      # imports CasADi, builds the default integrator
    rows = []

    def add(name, fn, note=""):
        wall, cpu, r = _timed(fn, args.repeat)
        x, nfev = (r.x, r.info["nfev"]) if isinstance(r, fm.SimResult) else r
        rows.append((name, wall, cpu, _accuracy(x, ref), nfev, note))
        print(f"  {name}: {wall * 1e3:.1f} ms", flush=True)

    r_radau = engines.run(case, law, "mujoco", p, "corrected", DURATION, arm=arm, method="radau")
    add("radau (old default): scipy Radau on mj_forward, 1e-6", lambda: engines.run(
        case, law, "mujoco", p, "corrected", DURATION, arm=arm, method="radau"))
    add(f"**cvodes (new default), {MujocoPlant.CVODES_TOL:g}**", lambda: engines.run(
        case, law, "mujoco", p, "corrected", DURATION, arm=arm))
    for tol in (1e-9, 1e-10):
        engines.run(case, law, "mujoco", p, "corrected", 0.1, arm=arm, rtol=tol, atol=tol)     # build outside the timing
        add(f"cvodes, {tol:g}", lambda tol=tol: engines.run(case, law, "mujoco", p, "corrected", DURATION, arm=arm, rtol=tol, atol=tol))
    add("radau, error coordinates, analytic Newton matrix, 1e-6 (idea b)",
        lambda: _radau_error_coordinates(arm, case, law, p, 1e-6, 1e-6), "built in this script only")
    fwd, rhs_us, jac_us, cb_dm, floor = _per_call_us(arm, case, law, p, r_radau)
    body, ncalls, wall_s, spent = _callback_body_us(arm, case, law, p)
    load1 = os.getloadavg()
    print(f"\nCase 2, L2 = 0.05 m, M2 = 1 kg, pd, {DURATION:g} s, 1 ms output; wall = median of {args.repeat}; "
          "accuracy vs analytic CVODES at 1e-12")
    print(f"load average (1, 5, 15 min) before: {tuple(round(v, 2) for v in load0)}, after: "
          f"{tuple(round(v, 2) for v in load1)}; {os.cpu_count()} cores; mujoco {mujoco.__version__}\n")
    print("| MuJoCo path | wall [ms] | CPU [ms] | accuracy [rad] | MuJoCo calls | note |")
    print("|---|---|---|---|---|---|")
    for name, wall, cpu, acc, nfev, note in rows:
        print(f"| {name} | {wall * 1e3:.1f} | {cpu * 1e3:.1f} | {acc:.2g} | {nfev} | {note} |")
    old, new = rows[0][1], rows[1][1]
    print(f"\nnew / old wall in this run: {new / old:.3f} ({old / new:.1f}x faster)")
    print(f"\nper call: bare mj_forward {fwd:.2f} µs; Radau path RHS {rhs_us:.2f} µs, Jacobian {jac_us:.1f} µs; "
          f"CasADi callback called with DM arguments {cb_dm:.1f} µs; callback body inside a run {body:.2f} µs "
          f"({ncalls} calls, {spent * 1e3:.1f} of {wall_s * 1e3:.1f} ms of integration)")
    print(f"idea (c): the Radau path's own scipy cost (wall minus the time of its {r_radau.info['nfev']} RHS and "
          f"{r_radau.info['njev']} Jacobian calls made alone) = {floor * 1e3:.0f} ms of {r_radau.info['wall_s'] * 1e3:.0f} ms: "
          "the floor of any cheaper evaluation, at an accuracy (1e-6 tolerances) already at the 1e-7 limit")
    if args.study:
        study()


if __name__ == "__main__":
    main()
