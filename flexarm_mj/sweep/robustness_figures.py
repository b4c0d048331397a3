"""Figures of the robustness report (:mod:`flexarm_mj.sweep.robustness`): histograms and empirical
CDFs of max |e1|, |e3| over the window and of the peak |i|, |V| per motor, over the ok runs.

Errors are drawn in µrad (the link errors of the lab controller are a few encoder counts,
2π/2¹⁸ = 24 µrad each). The axes come from the data: a requirement (red, dashed) or a drive limit
(black, dotted) is drawn when it lies within :data:`NEAR` of the data's span beyond the largest
value, else the panel's title states it and where it lies, so that a 30 A limit does not squash a
histogram of 16–18 A peaks to a hairline. The titles say what the lines are (no legend over the
bars) and how many runs are within the requirement; the histogram's bins have an edge on the
requirement, so that the bars left of it count the runs that pass.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from flexarm_mj.model.fileio import save_figure
from flexarm_mj.sweep.robustness import QUANTITIES, describe

__all__ = ["HISTOGRAMS", "ECDF", "histograms", "ecdfs", "write_robustness_figures"]

#: File names of the two figures in the sweep's folder.
HISTOGRAMS, ECDF = "robustness_histograms.png", "robustness_ecdf.png"
_SCALE = {"rad": (1e6, "µrad")}
#: A requirement or limit more than this many data spans beyond the largest value is named in the
#: title instead of drawn (it would set the scale).
NEAR = 0.5


def _panels(table: dict, spec):
    """Per quantity: (column, what, display unit, values of the ok runs in that unit, requirement, limit)."""
    ok = np.asarray(table["status"], dtype=object) == "ok"
    req = spec.requirements
    out = []
    for col, what, unit, lim_col in QUANTITIES:
        scale, shown = _SCALE.get(unit, (1.0, unit))
        v = np.abs(np.asarray(table[col], float))[ok] * scale
        v = v[np.isfinite(v)]
        r = req.get(f"{col}_max")
        lim = None
        if lim_col is not None:
            lims = np.unique(np.asarray(table[lim_col], float)[ok])
            lims = lims[np.isfinite(lims)]
            lim = float(lims.max()) if lims.size else None
        out.append((col, what, shown, v, None if r is None else r * scale, lim))
    return out, int(ok.sum()), int(ok.size)


#: Characters of a title line of the robustness figures (their width at the title's font size).
TITLE_WIDTH = 120


def _title(spec, n_ok: int, n: int) -> str:
    d = describe(spec)
    lines = ["drawn:"]
    for draw in d["draws"]:                   # the draws on as many lines as the figure's width needs
        if len(lines[-1]) + len(draw) > TITLE_WIDTH and lines[-1] != "drawn:":
            lines[-1] += ";"
            lines.append(draw)
        else:
            lines[-1] += (" " if lines[-1] == "drawn:" else "; ") + draw
    return (f"{spec.case}, {spec.controller}, {spec.engine}: {n} runs ({d['runs']}), {n_ok} ok; window "
            f"{spec.window[0]:g}–{spec.window[1]:g} s\n" + "\n".join(lines) + f"\n{d['noise']}; {d['design']}")


def _near(v, x) -> bool:
    span = max(float(v.max() - v.min()), 1e-12 * abs(float(v.max())))
    return x <= v.max() + NEAR * span


def _marks(ax, v, r, lim, unit) -> str:
    """Draw the requirement and the drive limit when near the data; return the title's note of each."""
    notes = []
    if r is not None:
        within = int((v <= r).sum())
        if _near(v, r):
            ax.axvline(r, color="C3", ls="--", lw=1.4)
            notes.append(f"red dashed: requirement {r:.3g} {unit}, {within} of {v.size} within")
        else:
            notes.append(f"requirement {r:.3g} {unit} (right of the axis): {within} of {v.size} within")
    if lim is not None:
        if _near(v, lim):
            ax.axvline(lim, color="k", ls=":", lw=1.4)
            notes.append(f"dotted: drive limit {lim:.3g} {unit}")
        else:
            notes.append(f"drive limit {lim:.3g} {unit} (right of the axis; max {100 * v.max() / lim:.0f} % of it)")
    return ("\n" + "; ".join(notes)) if notes else ""


