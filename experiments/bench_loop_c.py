"""Speed of software in the loop as a simulate option: ``fm.simulate(..., loop="c")`` against the built-in law.

Method: case 2, the lab controller (σ = 1 count), 20 s, on each engine. The design is made once
before any timing (a warm-up run). ``built-in`` is the default loop (the compiled law, CasADi's
VM); ``loop="c"`` runs the exported C (generated, compiled with the system compiler and loaded
through ``ctypes``) once per sample from Python. Each is the wall time of the whole
``fm.simulate`` call, best of ``--repeat``; the C's runs after the first reuse the library compiled
in the process, and the first call's extra time (generating the 20 000-row C and compiling it) is
stated on its own. The trajectories are checked bit-identical. Times are in yardsticks (10,000
``mj_forward`` calls on ``models/flexarm.xml`` from Python, best of 3, :func:`bench_engines.yardstick_s`),
measured in the same process right before and right after each engine's runs: that engine's row is in
the lesser of its two (on a shared machine the load moves between the rows; every yardstick and the
load average at each are printed, the spread is part of the result).

Usage: ``python experiments/bench_loop_c.py [--repeat 3] [--duration 20]``. Say whether the machine
was shared (the load average is printed).
"""

from __future__ import annotations

import argparse
import os
import sys
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))

import flexarm_mj as fm  # noqa: E402
from bench_engines import yardstick_s  # noqa: E402


def _best(fn, repeat):
    out, best = None, float("inf")
    for _ in range(repeat):
        t0 = time.perf_counter()
        out = fn()
        best = min(best, time.perf_counter() - t0)
    return best, out


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeat", type=int, default=3)
    ap.add_argument("--duration", type=float, default=20.0)
    a = ap.parse_args(argv)
    fm.simulate("case2", "lab", engine="analytic", duration=0.01, noise=1.0)       # the design, once
    marks = [(yardstick_s(), os.getloadavg()[0])]
    rows = []
    for engine in ("mujoco", "analytic"):
        kw = dict(engine=engine, duration=a.duration, noise=1.0)
        t0 = time.perf_counter()
        c = fm.simulate("case2", "lab", loop="c", **kw)
        first = time.perf_counter() - t0
        tb, r = _best(lambda: fm.simulate("case2", "lab", **kw), a.repeat)
        tc, c2 = _best(lambda: fm.simulate("case2", "lab", loop="c", **kw), a.repeat)
        assert c.x.tobytes() == r.x.tobytes() == c2.x.tobytes(), "loop='c' is not the built-in run"
        marks.append((yardstick_s(), os.getloadavg()[0]))
        rows.append((engine, tb, tc, first, min(marks[-2][0], marks[-1][0])))
    print(f"on {os.cpu_count()} cores; yardsticks (ms) and load averages (1 min) before, between and after the "
          "engines: " + ", ".join(f"{y * 1e3:.1f} ms at {load:.1f}" for y, load in marks))
    print('''| engine | built-in (compiled law) | loop="c" | ratio | first loop="c" call (generate + compile) | yardstick |''')
    print("|---|---|---|---|---|---|")
    for engine, tb, tc, first, y in rows:
        print(f"| {engine} | {tb / y:.1f} | {tc / y:.1f} | {tc / tb:.2f} | {first / y:.1f} | {y * 1e3:.1f} ms |")
    return 0


if __name__ == "__main__":
    sys.exit(main())
