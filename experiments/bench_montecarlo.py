"""Cost of the lab Monte-Carlo through the sweep command line, in yardsticks.

Runs ``python -m flexarm_mj.sweep`` on ``experiments/specs/lab_montecarlo.toml`` (the lab
controller on case 2, 20 s runs, design on the nominal parameters, plant ks, bs, M2, ka, bv uniform
±20 %, σ = 1 count of noise with a seed per draw), or on ``--spec``, on 2 local workers, as a child
process timed from this one (the whole command: start-up, cluster, warm-up, the runs, the merge, the
report and its figures).

``--n N`` runs the spec once with ``N`` draws (``--n 1000``: the Monte-Carlo itself, measured, not
projected) and prints its wall time in yardsticks and the sweep's yield. The yardstick is also sampled
while the sweep runs (``--every``): on a machine with as many cores as workers those samples share
the cores with the sweep itself and read slow, so the ratio against the mean of before and after is
the figure; the samples show how much the load moved. Without it, the spec's ``n``
is cut to two sizes (``--small``, ``--large``). With wall(n) = fixed + n × per run, two estimates:

- from the workers' clocks, on each sweep: per run = Σ ``wall_s`` / (2 n) (the rows' run times
  shared by the 2 workers), fixed = wall − Σ ``wall_s`` / 2 (every second not spent running a
  point on both workers: start-up, cluster, warm-up, idle tail, merge, report, figures);
- from the two sizes: per run = (wall(n_large) − wall(n_small)) / (n_large − n_small), fixed =
  wall(n_small) − n_small × per run (only meaningful when the machine's load was the same for both);
- the 1000-run projection = fixed + 1000 × per run, against the issue's 3000 yardsticks.

The yardstick is measured in this process before and after (10,000 ``mj_forward`` calls on
``models/flexarm.xml``, best of 3: ``bench_engines.yardstick_s``); every time is printed as a
multiple of the mean of the two, with the 1-minute load average.

    python experiments/bench_montecarlo.py [--small 10] [--large 40] [--out renders/bench_montecarlo.md]
    python experiments/bench_montecarlo.py --n 1000 [--keep sweeps/bench_montecarlo_1000]
"""

from __future__ import annotations

import argparse
import os
import re
import subprocess
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
SPEC = ROOT / "experiments" / "specs" / "lab_montecarlo.toml"
sys.path.insert(0, str(Path(__file__).resolve().parent))


def sweep_wall(n: int, folder: Path, source: Path = SPEC, out: Path | None = None, every: float = 0.0) -> dict:
    """Run the spec ``source`` with ``n`` draws through the command line (into ``out``, default under
    ``folder``); its wall time [s], the table's figures and the robustness report's yield. ``every`` > 0:
    the yardstick is also measured in this process every ``every`` seconds while the sweep runs
    (``samples``: (t, yardstick [s]) pairs; this process is otherwise idle, waiting on the child)."""
    import json

    import numpy as np

    from flexarm_mj.sweep import read_table

    text, k = re.subn(r"(?m)^n = \d+", f"n = {n}", source.read_text())
    if k != 1:
        raise SystemExit(f"{source}: its [random] n line was not found")
    spec = folder / f"{source.stem}_{n}.toml"
    spec.write_text(text)
    out = out if out is not None else folder / f"out_{n}"
    env = dict(os.environ, PYTHONPATH=os.pathsep.join(filter(None, [str(ROOT), os.environ.get("PYTHONPATH")])))
    samples = []
    t = time.perf_counter()
    with tempfile.TemporaryFile("w+") as err:
        proc = subprocess.Popen([sys.executable, "-m", "flexarm_mj.sweep", str(spec), "--workers", "2", "--out",
                                 str(out), "--quiet"], env=env, stdout=subprocess.DEVNULL, stderr=err, text=True)
        while every > 0:
            try:
                proc.wait(timeout=every)
                break
            except subprocess.TimeoutExpired:
                from bench_engines import yardstick_s

                samples.append((time.perf_counter() - t, yardstick_s()))
        rc = proc.wait()
        wall = time.perf_counter() - t
        err.seek(0)
        if rc:
            raise SystemExit(f"the sweep failed ({rc}): {err.read().strip()}")
    tab = read_table(out)
    rob = json.loads((out / "robustness.json").read_text())
    return {"n": n, "wall": wall, "point_s": float(np.mean(tab["wall_s"])), "sum_s": float(np.sum(tab["wall_s"])),
            "ok": int((tab["status"] == "ok").sum()), "files": sorted(p.name for p in out.iterdir()),
            "load": os.getloadavg()[0], "yield": rob.get("inside_both"), "verdict": rob.get("verdict"),
            "samples": samples}


