"""Sweep throughput on Dask: a 32-point case-2 grid (L2 × M2, controller pd) on 1 then 2 workers,
measured in one run. Targets: 2 workers ≥ 1.7 × the throughput of 1 worker; per-point overhead
(scheduling, transfer, chunk files) ≤ 10 % of the run time.

Throughput = points / compute time (first task submitted → last chunk stored; the cluster start-up
and the final merge are reported apart). Overhead per point = (compute time × workers − Σ wall_s) /
points, where wall_s is each run's own time measured on its worker.

    python experiments/bench_sweep.py [--duration 5] [--repeat 1]
"""

from __future__ import annotations

import argparse
import os
import sys
import tempfile
import time
from pathlib import Path



def grid_spec(duration: float) -> dict:
    return {"case": "case2", "controller": "pd", "duration": duration,
            "grid": {"L2": [0.05, 0.1, 0.2, 0.4], "M2": [0.05, 0.1, 0.2, 0.4, 0.6, 0.8, 1.0, 1.2]}}


def _spin(n: int) -> float:
    t = time.perf_counter()
    x = 0
    for i in range(n):
        x += i * i % 7
    return time.perf_counter() - t


def machine_ratio(n: int = 3_000_000) -> float:
    """What the machine offers right now: throughput of a fixed pure-Python loop in 2 processes at
    once / in 1 process (2.0 on 2 idle cores; less when other jobs share them)."""
    import multiprocessing as mp

    with mp.get_context("spawn").Pool(2) as pool:
        pool.map(_spin, [1000, 1000])
        t = time.perf_counter()
        pool.map(_spin, [n])
        one = time.perf_counter() - t
        t = time.perf_counter()
        pool.map(_spin, [n, n])
        two = time.perf_counter() - t
    return 2 * one / two


def measure(workers: int, duration: float, tmp: Path) -> dict:
    from distributed import Client, LocalCluster

    from flexarm_mj.sweep import read_table, run

    t0 = time.perf_counter()
    cluster = LocalCluster(n_workers=workers, threads_per_worker=1, processes=True, dashboard_address=":0")
    Client(cluster, set_as_default=False).close()
    start_s = time.perf_counter() - t0
    try:
        out = tmp / f"w{workers}"
        rep = run(grid_spec(duration), out, scheduler=cluster.scheduler_address, progress=False, log=False)
    finally:
        cluster.close()
    wall = read_table(out)["wall_s"].astype(float)
    n = rep.computed
    overhead = (rep.compute_s * workers - wall.sum()) / n
    return {"workers": workers, "points": n, "batch": rep.batch, "start_s": start_s, "compute_s": rep.compute_s,
            "total_s": rep.wall_s, "throughput": n / rep.compute_s, "run_s": float(wall.mean()),
            "overhead_s": overhead, "overhead_pct": 100 * overhead / wall.mean(), "ok": rep.counts["ok"]}


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--duration", type=float, default=5.0, help="simulated time per point [s] (default 5)")
    args = ap.parse_args(argv)
    load0 = os.getloadavg()
    ceiling0 = machine_ratio()
    rows = []
    with tempfile.TemporaryDirectory() as d:
        for w in (1, 2):
            rows.append(measure(w, args.duration, Path(d)))
    ceiling1 = machine_ratio()
    load1 = os.getloadavg()
    print(f"32-point case-2 grid (L2 × M2), pd, {args.duration:g} s simulated per point, analytic engine; "
          f"{os.cpu_count()} CPUs; load average {load0[0]:.1f} before, {load1[0]:.1f} after\n")
    print(f"{'workers':>7} {'batch':>5} {'start [s]':>9} {'compute [s]':>11} {'points/s':>8} {'run [s]':>8} "
          f"{'overhead/pt [s]':>15} {'overhead [%]':>12} {'ok':>3}")
    for r in rows:
        print(f"{r['workers']:7d} {r['batch']:5d} {r['start_s']:9.2f} {r['compute_s']:11.2f} {r['throughput']:8.2f} "
              f"{r['run_s']:8.3f} {r['overhead_s']:15.4f} {r['overhead_pct']:12.1f} {r['ok']:3d}")
    ratio = rows[1]["throughput"] / rows[0]["throughput"]
    worst = max(r["overhead_pct"] for r in rows)
    print(f"\nthroughput 2 workers / 1 worker = {ratio:.2f} (target >= 1.7: {'met' if ratio >= 1.7 else 'NOT met'})")
    print(f"per-point overhead <= {worst:.1f} % of the run time (target <= 10 %: "
          f"{'met' if worst <= 10 else 'NOT met'})")
    print(f"the machine itself gave 2 processes {ceiling0:.2f} × (before) and {ceiling1:.2f} × (after) the "
          "throughput of 1 (a pure-Python loop; 2.00 on 2 idle cores)")
    if load0[0] > 1.5 or load1[0] > 1.5:
        print("note: the machine was shared (load average above the 2 CPUs' idle level); ratios measured under load")
    return 0


if __name__ == "__main__":
    sys.exit(main())