def _bins(v, r):
    """Histogram edges: 10–40 bins over the data, with an edge on the requirement ``r`` when it is inside."""
    nb = min(40, max(10, int(np.sqrt(v.size))))
    lo, hi = float(v.min()), float(v.max())
    if hi <= lo:
        return nb
    w = (hi - lo) / nb
    if r is not None and lo < r < hi:
        k0 = np.floor((lo - r) / w)
        return r + w * np.arange(k0, np.ceil((hi - r) / w) + 1)
    return np.linspace(lo, hi, nb + 1)


def _figure(table: dict, spec, path, kind: str) -> Path:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    from matplotlib.ticker import MaxNLocator

    panels, n_ok, n = _panels(table, spec)
    fig, axs = plt.subplots(2, 3, figsize=(12.0, 7.2), constrained_layout=True)
    for ax, (col, what, unit, v, r, lim) in zip(axs.T.ravel(), panels):
        ax.set_xlabel(f"{what} [{unit}]", fontsize=8)
        if not v.size:
            ax.text(0.5, 0.5, "no ok run with this quantity", transform=ax.transAxes, ha="center", fontsize=8)
            ax.set_xticks([])                  # no 0 … 1 scale for a quantity that has no values
            ax.set_yticks([])
            continue
        # one value (e.g. a peak the same in every run): the axis ±5 % around it, a bar a tenth as wide,
        # not matplotlib's ±0.5 around it with an offset label
        half = (0.05 * abs(float(v[0])) or 1.0) if np.ptp(v) == 0 else None
        if kind == "hist":
            bins = _bins(v, r) if half is None else [v[0] - half / 10, v[0] + half / 10]
            ax.hist(v, bins=bins, color="C0", alpha=0.85, edgecolor="white", lw=0.5)
            ax.set_ylabel("runs [count]")
            ax.yaxis.set_major_locator(MaxNLocator(integer=True))
        else:
            xs = np.sort(v)
            ax.step(xs, np.arange(1, xs.size + 1) / xs.size, where="post", color="C0")
            ax.set_ylabel("fraction of ok runs ≤ x [–]")
            ax.set_ylim(0.0, 1.02)
            y = spec.requirements.get("yield")
            if y is not None and y < 1:
                ax.axhline(y, color="0.5", lw=0.8, ls="-.")
        if half is not None:
            ax.set_xlim(float(v[0]) - half, float(v[0]) + half)
        ax.xaxis.set_major_locator(MaxNLocator(5))   # at most 5 labels: long µrad labels do not collide
        note = _marks(ax, v, r, lim, unit)
        if kind != "hist" and y is not None and y < 1:
            note += f"\ngrey: required yield {y:.3g}"
        ax.set_title(f"{col}: median {np.median(v):.3g}, max {v.max():.3g} {unit}{note}", fontsize=8)
    fig.suptitle(("Histograms" if kind == "hist" else "Empirical CDFs") + " — " + _title(spec, n_ok, n),
                 fontsize=9)
    return save_figure(fig, path)


def histograms(table: dict, spec, path) -> Path:
    """Histograms of the six quantities over the ok runs (counts on integer ticks). Returns the path."""
    return _figure(table, spec, path, "hist")


def ecdfs(table: dict, spec, path) -> Path:
    """Empirical CDFs of the six quantities over the ok runs. Returns the path."""
    return _figure(table, spec, path, "ecdf")


def write_robustness_figures(out, spec) -> list[Path]:
    """Both figures of a finished Monte-Carlo sweep in ``out``. Returns the paths."""
    from flexarm_mj.sweep.table import read_table

    out = Path(out)
    table = read_table(out)
    return [histograms(table, spec, out / HISTOGRAMS), ecdfs(table, spec, out / ECDF)]