def one_size(args) -> str:
    """``--n``: the spec run once with ``args.n`` draws; its cost in yardsticks measured in this process."""
    from bench_engines import yardstick_s

    source = Path(args.spec)
    if not source.is_file():
        raise SystemExit(f"--spec {source}: no such file")
    keep = Path(args.keep) if args.keep else None
    if keep is not None and keep.exists():
        raise SystemExit(f"--keep {keep}: the folder exists (the sweep refuses to overwrite a sweep)")
    y0, load0 = yardstick_s(), os.getloadavg()
    with tempfile.TemporaryDirectory() as tmp:
        r = sweep_wall(args.n, Path(tmp), source, keep, args.every)
    y1, load1 = yardstick_s(), os.getloadavg()
    y = 0.5 * (y0 + y1)
    per_worker = r["sum_s"] / 2
    yld = "–" if r["yield"] is None else f"{100 * r['yield']:.1f} %"
    # the yardsticks that elapsed during the sweep: ∫ dt / y(t), y piecewise constant between the samples
    ts = [0.0] + [a for a, _ in r["samples"]] + [r["wall"]]
    ys = [y0] + [b for _, b in r["samples"]]
    elapsed = sum((b - a) / yy for a, b, yy in zip(ts[:-1], ts[1:], ys))
    during = ("" if not r["samples"] else
              f" While it ran, measured every {args.every:g} s ({len(r['samples'])} samples): {1e3 * min(ys):.1f} … "
              f"{1e3 * max(ys):.1f} ms, median {1e3 * float(sorted(ys)[len(ys) // 2]):.1f} ms; the yardsticks elapsed "
              f"during the sweep (∫ dt / yardstick(t), each interval at the yardstick measured at its start): "
              f"**{elapsed:.0f}**.")
    return "\n".join([
        f"# `python -m flexarm_mj.sweep {source.name}` with n = {r['n']} on 2 workers "
        f"({time.strftime('%Y-%m-%d %H:%M UTC', time.gmtime())})", "",
        f"Yardstick (10k `mj_forward` on models/flexarm.xml, best of 3, this process): {1e3 * y0:.1f} ms before, "
        f"{1e3 * y1:.1f} ms after, ratios against their mean {1e3 * y:.1f} ms. Load average (1, 5, 15 min): "
        f"{load0[0]:.2f}, {load0[1]:.2f}, {load0[2]:.2f} at the start; {load1[0]:.2f}, {load1[1]:.2f}, {load1[2]:.2f} "
        f"at the end ({os.cpu_count()} CPUs).{during}", "",
        "| draws | wall [s] | wall [yardsticks] | target [yardsticks] | ok runs | a run on its worker (mean `wall_s`) "
        "[yardsticks] | fixed = wall − Σ `wall_s` / 2 [yardsticks] | yield (verdict) |",
        "|---|---|---|---|---|---|---|---|",
        f"| {r['n']} | {r['wall']:.1f} | **{r['wall'] / y:.0f}** | 3000 | {r['ok']} | {r['point_s'] / y:.1f} | "
        f"{(r['wall'] - per_worker) / y:.0f} | {yld} ({r['verdict']}) |", "",
        f"- {r['wall'] / y:.0f} yardsticks: {'within' if r['wall'] / y <= 3000 else 'above'} the 3000 asked for "
        f"1000 runs" + ("" if r["n"] == 1000 else f" (this was {r['n']} runs)"),
        f"- written: {', '.join(r['files'])}" + (f" (kept in {keep})" if keep else ""), ""])


