"""The identification's report (markdown) and its figure (measured against replayed angles, residuals in counts).

Every number and the verdict come from the :class:`~flexarm_mj.ident.result.IdentResult`; nothing
here is typed as prose about a particular log.
"""

from __future__ import annotations

import math
import os
from pathlib import Path

import numpy as np

from flexarm_mj.model.fileio import save_figure

__all__ = ["report_markdown", "fit_figure", "ENCODERS"]

#: The four encoders, in the log's column order.
ENCODERS = ("θ1", "θ2", "θM1", "θM2")


def _g(v: float, digits: int = 6) -> str:
    return f"{v:.{digits}g}"


def report_markdown(res) -> str:
    """The markdown report of an identification (estimates, intervals, correlations, identifiability)."""
    q = 1.0 / 12.0
    noise = math.sqrt(max(res.noise_variance_counts2 - q, 0.0))
    adq = res.adequacy
    lines = ([f"**The model does not explain the log:** {'; '.join(adq.failures) if adq is not None else 'not converged'}."
              " No parameter is identified; the intervals below are invalid.", ""] if not res.adequate else [])
    lines += ["# Identification of the arm from a lab log", "",
             f"**Verdict:** {res.verdict()}", "",
             f"- log: `{res.log_path or '(in memory)'}` — {res.log_source or 'no source given'}",
             f"- {res.duration_s:g} s at {res.rate:g} Hz, encoders {res.counts_per_rev} counts per revolution",
             f"- method: output error over {res.windows} windows of {res.window_s:g} s with free initial states "
             f"(multiple shooting), the analytic arm replayed under the logged commands ({res.substeps} ROS2 steps "
             f"per sample), Levenberg–Marquardt on exact sensitivities; {res.iterations} iterations, "
             f"{'converged' if res.converged else 'NOT converged'}, {res.wall_s:.1f} s",
             f"- residual variance s² = {res.noise_variance_counts2:.4g} counts² "
             f"(quantisation alone gives 1/12 = {q:.4g}; implied noise σ ≈ {noise:.3g} counts)",
             "- intervals: cluster-robust (sandwich over windows; never below the classic s²(JᵀJ)⁻¹), "
             f"Student t = {res.t95:.3g} with {res.windows - len(res.free)} degrees of freedom; σ includes the "
             "replay's integration bias (a replay at twice the substeps)",
             f"- drive model of the replay: {res.drive}; computation delay replayed: {res.delay_samples} samples", ""]
    if adq is not None:
        lines += ["## Model adequacy", "",
                  f"**{'passed' if res.adequate else 'FAILED'}** — {adq.summary()}", "",
                  "| encoder | RMS [counts] | RMS / √(1/12 + σ²) | Ljung–Box median Q | windows over the bound |",
                  "|---|---|---|---|---|"]
        lines += [f"| {e} | {adq.rms[j]:.4g} | {adq.ratio[j]:.3g} | {adq.lb_median[j]:.3g} | {adq.lb_reject[j]:.0%} |"
                  for j, e in enumerate(ENCODERS)]
        lines.append("")
    head = "95 % interval" if res.adequate else "95 % interval (invalid)"
    lines += ["## Estimates", "",
              f"| parameter | unit | start | estimate | σ | σ (classic) | integration bias | σ / value | {head} | identifiable |",
              "|---|---|---|---|---|---|---|---|---|---|"]
    for k in res.free:
        lo, hi = res.ci95[k]
        start = getattr(res.params0, k) if k not in res.coulomb else res.coulomb_start.get(k, float("nan"))
        lines.append(f"| {k} | {res.unit(k)} | {_g(start)} | {_g(res.values[k], 8)} | "
                     f"{_g(res.stderr[k], 3)} | {_g(res.stderr_classic[k], 3)} | "
                     f"{_g(res.integration_bias.get(k, float('nan')), 3)} | {res.relative_stderr[k]:.2e} | "
                     f"[{_g(lo, 8)}, {_g(hi, 8)}]{'' if res.adequate else ' (invalid)'} | "
                     f"{'yes' if res.identifiable[k] else '**no**'} |")
    lines += ["", "## Correlations", "", "| | " + " | ".join(res.free) + " |",
              "|---|" + "---|" * len(res.free)]
    C = np.asarray(res.correlation)
    for i, k in enumerate(res.free):
        lines.append(f"| {k} | " + " | ".join(f"{C[i, j]:+.3f}" for j in range(len(res.free))) + " |")
    strong = [(res.free[i], res.free[j], C[i, j]) for i in range(len(res.free)) for j in range(i + 1, len(res.free))
              if abs(C[i, j]) >= 0.9]
    if strong:
        lines += ["", "Strongly correlated (|ρ| ≥ 0.9): the log pins their combination better than each: "
                  + "; ".join(f"{a}–{b} ρ = {r:+.4f}" for a, b, r in strong) + "."]
    bad = [k for k in res.free if not res.identifiable[k]]
    lines += ["", "## What this log cannot tell", ""]
    if bad:
        lines += [f"- **{k}**: {res.reasons[k]}" for k in bad]
    else:
        lines.append("Every free parameter is identifiable from this log (criteria in `docs/identification.md`).")
    lines += ["", "## Residuals", "", "| encoder | RMS [counts] |", "|---|---|"]
    lines += [f"| {e} | {v:.4g} |" for e, v in zip(ENCODERS, res.residual_rms_counts)]
    lines += ["", "Fixed (not identified): " + ", ".join(f"{k} = {_g(v)}" for k, v in res.params.as_dict().items()
                                                       if k not in res.free), ""]
    return "\n".join(lines)


def fit_figure(res, path: str | os.PathLike) -> Path:
    """Write ``fit.png``: per encoder the measured and replayed angle [rad] and the residual [counts]."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    tr = res.trace
    t, y, r = tr["t"], tr["counts"], tr["residual"]
    q = 2.0 * math.pi / res.counts_per_rev
    fig, axes = plt.subplots(4, 2, figsize=(12, 9), sharex=True)
    for j, name in enumerate(ENCODERS):
        ax = axes[j, 0]
        ax.plot(t, y[:, j] * q, ".", ms=1.5, color="0.5", label="measured (encoder)")
        model = (y[:, j] - r[:, j]) * q
        # one line broken at the window boundaries: each window starts from its own state
        tt = np.insert(t, np.arange(tr["M"], t.size, tr["M"]), np.nan)
        mm = np.insert(model, np.arange(tr["M"], t.size, tr["M"]), np.nan)
        ax.plot(tt, mm, "-", lw=0.8, color="C0", label="replayed (identified)")
        ax.set_ylabel(f"{name} [rad]")
        ax = axes[j, 1]
        ax.plot(t, r[:, j], ".", ms=1.0, color="C3")
        ax.axhline(0.0, color="k", lw=0.5)
        ax.set_ylabel(f"{name} residual [counts]")
    axes[0, 0].legend(loc="best", fontsize=8, markerscale=6)
    axes[-1, 0].set_xlabel("t [s]")
    axes[-1, 1].set_xlabel("t [s]")
    fig.suptitle(f"Identification: measured vs replayed angles, residuals (RMS "
                 f"{', '.join(f'{v:.3g}' for v in res.residual_rms_counts)} counts)", fontsize=10)
    fig.tight_layout()
    out = save_figure(fig, path)
    plt.close(fig)
    return Path(out) if out is not None else Path(path)
