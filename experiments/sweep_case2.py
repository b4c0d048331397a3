"""Case 2 over the (L2, M2) plane: the map of max |e3| (θ2 error, t ∈ [15, 20] s) per controller.

Runs one sweep per controller (pd, gc, flat, and lab once it is registered) on a Dask LocalCluster,
resumable (a rerun reuses the stored points), then writes into ``--out`` (default ``renders/``):
``sweep_case2_e3.png`` (the maps side by side, one colour scale), ``sweep_case2.md`` (numbers and
verdicts computed from the tables) and the tables under ``sweeps/case2_<controller>/``.

    python experiments/sweep_case2.py [--n 20] [--workers 2] [--out renders]
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

import numpy as np

import flexarm_mj as fm
from flexarm_mj.model.fileio import write_text
from flexarm_mj.sweep import read_table, run
from flexarm_mj.sweep.figures import cell_values, compare_heatmaps
from flexarm_mj.sweep.runner import connect

L2_RANGE = (0.05, 0.8)   # [m]: the paper's variants (0.05, 0.10) up to Table 1's 0.8
M2_RANGE = (0.05, 1.2)   # [kg]: the paper's variants (0.05 … 1) and a little beyond


def solver_atol(controller: str) -> float | None:
    """The absolute tolerance [rad] the analytic engine's default path uses for ``controller`` on case 2.

    Read off a short run (``SimResult.info``): CVODES at its default for the laws with a symbolic
    form, scipy Radau's default for the others; None for a path without one (the sampled `lab`).
    """
    return fm.simulate("case2", controller, duration=0.01).info.get("atol")


def controllers() -> list[str]:
    return [c for c in ("pd", "gc", "flat", "lab") if c in fm.REGISTRY]


def spec(controller: str, n: int) -> dict:
    return {"case": "case2", "controller": controller, "duration": 20.0, "window": [15.0, 20.0],
            "grid": {"L2": [float(v) for v in np.round(np.linspace(*L2_RANGE, n), 6)],
                     "M2": [float(v) for v in np.round(np.geomspace(*M2_RANGE, n), 6)]}}


def summary(tables: dict) -> dict:
    """Per controller: worst and median max |e3| [rad], where the worst is, failed cells; pairwise wins."""
    out = {}
    for name, t in tables.items():
        xs, ys, vals, failed = cell_values(t, "e3", "L2", "M2")
        j, i = np.unravel_index(np.nanargmax(vals), vals.shape)
        failures = [str(m) for m, st in zip(t["message"], t["status"]) if st != "ok"]
        out[name] = {"atol": solver_atol(name), "failure": failures[0] if failures else "", "worst": float(vals[j, i]), "worst_at": (float(xs[i]), float(ys[j])),
                     "median": float(np.nanmedian(vals)), "best": float(np.nanmin(vals)),
                     "failed_cells": int((failed > 0).sum()), "cells": int(vals.size), "vals": vals}
    return out


def report(s: dict, n: int, wall: float, computed: int, run_s: float, files: list[str]) -> str:
    names = list(s)
    lines = ["# Case 2 over (L2, M2): max |e3| in t ∈ [15, 20] s\n",
             f"{n} × {n} grid, L2 ∈ [{L2_RANGE[0]:g}, {L2_RANGE[1]:g}] m (linear), M2 ∈ [{M2_RANGE[0]:g}, "
             f"{M2_RANGE[1]:g}] kg (geometric); corrected model, analytic engine, 20 s runs; "
             f"{len(names) * n * n} runs taking {run_s:.0f} s in total on their workers (Σ wall_s); the "
             f"invocation that wrote this file computed {computed} of them in {wall:.0f} s wall and reused "
             f"the others from the stored tables.\n",
             "| controller | worst max \\|e3\\| [rad] | at (L2 [m], M2 [kg]) | median [rad] | best [rad] | "
             "cells with a failed run |", "|---|---|---|---|---|---|"]
    for c in names:
        r = s[c]
        lines.append(f"| {c} | {r['worst']:.3g} | ({r['worst_at'][0]:.3g}, {r['worst_at'][1]:.3g}) | "
                     f"{r['median']:.3g} | {r['best']:.3g} | {r['failed_cells']} of {r['cells']} |")
    lines.append("")
    if "pd" in s:
        for c in names:
            if c == "pd":
                continue
            a, b = s[c]["vals"], s["pd"]["vals"]
            both = np.isfinite(a) & np.isfinite(b)
            wins = int((a[both] < b[both]).sum())
            ratio = float(np.median(a[both] / b[both])) if both.any() else float("nan")
            verdict = ("everywhere on the map" if wins == both.sum() else
                       "nowhere on the map" if wins == 0 else f"at {wins} of {int(both.sum())} cells")
            lines.append(f"- {c} holds θ2 closer than pd {verdict}; median ratio |e3|({c}) / |e3|(pd) = "
                         f"{ratio:.3g}.")
    for c in names:
        r = s[c]
        spread = r["worst"] / r["best"] if r["best"] > 0 else float("inf")
        atol = r["atol"]
        lines.append(f"- {c}: the worst cell is {spread:.3g} × the best one"
                     + (f"; {r['failed_cells']} cell(s) hold a failed run (the first: “{r['failure']}”)"
                        if r["failed_cells"] else "")
                     + (f"; every cell is below the solver's absolute tolerance atol = {atol:g} rad, so its "
                        "pattern over the map is integration noise, not physics" if atol and r["worst"] < atol else "")
                     + ".")
    lines += ["", "Files: " + ", ".join(f"`{f}`" for f in files), ""]
    return "\n".join(lines)


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--n", type=int, default=20, help="grid points per axis (default 20)")
    ap.add_argument("--workers", type=int, default=None, help="local Dask workers (default: CPUs)")
    ap.add_argument("--scheduler", default=None, help="an existing Dask scheduler instead")
    ap.add_argument("--out", default="renders")
    args = ap.parse_args(argv)
    out = Path(args.out)
    t0 = time.perf_counter()
    tables = {}
    computed = 0
    client = cluster = None
    if args.scheduler is None:  # one local cluster for all the controllers (the sweep's own worker settings)
        client, cluster = connect(args.workers)
    try:
        for c in controllers():
            d = out / "sweeps" / f"case2_{c}_{args.n}x{args.n}"
            print(f"--- {c} → {d}", flush=True)
            computed += run(spec(c, args.n), d, scheduler=args.scheduler or cluster.scheduler_address,
                            resume=True).computed
            tables[c] = read_table(d)
    finally:
        if cluster is not None:
            client.close()
            cluster.close()
    wall = time.perf_counter() - t0
    fig = compare_heatmaps(tables, "e3", "L2", "M2", out / "sweep_case2_e3.png", shared=False,
                           title=f"case 2, corrected model, t ∈ [15, 20] s, {args.n} × {args.n} (L2, M2) grid "
                                 "(one colour scale per controller)")
    s = summary(tables)
    run_s = float(sum(np.nansum(t["wall_s"]) for t in tables.values()))
    md = write_text(out / "sweep_case2.md", report(s, args.n, wall, computed, run_s, [fig.name] + [
        f"sweeps/case2_{c}_{args.n}x{args.n}/results.parquet" for c in tables]))
    print(f"wrote {fig} and {md}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
