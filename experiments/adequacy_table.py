"""The adequacy test on the foreign logs of ``tests/data`` (the table of ``docs/identification.md``).

Usage::

  python experiments/adequacy_table.py

Each log is identified with the lag model from case 2's nominal arm (ks, bs, ka free, 0.2 s
windows; ``fc1``, ``fc2`` too with 0.1 s windows on the friction row that frees them); the truth is
the quick test's plant (``tests/test_identify.py``) and the friction of ``experiments/foreign_logs.py``.
"""

import sys
from pathlib import Path

import numpy as np

import flexarm_mj as fm

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT / "tests"))
from test_identify import NOMINAL, QUICK_TRUTH  # noqa: E402

TRUTH = {**QUICK_TRUTH.as_dict(), "fc1": 0.4, "fc2": 0.15}
ROWS = (("lag", ("ks", "bs", "ka"), {}), ("pi", ("ks", "bs", "ka"), {}), ("friction", ("ks", "bs", "ka"), {}),
        ("friction", ("ks", "bs", "ka", "fc1", "fc2"), {"window": 0.1, "coulomb": (0.2, 0.2)}),
        ("delay", ("ks", "bs", "ka"), {}), ("delay", ("ks", "bs", "ka"), {"delay": 1}),
        ("pi200", ("ks", "bs", "ka"), {}), ("pi200", ("ks", "bs", "ka"), {"drive": "pi"}))


def main(argv=None):
    import argparse

    argparse.ArgumentParser(description="The adequacy test on the foreign logs of tests/data (a markdown table).") \
        .parse_args(argv)
    print("| log | free | options | adequate | RMS / √(1/12+σ²) | Ljung–Box median Q | intervals holding | errors |")
    print("|---|---|---|---|---|---|---|---|")
    for kind, free, kw in ROWS:
        opts = {"window": 0.2, **kw}
        res = fm.identify(ROOT / "tests" / "data" / f"foreign_{kind}.csv", free, NOMINAL, **opts)
        a = res.adequacy
        held = sum(res.ci95[k][0] <= TRUTH[k] <= res.ci95[k][1] for k in free)
        err = ", ".join(f"{k} {res.values[k] / TRUTH[k] - 1:+.1e}" for k in free)
        print(f"| foreign_{kind}.csv | {', '.join(free)} | {kw or ''} | {'yes' if res.adequate else '**no**'} | "
              f"{', '.join(f'{v:.3g}' for v in a.ratio)} | {', '.join(f'{v:.3g}' for v in a.lb_median)} | "
              f"{held} of {len(free)}{'' if res.adequate else ' (invalid)'} | {err} |", flush=True)


if __name__ == "__main__":
    main()
