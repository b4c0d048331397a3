"""Sweep throughput on Dask: case-2 grids (L2 × M2, `pd`, 20 s
per point, the analytic engine's default path) on 1 and 2 local workers, measured in one run,
interleaved (1, 2, 2, 1, …; the median of each), on a 32-point grid and a 200-point
grid.

Definitions (all measured in this run):

- throughput = points / compute time, the compute time running from the first task submitted to
  the last chunk stored (the cluster start-up, the warm-up of the workers and the final merge are
  one-time costs, reported apart);
- compute Σ = Σ of the points' `wall_s`, each measured inside its worker (the run and its row);
- overhead = (workers × compute time − compute Σ) / compute Σ: every second a worker was not
  computing a point (scheduling, transfer and deserialisation, idle head and tail, the driver's and
  scheduler's CPU taken from the same 2 cores), relative to the computing itself;
- where it goes, per worker, summed over the workers (from `SweepReport.timing["task_log"]`):
  head = first submission → the worker's first task starts; gaps = between its tasks (the round
  trip worker → scheduler → worker, deserialisation); tail = its last task ends → the last result
  is received by the driver; in-task = inside a task but outside its points; "between and inside
  tasks" = (gaps + in-task) / compute Σ, the part that grows with the number of tasks, while head
  and tail are paid once per sweep: it is the per-point overhead that the target bounds (≤ 10 %), the
  whole-sweep idle (head and tail included) is printed beside it;
- the ceiling: a plain `multiprocessing` pool running the same tasks (no Dask, no files), and a
  pure-Python loop in 1 vs 2 processes — what the machine offered at that moment.

    python experiments/bench_sweep.py [--repeat 7] [--duration 20] [--out renders/bench_sweep.md]
                                      [--quiet-load 1.0 --max-wait 900]
"""

from __future__ import annotations

import os

os.environ.update({"OMP_NUM_THREADS": "1", "OPENBLAS_NUM_THREADS": "1", "MKL_NUM_THREADS": "1"})

import argparse
import itertools
import multiprocessing as mp
import statistics
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
GRIDS = {32: (4, 8), 200: (10, 20)}


def grid_spec(n: int, duration: float) -> dict:
    nl, nm = GRIDS[n]
    return {"case": "case2", "controller": "pd", "duration": duration,
            "grid": {"L2": [float(v) for v in np.round(np.linspace(0.05, 0.4, nl), 6)],
                     "M2": [float(v) for v in np.round(np.linspace(0.05, 1.2, nm), 6)]}}


def _spin(n: int) -> float:
    t = time.perf_counter()
    x = 0
    for i in range(n):
        x += i * i % 7
    return time.perf_counter() - t


def machine_ratio(pool, n: int = 2_000_000) -> float:
    """Throughput of a pure-Python loop in 2 processes at once / in 1 (2.00 on 2 idle cores)."""
    t = time.perf_counter()
    pool.map(_spin, [n], chunksize=1)
    one = time.perf_counter() - t
    t = time.perf_counter()
    pool.map(_spin, [n, n], chunksize=1)
    return 2 * one / (time.perf_counter() - t)


def pool_sweep(pool, items: list, sizes: list[int]) -> tuple[float, float]:
    """The same tasks on a plain process pool: (wall [s], Σ wall_s of the points [s])."""
    from flexarm_mj.sweep.worker import run_batch
    from flexarm_mj.sweep.tasks import deal

    batches = deal(items, sizes)
    t = time.perf_counter()
    res = list(pool.imap_unordered(run_batch, batches))
    return time.perf_counter() - t, sum(r["compute_s"] for r in res)


