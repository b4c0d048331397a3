"""A :class:`~.loop.LoopAnalysis` as a Markdown report and two figures (Bode per loop, poles).

Data in, text and matplotlib figures out: the command line (:mod:`flexarm_mj.cli.analyze`) writes
them (atomically) and nothing here touches the file system.
"""

from __future__ import annotations

import math

import numpy as np

from flexarm_mj.analysis.loop import LOOPS, LoopAnalysis
from flexarm_mj.analysis.loop_margins import frequency_response
from flexarm_mj.control.targets import LAB_TARGETS, LoopTargets

__all__ = ["report_markdown", "verdicts", "fast_mode", "bode_time", "bode_data", "bode_figure", "poles_figure",
           "margin_rows", "margin_table"]


def _f(v, spec=".4g"):
    if isinstance(v, float) and math.isinf(v):
        return "+inf" if v > 0 else "−inf"
    if isinstance(v, float) and math.isnan(v):
        return "n/a"
    return format(v, spec)


def _lab_period() -> float:
    """The lab loop's default sample period [s] (:class:`~flexarm_mj.control.digital.DigitalLoop`'s rate),
    the yardstick of a continuous loop's delay margin in samples."""
    import dataclasses

    from flexarm_mj.control.digital import DigitalLoop

    return 1.0 / next(f.default for f in dataclasses.fields(DigitalLoop) if f.name == "rate")


def verdicts(r: LoopAnalysis, targets: LoopTargets = LAB_TARGETS) -> list[str]:
    """Every margin of ``r`` that misses ``targets`` (default: the lab design's,
    :data:`~flexarm_mj.control.targets.LAB_TARGETS`), one sentence each with its value and the
    target; an unstable loop first. Empty when every margin meets its target.

    Per motor: the phase margin, the gain margin on each finite side (the lower one is a gain
    reduction, negative dB), the delay margin in samples (a continuous loop's in samples of the lab
    loop's default period, since a computer would have to run it), the peak sensitivity Ms; then the
    disk margin α of both motors at once. A continuous loop's crossover above the Nyquist frequency
    of that period is named too: no 1 kHz loop can implement it."""
    out = [] if r.stable else ["the closed loop is UNSTABLE (a pole outside the stability region)"]
    h = r.period if r.discrete else _lab_period()
    per = "" if r.discrete else f" of the {1 / h:g} Hz lab loop"
    for name in LOOPS:
        m = r.margins[name]
        lo, hi = m["gain_db"]
        if m["phase_deg"] < targets.phase_margin_deg:
            out.append(f"{name}: phase margin {m['phase_deg']:.1f}° < {targets.phase_margin_deg:g}°")
        if math.isfinite(hi) and hi < targets.gain_margin_db:
            out.append(f"{name}: upper gain margin {hi:.2f} dB < {targets.gain_margin_db:g} dB")
        if math.isfinite(lo) and -lo < targets.gain_margin_db:
            out.append(f"{name}: lower gain margin {lo:.2f} dB > −{targets.gain_margin_db:g} dB")
        d = m["delay_s"] / h
        if d < targets.delay_margin_samples:
            out.append(f"{name}: delay margin {_f(m['delay_s'] * 1e3, '.3g')} ms = {_f(d, '.3g')} samples{per} "
                       f"< {targets.delay_margin_samples:g} samples")
        if r.sensitivity_peak[name] > targets.ms_max:
            out.append(f"{name}: peak sensitivity Ms {r.sensitivity_peak[name]:.2f} > {targets.ms_max:g}")
        fc = m["crossover_hz"]
        if not r.discrete and math.isfinite(fc) and fc > 0.5 / h:
            out.append(f"{name}: crossover {fc:.3g} Hz, above the {0.5 / h:g} Hz Nyquist frequency{per}")
    disk = r.margins["disk"]
    if disk["alpha"] < targets.disk_alpha:
        out.append(f"disk margin α {disk['alpha']:.3f} < {targets.disk_alpha:g} (gain ±{abs(disk['gain_db'][1]):.2f} dB, "
                   f"phase ±{disk['phase_deg']:.1f}° together)")
    return out


