"""The integral design's grid on one case: per (w, ρ), the drive budget, the worst margins at the
nominal model with the box's 32 corners and, apart, at the other check poses, and the predicted
chatter: what binds the search (docs/lab_integral.md, "Case 1's chatter").

    python experiments/lab_pose_scan.py [--case case1] [--noise 0] [--w-max 10]
"""

from __future__ import annotations

import argparse

import numpy as np

from flexarm_mj.control import lab_observer as lo
from flexarm_mj.control import make_controller
from flexarm_mj.control.lab import CHECK_POSES, Q0, _budget
from flexarm_mj.model.cases import get_case
from flexarm_mj.names import POS


def _fmt(d):
    if not d.get("stable"):
        return "unstable"
    return (f"PM {d['phase_deg']:5.1f} GM {d['gain_db']:5.2f} DM {d['delay_samples']:5.2f} Ms {d['ms']:4.2f} "
            f"a {d['alpha']:5.3f}")


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--case", default="case1")
    ap.add_argument("--noise", type=float, default=0.0)
    ap.add_argument("--w-max", type=float, default=10.0)
    args = ap.parse_args(argv)
    c = get_case(args.case)
    p = c.default_params()
    law = make_controller("lab", p, reference=c.reference, structure="static")     # the plan, drive, sensors
    sensors = law.sensors.replace(noise=args.noise)
    h, drive = law.period, law.drive
    budget = _budget(law.plan, drive, h, 0.1, 20.0)
    harm = lo.harmonics_of(law.plan.reference)
    q = sensors.quantum
    meas_var = q * q * (1.0 / 12.0 + sensors.noise ** 2)
    eps = sensors.error_bound(h)[list(POS)]
    A, B, C = lo.design_model(p, h, drive, True)
    box = [(A, B, C)] + [lo.design_model(pp, h, drive, True) for pp in lo.corners(p)]
    poses = [lo.design_model(p, h, drive, True, ps) for ps in CHECK_POSES[:-1]]
    cap_i, cap_v = budget.caps
    print(f"caps {cap_i:.2f} A, {cap_v:.2f} V; poses {CHECK_POSES[:-1]}")
    for w in sorted((x for x in lo.W_GRID if x <= args.w_max * 1.0001), reverse=True):
        K = lo._lqr_gain(A, B, Q0, w, h, harm)
        for rho in sorted(lo.RHO_GRID, reverse=True):
            ctl = lo._assemble(A, B, C, K, lo._kalman(A, B, C, rho, meas_var), h, harm)
            fb, st = lo.noise_bounds(A, B, C, ctl, eps)
            i_b, v_b = budget.bounds(fb, st if budget.step_volts else None)
            nb = lo._worst_of([lo.fast_margins(*M, ctl, h) for M in box])
            ms = [lo.fast_margins(*M, ctl, h) for M in poses]
            pm = [min(m["motor1"]["phase_deg"], m["motor2"]["phase_deg"]) if m.get("stable") else float("nan")
                  for m in ms]
            chat = budget.step_volts * lo.chatter_rms(A, B, C, ctl, meas_var)
            fits = "fits" if np.all(i_b <= cap_i) and np.all(v_b <= cap_v) else "over"
            print(f"w {w:8.3g} rho {rho:8.3g} | i {i_b.max():5.2f} V {v_b.max():5.1f} {fits} | nominal + corners "
                  f"{_fmt(nb)} | poses {_fmt(lo._worst_of(ms))}, PM per pose {np.round(pm, 1).tolist()} | "
                  f"chatter {chat[0]:5.2f} {chat[1]:5.2f} V", flush=True)


if __name__ == "__main__":
    main()
