"""Figures of a sweep table: a heatmap for a 2-D grid and any metric, histograms for Monte-Carlo."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from ..errors import ParameterError
from ..fileio import save_figure
from ..names import POS, STATE_NAMES
from .keys import METRICS
from .table import read_table

__all__ = ["UNITS", "label", "metric_label", "cell_values", "heatmap", "histogram", "write_figures"]

#: Units of the sweepable settings (axis labels).
UNITS = {"M1": "kg", "M2": "kg", "L1": "m", "L2": "m", "g": "m/s²", "kt": "N m/A", "ks": "N m/rad",
         "bs": "N m s/rad", "ka": "N m s/rad", "bv": "N m s/rad", "J": "kg m²", "current_limit": "A",
         "motor.R": "Ω", "motor.L": "H", "motor.ke": "V s/rad", "motor.V": "V", "motor.ramp": "s",
         "motor.V_max": "V", "motor.i_max": "A", "dt_out": "s", "dt": "s", "rtol": "1", "atol": "rad, rad/s"}


def label(key: str) -> str:
    """Axis label of a setting with its unit, e.g. ``"L2 [m]"``."""
    return f"{key} [{UNITS[key]}]" if key in UNITS else key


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
    return {"peak_i1": "peak |i1| [A]", "peak_i2": "peak |i2| [A]", "wall_s": "wall time per run [s]"}[metric]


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
    """Heatmap of max |metric| over the (x, y) grid; cells with a failed run are hatched. Returns the path."""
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
    fig, ax = plt.subplots(figsize=(6.4, 5.0), constrained_layout=True)
    norm = LogNorm(fin.min(), fin.max()) if log else None
    im = ax.imshow(vals, origin="lower", aspect="auto", norm=norm, cmap="viridis",
                   extent=(-0.5, xs.size - 0.5, -0.5, ys.size - 0.5))
    for j, i in zip(*np.nonzero(failed)):
        ax.add_patch(plt.Rectangle((i - 0.5, j - 0.5), 1, 1, fill=False, hatch="xx", edgecolor="red", lw=0))
    if xs.size * ys.size <= 100:
        for j in range(ys.size):
            for i in range(xs.size):
                if np.isfinite(vals[j, i]):
                    shade = im.norm(vals[j, i])
                    ax.text(i, j, f"{vals[j, i]:.2g}", ha="center", va="center", fontsize=7,
                            color="k" if shade > 0.6 else "w")
    step = max(1, xs.size // 10), max(1, ys.size // 10)
    ax.set_xticks(range(0, xs.size, step[0]), [f"{v:.3g}" for v in xs[::step[0]]])
    ax.set_yticks(range(0, ys.size, step[1]), [f"{v:.3g}" for v in ys[::step[1]]])
    ax.set_xlabel(label(x))
    ax.set_ylabel(label(y))
    fig.colorbar(im, ax=ax, label=metric_label(metric, absolute=True) + ", worst run of the cell")
    n_fail = int(failed.sum())
    ax.set_title((title + "\n" if title else "") + f"{int(np.isfinite(vals).sum())} of {vals.size} cells ok"
                 + (f", {n_fail} failed run(s) hatched" if n_fail else ""), fontsize=9)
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
    bins = np.histogram_bin_edges(v[ok], bins=min(40, max(5, int(np.sqrt(ok.sum()))))) if ok.any() else 10
    for g, sel in groups:
        ax.hist(v[sel], bins=bins, histtype="step" if g is not None else "stepfilled", lw=1.5,
                alpha=1.0 if g is not None else 0.7, label=f"{label(by)} = {g:.3g}" if g is not None else None)
    if groups[0][0] is not None:
        ax.legend(fontsize=8)
    ax.set_xlabel(metric_label(metric))
    ax.set_ylabel("runs [count]")
    bad = int((~ok).sum())
    ax.set_title((title + "\n" if title else "") + f"{int(ok.sum())} ok runs" + (f", {bad} failed (not shown)"
                                                                                  if bad else ""), fontsize=9)
    return save_figure(fig, path)


def write_figures(out, spec, metrics=("e3",)) -> list[Path]:
    """The standard figures of a finished sweep in ``out``: heatmaps when the grid has two or more
    axes of ≥ 2 values (the first two; worst case over the others and the draws), histograms when
    ``[random]`` draws ≥ 2 runs per grid point. Returns the paths written."""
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
    return paths
