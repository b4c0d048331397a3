"""The first run's cost: a fresh process running the first analytic ``fm.simulate("case1", "pd")``
against the yardstick, a fresh process running ``import numpy, scipy.linalg, casadi``.

Each is a whole ``python -c`` process (interpreter start-up included in both), run in turn
(yardstick, first run, yardstick, ...) ``--runs`` times; the ratio is best against best. The
target is a ratio ≤ 2.

    PYTHONPATH=. python3 experiments/bench_first_run.py            # 3 runs
    PYTHONPATH=. python3 experiments/bench_first_run.py --runs 5
    PYTHONPATH=. python3 experiments/bench_first_run.py --method cvodes   # the same run, an option given
"""

from __future__ import annotations

import argparse
import subprocess
import sys
import time

YARDSTICK = "import numpy, scipy.linalg, casadi"
FIRST_RUN = "import flexarm_mj as fm; fm.simulate('case1', 'pd')"
LIMIT = 2.0


def wall(code: str) -> float:
    """Wall time [s] of ``python -c CODE`` as a whole process (it must succeed)."""
    t0 = time.perf_counter()
    subprocess.run([sys.executable, "-c", code], check=True, stdout=subprocess.DEVNULL)
    return time.perf_counter() - t0


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--runs", type=int, default=3, help="runs of each (default 3; the best counts)")
    ap.add_argument("--method", help="give the run this engine option method= (the default path is cvodes; an "
                    "option given must load nothing more)")
    args = ap.parse_args(argv)
    first_run = FIRST_RUN if args.method is None else FIRST_RUN[:-1] + f", method={args.method!r})"
    wall(YARDSTICK), wall(first_run)             # warm-up: the file cache, .pyc files
    base, first = [], []
    for _ in range(args.runs):
        base.append(wall(YARDSTICK))
        first.append(wall(first_run))
    ratio = min(first) / min(base)
    print(f"yardstick `{YARDSTICK}`: best {min(base):.3f} s of {', '.join(f'{t:.3f}' for t in base)}")
    print(f"first run `{first_run}`: best {min(first):.3f} s of {', '.join(f'{t:.3f}' for t in first)}")
    print(f"ratio {ratio:.2f} ({'within' if ratio <= LIMIT else 'above'} the limit of {LIMIT:g})")
    return 0 if ratio <= LIMIT else 1


if __name__ == "__main__":
    sys.exit(main())
