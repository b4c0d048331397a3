"""Cost of one identification of a 20 s case-2 lab log, in yardsticks (10k ``mj_forward``).

Records (once, to ``--log``, default a temporary file) a 20 s case-2 log of the lab controller
designed on the nominal arm, run on MuJoCo with σ = 1 count on a plant with ks ×1.08, bs ×0.88,
ka ×1.15, bv ×1.1, M2 ×0.95; then identifies ks, bs, ka, bv, M2 twice in this process: the first
call includes compiling the replay to C (once per process), the second does not. Target: one
identification ≤ 600 yardsticks. The yardstick is measured before and after in the same process
(:func:`bench_engines.yardstick_s`). Usage: ``python experiments/bench_identify.py [--log FILE.csv]``.
"""

from __future__ import annotations

import argparse
import os
import sys
import tempfile
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))

import flexarm_mj as fm                       # noqa: E402
from bench_engines import yardstick_s         # noqa: E402

NOMINAL = fm.variant("L2_0.05_M2_1")
TRUTH = NOMINAL.replace(ks=NOMINAL.ks * 1.08, bs=NOMINAL.bs * 0.88, ka=NOMINAL.ka * 1.15, bv=NOMINAL.bv * 1.1,
                        M2=NOMINAL.M2 * 0.95)


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--log", help="the log to record (if absent) and identify (.csv or .npz)")
    ap.add_argument("--vm", action="store_true",
                    help="never compile the replay to C: CasADi's virtual machine, as on a machine without a C compiler")
    args = ap.parse_args(argv)
    if args.vm:
        import flexarm_mj.ident.model as model

        model.COMPILE_ABOVE = float("inf")
    path = Path(args.log) if args.log else Path(tempfile.gettempdir()) / "flexarm_bench_identify_case2_20s.npz"
    if not path.exists():
        r = fm.simulate("case2", "lab", engine="mujoco", params=TRUTH, duration=20.0, noise=1.0, seed=3,
                        design_params=NOMINAL)
        fm.write_log(r, path)
    log = fm.read_log(path)
    print(f"load average before: {os.getloadavg()[0]:.2f} on {os.cpu_count()} cores")
    y0 = yardstick_s()
    times = []
    for _ in range(2):
        t0 = time.perf_counter()
        res = fm.identify(log, ("ks", "bs", "ka", "bv", "M2"), NOMINAL)
        times.append(time.perf_counter() - t0)
    y1 = yardstick_s()
    y = min(y0, y1)
    print(f"yardstick (10k mj_forward, best of 3): {y * 1e3:.1f} ms (before {y0 * 1e3:.1f}, after {y1 * 1e3:.1f})")
    print(f"identification of a {log.duration:g} s log, {res.windows} windows, {res.iterations} iterations:")
    how = ("virtual machine", "virtual machine") if args.vm else ("compiles the replay", "compiled")
    print(f"  first ({how[0]}): {times[0]:.2f} s = {times[0] / y:.0f} yardsticks")
    print(f"  second ({how[1]}): {times[1]:.2f} s = {times[1] / y:.0f} yardsticks  (target <= 600)")
    for k in res.free:
        t = getattr(TRUTH, k)
        print(f"  {k}: {res.values[k]:.8g} (truth {t:.8g}, error {(res.values[k] - t) / t:+.2e}, "
              f"σ/value {res.relative_stderr[k]:.2e})")
    print(f"load average after: {os.getloadavg()[0]:.2f}")


if __name__ == "__main__":
    main()
