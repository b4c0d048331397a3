"""Speed of the lab loop: a 20 s case-2 lab run on both engines, compiled and Python loops, and the live viewer's loop.

Prints one table in yardsticks (10,000 ``mj_forward`` calls on ``models/flexarm.xml`` from Python,
best of 3, :func:`bench_engines.yardstick_s`), every row measured in this one process, best of
``--repeat`` (the Python loops, ~60–100 yardsticks each, once unless ``--python-repeat``):

- ``lab`` on the analytic engine, compiled loop (CasADi VM, :mod:`flexarm_mj.engines.compiled_loop`)
  and the Python loop (``loop="python"``, the reference);
- ``lab`` on MuJoCo, the law compiled (:mod:`flexarm_mj.engines.compiled_mujoco`) and the Python loop;
- the floors of the MuJoCo loop: the same 40,000 physics steps as 40,000 Python ``mj_step`` calls
  (one per physics step, what the current loop's per-step mean needs) and as 20,000
  ``mj_step(nstep=2)`` calls;
- the live viewer's loop (:class:`flexarm_mj.engines.live.LiveLoop` on the viewer's scene arm, no
  window) over 20 s, with its real-time capacity (simulated over wall time).

Also the [15, 20] figures of the compiled runs against the Python loop's (in encoder counts) and
whether every sample stayed inside i_max and V_max. Targets: analytic ≤ 5, MuJoCo ≤ 8
yardsticks. Say whether the machine was shared when you quote the numbers (the load average is
printed before and after). Usage: ``python experiments/bench_lab.py [--repeat 3] [--python-repeat 1]``.
"""

from __future__ import annotations

import argparse
import math
import os
import sys
import time
from pathlib import Path

import mujoco
import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))

import flexarm_mj as fm  # noqa: E402
from bench_engines import yardstick_s  # noqa: E402
from flexarm_mj.engines.live import LiveLoop, viewer_arm  # noqa: E402
from flexarm_mj.engines.mujoco import default_dt  # noqa: E402
from flexarm_mj.engines.mujoco_arm import MujocoArm  # noqa: E402

Q = 2 * math.pi / 2 ** 18
DURATION = 20.0


def _best(fn, repeat):
    best, out = math.inf, None
    for _ in range(repeat):
        t0 = time.perf_counter()
        out = fn()
        best = min(best, time.perf_counter() - t0)
    return best, out


def _figures(r):
    e = r.max_error((15.0, 20.0))
    return e[0], e[2], float(np.abs(r.current).max()), float(np.abs(r.voltage).max())


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--repeat", type=int, default=3)
    ap.add_argument("--python-repeat", type=int, default=1)
    args = ap.parse_args(argv)
    print(f"load average before: {os.getloadavg()[0]:.2f} on {os.cpu_count()} cores")
    case = fm.get_case("case2")
    p = case.default_params()
    for engine in ("analytic", "mujoco"):        # imports, the design cache, the compiled functions
        fm.simulate("case2", "lab", engine=engine, duration=0.05)
    yards = [yardstick_s()]

    def lab(engine, loop):
        return lambda: fm.simulate("case2", "lab", engine=engine, duration=DURATION, loop=loop)

    rows, runs = [], {}
    for engine in ("analytic", "mujoco"):
        for loop, rep in (("compiled", args.repeat), ("python", args.python_repeat)):
            t, r = _best(lab(engine, loop), rep)
            runs[engine, loop] = r
            rows.append((f"lab, {engine}, {loop} loop", t))
            yards.append(yardstick_s())
    arm = MujocoArm(p)
    m, d = arm.model, arm.data
    m.opt.timestep = default_dt(1e-3)
    n = int(round(DURATION / m.opt.timestep))
    mujoco.mj_resetData(m, d)
    rows.append((f"{n} Python mj_step calls (no law)", _best(lambda: [mujoco.mj_step(m, d) for _ in range(n)],
                                                                args.repeat)[0]))
    mujoco.mj_resetData(m, d)
    rows.append((f"{n // 2} Python mj_step(nstep=2) calls", _best(lambda: [mujoco.mj_step(m, d, 2) for _ in range(n // 2)],
                                                                  args.repeat)[0]))
    law = fm.make_controller("lab", p, reference=case.reference, start_pose=tuple(float(a) for a in case.x0[0::2]))
    live_arm = viewer_arm(p, law)            # the viewer's own scene for this law

    def live():
        loop = LiveLoop(live_arm, case, law, frame_budget=3600.0)
        loop.step(DURATION)
        return loop

    t_live, loop = _best(live, args.repeat)
    rows.append((f"live viewer loop ({loop.label})", t_live))
    yards.append(yardstick_s())
    # the rows are best-of times, so the yardstick is too: the fastest of its measurements between
    # the rows (a shared machine slows some of them; the fastest gives the largest, safe ratio)
    yard = min(yards)
    print(f"\n20 s case-2 lab run, 1 kHz, MuJoCo dt = {m.opt.timestep:g} s; best of {args.repeat} "
          f"(Python loops: {args.python_repeat}); yardstick {yard * 1e3:.1f} ms, the fastest of "
          f"{len(yards)} measurements between the rows ({', '.join(f'{y * 1e3:.1f}' for y in yards)} ms)\n")
    print(f"| {'run':52} | {'wall [s]':>8} | {'yardsticks':>10} |")
    print(f"|{'-' * 54}|{'-' * 10}:|{'-' * 12}:|")
    for label, t in rows:
        print(f"| {label:52} | {t:8.3f} | {t / yard:10.2f} |")
    print(f"\nlive viewer loop capacity: {DURATION / t_live:.1f}x real time (needs >= 1)")
    print("\n[15, 20] figures, compiled minus Python loop: Δ max|e1|, Δ max|e3| [counts]; peak |i| [A], |V| [V]")
    for engine in ("analytic", "mujoco"):
        fc, fp = _figures(runs[engine, "compiled"]), _figures(runs[engine, "python"])
        r = runs[engine, "compiled"]
        inside = np.abs(r.current).max() <= r.info["i_max"] and np.abs(r.voltage).max() <= r.info["V_max"]
        dth = np.abs(r.x[:, 0::2] - runs[engine, "python"].x[:, 0::2]).max() / Q
        print(f"  {engine:8}: {(fc[0] - fp[0]) / Q:+.3f}, {(fc[1] - fp[1]) / Q:+.3f} counts; max |Δθ| {dth:.2f} counts; "
              f"peak |i| {fc[2]:.3f} "
              f"(Python {fp[2]:.3f}), |V| {fc[3]:.3f} (Python {fp[3]:.3f}); every sample inside i_max, V_max: {inside}")
    a, mj = runs["analytic", "compiled"], runs["mujoco", "compiled"]
    dd = np.abs(a.x[:, 0::2] - mj.x[:, 0::2]).max()
    print(f"engines (compiled): max |Δθ| over the run {dd:.3g} rad = {dd / Q:.2f} counts")
    ta, tm = rows[0][1] / yard, rows[2][1] / yard
    print(f"targets: analytic {ta:.2f} <= 5 -> {'met' if ta <= 5 else 'NOT met'}; MuJoCo {tm:.2f} <= 8 -> "
          f"{'met' if tm <= 8 else 'NOT met'}; load average after: {os.getloadavg()[0]:.2f}")


if __name__ == "__main__":
    main()
