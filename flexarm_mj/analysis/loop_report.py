"""A :class:`~.loop.LoopAnalysis` as a Markdown report and two figures (Bode per loop, poles).

Data in, text and matplotlib figures out: the command line (:mod:`flexarm_mj.cli.analyze`) writes
them (atomically) and nothing here touches the file system.
"""

from __future__ import annotations

import math

import numpy as np

from flexarm_mj.analysis.loop import LOOPS, LoopAnalysis
from flexarm_mj.analysis.loop_margins import frequency_response

__all__ = ["report_markdown", "bode_data", "bode_figure", "poles_figure", "margin_rows", "margin_table"]


def _f(v, spec=".4g"):
    if isinstance(v, float) and math.isinf(v):
        return "+inf" if v > 0 else "−inf"
    if isinstance(v, float) and math.isnan(v):
        return "n/a"
    return format(v, spec)


def report_markdown(r: LoopAnalysis, title: str | None = None) -> str:
    """The analysis as Markdown: setting, margins per loop, modes, notes."""
    kind = f"discrete, h = {r.period * 1e3:g} ms" if r.discrete else "continuous"
    lines = [f"# Loop analysis: {r.controller} on {r.case}" if title is None else f"# {title}", "",
             f"- loop: {kind}; closed loop {'stable' if r.stable else 'UNSTABLE'}",
             f"- linearised at t = {', '.join(f'{t:.4g}' for t in r.at)} s"
             + (" (frozen times; margins: the worst over them)" if r.frozen else ""),
             "- operating state x = [" + ", ".join(f"{v:.6g}" for v in r.x_op) + "] [rad, rad/s]",
             "- current there u = [" + ", ".join(f"{v:.4g}" for v in r.u_op) + "] A",
             "- each loop broken at that motor's plant input (current command), the other loop closed;"
             " sign convention u = K e + …, e = x_ref − x", "",
             "## Margins", "",
             "| loop | gain margin lower [dB] | upper [dB] | phase margin [deg] | delay margin [ms] |"
             + (" [samples] |" if r.discrete else "") + " crossover [Hz] | Ms | Mt |",
             "|---|---|---|---|---|" + ("---|" if r.discrete else "") + "---|---|---|"]
    for name in LOOPS:
        m = r.margins[name]
        row = (f"| {name} | {_f(m['gain_db'][0], '.2f')} | {_f(m['gain_db'][1], '.2f')} | {_f(m['phase_deg'], '.2f')} "
               f"| {_f(m['delay_s'] * 1e3, '.4g')} |")
        if r.discrete:
            d = m["delay_s"] / r.period
            row += f" {_f(d, '.2f')} |"
        row += (f" {_f(m['crossover_hz'], '.4g')} | {_f(r.sensitivity_peak[name], '.3f')} "
                f"| {_f(r.complementary_peak[name], '.3f')} |")
        lines.append(row)
    d = r.margins["disk"]
    lines += ["", f"Disk margin (both motors at once, balanced, conservative): α = {_f(d['alpha'], '.3f')}, gain "
                  f"{_f(d['gain_db'][0], '.2f')} / {_f(d['gain_db'][1], '.2f')} dB and phase ±{_f(d['phase_deg'], '.1f')}° "
                  f"together, peak at {_f(d['crossover_hz'], '.4g')} Hz."]
    lines += ["", "## Modes", "", "| frequency [Hz] | damping ratio | dominant group | pole s [1/s] |", "|---|---|---|---|"]
    for md in r.modes:
        lines.append(f"| {md.frequency_hz:.4g} | {md.damping:.4f} | {md.group} | {md.pole.real:.5g} "
                     f"{'+' if md.pole.imag >= 0 else '−'} {abs(md.pole.imag):.5g}j |")
    if r.discrete:
        lines += ["", f"max |z| = {np.max(np.abs(r.poles_z)):.6f} (inside the unit circle: stable)"]
    if r.frozen:
        lines += ["", "## Frozen times", "", "| t [s] | motor1 upper GM [dB] | motor1 PM [deg] | motor2 upper GM [dB] "
                  "| motor2 PM [deg] |", "|---|---|---|---|---|"]
        for f in r.frozen:
            a, b = f.margins["motor1"], f.margins["motor2"]
            lines.append(f"| {f.at[0]:.4g} | {_f(a['gain_db'][1], '.2f')} | {_f(a['phase_deg'], '.2f')} "
                         f"| {_f(b['gain_db'][1], '.2f')} | {_f(b['phase_deg'], '.2f')} |")
    lines += ["", "## What the model includes", ""] + [f"- {n}" for n in r.notes] + [""]
    return "\n".join(lines)


