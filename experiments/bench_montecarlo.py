"""Cost of the lab Monte-Carlo through the sweep command line, in yardsticks.

Runs ``python -m flexarm_mj.sweep`` on ``experiments/specs/lab_montecarlo.toml`` (the lab
controller on case 2, 20 s runs, design on the nominal parameters, plant ks, bs, M2 uniform ±10 %,
σ = 1 count of noise with a seed per draw) with its ``n`` cut to two sizes, on 2 local workers, as
a child process timed from this one (the whole command: start-up, cluster, warm-up, the runs, the
merge, the report and its figures). With wall(n) = fixed + n × per run, two estimates:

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


def sweep_wall(n: int, folder: Path) -> dict:
    """Run the spec with ``n`` draws through the command line; its wall time [s] and the table's figures."""
    import numpy as np

    from flexarm_mj.sweep import read_table

    text, k = re.subn(r"(?m)^n = \d+", f"n = {n}", SPEC.read_text())
    assert k == 1, "the spec's [random] n line was not found"
    spec = folder / f"lab_montecarlo_{n}.toml"
    spec.write_text(text)
    out = folder / f"out_{n}"
    env = dict(os.environ, PYTHONPATH=os.pathsep.join(filter(None, [str(ROOT), os.environ.get("PYTHONPATH")])))
    t = time.perf_counter()
    proc = subprocess.run([sys.executable, "-m", "flexarm_mj.sweep", str(spec), "--workers", "2", "--out", str(out),
                           "--quiet"], env=env, capture_output=True, text=True)
    wall = time.perf_counter() - t
    if proc.returncode:
        raise SystemExit(f"the sweep failed ({proc.returncode}): {proc.stderr.strip()}")
    tab = read_table(out)
    return {"n": n, "wall": wall, "point_s": float(np.mean(tab["wall_s"])), "sum_s": float(np.sum(tab["wall_s"])),
            "ok": int((tab["status"] == "ok").sum()), "files": sorted(p.name for p in out.iterdir()),
            "load": os.getloadavg()[0]}


def main(argv=None) -> int:
    from bench_engines import yardstick_s

    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--small", type=int, default=10)
    ap.add_argument("--large", type=int, default=40)
    ap.add_argument("--out", default=str(ROOT / "renders" / "bench_montecarlo.md"))
    args = ap.parse_args(argv)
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