def fast_mode(r: LoopAnalysis, md) -> float | None:
    """|z| of a sampled loop's mode whose s = ln(z)/h lies beyond the Nyquist frequency (a pole near
    z = 0: it decays by |z| each sample, and its "frequency" has no meaning); None otherwise."""
    if not r.discrete or md.frequency_hz <= 0.5 / r.period:
        return None
    return float(abs(np.exp(md.pole * r.period)))


def bode_time(r: LoopAnalysis, loop: str) -> LoopAnalysis:
    """The analysis :func:`bode_figure` draws for ``loop``: with frozen times, the time of its
    smallest phase margin (the margins table gives the worst of each margin over all times)."""
    return min(r.frozen, key=lambda x: x.margins[loop]["phase_deg"]) if r.frozen else r


def report_markdown(r: LoopAnalysis, title: str | None = None) -> str:
    """The analysis as Markdown: the verdicts against :data:`~flexarm_mj.control.targets.LAB_TARGETS`
    first, then the setting, margins per loop, modes, notes."""
    kind = f"discrete, h = {r.period * 1e3:g} ms" if r.discrete else "continuous"
    t = LAB_TARGETS
    found = verdicts(r)
    head = (f"Against the lab design's targets (phase margin ≥ {t.phase_margin_deg:g}°, gain margin ≥ "
            f"{t.gain_margin_db:g} dB, delay margin ≥ {t.delay_margin_samples:g} samples, Ms ≤ {t.ms_max:g}, "
            f"disk α ≥ {t.disk_alpha:g}; `flexarm_mj/control/targets.py`):")
    lines = [f"# Loop analysis: {r.controller} on {r.case}" if title is None else f"# {title}", "",
             "## Verdict", "", head + (f" **{len(found)} missed**" if found else " **every margin met**"), ""]
    lines += [f"- {v}" for v in found] + ([""] if found else [])
    lines += ["## Setting", "",
             f"- loop: {kind}; closed loop {'stable' if r.stable else 'UNSTABLE'}",
             f"- linearised at t = {', '.join(f'{t:.4g}' for t in r.at)} s"
             + (" (frozen times; margins: the worst over them)" if r.frozen else ""),
             "- operating state x = [" + ", ".join(f"{v:.6g}" for v in r.x_op) + "] [rad, rad/s]",
             "- current there u = [" + ", ".join(f"{v:.4g}" for v in r.u_op) + "] A",
             "- each loop broken at that motor's plant input (current command), the other loop closed;"
             " sign convention u = K e + …, e = x_ref − x", "",
             "## Margins", "",
             *([f"The worst of each margin over the frozen times. `bode.png` draws each loop at its time of smallest "
                f"phase margin ({', '.join(f'{n} t = {bode_time(r, n).at[0]:.4g} s' for n in LOOPS)}), with that "
                "time's gain margins (see the frozen-times table).", ""] if r.frozen else []),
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
    fast = []
    for md in r.modes:
        z = fast_mode(r, md)
        if z is not None:
            fast.append((z, md))
            continue
        lines.append(f"| {md.frequency_hz:.4g} | {md.damping:.4f} | {md.group} | {md.pole.real:.5g} "
                     f"{'+' if md.pole.imag >= 0 else '−'} {abs(md.pole.imag):.5g}j |")
    if fast:
        lines += ["", f"Fast modes (poles near z = 0, beyond the {0.5 / r.period:g} Hz Nyquist frequency: each decays "
                      "by |z| per sample; no frequency is meaningful for them):", "",
                  "| \\|z\\| | dominant group |", "|---|---|"]
        lines += [f"| {z:.3g} | {md.group} |" for z, md in sorted(fast, key=lambda p: -p[0])]
    if r.discrete:
        lines += ["", f"max |z| = {np.max(np.abs(r.poles_z)):.6f} "
                      + ("(inside the unit circle: stable)" if r.stable else "(UNSTABLE)")]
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
        one = bode_time(r, name)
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
        # one short line each, so that the two panels' titles neither overlap nor run off the figure
        when = "\n(its smallest PM; analysis.md: worst over all times)" if r.frozen else ""
        am.set_title(f"{name} at t = {one.at[0]:.4g} s: broken at motor {j + 1}'s current{when}\n({text} at this time)",
                     fontsize=9)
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


#: The smallest y-span of a robustness panel [dB for gain, deg for phase]: a 0.2° change drawn over
#: the full height would read as a large one.
MIN_SPAN = {"gain": 6.0, "phase": 20.0}


def robustness_figure(rows: list[dict], title: str = "", targets: LoopTargets = LAB_TARGETS):
    """The rows of :func:`~.loop_robustness.robustness`: per motor, the upper gain margin [dB] and the
    phase margin [deg] against each parameter's factor (one line per parameter, each its own marker
    and dash so that lines on top of each other still show; a point the perturbed loop has no
    analysis for, or an unstable one, is left out). The y-axis comes from the data, at least
    :data:`MIN_SPAN` tall; the target (``targets``) is a red line when it falls inside, else the
    panel's title says where it lies. The legend sits below the panels, outside the data."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(2, len(LOOPS), figsize=(11, 7.0), sharex=True, squeeze=False)
    params = list(dict.fromkeys(r["parameter"] for r in rows))
    styles = [("o", "-", 9), ("s", "--", 7), ("^", ":", 6), ("D", "-.", 5), ("v", (0, (5, 1)), 5)]
    for j, loop in enumerate(LOOPS):
        data = {0: [], 1: []}
        for k, p in enumerate(params):
            pts = [r for r in rows if r["parameter"] == p and "error" not in r and r["stable"]]
            f = [r["factor"] for r in pts]
            gm = np.array([r["margins"][loop]["gain_db"][1] for r in pts], float)
            pm = np.array([r["margins"][loop]["phase_deg"] for r in pts], float)
            mk, ls, ms = styles[k % len(styles)]
            for i, v in ((0, np.where(np.isfinite(gm), gm, np.nan)), (1, pm)):
                axes[i, j].plot(f, v, marker=mk, ls=ls, ms=ms, lw=1.6, mfc="none" if k else None, label=p,
                                zorder=3 + k)      # the hollow, dashed ones over the filled first
                data[i] += [x for x in v if np.isfinite(x)]
        for i, (kind, name, unit, target) in enumerate((("gain", "upper gain margin", "dB", targets.gain_margin_db),
                                                        ("phase", "phase margin", "deg", targets.phase_margin_deg))):
            ax = axes[i, j]
            note = ""
            if data[i]:
                lo, hi = min(data[i]), max(data[i])
                mid, half = 0.5 * (lo + hi), max(0.5 * (hi - lo) * 1.15, 0.5 * MIN_SPAN[kind])
                ax.set_ylim(mid - half, mid + half)
                if mid - half <= target <= mid + half:
                    ax.axhline(target, color="C3", lw=1.2, ls=(0, (6, 3)), label="target")
                else:
                    note = f" (target ≥ {target:g} {unit}: {'above' if target > mid else 'below'} the axis)"
            ax.set_title(f"{loop}: {name}{note}", fontsize=9)
            ax.set_ylabel(f"{name} [{unit}]")
            ax.axvline(1.0, color="0.6", lw=0.8)
            ax.grid(True, alpha=0.3)
        axes[1, j].set_xlabel("parameter / nominal [-]")
    handles, labels = axes[0, 0].get_legend_handles_labels()
    for ax in axes.flat:      # the target line, wherever it was drawn
        for h, lab in zip(*ax.get_legend_handles_labels()):
            if lab not in labels:
                handles.append(h)
                labels.append(lab)
    fig.legend(handles, [f"margin with {lab} varied" if lab in params else f"the lab design's {lab}" for lab in labels],
               loc="lower center", ncol=len(labels), fontsize=9, frameon=False)
    fig.suptitle(title or "Margins as one parameter varies (the controller on its nominal design)")
    fig.tight_layout(rect=(0, 0.05, 1, 1))
    return fig
