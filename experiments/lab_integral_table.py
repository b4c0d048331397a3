"""The default lab law (structure "integral", one sample of delay) against the loop targets: the table of
docs/lab_integral.md.

Measures, each with the package's own tools:

- margins per motor (``fm.analyze``) on cases 1 and 2, nominal, for the default and for
  ``structure="static"``; the worst over the 8 corners of ±20 % on ks, bs, M2 with the design on
  the nominal parameters (``fm.analyze(case, "lab", params=P, design_params=D)``);
- nonlinear checks (the Python loop, 20 s): 2 extra samples of delay on both commands, and 0.5× /
  2× on each motor's command in turn: bounded, and the [15, 20] errors in counts;
- nominal accuracy in counts ([15, 20] and the whole run) on both engines (compiled loops), and the
  chatter: RMS of the sample-to-sample step of V1 over [15, 20].

    python experiments/lab_integral_table.py [--out docs/lab_integral.md]
"""

from __future__ import annotations

import argparse
import math
from dataclasses import dataclass, replace

import numpy as np

import flexarm_mj as fm
from flexarm_mj.control import make_controller
from flexarm_mj.control.lab import LabLaw
from flexarm_mj.control.lab_observer import corners
from flexarm_mj.control.targets import LAB_TARGETS
from flexarm_mj.model.cases import get_case

Q = 2.0 * math.pi / 2 ** 18


@dataclass
class Perturbed(LabLaw):
    """The lab law with ``extra`` samples of delay on its commands and a gain per motor on them."""

    extra: int = 0
    gain: tuple = (1.0, 1.0)

    def command(self, k, t, xhat, run):
        i = LabLaw.command(self, k, t, xhat, run) * np.asarray(self.gain)
        fifo = getattr(run, "fifo", None)
        if fifo is None:
            fifo = run.fifo = [i.copy()] * self.extra
        if not self.extra:
            return i
        fifo.append(i)
        return fifo.pop(0)


def _errors(r):
    e = np.abs(r.x[:, [0, 2]] - r.x_ref[:, [0, 2]])
    m = r.t >= 15.0
    return e[m].max(axis=0) / Q, e.max(axis=0) / Q


def _margin_row(a):
    h = a.period
    out = []
    for k in ("motor1", "motor2"):
        m = a.margins[k]
        out.append((m["phase_deg"], min(-m["gain_db"][0], m["gain_db"][1]), m["delay_s"] / h, m["delay_s"] * 1e3,
                    a.sensitivity_peak[k]))
    return out, a.margins["disk"]["alpha"]


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--out", default=None)
    args = ap.parse_args(argv)
    lines = ["| case | structure | plant | motor | PM [deg] | GM [dB] | DM [samples] | DM [ms] | Ms | disk α |",
             "|---|---|---|---|---|---|---|---|---|---|"]
    for case in ("case1", "case2"):
        D = get_case(case).default_params()
        for structure in ("integral", "static"):
            rows, alpha = _margin_row(fm.analyze(case, "lab", structure=structure))
            for i, (pm, gm, ds, dms, ms) in enumerate(rows):
                lines.append(f"| {case} | {structure} | nominal | {i + 1} | {pm:.1f} | {gm:.1f} | {ds:.2f} | {dms:.2f} | "
                             f"{ms:.2f} | {alpha:.3f} |")
        worst = None
        for P in corners(D, ("ks", "bs", "M2")):
            rows, alpha = _margin_row(fm.analyze(case, "lab", params=P, design_params=D))
            w = [min(r[j] for r in rows) for j in range(4)] + [max(r[4] for r in rows), alpha]
            worst = w if worst is None else [min(a, b) for a, b in zip(worst[:4], w[:4])] + \
                [max(worst[4], w[4]), min(worst[5], w[5])]
        pm, gm, ds, dms, ms, alpha = worst
        lines.append(f"| {case} | integral | worst of 8 corners ±20 % ks, bs, M2 | both | {pm:.1f} | {gm:.1f} | {ds:.2f} | "
                     f"{dms:.2f} | {ms:.2f} | {alpha:.3f} |")
    t = LAB_TARGETS
    lines.append(f"| targets | | | | ≥ {t.phase_margin_deg:g} | ≥ {t.gain_margin_db:g} | ≥ {t.delay_margin_samples:g} | "
                 f"| ≤ {t.ms_max:g} | ≥ {t.disk_alpha:g} |")
    lines += ["", "| case | engine | [15, 20] max \\|e1\\|, \\|e3\\| [counts] | whole run [counts] | RMS ΔV1 [15, 20] [V] | "
              "max \\|i\\| [A] | max \\|V\\| [V] |", "|---|---|---|---|---|---|---|"]
    for case in ("case1", "case2"):
        for engine in ("analytic", "mujoco"):
            r = fm.simulate(case, "lab", engine=engine)
            late, whole = _errors(r)
            m = r.t >= 15.0
            dv = np.diff(r.voltage[m, 0])
            lines.append(f"| {case} | {engine} | {late[0]:.2f}, {late[1]:.2f} | {whole[0]:.2f}, {whole[1]:.2f} | "
                         f"{math.sqrt(np.mean(dv ** 2)):.3f} | {np.abs(r.current).max():.1f} | {np.abs(r.voltage).max():.1f} |")
    lines += ["", "| case | perturbation (Python loop, 20 s) | bounded | [15, 20] max \\|e1\\|, \\|e3\\| [counts] | max \\|i\\| [A] |",
              "|---|---|---|---|---|"]
    for case in ("case1", "case2"):
        c = get_case(case)
        law = make_controller("lab", c.default_params(), reference=c.reference,
                              start_pose=tuple(float(a) for a in c.x0[0::2]))
        base = {f.name: getattr(law, f.name) for f in law.__dataclass_fields__.values() if f.init}
        for label, extra, gain in (("2 extra samples of delay", 2, (1.0, 1.0)), ("0.5× motor 1", 0, (0.5, 1.0)),
                                   ("2× motor 1", 0, (2.0, 1.0)), ("0.5× motor 2", 0, (1.0, 0.5)),
                                   ("2× motor 2", 0, (1.0, 2.0))):
            p = Perturbed(**base, extra=extra, gain=gain)
            try:
                r = fm.simulate(case, p)
                late, _ = _errors(r)
                ok = bool(np.all(np.isfinite(r.x)) and np.max(late) < 1e3)
                lines.append(f"| {case} | {label} | {'yes' if ok else 'no'} | {late[0]:.2f}, {late[1]:.2f} | "
                             f"{np.abs(r.current).max():.1f} |")
            except Exception as exc:          # a blown-up run is a row of the table, not a crash
                lines.append(f"| {case} | {label} | no ({type(exc).__name__}) | | |")
    text = "\n".join(lines)
    print(text)
    if args.out:
        with open(args.out, "w") as f:
            f.write(text + "\n")


if __name__ == "__main__":
    main()
