"""The default blueprint of a Rerun recording: one tab per controller, each panel's y-range on the
steady band of its quantity (see :mod:`flexarm_mj.visuals.rerun_log` for the entity layout and
:func:`flexarm_mj.visuals.rerun_log.write_recording`, which computes the bands).

Why the plots carry no legend: in Rerun 0.41 a time-series legend is drawn inside the plot, in a
corner, and with two engines × four quantities it covers a quarter to a third of a panel and clips
its last entries. Each panel's title names its colours instead (one hue per quantity, the analytic
engine thick, MuJoCo thin and lighter on top), the numbers a legend carried (peaks and their times,
the window maxima) are in the ``figures`` text panel beside the plots, and hovering a trace still
shows its full name.
"""

from __future__ import annotations

import math
from typing import Iterable

__all__ = ["HUE_NAMES", "axis_range", "blueprint", "colour_key"]

#: The names of :data:`flexarm_mj.visuals.rerun_log.HUES`, in the panel titles.
HUE_NAMES = ("blue", "orange", "green", "red")
#: Most labelled grid steps an axis may hold (see :func:`axis_range`).
MAX_STEPS = 7
#: The margin of an axis beyond its outer labelled grid lines, as a fraction of their distance.
EDGE = 0.06


#: Rows of the left column, most important first: the first :data:`LEFT_ROWS` present are drawn
#: there (in the order errors, speed, difference, currents, voltages, velocity errors), the others
#: become tabs after the figures and parameters on the right. Four rows leave each plot ~150 px high on a
#: 1000 px window: enough for the viewer to label every 10^k grid line of :func:`axis_range`.
ROW_PRIORITY = ("errors", "currents", "voltages", "speed", "diff", "velocity")
LEFT_ROWS = 4


def colour_key(names: Iterable[str], hues: Iterable[int]) -> str:
    """``"e1 blue, e3 orange"``: the colour of each series of a panel, for its title."""
    return ", ".join(f"{n} {HUE_NAMES[h % len(HUE_NAMES)]}" for n, h in zip(names, hues))


def axis_range(lo: float, hi: float) -> tuple[float, float]:
    """A y-range around the steady band [lo, hi]: its grid ends are multiples of a power of ten s
    with 2 to :data:`MAX_STEPS` steps of s between them, and the range reaches :data:`EDGE` of its
    height beyond them. Why: the viewer labels only power-of-ten grid lines, at least ~22 px apart
    (a panel ~130 px high labels seven steps), and drops a label that sits on the panel's edge. A flat
    band gets ±2 % of its magnitude before rounding; the band fills at least ~15 % of the range."""
    pad = max(0.05 * (hi - lo), 0.02 * max(abs(lo), abs(hi)), 1e-12)
    a, b = lo - pad, hi + pad
    big = 10.0 ** math.ceil(math.log10(b - a))
    for step in (big / 10, big):
        n = math.ceil(b / step - 1e-9) - math.floor(a / step + 1e-9)
        if 2 <= n <= MAX_STEPS or step == big:
            a, b = math.floor(a / step + 1e-9) * step, math.ceil(b / step - 1e-9) * step
            if n < 2:     # one step holds the band: add the one on the side the band leans to
                a, b = (a - step, b) if lo + hi < a + b else (a, b + step)
            m = EDGE * (b - a)
            return float(a - m), float(b + m)


