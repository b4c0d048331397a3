"""Close the loop: identify a perturbed arm from a lab log, re-design the lab controller on it,
and compare it on that arm with the design on the nominal arm and on the perfectly known arm.

The plant is drawn with ``--seed``: ks, bs, ka, bv, M2 each off by a uniform factor in ±20 % of
case 2's default arm (L2 = 0.05 m). A 20 s log of the lab controller designed on the nominal arm,
run on MuJoCo with σ = 1 count, is identified (ks, bs, ka, bv, M2 free); then three 20 s runs on
the plant: designed on the nominal, on the identified, on the true parameters. Prints (and with
``--out`` writes) a markdown table of max |e1|, |e3| over [15, 20] s and the ratios to the
perfectly known design; the verdict line is computed from those ratios (target ≤ 2).
All the work is :func:`flexarm_mj.ident.closed_loop.compare_designs`.
Usage: ``python experiments/identify_lab.py [--seed 0] [--out renders/identify_lab.md]``.
"""

from __future__ import annotations

import argparse

import numpy as np

import flexarm_mj as fm
from flexarm_mj.model.fileio import write_text
from flexarm_mj.ident.closed_loop import compare_designs

FREE = ("ks", "bs", "ka", "bv", "M2")
#: The largest relative error of the re-designed controller against the perfectly known plant's.
TARGET_RATIO = 2.0


def draw_plant(seed: int, base=None, spread: float = 0.2):
    """ks, bs, ka, bv, M2 of ``base`` (case 2's default) each × (1 + U(−spread, spread))."""
    base = fm.variant("L2_0.05_M2_1") if base is None else base
    f = np.random.default_rng(seed).uniform(-spread, spread, len(FREE))
    return base.replace(**{k: getattr(base, k) * (1 + x) for k, x in zip(FREE, f)})


def table(cmp) -> list[str]:
    lines = ["| designed on | max abs e1 [rad] | max abs e3 [rad] | e1 / known | e3 / known |", "|---|---|---|---|---|"]
    for name in ("nominal", "identified", "truth"):
        e, r = cmp.errors[name], cmp.ratio(name)
        lines.append(f"| {name} | {e['e1']:.3e} | {e['e3']:.3e} | {r['e1']:.2f} | {r['e3']:.2f} |")
    worst = max(cmp.ratio("identified").values())
    lines += ["", f"Re-designed on the identified arm: {worst:.2f}× the perfectly known plant's errors "
              f"({'within' if worst <= TARGET_RATIO else 'NOT within'} {TARGET_RATIO:g}×); the nominal design: "
              f"{max(cmp.ratio('nominal').values()):.1f}×."]
    return lines


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--seed", type=int, default=0, help="seed of the drawn plant (and of the log's noise)")
    ap.add_argument("--out", help="write the markdown report here")
    args = ap.parse_args(argv)
    truth = draw_plant(args.seed)
    cmp = compare_designs(truth, "case2", "mujoco", FREE, seed=args.seed)
    res = cmp.identification
    lines = ["# The lab controller re-designed on identified parameters", "",
             f"Plant (seed {args.seed}): " + ", ".join(f"{k} = {getattr(truth, k):.6g}" for k in FREE), "",
             "| parameter | truth | identified | error | σ / value |", "|---|---|---|---|---|"]
    for k in FREE:
        t = getattr(truth, k)
        lines.append(f"| {k} | {t:.6g} | {res.values[k]:.8g} | {(res.values[k] - t) / t:+.2e} | "
                     f"{res.relative_stderr[k]:.1e} |")
    lines += ["", *table(cmp), ""]
    text = "\n".join(lines)
    print(text)
    if args.out:
        write_text(args.out, text)


if __name__ == "__main__":
    main()
