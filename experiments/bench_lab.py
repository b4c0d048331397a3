"""Speed of the lab loop on MuJoCo natively: a 20 s case-2 lab run with mj_step, against the analytic engine.

Prints a table (best of ``--repeat``, measured in this process): wall time of the MuJoCo ``mj_step``
run, of the bare C stepping alone (the same number of ``mj_step`` calls with no controller), of the
analytic engine, and the largest |Δθ| between the two engines; also case 3 (motor 2 on its voltage
source) and the ideal current loop (``DriveParams(lag=False)``: one ``mj_step(nstep)`` call per sample
instead of one call per physics step), as ratios to the default run (current loop simulated). Targets: MuJoCo ≤ 1.0 s
per 20 s run on 2 cores; within 1e-3 rad of the analytic engine. Say whether the machine was
shared when you quote the numbers (``os.getloadavg()`` is printed).
Usage: ``python experiments/bench_lab.py [--repeat 3]``.
"""

from __future__ import annotations

import argparse
import os
import time

import mujoco
import numpy as np

import flexarm_mj as fm
from flexarm_mj.hardware.drive import DriveParams
from flexarm_mj.engines.mujoco import MujocoArm
from flexarm_mj.engines.mujoco import default_dt


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--repeat", type=int, default=3)
    args = ap.parse_args(argv)
    print(f"load average before: {os.getloadavg()[0]:.2f} on {os.cpu_count()} cores")
    fm.simulate("case2", "lab", engine="mujoco", duration=0.01)       # imports, design cache
    rows = []
    for label, case, opts in (("default", "case2", {}), ("ideal sensors", "case2", {"encoder_counts": None}),
                              ("ideal current loop", "case2", {"drive": DriveParams(lag=False)}),
                              ("case 3 (source)", "case3", {})):
        mj = [fm.simulate(case, "lab", engine="mujoco", **opts) for _ in range(args.repeat)]
        an = fm.simulate(case, "lab", engine="analytic", **opts)
        d = np.abs(mj[0].x[:, [0, 2, 4, 6]] - an.x[:, [0, 2, 4, 6]]).max()
        rows.append((label, min(r.info["wall_s"] for r in mj), an.info["wall_s"], d))
    arm = MujocoArm(fm.CASES["case2"].default_params())
    dt = default_dt(1e-3)
    arm.model.opt.timestep = dt
    n = int(round(20.0 / dt))
    best = np.inf
    for _ in range(args.repeat):
        mujoco.mj_resetData(arm.model, arm.data)
        t0 = time.perf_counter()
        for _ in range(20000):
            mujoco.mj_step(arm.model, arm.data, n // 20000)
        best = min(best, time.perf_counter() - t0)
    print(f"\n20 s case-2 lab run, 1 kHz, MuJoCo dt = {dt:g} s ({n} steps), best of {args.repeat}")
    print(f"{'run':20} {'MuJoCo mj_step [s]':>19} {'ratio':>6} {'analytic [s]':>13} {'max |Δθ| [rad]':>15}")
    for s, m, a, d in rows:
        print(f"{s:20} {m:19.3f} {m / rows[0][1]:6.2f} {a:13.3f} {d:15.2e}")
    print(f"bare C stepping (no controller, one mj_step(nstep) call per sample): {best:.3f} s; "
          f"Python per sample ≈ {(rows[0][1] - best) / 20000 * 1e6:.0f} µs")
    print(f"target: MuJoCo ≤ 1.0 s -> {'met' if rows[0][1] <= 1.0 else 'NOT met'} in this run; "
          f"load average after: {os.getloadavg()[0]:.2f}")


if __name__ == "__main__":
    main()
