"""The default blueprint of a Rerun recording: one tab per controller, each panel's y-range on the
steady band of its quantity (see :mod:`flexarm_mj.rerun_log` for the entity layout and
:func:`flexarm_mj.rerun_log.write_recording`, which computes the bands)."""

from __future__ import annotations

import math
from typing import Iterable

__all__ = ["BAND_MARGIN", "axis_range", "blueprint"]

#: How far beyond the steady maximum the error panels' y-ranges reach (the Must-show bound is 10×).
BAND_MARGIN = 1.6


def axis_range(lo: float, hi: float) -> tuple[float, float]:
    """A y-range around the steady band [lo, hi] whose ends are multiples of a power of ten s with
    2–5 steps of s between them: the viewer labels only power-of-ten grid lines ~25 px apart, so a
    panel ~120 px high shows at least two labelled values. A flat band gets ±2 % of its magnitude
    before rounding; the band fills at least ~15 % of the range."""
    pad = max(0.05 * (hi - lo), 0.02 * max(abs(lo), abs(hi)), 1e-12)
    a, b = lo - pad, hi + pad
    big = 10.0 ** math.ceil(math.log10(b - a))
    for step in (big / 10, big):
        n = math.ceil(b / step - 1e-9) - math.floor(a / step + 1e-9)
        if 2 <= n <= 5 or step == big:
            a, b = math.floor(a / step + 1e-9) * step, math.ceil(b / step - 1e-9) * step
            if n < 2:     # one step holds the band: add the one on the side the band leans to
                a, b = (a - step, b) if lo + hi < a + b else (a, b + step)
            return float(a), float(b)


def _controller_tab(c: str, engines: list[str], with_video: bool, band: dict, with_diff: bool,
                    free_link2: bool = False, eye=None):
    import rerun.blueprint as rrb

    def paths(kind, ks):
        return [f"+ /{kind}/{c}/{g}/{k}" for g in engines for k in ks]

    def axis(key):    # a scalar: ± BAND_MARGIN × the steady maximum; a pair: the steady band (axis_range)
        b = band.get(key)
        if isinstance(b, tuple):
            return rrb.ScalarAxis(range=axis_range(*b)) if b[1] > b[0] or b[0] else None
        return rrb.ScalarAxis(range=(-BAND_MARGIN * b, BAND_MARGIN * b)) if b else None

    def box(tag):
        return [f"+ /window/{c}/{tag}_hi", f"+ /window/{c}/{tag}_lo"]

    pe, ve = (["e1", "e5"], ["e2", "e6"]) if free_link2 else (["e1", "e3", "e5", "e7"], ["e2", "e4", "e6", "e8"])
    left = [rrb.TimeSeriesView(name=f"{c}: position errors {' '.join(pe)} [rad]"
                               + (" (link 2 has no reference)" if free_link2 else ""), origin="/",
                               contents=paths("errors", pe) + box("e"), axis_y=axis("e"))]
    vel = rrb.TimeSeriesView(name=f"{c}: velocity errors {' '.join(ve)} [rad/s]", origin="/",
                             contents=paths("errors", ve), axis_y=axis("v"))
    if free_link2:
        left.append(rrb.TimeSeriesView(name=f"{c}: link-2 speed dθ2/dt [rad/s] (window mean in the legend)",
                                       origin="/", contents=paths("state", ["x4"]), axis_y=axis("s")))
    if with_diff:
        left.append(rrb.TimeSeriesView(name=f"{c}: analytic − MuJoCo, θ1 θ2 θM1 θM2 [µrad]", origin=f"/diff/{c}"))
    left.append(rrb.TimeSeriesView(name=f"{c}: currents i1 i2 [A] (peaks in the legend)", origin="/",
                                   contents=paths("current", ["i1", "i2"]) + box("i"), axis_y=axis("i")))
    motors = band.get("motors", ())
    if motors:
        vs = [f"v{k + 1}" for k in motors]
        left.append(rrb.TimeSeriesView(name=f"{c}: terminal voltages {' '.join(v.upper() for v in vs)} [V] "
                                       "(peaks in the legend)", origin="/", contents=paths("voltage", vs) + box("u"),
                                       axis_y=axis("u")))
    else:
        left.append(vel)
    right = [rrb.Spatial3DView(name=f"{c}: arm (MJCF geoms): {' | '.join(engines)}", origin=f"/arm/{c}",
                               eye_controls=eye)]
    if with_video:
        right.append(rrb.Spatial2DView(name=f"{c}: video", origin=f"/video/{c}"))
    params = rrb.TextDocumentView(name="parameters", origin="/params")
    # with a voltage panel the left column is full: velocity errors go behind the parameters (a tab)
    right.append(rrb.Tabs(params, vel, active_tab=0) if motors else params)
    shares = ([3] + [2] * (len(left) - 1))[:len(left)] if motors else ([3] + [2] * (len(left) - 2) + [1])[:len(left)]
    return rrb.Horizontal(rrb.Vertical(*left, row_shares=shares),
                          rrb.Vertical(*right, row_shares=[2, 2, 1] if with_video else [3, 1]),
                          column_shares=[3, 2], name=c)


def blueprint(controllers: Iterable[str], with_video: bool = False, *, engines: Iterable[str] = ("analytic", "mujoco"),
              bands: dict | None = None, window: tuple[float, float] | None = None, free_link2: bool = False,
              eye=None):
    """One tab per controller, from the steady figures ``bands[c]`` over the metric ``window`` [s].

    Left: position errors (y on ± :data:`BAND_MARGIN` × ``bands[c]["e"]``, the steady maximum
    [rad]; the metric window marked), the engine difference [µrad] (two engines only), currents (y
    on the steady band ``bands[c]["i"]`` = (min, max) [A], :func:`axis_range`), velocity errors (±
    :data:`BAND_MARGIN` × ``bands[c]["v"]`` [rad/s]). Right: the 3D arms (seen from ``eye``,
    :func:`flexarm_mj.rerun_arm.arm_eye`), the video and the parameter table. The time panel selects ``window`` and
    follows the end of the recording. ``free_link2`` (case 3: link 2 has no reference): position
    and velocity errors of link 1 and motor 1 only, and a panel of the link-2 speed (y on the
    steady band ``bands[c]["s"]`` [rad/s]). ``bands[c]["motors"]`` (motor indices 0, 1 that have
    voltages): a panel of their terminal voltages below the currents (y on the steady band
    ``bands[c]["u"]`` [V], the metric window marked), and the velocity errors in a tab behind the
    parameters.
    """
    import rerun.blueprint as rrb

    engines = list(engines)
    tabs = [_controller_tab(c, engines, with_video, (bands or {}).get(c, {}), {"analytic", "mujoco"} <= set(engines),
                            free_link2, eye)
            for c in controllers]
    sel = None
    if window is not None:
        from rerun.blueprint.components import AbsoluteTimeRange

        sel = AbsoluteTimeRange(min=int(round(window[0] * 1e9)), max=int(round(window[1] * 1e9)))
    panel = rrb.TimePanel(timeline="time", play_state="following", time_selection=sel, state="collapsed")
    return rrb.Blueprint(rrb.Tabs(*tabs, active_tab=0), panel, collapse_panels=True)
