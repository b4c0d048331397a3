"""The lab arm: paper's PD vs the buildable lab controller, sensitivity, MuJoCo convergence.

Writes ``renders/lab_report.md`` (or under ``--out``). Every verdict is chosen from computed numbers.
Usage: ``python experiments/lab_report.py [--out DIR] [--duration 20] [--sections setup,must_show,chatter]``.
The whole report takes ≈ 35 min on 2 shared cores at load ~4 (≈ 150 runs). ``--sections`` runs and
writes only the named sections (``flexarm_mj.studies.lab_report.SECTIONS``; the Must-show table then
holds the rows of the parts run), ``--duration`` shortens every run (the figures are then taken
over the last quarter of the run): ``--sections setup,chatter --duration 4`` checks the chatter
section's text in a few minutes.
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

import numpy as np

from flexarm_mj.errors import ParameterError
from flexarm_mj.studies import lab_report as LR
from flexarm_mj.studies.lab_report_text import render, setting_label
from flexarm_mj.hardware.drive import DriveParams
from flexarm_mj.model.fileio import save_figure, write_text


def _chatter_figure(rows, out: Path) -> Path:
    """i1 [A] and V1 [V] over one second of the window for each setting (case 2, MuJoCo) → PNG."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    d = DriveParams()
    fig, ax = plt.subplots(2, 1, figsize=(13, 6.5), sharex=True, layout="constrained")
    for r in rows:
        if r["key"] not in ("before", "same", "static", "default"):
            continue
        sr = r["series"]
        label = setting_label(r)
        ax[0].step(sr["t"], sr["i"][:, 0], where="post", lw=0.9, label=label)
        if r["key"] == "before":     # an ideal loop: the voltage a 2 kHz loop through 2 mH would need
            i, om = sr["i"][:, 0], sr["x"][:, 5]
            need = d.R * i[1:] + d.L * 2 * np.pi * d.bandwidth * np.diff(i) + d.ke * om[1:]
            ax[1].plot(sr["t"][1:], need, lw=0.9, label=f"{label}: V a 2 kHz current loop would need")
        else:
            ax[1].plot(sr["t"], sr["V"][:, 0], lw=0.9, label=f"{label}: V applied")
    for v in (48.0, -48.0):
        ax[1].axhline(v, color="k", ls="--", lw=0.8)
    ax[0].set_ylabel("motor-1 current i1 [A]")
    ax[1].set_ylabel("motor-1 voltage V1 [V] (just after each sample)")
    ax[1].set_xlabel("time t [s]")
    for a in ax:                                  # legends beside the panels, off the data
        a.legend(fontsize=7, loc="upper left", bbox_to_anchor=(1.01, 1.0))
    ax[0].set_title("Case 2 (L2 = 0.05 m, M2 = 1 kg), lab, MuJoCo: the per-sample command chatter (±48 V dashed)")
    out.mkdir(parents=True, exist_ok=True)
    return save_figure(fig, out / "lab_chatter.png")


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--out", default="renders")
    ap.add_argument("--duration", type=float, default=20.0, help="simulated time of each run [s] (> 0)")
    ap.add_argument("--sections", default=None,
                    help=f"comma-separated sections to run and write (default: all): {', '.join(LR.SECTIONS)}")
    args = ap.parse_args(argv)
    sections = None if args.sections is None else [n.strip() for n in args.sections.split(",") if n.strip()]
    try:
        if not args.duration > 0:
            raise ParameterError(f"--duration must be > 0 s, got {args.duration:g}")
        parts = LR.parts_of(sections)
    except ParameterError as exc:
        print(f"lab_report: {exc}", file=sys.stderr)
        return 2
    sys.path.insert(0, str(Path(__file__).resolve().parent))
    from bench_engines import yardstick_s       # the repository's yardstick (imports MuJoCo and the engines)

    out = Path(args.out)
    t_start = time.perf_counter()
    data = LR.run_all(duration=args.duration, parts=parts, yardstick=yardstick_s)
    png = Path("lab_chatter.png")
    if "lag" in data:
        png = _chatter_figure([r for r in data["lag"] if "series" in r], out)
    text = render(data, LR.findings(data), time.perf_counter() - t_start, png.name, sections=sections)
    out.mkdir(parents=True, exist_ok=True)
    write_text(out / "lab_report.md", text)
    print(f"wrote {out / 'lab_report.md'} in {time.perf_counter() - t_start:.0f} s")
    return 0


if __name__ == "__main__":
    sys.exit(main())