def dask_sweep(cluster, spec: dict, out: Path) -> dict:
    """One sweep on ``cluster``: throughput, overhead and where the time went."""
    from flexarm_mj.sweep import read_table, run

    rep = run(spec, out, scheduler=cluster.scheduler_address, progress=False, log=False)
    wall = read_table(out)["wall_s"].astype(float)
    w, T, tm = rep.workers, rep.compute_s, rep.timing
    log = sorted(tm["task_log"], key=lambda r: r["start"])
    t_first = min(r["submitted"] for r in log)
    t_last = max(r["received"] for r in log)
    head = tail = gap = 0.0
    for pid in {r["pid"] for r in log}:
        mine = [r for r in log if r["pid"] == pid]
        head += mine[0]["start"] - t_first
        tail += t_last - mine[-1]["end"]
        gap += sum(b["start"] - a["end"] for a, b in itertools.pairwise(mine))
    in_task = sum(r["end"] - r["start"] - r["compute_s"] for r in log)
    comp = float(wall.sum())
    return {"workers": w, "points": rep.computed, "tasks": rep.tasks, "batch": rep.batch, "compute_s": T,
            "throughput": rep.computed / T, "point_ms": 1e3 * comp / rep.computed,
            "overhead": (w * T - comp) / comp, "per_task": (gap + in_task) / comp, "head": head, "gap": gap, "tail": tail, "in_task": in_task,
            "write_s": tm["write_s"], "writes": tm["writes"], "submit_s": tm["submit_s"],
            "progress_s": tm["progress_s"], "merge_s": tm["merge_s"], "warmup_s": tm["warmup_s"],
            "cpu_driver": tm["driver_cpu_s"], "point_s": rep.point_s, "ok": rep.counts["ok"],
            "table": read_table(out)}


def serial_reference(spec: dict) -> dict:
    """In this process, one thread: the points as `run_point` (the sweep's task body) and the plain
    `simulate` calls, and `cvodes.run_many` (one mapped integrator) on the same points."""
    from flexarm_mj import simulate
    from flexarm_mj.model.cases import get_case
    from flexarm_mj.control import make_controller
    from flexarm_mj.model.dynamics import resolve_model
    from flexarm_mj.engines import cvodes
    from flexarm_mj.sweep import parse_spec
    from flexarm_mj.sweep.worker import run_point

    pts = parse_spec(spec).points()
    case, model = get_case("case2"), resolve_model("corrected")
    params = [case.default_params().replace(**{k: p.inputs[k] for k in ("L2", "M2")}) for p in pts]
    rows = [run_point(p.settings) for p in pts]                        # warm: builds the integrator
    t = time.perf_counter()
    rows = [run_point(p.settings) for p in pts]
    t_point = (time.perf_counter() - t) / len(pts)
    t = time.perf_counter()
    for q in params:
        simulate("case2", "pd", params=q, duration=spec["duration"])
    t_sim = (time.perf_counter() - t) / len(pts)
    laws = [make_controller("pd", q, model, reference=case.reference) for q in params]
    cvodes.run_many(case, laws, params, model, spec["duration"], threads=1)    # builds the map
    t = time.perf_counter()
    laws = [make_controller("pd", q, model, reference=case.reference) for q in params]
    many = cvodes.run_many(case, laws, params, model, spec["duration"], threads=1)
    t_many = (time.perf_counter() - t) / len(pts)
    single = [simulate("case2", "pd", params=q, duration=spec["duration"]) for q in params[:8]]
    same = max(float(np.max(np.abs(a.x - b.x))) for a, b in zip(single, many))
    return {"point": t_point, "simulate": t_sim, "run_many": t_many, "run_many_vs_single": same, "rows": rows}


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--duration", type=float, default=20.0, help="simulated time per point [s] (default 20)")
    ap.add_argument("--repeat", type=int, default=7, help="sweeps per (grid, workers), interleaved (default 7)")
    ap.add_argument("--out", default=str(ROOT / "renders" / "bench_sweep.md"), help="the Markdown table")
    ap.add_argument("--quiet-load", type=float, default=None, help="first wait until the 1-minute load "
                    "average is at most this (the machine is shared)")
    ap.add_argument("--max-wait", type=float, default=900.0, help="give up waiting after this [s] (then run)")
    args = ap.parse_args(argv)
    import logging

    if args.quiet_load is not None:
        t_wait = time.monotonic()
        while os.getloadavg()[0] > args.quiet_load and time.monotonic() - t_wait < args.max_wait:
            time.sleep(5.0)
        print(f"waited {time.monotonic() - t_wait:.0f} s for load <= {args.quiet_load:g} "
              f"(now {os.getloadavg()[0]:.2f})", flush=True)

    import dask
    from distributed import LocalCluster

    from flexarm_mj.model.fileio import write_text
    from flexarm_mj.sweep.runner import WORKER_CONFIG, WORKER_ENV
    from flexarm_mj.sweep.tasks import batch_plan

    logging.getLogger("distributed").setLevel(logging.WARNING)
    loads = [os.getloadavg()]
    t_start = time.perf_counter()
    serial = serial_reference(grid_spec(32, args.duration))
    with dask.config.set(WORKER_CONFIG):
        clusters = {w: LocalCluster(n_workers=w, threads_per_worker=1, processes=True, dashboard_address=":0",
                                    env=WORKER_ENV) for w in (1, 2)}
    res: dict = {(n, w): [] for n in GRIDS for w in (1, 2)}
    pool_res: dict = {(n, w): [] for n in GRIDS for w in (1, 2)}
    ceilings = []
    ctx = mp.get_context("spawn")
    pools = {w: ctx.Pool(w) for w in (1, 2)}
    try:
        from flexarm_mj.sweep import parse_spec
        from flexarm_mj.sweep.worker import warm_up

        for w, pool in pools.items():
            pool.map(warm_up, ["analytic"] * w, chunksize=1)
        with tempfile.TemporaryDirectory() as d:
            k = 0
            for rep in range(args.repeat):
                ceilings.append(machine_ratio(pools[2]))
                for n in GRIDS:
                    spec = grid_spec(n, args.duration)
                    pts = parse_spec(spec).points()
                    items = [(p.key, p.settings) for p in pts]
                    for w in ((1, 2) if rep % 2 == 0 else (2, 1)):
                        k += 1
                        res[(n, w)].append(dask_sweep(clusters[w], spec, Path(d) / f"s{k}"))
                        sizes = batch_plan(n, w, res[(n, w)][-1]["point_s"])
                        pool_sweep(pools[w], items[:w], [1] * w)           # integrator built on each worker
                        pool_res[(n, w)].append(pool_sweep(pools[w], items, sizes))
                loads.append(os.getloadavg())
            ceilings.append(machine_ratio(pools[2]))
    finally:
        for pool in pools.values():
            pool.terminate()
        for c in clusters.values():
            c.close()
    loads.append(os.getloadavg())
    lines = report(args, res, pool_res, serial, ceilings, loads, time.perf_counter() - t_start)
    text = "\n".join(lines) + "\n"
    print(text)
    write_text(args.out, text)
    print(f"written: {args.out}")
    return 0


