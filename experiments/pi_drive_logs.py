"""Identification of lab logs recorded with the simulated PI drive (``DriveParams(current_loop="pi")``).

Usage::

  python experiments/pi_drive_logs.py OUT_DIR [N_LOGS [FIRST]]

Truths drawn as in ``experiments/adequacy_long.py`` (seed 2024; ks, bs, ka, bv, M2 ±20 % of case 2's
nominal arm); for each, a 5 s MuJoCo lab log (Python loop, σ = 1, seed 100 + i) with the PI current
loop, identified with ks, bs, ka, bv, M2 free from the nominal arm, with the drive the log's header
declares (``pi``) and with ``--drive lag``. Prints a row per (log, drive) and the intervals holding.
"""

import argparse
from pathlib import Path

import numpy as np

import flexarm_mj as fm
from flexarm_mj.hardware.drive import DriveParams

NOMINAL = fm.variant("L2_0.05_M2_1")
FREE = ("ks", "bs", "ka", "bv", "M2")


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("out", nargs="?", default="pi_drive_logs", help="folder for the logs (default pi_drive_logs)")
    ap.add_argument("n_logs", nargs="?", type=int, default=5, help="number of logs (default 5)")
    ap.add_argument("first", nargs="?", type=int, default=0,
                    help="identify the logs FIRST … N_LOGS − 1 only (the same draws; default 0)")
    a = ap.parse_args(argv)
    out, n, first = Path(a.out), a.n_logs, a.first
    out.mkdir(parents=True, exist_ok=True)
    rng = np.random.default_rng(2024)
    held = {"pi": 0, "lag": 0}
    print("| log (5 s) | drive | explained | intervals holding | errors |")
    print("|---|---|---|---|---|")
    for i in range(n):
        f = rng.uniform(-0.2, 0.2, len(FREE))
        truth = NOMINAL.replace(**{k: getattr(NOMINAL, k) * (1 + x) for k, x in zip(FREE, f)})
        if i < first:
            continue
        r = fm.simulate("case2", "lab", engine="mujoco", params=truth, duration=5.0, noise=1.0, seed=100 + i,
                        design_params=NOMINAL, drive=DriveParams(current_loop="pi"), loop="python")
        path = fm.write_log(r, out / f"pidrive{i}.npz")
        for drive in ("pi", "lag"):
            res = fm.identify(path, FREE, NOMINAL, **({} if drive == "pi" else {"drive": "lag"}))
            h = sum(res.ci95[k][0] <= getattr(truth, k) <= res.ci95[k][1] for k in FREE)
            held[drive] += h
            err = ", ".join(f"{k} {res.values[k] / getattr(truth, k) - 1:+.1e}" for k in FREE)
            print(f"| PI drive, truth {i} | {drive} | {'yes' if res.adequate else '**no**'} | {h} of 5 | {err} |",
                  flush=True)
    print(f"intervals holding over {n - first} PI-drive logs x 5 parameters: {held}")


if __name__ == "__main__":
    main()
