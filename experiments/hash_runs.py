"""Fingerprint of every run of cases 1-3 x laws x both engines (and the scipy/CVODES methods on
case 1): a SHA-256 over every numeric array of each SimResult, to check that a refactoring leaves
the runs bit-identical.

    PYTHONPATH=. python3 experiments/hash_runs.py > before.txt   # ... change ...
    PYTHONPATH=. python3 experiments/hash_runs.py > after.txt && diff before.txt after.txt
"""

import argparse
import dataclasses
import hashlib

import numpy as np

import flexarm_mj as fm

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
    argparse.ArgumentParser(description=__doc__.split("\n\n")[0]).parse_args(argv)
    for case, law, engine, method in RUNS:
        kw = {} if method is None else {"method": method}
        try:
            out = fingerprint(fm.simulate(case, law, engine=engine, duration=5.0, **kw))
        except Exception as exc:            # a failure is a fingerprint too
            out = f"ERR {type(exc).__name__}: {exc}"
        print(case, law, engine, method or "-", out, flush=True)


if __name__ == "__main__":
    main()