def margin_rows(pairs) -> list[dict]:
    """One row per (controller, case) of ``pairs`` and loop: the margins of :func:`~.loop.analyze` with its
    defaults (for the paper report). Keys: controller, case, loop, gain_db, phase_deg, delay_s,
    crossover_hz, Ms, Mt, disk_alpha, stable."""
    from flexarm_mj.analysis.loop import analyze

    rows = []
    for controller, case in pairs:
        r = analyze(case, controller)
        for name in LOOPS:
            m = r.margins[name]
            rows.append({"controller": controller, "case": case, "loop": name, "stable": r.stable, **m,
                         "Ms": r.sensitivity_peak[name], "Mt": r.complementary_peak[name],
                         "disk_alpha": r.margins["disk"]["alpha"]})
    return rows


def margin_table(rows: list[dict]) -> str:
    """:func:`margin_rows` as a Markdown table."""
    out = ["| controller | case | loop | gain margin [dB] | phase margin [deg] | delay margin [ms] | crossover [Hz] "
           "| Ms | Mt | disk α |", "|---|---|---|---|---|---|---|---|---|---|"]
    for r in rows:
        out.append(f"| {r['controller']} | {r['case']} | {r['loop']} | {_f(r['gain_db'][0], '.1f')} / "
                   f"{_f(r['gain_db'][1], '.1f')} | {_f(r['phase_deg'], '.1f')} | {_f(r['delay_s'] * 1e3, '.3g')} "
                   f"| {_f(r['crossover_hz'], '.4g')} | {_f(r['Ms'], '.3f')} | {_f(r['Mt'], '.3f')} "
                   f"| {_f(r['disk_alpha'], '.3f')} |")
    return "\n".join(out)


def bode_data(r: LoopAnalysis, loop: str, n: int = 2000) -> tuple[np.ndarray, np.ndarray]:
    """Frequencies f (n,) [Hz] and L(j2πf) (n,) of ``loop`` (up to the Nyquist frequency of a discrete loop)."""
    A, b, k = r.open_loops[loop]
    if r.discrete:
        f = np.geomspace(1e-2, 0.5 / r.period, n)
    else:
        top = max(float(np.max(np.abs(r.poles))) / (2 * math.pi), 1.0)
        f = np.geomspace(1e-2, 10 * top, n)
    return f, frequency_response(A, b, k, 2 * math.pi * f, r.period)