def _controller_tab(c: str, engines: list[str], with_video: bool, band: dict, with_diff: bool,
                    free_link2: bool = False, eye=None, time_axis=None):
    import rerun.blueprint as rrb

    two = len(engines) > 1
    style = " · analytic thick, MuJoCo thin light" if two else ""
    hidden = rrb.PlotLegend(visible=False)

    def paths(kind, ks):
        return [f"+ /{kind}/{c}/{g}/{k}" for g in engines for k in ks]

    def rng(b):   # a scalar: ± the steady maximum; a pair: the steady band; both rounded by axis_range
        if b is None:
            return None
        lo, hi = b if isinstance(b, tuple) else (-b, b)
        return rrb.ScalarAxis(range=axis_range(lo, hi)) if hi > lo or lo else None

    def box(tag):
        return [f"+ /window/{c}/{tag}_hi", f"+ /window/{c}/{tag}_lo"]

    def plot(name, contents, axis=None, origin="/"):
        return rrb.TimeSeriesView(name=f"{c}: {name}", origin=origin, contents=contents, axis_y=axis,
                                  axis_x=time_axis, plot_legend=hidden)

    window = band.get("window")
    wtxt = f"grey box: metric window [{window[0]:g}, {window[1]:g}] s" if window else "grey box: metric window"
    pe, ve = (["e1", "e5"], ["e2", "e6"]) if free_link2 else (["e1", "e3", "e5", "e7"], ["e2", "e4", "e6", "e8"])
    hue = {f"e{k + 1}": k // 2 for k in range(8)}
    if band.get("split"):     # link errors ≪ motor-side errors: each on its own scale
        links, motors_e = pe[:len(pe) // 2], pe[len(pe) // 2:]
        count = band.get("count_urad")
        unit = f"[µrad], 1 count {count:.3g} µrad" if count else "[µrad]"
        el_axis, clipped = rng(band.get("el")), ""
        peak = band.get("el_peak")
        if el_axis is not None and peak is not None and peak > max(abs(v) for v in axis_range(-band["el"], band["el"])):
            clipped = f", start clipped (to {peak:.3g} µrad)"      # first: a narrow panel cuts its title's end
        first = rrb.Horizontal(
            plot(f"link errors{clipped} {colour_key(links, [hue[k] for k in links])} {unit}",
                 paths("errors_urad", links) + box("el"), el_axis),
            plot(f"{colour_key(motors_e, [hue[k] for k in motors_e])} [rad]: spring deflection",
                 paths("errors", motors_e) + box("em"), rng(band.get("em"))),
            column_shares=[1, 1])
    else:
        first = plot(f"position errors {colour_key(pe, [hue[k] for k in pe])} [rad]"
                     + (" (link 2 has no reference)" if free_link2 else "") + f"{style}; {wtxt}",
                     paths("errors", pe) + box("e"), rng(band.get("e")))
    rows = {"errors": first}     # in the order drawn; the left column holds LEFT_ROWS of them
    if free_link2:
        rows["speed"] = plot("link-2 speed dθ2/dt [rad/s] (window mean: figures)", paths("state", ["x4"]),
                             rng(band.get("s")))
    if with_diff:
        unit = band.get("diff_unit", ("µrad", 1e6))[0]
        rows["diff"] = plot(f"analytic − MuJoCo [{unit}]: {colour_key(['Δθ1', 'Δθ2', 'ΔθM1', 'ΔθM2'], range(4))}",
                            [f"+ /diff/{c}/**"], rng(band.get("diff")))
    rows["currents"] = plot(f"currents [A]: {colour_key(['i1', 'i2'], range(2))}{style} (peaks: figures)",
                            paths("current", ["i1", "i2"]) + box("i"), rng(band.get("i")))
    motors = band.get("motors", ())
    if motors:
        vs = [f"v{k + 1}" for k in motors]
        rows["voltages"] = plot(f"terminal voltages {' '.join(v.upper() for v in vs)} [V]: "
                                f"{colour_key([v.upper() for v in vs], motors)}{style} (peaks: figures)",
                                paths("voltage", vs) + box("u"), rng(band.get("u")))
    rows["velocity"] = plot(f"velocity errors [rad/s]: {colour_key(ve, [hue[k] for k in ve])}{style}",
                            paths("errors", ve), rng(band.get("v")))
    keep = sorted(rows, key=ROW_PRIORITY.index)[:LEFT_ROWS]
    left = [v for k, v in rows.items() if k in keep]
    behind = [v for k, v in rows.items() if k not in keep]     # tabs behind the figures, on the right
    right = [rrb.Spatial3DView(name=f"{c}: arm (MJCF geoms): {' | '.join(engines)}", origin=f"/arm/{c}",
                               eye_controls=eye)]
    if with_video:
        right.append(rrb.Spatial2DView(name=f"{c}: video", origin=f"/video/{c}"))
    right.append(rrb.Tabs(rrb.TextDocumentView(name=f"{c}: figures", origin=f"/figures/{c}"),
                          rrb.TextDocumentView(name="parameters", origin="/params"), *behind, active_tab=0))
    return rrb.Horizontal(rrb.Vertical(*left, row_shares=[3] + [2] * (len(left) - 1)),
                          rrb.Vertical(*right, row_shares=[2, 3, 4] if with_video else [1, 1]),
                          column_shares=[3, 2], name=c)


def blueprint(controllers: Iterable[str], with_video: bool = False, *, engines: Iterable[str] = ("analytic", "mujoco"),
              bands: dict | None = None, window: tuple[float, float] | None = None, free_link2: bool = False,
              eye=None):
    """One tab per controller, from the steady figures ``bands[c]`` over the metric ``window`` [s].

    Left, one panel a row, every one on the time axis of the whole run (``bands[c]["t_end"]`` [s])
    and without a legend (module docstring), each y-range a steady band rounded by
    :func:`axis_range` (the start-up transient leaves the axis): the position errors (y on ±
    ``bands[c]["e"]``, the steady maximum [rad]; the metric window marked) — or, when
    ``bands[c]["split"]`` (the link errors are far below the motor-side ones, as in a lab run), the
    link errors in µrad (± ``"el"``, with the encoder count ``"count_urad"``) beside the motor-side
    errors, the spring deflection, in rad (``"em"`` = (min, max)); the link-2 speed (``free_link2``, case 3:
    link 2 has no reference, so only link 1 and motor 1 have errors; y on the steady band
    ``"s"`` [rad/s]); the engine difference (two engines only; in ``"diff_unit"`` = (name, per rad),
    y on ``"diff"``); the currents (y on the steady
    band ``"i"`` = (min, max) [A], :func:`axis_range`); the terminal voltages of the motors
    ``"motors"`` that have them (y on ``"u"`` [V]); the velocity errors (± ``"v"`` [rad/s]). Only
    the first :data:`LEFT_ROWS` of :data:`ROW_PRIORITY` stay on the left, the others become tabs.
    Right: the 3D arms (seen from ``eye``, :func:`flexarm_mj.visuals.rerun_arm.arm_eye`),
    the video, and the figures (peaks, window maxima: ``/figures/{c}``) in a tab before the
    parameters. The time panel selects ``window`` and follows the end of the recording.
    """
    import rerun.blueprint as rrb

    engines = list(engines)
    t_end = max([b.get("t_end", 0.0) for b in (bands or {}).values()] + [0.0])
    time_axis = None
    if t_end > 0:     # a margin on both sides, so that the last tick label (the run's end) is not cut
        time_axis = rrb.TimeAxis(view_range=rrb.TimeRange(start=rrb.TimeRangeBoundary.absolute(seconds=-0.01 * t_end),
                                                          end=rrb.TimeRangeBoundary.absolute(seconds=1.05 * t_end)))
    tabs = [_controller_tab(c, engines, with_video, (bands or {}).get(c, {}), {"analytic", "mujoco"} <= set(engines),
                            free_link2, eye, time_axis)
            for c in controllers]
    sel = None
    if window is not None:
        from rerun.blueprint.components import AbsoluteTimeRange

        sel = AbsoluteTimeRange(min=int(round(window[0] * 1e9)), max=int(round(window[1] * 1e9)))
    panel = rrb.TimePanel(timeline="time", play_state="following", time_selection=sel, state="collapsed")
    return rrb.Blueprint(rrb.Tabs(*tabs, active_tab=0), panel, collapse_panels=True)