def main(argv=None) -> int:
    from bench_engines import yardstick_s

    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--small", type=int, default=10)
    ap.add_argument("--large", type=int, default=40)
    ap.add_argument("--out", default=str(ROOT / "renders" / "bench_montecarlo.md"))
    ap.add_argument("--n", type=int, default=None, help="run the spec once with N draws (measured, not projected)")
    ap.add_argument("--spec", default=str(SPEC), help="the sweep spec (default experiments/specs/lab_montecarlo.toml)")
    ap.add_argument("--keep", default=None, help="with --n: the sweep's output folder, kept (default a temporary one)")
    ap.add_argument("--every", type=float, default=20.0,
                    help="with --n: measure the yardstick every S seconds while the sweep runs (0: before and after only)")
    args = ap.parse_args(argv)
    if args.n is not None and args.n < 1:
        ap.error("--n: at least 1 draw")
    if args.n is None and (args.keep or args.spec != str(SPEC)):
        ap.error("--keep and --spec apply to --n only")
    if args.every < 0:
        ap.error("--every: seconds ≥ 0")
    if args.n is not None:
        text = one_size(args)
        print(text)
        Path(args.out).parent.mkdir(parents=True, exist_ok=True)
        Path(args.out).write_text(text)
        return 0
    y0 = yardstick_s()
    load0 = os.getloadavg()[0]
    with tempfile.TemporaryDirectory() as tmp:
        small = sweep_wall(args.small, Path(tmp))
        large = sweep_wall(args.large, Path(tmp))
    y1 = yardstick_s()
    y = 0.5 * (y0 + y1)
    per = (large["wall"] - small["wall"]) / (large["n"] - small["n"])
    fixed = small["wall"] - small["n"] * per
    proj = fixed + 1000 * per
    lines = [f"# Lab Monte-Carlo through `python -m flexarm_mj.sweep` on 2 workers ({time.strftime('%Y-%m-%d %H:%M UTC', time.gmtime())})",
             "", f"Yardstick (10k `mj_forward`, best of 3, this process): {1e3 * y0:.1f} ms before, {1e3 * y1:.1f} ms after; "
             f"1-minute load {load0:.2f} at the start, {os.getloadavg()[0]:.2f} at the end.", "",
             "| draws | wall [s] | wall [yardsticks] | ok runs | a run on its worker (mean `wall_s`) [yardsticks] "
             "| per run, 2 workers [yardsticks] | fixed = wall − Σ `wall_s` / 2 [yardsticks] | 1000 runs projected [yardsticks] | load at the end |",
             "|---|---|---|---|---|---|---|---|---|"]
    for r in (small, large):
        f = r["wall"] - r["sum_s"] / 2
        lines.append(f"| {r['n']} | {r['wall']:.1f} | {r['wall'] / y:.0f} | {r['ok']} | {r['point_s'] / y:.1f} | "
                     f"{r['point_s'] / 2 / y:.1f} | {f / y:.0f} | {(f + 500 * r['point_s']) / y:.0f} | {r['load']:.2f} |")
    lines += ["", f"- from the two sizes: per run (2 workers) {per:.2f} s = **{per / y:.1f} yardsticks**; fixed "
              f"{fixed:.1f} s = **{fixed / y:.0f} yardsticks**; 1000 runs projected: {proj:.0f} s = {proj / y:.0f} "
              f"yardsticks ({'within' if proj / y <= 3000 else 'above'} the issue's 3000)",
              f"- written beside the table: {', '.join(large['files'])}", ""]
    text = "\n".join(lines)
    print(text)
    Path(args.out).parent.mkdir(parents=True, exist_ok=True)
    Path(args.out).write_text(text)
    return 0


if __name__ == "__main__":
    sys.exit(main())