def bode_figure(r: LoopAnalysis):
    """Bode plots of L_motor1 and L_motor2 (magnitude [dB], phase [deg]) with the margins marked."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(2, 2, figsize=(11, 6.5), sharex="col")
    for j, name in enumerate(LOOPS):
        # frozen times: each loop at the time of its smallest phase margin (the reported one)
        one = min(r.frozen, key=lambda x: x.margins[name]["phase_deg"]) if r.frozen else r
        f, L = bode_data(one, name)
        m = one.margins[name]
        mag, ph = 20 * np.log10(np.abs(L)), np.degrees(np.unwrap(np.angle(L)))
        am, ap = axes[0, j], axes[1, j]
        am.semilogx(f, mag, lw=1.2, label=f"|L| of {name}")
        am.axhline(0, color="0.5", lw=0.8)
        ap.semilogx(f, ph, lw=1.2, label=f"∠L of {name}")
        # −180° lines at the level the phase sits
        k180 = np.round((np.median(ph) + 180) / 360)
        ap.axhline(-180 + 360 * k180, color="0.5", lw=0.8, label="−180° (mod 360°)")
        fc = m["crossover_hz"]
        if math.isfinite(fc):
            am.axvline(fc, color="C3", ls="--", lw=0.9, label=f"crossover {fc:.3g} Hz")
            ap.axvline(fc, color="C3", ls="--", lw=0.9,
                       label=f"PM {m['phase_deg']:.1f}°, delay margin {m['delay_s'] * 1e3:.3g} ms")
        lo, hi = m["gain_db"]
        text = f"GM: {_f(lo, '.1f')} / {_f(hi, '.1f')} dB"
        if math.isfinite(hi):
            am.axhline(-hi, color="C2", ls=":", lw=1.0, label=f"−(upper GM) = {-hi:.1f} dB")
        if math.isfinite(lo):
            am.axhline(-lo, color="C4", ls=":", lw=1.0, label=f"−(lower GM) = {-lo:.1f} dB")
        am.set_title(f"{name} at t = {one.at[0]:.4g} s: broken at motor {j + 1}'s current ({text})", fontsize=9)
        am.set_ylabel("magnitude [dB]")
        ap.set_ylabel("phase [deg]")
        ap.set_xlabel("frequency [Hz]" + (f" (Nyquist {0.5 / r.period:g} Hz)" if r.discrete else ""))
        am.legend(fontsize=7, loc="best")
        ap.legend(fontsize=7, loc="best")
        am.grid(True, which="both", alpha=0.3)
        ap.grid(True, which="both", alpha=0.3)
    fig.suptitle(f"Loop transfer L_i: {r.controller} on {r.case} "
                 f"({'sampled, h = %g ms' % (r.period * 1e3) if r.discrete else 'continuous'}); "
                 "margins at the crossings where |L| = 1 and where the phase is −180°", fontsize=10)
    fig.tight_layout()
    return fig


def poles_figure(r: LoopAnalysis):
    """Closed-loop poles by mode group: z-plane with the unit circle and a zoom near z = 1 (discrete),
    or the s-plane on symmetric-log axes (continuous)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    def abscissa(x):
        return float(np.max(np.abs(x.poles_z)) if x.discrete else np.max(x.poles.real))

    one = max(r.frozen, key=abscissa) if r.frozen else r        # the least stable frozen time
    groups = {}
    for md in one.modes:
        groups.setdefault(md.group, []).append(md.pole)
    n_ax = 2 if r.discrete else 1
    fig, axes = plt.subplots(1, n_ax, figsize=(6.2 * n_ax, 5.8))
    axes = np.atleast_1d(axes)
    for ax in axes:
        for i, (g, ps) in enumerate(sorted(groups.items())):
            ps = np.array(ps + [np.conj(p) for p in ps if p.imag > 0])
            if r.discrete:
                ps = np.exp(ps * r.period)
            ax.plot(ps.real, ps.imag, "x", ms=8, mew=1.6, color=f"C{i}", label=f"{g} ({len(ps)})")
        ax.grid(True, alpha=0.3)
    where = f"t = {one.at[0]:.4g} s" + (" (least stable frozen time)" if r.frozen else "")
    if r.discrete:
        th = np.linspace(0, 2 * np.pi, 2000)
        for ax in axes:
            ax.plot(np.cos(th), np.sin(th), color="0.4", lw=0.8, label="|z| = 1")
            ax.set_xlabel("Re z")
            ax.set_ylabel("Im z")
        axes[0].set_aspect("equal")
        axes[0].set_title(f"poles in z, max |z| = {np.max(np.abs(one.poles_z)):.5f}", fontsize=9)
        axes[1].set_xlim(0.9, 1.005)
        axes[1].set_ylim(-0.15, 0.15)
        axes[1].set_title("zoom near z = 1", fontsize=9)
    else:
        ax = axes[0]
        ax.set_xscale("symlog", linthresh=1.0)
        ax.set_yscale("symlog", linthresh=1.0)
        ax.axvline(0, color="0.4", lw=0.8, label="Re s = 0")
        ax.set_xlabel("Re s [1/s] (symlog)")
        ax.set_ylabel("Im s [1/s] (symlog)")
        ax.set_title("poles in s", fontsize=9)
    # beside the axes, not over them: "best" still covered the poles near z = 0
    axes[0].legend(fontsize=8, loc="upper left", bbox_to_anchor=(0.0, -0.12), ncol=4, frameon=False)
    fig.suptitle(f"Closed-loop poles: {r.controller} on {r.case}, {where}", fontsize=10)
    fig.tight_layout()
    return fig


def robustness_figure(rows: list[dict], title: str = ""):
    """The rows of :func:`~.loop_robustness.robustness`: per motor, the upper gain margin [dB] and the
    phase margin [deg] against each parameter's factor (one line per parameter; a point the
    perturbed loop has no analysis for, or an unstable one, is left out)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(2, len(LOOPS), figsize=(11, 6.5), sharex=True, squeeze=False)
    params = list(dict.fromkeys(r["parameter"] for r in rows))
    for j, loop in enumerate(LOOPS):
        for p in params:
            pts = [r for r in rows if r["parameter"] == p and "error" not in r and r["stable"]]
            f = [r["factor"] for r in pts]
            gm = [r["margins"][loop]["gain_db"][1] for r in pts]
            pm = [r["margins"][loop]["phase_deg"] for r in pts]
            axes[0, j].plot(f, np.where(np.isfinite(gm), gm, np.nan), "o-", label=p)
            axes[1, j].plot(f, pm, "o-", label=p)
        axes[0, j].set_title(f"{loop}: upper gain margin")
        axes[1, j].set_title(f"{loop}: phase margin")
        axes[0, j].set_ylabel("gain margin [dB]")
        axes[1, j].set_ylabel("phase margin [deg]")
        axes[1, j].set_xlabel("parameter / nominal [-]")
        for ax in axes[:, j]:
            ax.axvline(1.0, color="0.6", lw=0.8)
            ax.grid(True, alpha=0.3)
            ax.legend(fontsize=8)
    fig.suptitle(title or "Margins as one parameter varies (the controller on its nominal design)")
    fig.tight_layout()
    return fig
