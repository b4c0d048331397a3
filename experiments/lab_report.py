"""The lab arm: paper's PD vs the buildable lab controller, sensitivity, MuJoCo convergence.

Writes ``renders/lab_report.md`` (or under ``--out``). Every verdict is chosen from computed numbers.
Usage: ``python experiments/lab_report.py [--out DIR] [--duration 20]``. Takes ≈ 4 min on 2 shared cores (≈ 100 runs).
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

import numpy as np

from flexarm_mj.studies import lab_report as LR
from flexarm_mj.studies.lab_report_text import render
from flexarm_mj.hardware.drive import DriveParams
from flexarm_mj.model.fileio import save_figure, write_text


def _chatter_figure(rows, out: Path) -> Path:
    """i1 [A] and V1 [V] over one second of the window for each setting (case 2, MuJoCo) → PNG."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    d = DriveParams()
    fig, ax = plt.subplots(2, 1, figsize=(9, 6.5), sharex=True)
    for r in rows:
        if r["setting"].startswith(("lag-aware", "ideal current")):
            continue
        sr = r["series"]
        ax[0].step(sr["t"], sr["i"][:, 0], where="post", lw=0.9, label=r["setting"])
        if r["setting"].startswith("before"):     # an ideal loop: the voltage a 2 kHz loop through 2 mH would need
            i, om = sr["i"][:, 0], sr["x"][:, 5]
            need = d.R * i[1:] + d.L * 2 * np.pi * d.bandwidth * np.diff(i) + d.ke * om[1:]
            ax[1].plot(sr["t"][1:], need, lw=0.9, label="before: V a 2 kHz current loop would need")
        else:
            ax[1].plot(sr["t"], sr["V"][:, 0], lw=0.9, label=f"{r['setting'].split(':')[0]}: V applied")
    for v in (48.0, -48.0):
        ax[1].axhline(v, color="k", ls="--", lw=0.8)
    ax[0].set_ylabel("motor-1 current i1 [A]")
    ax[1].set_ylabel("motor-1 voltage V1 [V] (just after each sample)")
    ax[1].set_xlabel("time t [s]")
    ax[0].legend(fontsize=7, loc="upper right")
    ax[1].legend(fontsize=7, loc="upper right")
    ax[0].set_title("Case 2 (L2 = 0.05 m, M2 = 1 kg), lab, MuJoCo: the per-sample command chatter (±48 V dashed)")
    out.mkdir(parents=True, exist_ok=True)
    return save_figure(fig, out / "lab_chatter.png")


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--out", default="renders")
    ap.add_argument("--duration", type=float, default=20.0)
    args = ap.parse_args(argv)
    out = Path(args.out)
    t_start = time.perf_counter()
    data = LR.run_all(duration=args.duration)
    png = _chatter_figure([r for r in data["lag"] if "series" in r], out)
    text = render(data, LR.findings(data), time.perf_counter() - t_start, png.name)
    out.mkdir(parents=True, exist_ok=True)
    write_text(out / "lab_report.md", text)
    print(f"wrote {out / 'lab_report.md'} in {time.perf_counter() - t_start:.0f} s")
    return 0


if __name__ == "__main__":
    sys.exit(main())
