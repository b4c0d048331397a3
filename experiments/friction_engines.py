"""The link joints' Coulomb friction in both engines: how closely MuJoCo (the smooth torque added by
``mjcb_passive``) agrees with the analytic engine, beside the size of the friction's own effect.

    PYTHONPATH=. python3 experiments/friction_engines.py

Per case and controller, 5 s runs with fc1 = 0.4, fc2 = 0.15 N m: max |Δθ| of the four angles
between the engines (default method of each, CVODES, or the sampled stepper for ``lab``), the same
without friction (the engines' own difference), and max |Δθ| of the link angles that the friction
makes in the analytic run. The table of ``docs/identification.md`` (Coulomb friction) is its output.
"""

import argparse

import numpy as np

import flexarm_mj as fm
from flexarm_mj.model.cases import get_case

FC = {"fc1": 0.4, "fc2": 0.15}
ANGLES = [0, 2, 4, 6]


def main(argv=None):
    argparse.ArgumentParser(description=__doc__.split("\n\n")[0]).parse_args(argv)
    print("| case | controller | method | engines, fc on [rad] | engines, fc = 0 [rad] | friction's effect [rad] |")
    print("|---|---|---|---|---|---|")
    for case in ("case1", "case2"):
        p0 = get_case(case).default_params()
        p = p0.replace(**FC)
        for law in ("pd", "lab"):
            r = {(eng, f): fm.simulate(case, law, engine=eng, params=q, duration=5.0)
                 for eng in ("analytic", "mujoco") for f, q in ((True, p), (False, p0))}
            on = np.max(np.abs(r["analytic", True].x[:, ANGLES] - r["mujoco", True].x[:, ANGLES]))
            off = np.max(np.abs(r["analytic", False].x[:, ANGLES] - r["mujoco", False].x[:, ANGLES]))
            eff = np.max(np.abs(r["analytic", True].x[:, [0, 2]] - r["analytic", False].x[:, [0, 2]]))
            print(f"| {case} | {law} | {r['mujoco', True].info.get('method')} | {on:.2e} | {off:.2e} | {eff:.2e} |",
                  flush=True)


if __name__ == "__main__":
    main()
