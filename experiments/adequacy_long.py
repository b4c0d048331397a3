"""The 5 s rows of the adequacy table in ``docs/identification.md`` (~15 minutes on 2 shared cores).

Usage::

  python experiments/adequacy_long.py OUT_DIR

Three truths drawn as in ``tests/test_identify_slow.py`` (seed 2024; ks, bs, ka, bv, M2 ±20 % of
case 2's nominal arm); for each, a 5 s package MuJoCo lab log at σ = 1 and σ = 0 (seed 100 + i).
On the first truth's σ = 1 run, the foreign plant of ``experiments/foreign_logs.py`` with the PI
drive, and with the PI drive + Coulomb friction 0.4 / 0.15 N m + one extra sample of delay. Each
log identified with ks, bs, ka, bv, M2 free from the nominal arm (and the first from Table 1).
Then five truths (the same draws, i = 0…4): the foreign plant with the PI drive (seed 7 + i)
tracking each truth's σ = 1 package run, identified with the lag and with the PI drive model
(the "5 logs × 5 parameters" count).
"""

import sys
from pathlib import Path

import numpy as np

import flexarm_mj as fm

sys.path.insert(0, str(Path(__file__).resolve().parent))
from foreign_logs import foreign_log  # noqa: E402

NOMINAL = fm.variant("L2_0.05_M2_1")
FREE = ("ks", "bs", "ka", "bv", "M2")


def row(name, path, truth, params0, **kw):
    res = fm.identify(path, FREE, params0, **kw)
    a = res.adequacy
    held = sum(res.ci95[k][0] <= getattr(truth, k) <= res.ci95[k][1] for k in FREE)
    err = ", ".join(f"{k} {res.values[k] / getattr(truth, k) - 1:+.1e}" for k in FREE)
    print(f"| {name} | {'yes' if res.adequate else '**no**'}{'' if res.converged else ' (not converged)'} | "
          f"{', '.join(f'{v:.3g}' for v in a.rms)} | {', '.join(f'{v:.3g}' for v in a.lb_median)} | "
          f"{held} of 5{'' if res.adequate else ' (invalid)'} | {err} |", flush=True)
    return held


def main(argv=None):
    import argparse

    ap = argparse.ArgumentParser(description="The 5 s rows of the adequacy table (docs/identification.md).")
    ap.add_argument("out_dir", nargs="?", default="foreign_long", help="folder for the logs")
    out = Path(ap.parse_args(argv).out_dir)
    out.mkdir(parents=True, exist_ok=True)
    rng = np.random.default_rng(2024)
    truths = []
    print("| log (5 s) | explained | RMS [counts] | Ljung–Box median Q | intervals holding | errors |")
    print("|---|---|---|---|---|---|")
    for i in range(3):
        f = rng.uniform(-0.2, 0.2, len(FREE))
        truth = NOMINAL.replace(**{k: getattr(NOMINAL, k) * (1 + x) for k, x in zip(FREE, f)})
        truths.append(truth)
        for noise in (1.0, 0.0):
            r = fm.simulate("case2", "lab", engine="mujoco", params=truth, duration=5.0, noise=noise, seed=100 + i,
                            design_params=NOMINAL)
            path = fm.write_log(r, out / f"lag{i}_n{noise:g}.npz")
            row(f"MuJoCo lab, truth {i}, σ = {noise:g}", path, truth, NOMINAL)
            if i == 0 and noise == 1.0:
                row("the same, no --params, no header parameters (Table 1)", path, truth, fm.ArmParams())
                ref = fm.read_log(path)
                for name, kw in (("PI", dict(drive="pi")), ("PI + friction + delay",
                                                           dict(drive="pi", fc=(0.4, 0.15), delay=1))):
                    p = fm.write_log(foreign_log(ref, truth, source=name, **kw), out / f"foreign5_{name[:2]}.npz")
                    row(f"foreign, {name}", p, truth, NOMINAL)
    for i in range(3, 5):
        f = rng.uniform(-0.2, 0.2, len(FREE))
        truths.append(NOMINAL.replace(**{k: getattr(NOMINAL, k) * (1 + x) for k, x in zip(FREE, f)}))
    held = {"lag": 0, "pi": 0}
    for i, truth in enumerate(truths):
        ref_path = out / f"lag{i}_n1.npz"
        if not ref_path.exists():
            r = fm.simulate("case2", "lab", engine="mujoco", params=truth, duration=5.0, noise=1.0, seed=100 + i,
                            design_params=NOMINAL)
            fm.write_log(r, ref_path)
        p = fm.write_log(foreign_log(fm.read_log(ref_path), truth, drive="pi", seed=7 + i, source=f"pi {i}"),
                         out / f"pi5_{i}.npz")
        for drive in ("lag", "pi"):
            held[drive] += row(f"foreign PI {i}, --drive {drive}", p, truth, NOMINAL, drive=drive)
    print(f"intervals holding over 5 PI logs x 5 parameters: {held}")


if __name__ == "__main__":
    main()
