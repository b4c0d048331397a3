"""Wall time of a 200 s up-and-down voltage sweep of the Sommerfeld study (target ≤ 60 s, analytic engine).

Prints a table (and writes ``renders/bench_sommerfeld.md`` unless ``--no-write``): simulated time, wall
and CPU time, real-time factor, solver evaluations, per engine and damping; the load average is printed
with it, because the machine may be shared.

Usage: ``python experiments/bench_sommerfeld.py [--engines analytic,mujoco] [--out DIR] [--no-write]``
"""

from __future__ import annotations

import argparse
import os
import sys
import time
from pathlib import Path

from flexarm_mj.studies import sommerfeld as S
from flexarm_mj.studies import sommerfeld_theory as ST
from flexarm_mj.model.fileio import write_text


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--engines", default="analytic")
    ap.add_argument("--out", default="renders")
    ap.add_argument("--no-write", action="store_true")
    args = ap.parse_args(argv)
    engines = [e.strip() for e in args.engines.split(",") if e.strip()]
    # 0 → 34 → 0 V at 0.34 V/s: 200 s of sweep (+ 5 s at 0 V while link 1 settles)
    motor = ST.sweep_motor(V_hi=34.0, rate=0.34, settle=5.0)
    rows = []
    ST.resonance()  # warm-up: imports and the LQR design are not part of the sweep
    for eng in engines:
        for label, p in (("light (bs 0.5, ka 0.05)", ST.light_params()), ("Table 1 (bs 510, ka 6)", ST.table1_params())):
            load0 = os.getloadavg()[0]
            t0, c0 = time.perf_counter(), time.process_time()
            sw = S.run_sweep(p, motor, engine=eng)
            wall, cpu = time.perf_counter() - t0, time.process_time() - c0
            info = sw.result.info
            rows.append((eng, label, float(sw.result.t[-1]), wall, cpu, info.get("nfev", 0), load0,
                         os.getloadavg()[0]))
            print(f"{eng:9s} {label:24s} {rows[-1][2]:6.0f} s simulated  {wall:6.1f} s wall  {cpu:6.1f} s CPU",
                  flush=True)
    head = ("| engine | damping | simulated [s] | wall [s] | CPU of this process [s] | real-time factor (wall) | "
            "RHS evaluations | load average (before / after) |")
    lines = [head, "|---|---|---|---|---|---|---|---|"]
    for eng, label, T, wall, cpu, nfev, l0, l1 in rows:
        lines.append(f"| {eng} | {label} | {T:.0f} | {wall:.1f} | {cpu:.1f} | {T / wall:.1f}× | {nfev} | "
                     f"{l0:.1f} / {l1:.1f} |")
    ok = [r for r in rows if r[0] == "analytic" and r[1].startswith("light")]
    verdict = ("meets" if ok and ok[0][3] <= 60.0 else "misses") if ok else "did not measure"
    text = ("# Sommerfeld sweep benchmark\n\n" + "\n".join(lines) + "\n\n"
            + (f"The light-damping analytic sweep ({ok[0][2]:.0f} s) took {ok[0][3]:.1f} s wall ({ok[0][4]:.1f} s "
               f"CPU): {verdict} the ≤ 60 s target on wall time. " if ok else "")
            + f"{os.cpu_count()} CPUs; a load average above that count means other jobs shared them.\n")
    print("\n" + text)
    if not args.no_write:
        print(write_text(Path(args.out) / "bench_sommerfeld.md", text))
    return 0


if __name__ == "__main__":
    sys.exit(main())
