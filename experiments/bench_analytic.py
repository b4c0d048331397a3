"""Wall time of the paper's 18 runs (3 controllers × (case 1 + 5 variants)) on the analytic engine."""

from __future__ import annotations

import argparse
import sys
import time

import flexarm_mj as fm


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--model", default="corrected", choices=["corrected", "printed"])
    args = ap.parse_args(argv)
    groups = [("case1", None)] + [("case2", v) for v in fm.VARIANTS]
    fm.make_controller("pd")  # warm-up: imports python-control once (≈2 s), not counted per run
    print(f"model = {args.model}; scipy Radau, analytic Jacobian, rtol = atol = 1e-6, 20 s each\n")
    print(f"{'case':6} {'variant':16} {'controller':10} {'wall [s]':>9} {'solver [s]':>10} {'nfev':>7} {'nlu':>5}")
    total = 0.0
    for case, var in groups:
        params = fm.variant(var) if var else fm.ArmParams()
        for ctrl in fm.CONTROLLERS:
            t0 = time.perf_counter()
            r = fm.simulate(case, ctrl, params=params, model=args.model)
            dt = time.perf_counter() - t0
            total += dt
            print(f"{case:6} {var or '-':16} {ctrl:10} {dt:9.3f} {r.info['wall_s']:10.3f} {r.info['nfev']:7d} "
                  f"{r.info['nlu']:5d}", flush=True)
    print(f"\ntotal {total:.2f} s for {len(groups) * len(fm.CONTROLLERS)} runs (target < 10 s on 2 cores)")
    return 0


if __name__ == "__main__":
    sys.exit(main())