def _med(rows: list[dict], key: str) -> float:
    return statistics.median(r[key] for r in rows)


def report(args, res, pool_res, serial, ceilings, loads, total_s) -> list[str]:
    from flexarm_mj.sweep.keys import METRICS

    la = [x[0] for x in loads]
    lines = ["# Sweep throughput on Dask (generated by `experiments/bench_sweep.py`)", "",
             f"Case 2, `pd`, {args.duration:g} s per point, analytic engine (default path: CVODES), grids L2 × M2; "
             f"{os.cpu_count()} CPUs shared with other jobs; 1-minute load average {min(la):.1f} … {max(la):.1f} "
             f"during the run ({', '.join(f'{x:.1f}' for x in la)}); {args.repeat} sweeps per row, 1 and 2 "
             f"workers interleaved, medians; the whole benchmark took {total_s:.0f} s. Pure-Python loop in 2 "
             f"processes / 1 (what the machine offered): {', '.join(f'{c:.2f}' for c in ceilings)} × "
             "(2.00 on 2 idle cores).", "",
             "| grid | workers | tasks (largest) | compute [s] | points/s | point [ms] | overhead [%] | "
             "of which between and inside tasks [%] | head / gaps / tail / in-task [ms, Σ over workers] | chunk writes [ms] (files) | driver+scheduler CPU "
             "[% of compute] | plain pool points/s | plain pool point [ms] | plain pool overhead [%] |",
             "|---|---|---|---|---|---|---|---|---|---|---|---|---|---|"]
    for (n, w), rows in res.items():
        prow = pool_res[(n, w)]
        pw = statistics.median(t for t, _ in prow)
        po = statistics.median((w * t - c) / c for t, c in prow)
        pp = statistics.median(c / n for _, c in prow)
        lines.append(
            f"| {n} | {w} | {_med(rows, 'tasks'):.0f} ({_med(rows, 'batch'):.0f}) | {_med(rows, 'compute_s'):.3f} | "
            f"{_med(rows, 'throughput'):.1f} | {_med(rows, 'point_ms'):.1f} | {100 * _med(rows, 'overhead'):.1f} | "
            f"{100 * _med(rows, 'per_task'):.1f} | "
            f"{1e3 * _med(rows, 'head'):.0f} / {1e3 * _med(rows, 'gap'):.0f} / {1e3 * _med(rows, 'tail'):.0f} / "
            f"{1e3 * _med(rows, 'in_task'):.1f} | {1e3 * _med(rows, 'write_s'):.1f} ({_med(rows, 'writes'):.0f}) | "
            f"{100 * _med(rows, 'cpu_driver') / _med(rows, 'compute_s'):.0f} | {n / pw:.1f} | {1e3 * pp:.1f} | {100 * po:.1f} |")
    lines += ["", "| grid | 2 workers / 1 worker, Dask (target ≥ 1.7) | the same, each pair (1 worker then 2, or 2 then 1) | plain pool | worst per-point overhead, Dask "
              "(between and inside tasks; target ≤ 10 %) | worst whole-sweep idle (per-point + the sweep's head and "
              "tail) | runs/s on 2 workers (target ≥ 100) | merge [s] | warm-up [s] |",
              "|---|---|---|---|---|---|---|---|---|"]
    verdict = {}
    for n in GRIDS:
        r1, r2 = res[(n, 1)], res[(n, 2)]
        pairs = sorted(b["throughput"] / a["throughput"] for a, b in zip(r1, r2))
        ratio = statistics.median(pairs)
        pr = statistics.median(a[0] / b[0] for a, b in zip(pool_res[(n, 1)], pool_res[(n, 2)]))
        worst = max(_med(r1, "per_task"), _med(r2, "per_task"))
        idle = max(_med(r1, "overhead"), _med(r2, "overhead"))
        rate = _med(r2, "throughput")
        verdict[n] = (ratio, worst, idle, rate)
        lines.append(f"| {n} | {ratio:.2f} | {', '.join(f'{x:.2f}' for x in pairs)} | {pr:.2f} | {100 * worst:.1f} % | {100 * idle:.1f} % | {rate:.0f} | "
                     f"{_med(r2, 'merge_s'):.2f} | {_med(r2, 'warmup_s'):.2f} |")
    # figures of the sweep = the same points run in this process
    t = res[(32, 2)][0]["table"]
    figs = METRICS[:METRICS.index("wall_s")]       # e1…e8, iae1…iae8, peak_i1, peak_i2 (pd has no drive columns)
    diff = max(abs(float(t[m][i]) - serial["rows"][i][m]) for m in figs for i in range(len(t["key"])))
    lines += ["", f"Per point in this process, one thread (32-point grid): the sweep's task body (`run_point`: run "
              f"+ row) {1e3 * serial['point']:.1f} ms, the plain `simulate` call {1e3 * serial['simulate']:.1f} ms, "
              f"`cvodes.run_many` (one integrator mapped over the 32 parameter sets, laws included) "
              f"{1e3 * serial['run_many']:.1f} ms per run (max |Δx| against single runs "
              f"{serial['run_many_vs_single']:.1e}).",
              f"Figures of the 2-worker sweep against these in-process runs: max |Δ| = {diff:.1e} over e1…e8, "
              "iae1…iae8, peak_i1, peak_i2.", ""]
    for n, (ratio, worst, idle, rate) in verdict.items():
        lines.append(f"- {n} points: 2 workers / 1 = {ratio:.2f} ({'met' if ratio >= 1.7 else 'NOT met'}, "
                     f"target 1.7); per-point overhead ≤ {100 * worst:.1f} % ({'met' if worst <= 0.10 else 'NOT met'}, "
                     f"target 10 %); whole-sweep idle, the sweep's one-time head and tail included, "
                     f"{100 * idle:.1f} % ({'within' if idle <= 0.10 else 'above'} 10 %); {rate:.0f} runs/s "
                     f"({'met' if rate >= 100 else 'NOT met'}, target 100).")
    return lines


if __name__ == "__main__":
    sys.exit(main())
