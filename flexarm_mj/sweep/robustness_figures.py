"""Figures of the robustness report (:mod:`flexarm_mj.sweep.robustness`): histograms and empirical
CDFs of max |e1|, |e3| over the window and of the peak |i|, |V| per motor, over the ok runs.

Errors are drawn in µrad (the link errors of the lab controller are a few encoder counts,
2π/2¹⁸ = 24 µrad each). A requirement is a dashed line; a drive limit is a dotted line when it lies
within twice the largest value (else the panel's title states it), so that a 30 A limit does not
squash a histogram of 2 A peaks to one bar.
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


def _title(spec, n_ok: int, n: int) -> str:
    d = describe(spec)
    return (f"{spec.case}, {spec.controller}, {spec.engine}: {n} runs ({d['runs']}), {n_ok} ok; window "
            f"{spec.window[0]:g}–{spec.window[1]:g} s\ndrawn: {'; '.join(d['draws'])}\n{d['noise']}; {d['design']}")


def _marks(ax, v, r, lim, unit) -> str:
    """Draw the requirement and a near drive limit; return the title's note of a far limit."""
    if r is not None:
        ax.axvline(r, color="C3", ls="--", lw=1.2, label=f"requirement {r:.3g} {unit}")
    if lim is None:
        return ""
    if lim <= 2.0 * (v.max() if v.size else 0.0):
        ax.axvline(lim, color="k", ls=":", lw=1.2, label=f"drive limit {lim:.3g} {unit}")
        return ""
    return f"; drive limit {lim:.3g} {unit}"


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
            ax.set_yticks([])
            continue
        if kind == "hist":
            ax.hist(v, bins=min(40, max(5, int(np.sqrt(v.size)))), color="C0", alpha=0.8)
            ax.set_ylabel("runs [count]")
            ax.yaxis.set_major_locator(MaxNLocator(integer=True))
        else:
            xs = np.sort(v)
            ax.step(xs, np.arange(1, xs.size + 1) / xs.size, where="post", color="C0")
            ax.set_ylabel("fraction of ok runs ≤ x [–]")
            ax.set_ylim(0.0, 1.02)
            y = spec.requirements.get("yield")
            if y is not None and y < 1:
                ax.axhline(y, color="0.5", lw=0.8, ls="-.", label=f"yield {y:.3g}")
        note = _marks(ax, v, r, lim, unit)
        if ax.get_legend_handles_labels()[0]:
            ax.legend(fontsize=7, loc="center right")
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
