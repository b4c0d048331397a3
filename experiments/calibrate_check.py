"""Check ``calibrate`` on a case-2 log of a plant ±20 % off (the calibration rows of ``docs/identification.md``).

Usage::

  python experiments/calibrate_check.py LOG.csv TRUTH.toml CAL_DIR [--check-draws 1000] [--seeds 1,2,3]

``CAL_DIR`` is the output of ``python -m flexarm_mj calibrate LOG.csv ... --out CAL_DIR``. Prints:

1. the design made on the estimates (``CAL_DIR/design.json``) and a design made on the truth, each run
   on the true plant (both engines, σ = 1 count, the seeds): max(|e1|, |e3|) over [15, 20] s, in
   counts, and the ratio;
2. the predicted yield of ``CAL_DIR/report.md`` (``calibration.json``) against a check of
   ``--check-draws`` runs on plants drawn from the same distribution (the fit's covariance, another
   seed), the same requirements.
"""

import argparse
import json
import sys
import time
from pathlib import Path

import numpy as np

import flexarm_mj as fm


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("log")
    ap.add_argument("truth")
    ap.add_argument("cal")
    ap.add_argument("--check-draws", type=int, default=1000)
    ap.add_argument("--seeds", default="1,2,3")
    ap.add_argument("--engines", default="analytic,mujoco")
    args = ap.parse_args(argv)
    from flexarm_mj.cli.flags import load_design_params
    from flexarm_mj.ident import read_log
    from flexarm_mj.studies.calibrate import WINDOW, monte_carlo

    cal = Path(args.cal)
    truth = fm.load_params(args.truth)
    est = load_design_params(cal / "design.json", None)
    info = json.loads((cal / "calibration.json").read_text())
    log = read_log(args.log)
    q = log.quantum
    noise = float(info["noise_counts"])
    print(f"| engine | seed | on the estimates [counts] | on the truth [counts] | ratio |")
    print("|---|---|---|---|---|")
    for engine in args.engines.split(","):
        for seed in map(int, args.seeds.split(",")):
            e = []
            for design in (est, truth):
                r = fm.simulate("case2", "lab", engine, params=truth, design_params=design, noise=1.0, seed=seed,
                                structure=info["structure"])
                m = r.max_error(window=WINDOW)
                e.append(max(abs(m[0]), abs(m[2])) / q)
            print(f"| {engine} | {seed} | {e[0]:.3f} | {e[1]:.3f} | {e[0] / e[1]:.3f} |", flush=True)
    # the predicted yield against a larger check from the same distribution
    # the check draws from the calibration's own fit (its estimates, errors and correlation)
    from types import SimpleNamespace

    d = info["identification"]
    ident = SimpleNamespace(free=tuple(d["free"]), values=d["values"], stderr=d["stderr"],
                            correlation=np.asarray(d["correlation"]), params=est)
    t0 = time.perf_counter()
    rep, table = monte_carlo("case2", ident, noise, info["structure"], args.check_draws, 12345, info["requirements"])
    pred = info["monte_carlo"]["inside_both"]
    per_run = info["monte_carlo"].get("per_run")
    if per_run:     # yields at tighter bounds (the check's own quantiles of max(|e1|, |e3|)), both sets
        worst = (lambda t: np.maximum(np.abs(np.asarray(t["e1"], float)), np.abs(np.asarray(t["e3"], float))))
        a, b = worst(per_run), worst(table)
        for pct in (25, 50, 75, 90):
            bound = float(np.percentile(b, pct))
            print(f"bound {bound / q:.3f} counts (check's p{pct}): predicted {100 * np.mean(a <= bound):.1f} % "
                  f"({a.size} runs), check {100 * np.mean(b <= bound):.1f} % ({b.size} runs)")
    print(f"\npredicted yield {100 * pred:.1f} % ({info['monte_carlo']['runs']} runs); check "
          f"{100 * rep['inside_both']:.1f} % ({rep['runs']} runs, {time.perf_counter() - t0:.0f} s); "
          f"e1 p95 {rep['quantities']['e1']['p95']:.3g} rad, e3 p95 {rep['quantities']['e3']['p95']:.3g} rad")


if __name__ == "__main__":
    sys.exit(main())
