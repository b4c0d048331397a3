"""Figures of a sweep table: a heatmap for a 2-D grid and any metric, histograms for Monte-Carlo."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from flexarm_mj.errors import ParameterError
from flexarm_mj.model.fileio import save_figure
from flexarm_mj.names import POS, STATE_NAMES
from flexarm_mj.sweep.keys import METRICS
from flexarm_mj.sweep.table import read_table
from flexarm_mj.sweep.units import UNITS, label

__all__ = ["metric_label", "cell_values", "heatmap", "histogram", "write_figures", "compare_heatmaps",
           "RELATIVE_SPREAD"]

#: A heatmap whose cells span less than this fraction of their largest value is coloured by the
#: deviation from the smallest cell [%] (each cell still prints its value): on an absolute scale
#: from 0 the cells would look alike, on one from min to max a 3 % spread would look like a factor.
RELATIVE_SPREAD = 0.2

def metric_label(metric: str, absolute: bool = False) -> str:
    """Label of a metric column with its unit, e.g. ``"|e3| (θ2) [rad]"``."""
    if metric not in METRICS:
        raise ParameterError(f"unknown metric {metric!r}; choose from {', '.join(METRICS)}")
    if metric.startswith(("e", "iae")):
        k = int(metric.lstrip("eia")) - 1
        pos = k in POS
        unit = ("rad" if pos else "rad/s") if metric[0] == "e" else ("rad·s" if pos else "rad")
        name = f"|{metric}|" if absolute else metric
        what = "highest error in the window" if metric[0] == "e" else "IAE over the window"
        return f"{what} {name} ({STATE_NAMES[k]}) [{unit}]"
    return {"peak_i1": "peak |i1| [A]", "peak_i2": "peak |i2| [A]", "wall_s": "wall time per run [s]",
            "peak_V1": "peak |V1| [V]", "peak_V2": "peak |V2| [V]", "i_max1": "drive limit i_max of motor 1 [A]",
            "i_max2": "drive limit i_max of motor 2 [A]", "V_max1": "drive limit V_max of motor 1 [V]",
            "V_max2": "drive limit V_max of motor 2 [V]"}[metric]


def cell_values(table: dict, metric: str, x: str, y: str):
    """Grid of max |metric| over the rows at each (x, y) (the worst over other axes and draws).

    Returns
    -------
    xs : (nx,) ndarray, ys : (ny,) ndarray, values : (ny, nx) ndarray
        NaN where no row is ``ok``; ``failed`` (ny, nx) int array: rows not ``ok`` per cell.
    """
    xs, ys = np.unique(table[x]), np.unique(table[y])
    vals = np.full((ys.size, xs.size), np.nan)
    failed = np.zeros((ys.size, xs.size), int)
    ok = table["status"] == "ok"
    m = np.abs(np.asarray(table[metric], float))
    for j, yv in enumerate(ys):
        for i, xv in enumerate(xs):
            sel = (table[x] == xv) & (table[y] == yv)
            failed[j, i] = int((sel & ~ok).sum())
            if (sel & ok).any():
                vals[j, i] = m[sel & ok].max()
    return xs, ys, vals, failed


def heatmap(table: dict, metric: str, x: str, y: str, path, title: str = ""):
    """Heatmap of max |metric| over the ok runs at each (x, y); failed runs counted in the cell, a cell
    without an ok run hatched. ``table`` from :func:`read_table`. Returns the path."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    from matplotlib.colors import LogNorm

    for k in (x, y):
        if k not in table:
            raise ParameterError(f"the table has no column {k!r}")
    xs, ys, vals, failed = cell_values(table, metric, x, y)
    fin = vals[np.isfinite(vals)]
    log = fin.size and fin.min() > 0 and fin.max() / fin.min() > 30
    relative = bool(fin.size and fin.min() > 0 and not log and (fin.max() - fin.min()) < RELATIVE_SPREAD * fin.max())
    fig, ax = plt.subplots(figsize=(6.4, 5.0), constrained_layout=True)
    norm = LogNorm(fin.min(), fin.max()) if log else None
    shown = 100.0 * (vals / fin.min() - 1.0) if relative else vals
    im = ax.imshow(shown, origin="lower", aspect="auto", norm=norm, cmap="viridis",
                   extent=(-0.5, xs.size - 0.5, -0.5, ys.size - 0.5))
    for j, i in zip(*np.nonzero(~np.isfinite(vals))):  # no ok run in the cell
        ax.add_patch(plt.Rectangle((i - 0.5, j - 0.5), 1, 1, fill=False, hatch="xx", edgecolor="red", lw=0))
    if xs.size * ys.size <= 100:
        for j in range(ys.size):
            for i in range(xs.size):
                if np.isfinite(vals[j, i]):
                    shade = im.norm(shown[j, i])
                    rel = f"\n+{shown[j, i]:.1f} %" if relative else ""
                    ax.text(i, j, f"{vals[j, i]:.4g}{rel}" + (f"\n{failed[j, i]} failed" if failed[j, i] else ""),
                            ha="center", va="center", fontsize=7, color="k" if shade > 0.6 else "w")
    step = max(1, xs.size // 10), max(1, ys.size // 10)
    ax.set_xticks(range(0, xs.size, step[0]), [f"{v:.3g}" for v in xs[::step[0]]])
    ax.set_yticks(range(0, ys.size, step[1]), [f"{v:.3g}" for v in ys[::step[1]]])
    ax.set_xlabel(label(x))
    ax.set_ylabel(label(y))
    what = metric_label(metric, absolute=True) + ", worst run of the cell"
    if relative:       # the spread is small: the colour is the deviation from the smallest cell
        what = f"above the smallest cell ({fin.min():.4g}) [%]\n" + what
    fig.colorbar(im, ax=ax, label=what)
    n_fail, n_empty = int(failed.sum()), int((~np.isfinite(vals)).sum())
    per = np.array([[int(((table[x] == xv) & (table[y] == yv)).sum()) for xv in xs] for yv in ys])
    per_cell = f"{per.min()}" if per.min() == per.max() else f"{per.min()}–{per.max()}"
    ax.set_title((title + "\n" if title else "") + f"{len(table['status'])} runs, {n_fail} failed (not in the map)\n"
                 f"{per_cell} per cell (random draws × other axes), the worst shown"
                 + (f"; {n_empty} cell(s) without an ok run hatched" if n_empty else ""), fontsize=9)
    return save_figure(fig, path)


def histogram(table: dict, metric: str, path, by: str | None = None, title: str = ""):
    """Histogram of ``metric`` over the ``ok`` rows (one outline per value of ``by``, at most 6). Returns the path."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    ok = table["status"] == "ok"
    v = np.asarray(table[metric], float)
    fig, ax = plt.subplots(figsize=(6.4, 4.2), constrained_layout=True)
    groups = [(None, ok)]
    if by is not None and 1 < np.unique(table[by]).size <= 6:
        groups = [(g, ok & (table[by] == g)) for g in np.unique(table[by])]
    bins = np.histogram_bin_edges(v[ok], bins=min(40, max(8, int(np.sqrt(ok.sum()))))) if ok.any() else 10
    if groups[0][0] is None:
        ax.hist(v[ok], bins=bins, histtype="stepfilled", alpha=0.7)
    else:      # side-by-side bars, one colour per group: no outline hides under another
        ax.hist([v[sel] for _, sel in groups], bins=bins, histtype="bar", rwidth=0.9,
                label=[f"{by} = {g:.3g} {UNITS.get(by, '')}".rstrip() + f" ({int(sel.sum())} runs)" for g, sel in groups])
        ax.legend(fontsize=8, loc="upper left", bbox_to_anchor=(1.01, 1.0), frameon=False)   # outside the bars
    ax.set_xlabel(metric_label(metric))
    ax.set_ylabel("runs [count]")
    ax.yaxis.set_major_locator(plt.MaxNLocator(integer=True))     # counts are whole numbers
    ax.xaxis.set_major_locator(plt.MaxNLocator(5))                # tick labels that do not touch
    bad = int((~ok).sum())
    ax.set_title((title + "\n" if title else "") + f"{int(ok.sum())} ok runs" + (f", {bad} failed (not shown)"
                                                                                  if bad else ""), fontsize=9)
    return save_figure(fig, path)


def write_figures(out, spec, metrics=("e3",)) -> list[Path]:
    """The standard figures of a finished sweep in ``out``: heatmaps when the grid has two or more
    axes of ≥ 2 values (the first two; worst case over the others and the draws), histograms when
    ``[random]`` draws ≥ 2 runs per grid point, and for a Monte-Carlo spec the robustness
    report's histograms and ECDFs. Returns the paths written."""
    out = Path(out)
    table = read_table(out)
    axes = [k for k, v in spec.grid.items() if len(v) >= 2 and k in table and table[k].dtype != object]
    title = f"{spec.case}, {spec.controller}, {spec.engine}, window {spec.window[0]:g}–{spec.window[1]:g} s"
    paths = []
    for m in metrics:
        if len(axes) >= 2:
            paths.append(heatmap(table, m, axes[0], axes[1], out / f"heatmap_{m}_{axes[0]}_{axes[1]}.png", title))
        if spec.n >= 2:
            by = axes[0] if axes else (next(iter(spec.grid)) if spec.grid else None)
            paths.append(histogram(table, m, out / f"histogram_{m}.png", by=by, title=title))
    if spec.monte_carlo:           # the robustness report's figures (flexarm_mj.sweep.robustness_figures)
        from flexarm_mj.sweep.robustness_figures import write_robustness_figures

        paths += write_robustness_figures(out, spec)
    return paths


def compare_heatmaps(tables: dict, metric: str, x: str, y: str, path, title: str = "", shared: bool = True):
    """Side-by-side heatmaps of max |metric| over (x, y), one per table (e.g. per controller), on one
    shared colour scale (``shared=False``: one scale and colour bar per panel; log when the values
    span > 30×); cells without an ok run hatched. Returns the path."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    from matplotlib.colors import LogNorm, Normalize

    cells = {name: cell_values(t, metric, x, y) for name, t in tables.items()}

    def scale(arrays):
        fin = np.concatenate([a[np.isfinite(a)] for a in arrays])
        if not fin.size:
            raise ParameterError(f"no ok run to map {metric!r}")
        return LogNorm(fin.min(), fin.max()) if fin.min() > 0 and fin.max() / fin.min() > 30 else \
            Normalize(fin.min(), fin.max())

    norm = scale([c[2] for c in cells.values()]) if shared else None
    fig, axs = plt.subplots(1, len(cells), figsize=((4.3 if shared else 5.0) * len(cells) + 1.0, 4.4),
                            constrained_layout=True, squeeze=False)
    for ax, (name, (xs, ys, vals, failed)) in zip(axs[0], cells.items()):
        im = ax.pcolormesh(_edges(xs), _edges(ys), vals, norm=norm or scale([vals]), cmap="viridis", shading="flat")
        if not shared:
            fig.colorbar(im, ax=ax, label=metric_label(metric, absolute=True))
        for j, i in zip(*np.nonzero(~np.isfinite(vals))):  # no ok run in the cell
            ex, ey = _edges(xs), _edges(ys)
            ax.add_patch(plt.Rectangle((ex[i], ey[j]), ex[i + 1] - ex[i], ey[j + 1] - ey[j], fill=False,
                                       hatch="xx", edgecolor="red", lw=0))
        if _log_axis(ys):
            ax.set_yscale("log")
        if _log_axis(xs):
            ax.set_xscale("log")
        ax.set_xlabel(label(x))
        ax.set_ylabel(label(y))
        ok = np.isfinite(vals)
        ax.set_title(f"{name}: max {np.nanmax(vals):.2g}, median {np.nanmedian(vals):.2g}"
                     + (f"\n{int(failed.sum())} failed run(s), {int((~ok).sum())} cell(s) without an ok run"
                        if failed.any() else ""), fontsize=9)
    if shared:
        fig.colorbar(im, ax=axs[0].tolist(), label=metric_label(metric, absolute=True))
    if title:
        fig.suptitle(title, fontsize=10)
    return save_figure(fig, path)


def _log_axis(v) -> bool:
    """A log axis for positive centres on a geometric grid, or whose linear cell edges would reach 0."""
    v = np.asarray(v, float)
    if v.size < 2 or not (v > 0).all():
        return False
    steps = np.diff(np.log(v))
    return (v.size > 2 and np.allclose(steps, steps[0], rtol=1e-3)) or 1.5 * v[0] - 0.5 * v[1] <= 0


def _edges(v) -> np.ndarray:
    """Cell edges around sorted centres ``v`` (midpoints in log space on a log axis)."""
    v = np.asarray(v, float)
    if v.size == 1:
        return np.array([v[0] * 0.9, v[0] * 1.1]) if v[0] else np.array([-0.5, 0.5])
    w = np.log(v) if _log_axis(v) else v
    mid = (w[1:] + w[:-1]) / 2
    e = np.concatenate([[2 * w[0] - mid[0]], mid, [2 * w[-1] - mid[-1]]])
    return np.exp(e) if _log_axis(v) else e
