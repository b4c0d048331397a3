"""Fingerprint of every run of cases 1-3 x laws x both engines (and the scipy/CVODES methods on
case 1): a SHA-256 over every numeric array of each SimResult, to check that a refactoring leaves
the runs bit-identical.

    PYTHONPATH=. python3 experiments/hash_runs.py > before.txt   # ... change ...
    PYTHONPATH=. python3 experiments/hash_runs.py > after.txt && diff before.txt after.txt

``--figures F.json`` also writes every run's figures (max error in the metric window and IAE of
the 8 states); ``--against F.json`` prints, per run, the largest difference of its figures from
those of F.json [rad, rad s] (to name the size of a difference that is not bit-identical).
"""

import argparse
import dataclasses
import hashlib
import json

import numpy as np

import flexarm_mj as fm
from flexarm_mj.model.metrics import metric_window

RUNS = [(case, law, engine, None)
        for case, laws in (("case1", ("pd", "pd_ff", "pid_ff", "gc", "flat", "lab")),
                           ("case2", ("pd", "pd_ff", "pid_ff", "gc", "flat", "lab")),
                           ("case3", ("voltage", "lab")))
        for law in laws for engine in ("analytic", "mujoco")]
RUNS += [("case1", "pd", engine, method) for engine in ("analytic", "mujoco") for method in ("radau", "cvodes")]
RUNS += [("case1", "pd", "mujoco", "mj_step")]


def fingerprint(result) -> str:
    h = hashlib.sha256()
    for f in dataclasses.fields(result):
        v = getattr(result, f.name)
        if isinstance(v, np.ndarray) and v.dtype != object:
            h.update(f.name.encode())
            h.update(np.ascontiguousarray(v).tobytes())
    return h.hexdigest()[:16]


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--figures", help="write every run's figures to this JSON file")
    ap.add_argument("--against", help="print the largest difference of each run's figures from this JSON file")
    args = ap.parse_args(argv)
    before = json.load(open(args.against)) if args.against else {}
    figures = {}
    for case, law, engine, method in RUNS:
        kw = {} if method is None else {"method": method}
        key = f"{case} {law} {engine} {method or '-'}"
        try:
            r = fm.simulate(case, law, engine=engine, duration=5.0, **kw)
            out = fingerprint(r)
            figures[key] = [*r.max_error(metric_window(5.0)).tolist(), *r.iae().tolist()]
        except Exception as exc:            # a failure is a fingerprint too
            out = f"ERR {type(exc).__name__}: {exc}"
        diff = ""
        if key in before and key in figures:
            diff = f" max|d figure| {max(abs(a - b) for a, b in zip(figures[key], before[key])):.3g}"
        print(key, out + diff, flush=True)
    if args.figures:
        with open(args.figures, "w") as fh:
            json.dump(figures, fh)


if __name__ == "__main__":
    main()
