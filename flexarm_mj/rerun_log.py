"""Rerun recordings of runs, with a default blueprint a person reads at a glance.

Entity layout (``{c}`` controller, ``{g}`` engine), all on the ``time`` timeline (duration, s)::

    errors/{c}/{g}/e1..e8       e = x̃ − x                                   [rad, rad/s]
    window/{c}/e_hi, e_lo       ± steady max |e1,e3,e5,e7| drawn over the metric window  [rad]
    window/{c}/i_hi, i_lo       ± steady max |i| drawn over the metric window            [A]
    diff/{c}/dtheta1..4         θ(analytic) − θ(MuJoCo) of θ1, θ2, θM1, θM2 on the analytic grid  [µrad]
    reference/{c}/x1..x8        x̃                                           [rad, rad/s]
    state/{c}/{g}/x1..x8        x                                            [rad, rad/s]
    current/{c}/{g}/i1, i2      motor currents (legend: peak |i| and its time)  [A]
    arm/{c}/{g}/{body}          Transform3D of each MuJoCo body (world pose, m) at the video frame times;
    arm/{c}/{g}/{body}/{geom}   the MJCF's own geoms (type, size, local pose, colour from MuJoCo)
    video/{c}                   AssetVideo (AV1 MP4) + VideoFrameReference (with --render)
    params                      TextDocument (static): parameter table and run settings

Colours: e1/e3/e5/e7 (and e2/e4/e6/e8, i1/i2, Δθ1..4) have one hue each (:data:`HUES`); the
analytic engine is drawn full-colour and thick, MuJoCo lighter and thin on top of it (:func:`series_color`).
Open a recording with ``rerun renders/<name>.rrd``.
"""

from __future__ import annotations

import json
import os
from pathlib import Path
from typing import Iterable

import numpy as np

from .fileio import atomic_path
from .names import POS, VEL
from .params import BOUNDS
from .result import SimResult
from .rerun_arm import log_arm, time_column

__all__ = ["write_recording", "blueprint", "series_color", "steady_band", "engine_difference", "HUES",
           "ENGINE_STYLE", "DIFF_SCALE", "time_column", "free_link2", "log_errors", "log_difference", "log_current", "log_arm", "log_video",
           "log_params"]

#: One hue per quantity index 0..3 (θ1, θ2, θM1, θM2 and their velocities; i1, i2 use 0, 1) [RGB].
HUES = ([31, 119, 180], [255, 127, 14], [44, 160, 44], [214, 39, 40])
#: Per engine: (fraction mixed towards white, line width [ui points]).
ENGINE_STYLE = {"analytic": (0.0, 3.0), "mujoco": (0.55, 1.2)}
#: The difference panel's unit: µrad per rad.
DIFF_SCALE = 1e6
#: How far beyond the steady maximum the y-ranges reach (the Must-show bound is 10×).
BAND_MARGIN = 1.6
_ERR_NAMES = ["e1 θ1", "e2 θ̇1", "e3 θ2", "e4 θ̇2", "e5 θM1", "e6 θ̇M1", "e7 θM2", "e8 θ̇M2"]
_THETA = ["θ1", "θ2", "θM1", "θM2"]


def series_color(hue: int, engine: str) -> list[int]:
    """RGB of quantity ``hue`` (0..3) for ``engine``: the hue itself, lightened for MuJoCo."""
    mix = ENGINE_STYLE.get(engine, (0.3, 2.0))[0]
    return [int(round(c + mix * (255 - c))) for c in HUES[hue % len(HUES)]]


def _width(engine: str) -> float:
    return ENGINE_STYLE.get(engine, (0.3, 2.0))[1]


def _scalars(rec, path: str, t: np.ndarray, values: np.ndarray) -> None:
    import rerun as rr

    rec.send_columns(path, indexes=[time_column(t)], columns=rr.Scalars.columns(scalars=np.asarray(values, float)))


def _style(rec, path: str, name: str, color, width: float = 1.5, aggregate: bool = True) -> None:
    import rerun as rr

    policy = None if aggregate else rr.components.AggregationPolicy.Off
    rec.log(path, rr.SeriesLines(names=name, colors=color, widths=width, aggregation_policy=policy), static=True)


def steady_band(results: list[SimResult], values, window: tuple[float, float]) -> float:
    """Largest |value| over ``window`` [s] across ``results``; ``values(r)`` gives an (N, k) array."""
    amp = 0.0
    for r in results:
        m = (r.t >= window[0]) & (r.t <= window[1])
        if m.any():
            amp = max(amp, float(np.max(np.abs(values(r)[m]))))
    return amp


def log_errors(rec, r: SimResult) -> None:
    """errors/{controller}/{engine}/e1..e8 [rad, rad/s]."""
    base = f"errors/{r.controller}/{r.engine}"
    E = r.error
    for k in range(8):
        _style(rec, f"{base}/e{k + 1}", f"{_ERR_NAMES[k]} · {r.engine}", series_color(k // 2, r.engine),
               _width(r.engine))
        _scalars(rec, f"{base}/e{k + 1}", r.t, E[:, k])


def log_reference(rec, r: SimResult) -> None:
    """reference/{controller}/x1..x8 (logged once per controller)."""
    for k in range(8):
        _style(rec, f"reference/{r.controller}/x{k + 1}", f"x̃{k + 1}", [120, 120, 120], 1.0)
        _scalars(rec, f"reference/{r.controller}/x{k + 1}", r.t, r.x_ref[:, k])


def log_state(rec, r: SimResult) -> None:
    """state/{controller}/{engine}/x1..x8."""
    for k in range(8):
        p = f"state/{r.controller}/{r.engine}/x{k + 1}"
        _style(rec, p, f"x{k + 1} · {r.engine}", series_color(k // 2, r.engine), _width(r.engine))
        _scalars(rec, p, r.t, r.x[:, k])


def log_current(rec, r: SimResult) -> None:
    """current/{controller}/{engine}/i1, i2 [A]; the legend names carry the peak |i| and its time."""
    for k in range(2):
        p = f"current/{r.controller}/{r.engine}/i{k + 1}"
        j = int(np.argmax(np.abs(r.current[:, k])))
        _style(rec, p, f"i{k + 1} · {r.engine} (peak {abs(r.current[j, k]):.3g} A at t = {r.t[j]:.3g} s)",
               series_color(k, r.engine), _width(r.engine))
        _scalars(rec, p, r.t, r.current[:, k])


def log_window(rec, controller: str, window: tuple[float, float], amp: float, what: str, unit: str) -> None:
    """window/{controller}/{what}_hi, _lo: the metric window drawn as a light box from −``amp`` to
    +``amp`` (the steady maximum) over ``window`` [s]: edges at t0 and t1, top and bottom at ±amp."""
    eps = 1e-4 * (window[1] - window[0])    # distinct times: the viewer averages samples at one time
    t = np.array([window[0], window[0] + eps, window[1] - eps, window[1]], float)
    for sign, tag in ((1.0, "hi"), (-1.0, "lo")):
        p = f"window/{controller}/{what}_{tag}"
        _style(rec, p, f"metric window [{window[0]:g}, {window[1]:g}] s, max |{what}| = {amp:.4g} {unit}"
               if tag == "hi" else f"metric window (−max |{what}|)", [200, 200, 200], 1.5, aggregate=False)
        _scalars(rec, p, t, sign * amp * np.array([0.0, 1.0, 1.0, 0.0]))


def engine_difference(a: SimResult, m: SimResult) -> np.ndarray:
    """θ1, θ2, θM1, θM2 of ``a`` minus those of ``m`` (interpolated onto ``a.t``), shape (N, 4) [rad]."""
    if a.t.shape == m.t.shape and np.array_equal(a.t, m.t):
        return a.x[:, POS] - m.x[:, POS]
    return a.x[:, POS] - np.column_stack([np.interp(a.t, m.t, m.x[:, k]) for k in POS])


def log_difference(rec, a: SimResult, m: SimResult) -> np.ndarray:
    """diff/{controller}/dtheta1..4 = (analytic − MuJoCo) × :data:`DIFF_SCALE` [µrad]; returns it (N, 4)."""
    d = engine_difference(a, m) * DIFF_SCALE
    for k in range(4):
        p = f"diff/{a.controller}/dtheta{k + 1}"
        _style(rec, p, f"Δ{_THETA[k]} = {a.engine} − {m.engine} (max |Δ| {np.max(np.abs(d[:, k])):.3g} µrad)",
               HUES[k], 3.0 if k < 2 else 1.2)   # θM1, θM2 thin over θ1, θ2 (they nearly coincide)
        _scalars(rec, p, a.t, d[:, k])
    return d


def log_video(rec, controller: str, mp4: Path, t0: float = 0.0) -> None:
    """video/{controller}: the MP4 as an asset and one frame reference per frame on ``time``."""
    import rerun as rr

    asset = rr.AssetVideo(path=str(mp4))
    rec.log(f"video/{controller}", asset, static=True)
    ts = asset.read_frame_timestamps_nanos()
    rec.send_columns(f"video/{controller}",
                     indexes=[rr.TimeColumn("time", duration=(ts + int(t0 * 1e9)).astype("timedelta64[ns]"))],
                     columns=rr.VideoFrameReference.columns_nanos(ts))


def params_markdown(results: list[SimResult], extra: dict | None = None) -> str:
    """The run description and parameter table (markdown) shown in the ``params`` panel."""
    r0 = results[0]
    lines = ["## Run", "", "| | |", "|---|---|", f"| case | {r0.case} |", f"| model | {r0.model} |",
             f"| controllers | {', '.join(dict.fromkeys(r.controller for r in results))} |",
             f"| engines | {', '.join(dict.fromkeys(r.engine for r in results))} |",
             f"| duration | {r0.t[-1] - r0.t[0]:g} s |", "", "## Parameters", "",
             "| name | value | unit |", "|---|---:|---|"]
    lines += [f"| {k} | {v:g} | {BOUNDS.get(k, (0, 0, ''))[2]} |" for k, v in r0.params.as_dict().items()]
    if extra:
        lines += ["", "## Settings", "", "| | |", "|---|---|"]
        lines += [f"| {k} | `{json.dumps(v, default=str)}` |" for k, v in extra.items()]
    return "\n".join(lines)


def log_params(rec, results: list[SimResult], extra: dict | None = None) -> None:
    """params: run description, parameter table and settings as a static markdown document."""
    import rerun as rr

    rec.log("params", rr.TextDocument(params_markdown(results, extra), media_type="text/markdown"), static=True)


def _controller_tab(c: str, engines: list[str], with_video: bool, e_amp: float | None, i_amp: float | None,
                    v_amp: float | None, with_diff: bool, free_link2: bool = False, s_amp: float | None = None):
    import rerun.blueprint as rrb

    def paths(kind, ks):
        return [f"+ /{kind}/{c}/{g}/{k}" for g in engines for k in ks]

    def axis(amp):
        return rrb.ScalarAxis(range=(-BAND_MARGIN * amp, BAND_MARGIN * amp)) if amp else None

    pe, ve = (["e1", "e5"], ["e2", "e6"]) if free_link2 else (["e1", "e3", "e5", "e7"], ["e2", "e4", "e6", "e8"])
    pos = rrb.TimeSeriesView(name=f"{c}: position errors {' '.join(pe)} [rad]"
                             + (" (link 2 has no reference)" if free_link2 else ""), origin="/",
                             contents=paths("errors", pe) + [f"+ /window/{c}/e_hi", f"+ /window/{c}/e_lo"],
                             axis_y=axis(e_amp))
    vel = rrb.TimeSeriesView(name=f"{c}: velocity errors {' '.join(ve)} [rad/s]", origin="/",
                             contents=paths("errors", ve), axis_y=axis(v_amp))
    cur = rrb.TimeSeriesView(name=f"{c}: currents i1 i2 [A] (peaks in the legend)", origin="/",
                             contents=paths("current", ["i1", "i2"]) + [f"+ /window/{c}/i_hi", f"+ /window/{c}/i_lo"], axis_y=axis(i_amp))
    left = [pos]
    if free_link2:
        left.append(rrb.TimeSeriesView(name=f"{c}: link-2 speed dθ2/dt [rad/s]", origin="/",
                                       contents=paths("state", ["x4"]), axis_y=axis(s_amp)))
    if with_diff:
        left.append(rrb.TimeSeriesView(name=f"{c}: analytic − MuJoCo, θ1 θ2 θM1 θM2 [µrad]", origin=f"/diff/{c}"))
    left += [cur, vel]
    right = [rrb.Spatial3DView(name=f"{c}: arm (MJCF geoms): {' | '.join(engines)}", origin=f"/arm/{c}")]
    if with_video:
        right.append(rrb.Spatial2DView(name=f"{c}: video", origin=f"/video/{c}"))
    right.append(rrb.TextDocumentView(name="parameters", origin="/params"))
    shares = ([3] + [2] * (len(left) - 2) + [1])[:len(left)]
    return rrb.Horizontal(rrb.Vertical(*left, row_shares=shares),
                          rrb.Vertical(*right, row_shares=[2, 2, 1] if with_video else [3, 1]),
                          column_shares=[3, 2], name=c)


def blueprint(controllers: Iterable[str], with_video: bool = False, *, engines: Iterable[str] = ("analytic", "mujoco"),
              e_amp: dict | None = None, i_amp: dict | None = None, v_amp: dict | None = None,
              window: tuple[float, float] | None = None, free_link2: bool = False, s_amp: dict | None = None):
    """One tab per controller: position errors (y on ± :data:`BAND_MARGIN` × ``e_amp[c]`` [rad], the
    metric window marked), the engine difference [µrad] (two engines only), currents (y on the
    steady band ``i_amp[c]`` [A]), velocity errors (``v_amp[c]`` [rad/s]); the 3D arms, the video and
    the parameter table. The time panel selects ``window`` [s] and follows the end of the recording.
    ``free_link2`` (case 3: link 2 has no reference): position and velocity errors of link 1 and
    motor 1 only, and a panel of the link-2 speed (y on ± ``s_amp[c]`` [rad/s])."""
    import rerun.blueprint as rrb

    engines = list(engines)
    tabs = [_controller_tab(c, engines, with_video, (e_amp or {}).get(c), (i_amp or {}).get(c),
                            (v_amp or {}).get(c), {"analytic", "mujoco"} <= set(engines), free_link2,
                            (s_amp or {}).get(c))
            for c in controllers]
    sel = None
    if window is not None:
        from rerun.blueprint.components import AbsoluteTimeRange

        sel = AbsoluteTimeRange(min=int(round(window[0] * 1e9)), max=int(round(window[1] * 1e9)))
    panel = rrb.TimePanel(timeline="time", play_state="following", time_selection=sel, state="collapsed")
    return rrb.Blueprint(rrb.Tabs(*tabs, active_tab=0), panel, collapse_panels=True)


def free_link2(case: str) -> bool:
    """True if link 2 has no reference in ``case`` (case 3: e3, e7 are −θ2, −θM2, not errors)."""
    from .cases import RegulateLink1Reference, get_case

    return isinstance(get_case(case).reference, RegulateLink1Reference)


def write_recording(path: str | os.PathLike, results: list[SimResult], videos: dict[str, Path] | None = None,
                    extra: dict | None = None, spawn: bool = False, *, window: tuple[float, float] | None = None,
                    arm_fps: float = 30.0) -> Path:
    """Write one ``.rrd`` holding every run of ``results`` (and ``videos``: controller → mp4), atomically.

    Parameters
    ----------
    path : path-like
        Destination ``.rrd``.
    results : list of SimResult
        Runs of one case (any controllers and engines).
    videos : dict, optional
        Controller name → MP4 path (AV1, as :func:`flexarm_mj.render.render_run` writes), on the same timeline.
    extra : dict, optional
        Settings logged with the parameters (``window_s`` is used as the metric window if ``window`` is None).
    spawn : bool
        Also open a viewer (needs a display).
    window : (float, float), optional
        Metric window [s] whose steady maxima set the y-ranges; default ``extra["window_s"]``, else the
        last quarter of the run.
    arm_fps : float
        Rate of the 3D arm poses [1/s].
    """
    import rerun as rr

    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    controllers = list(dict.fromkeys(r.controller for r in results))
    engines = list(dict.fromkeys(r.engine for r in results))
    t_end = float(max(r.t[-1] for r in results))
    window = tuple(window or (extra or {}).get("window_s") or (0.75 * t_end, t_end))
    e_amp, i_amp, v_amp, s_amp = {}, {}, {}, {}
    free = free_link2(results[0].case)
    pos, vel = ([0, 4], [1, 5]) if free else (POS, VEL)
    for c in controllers:
        rs = [r for r in results if r.controller == c]
        e_amp[c] = steady_band(rs, lambda r: r.error[:, pos], window)
        i_amp[c] = steady_band(rs, lambda r: r.current, window)
        v_amp[c] = steady_band(rs, lambda r: r.error[:, vel], window)
        s_amp[c] = steady_band(rs, lambda r: r.x[:, [3]], window)
    bp = blueprint(controllers, with_video=bool(videos), engines=engines, e_amp=e_amp, i_amp=i_amp, v_amp=v_amp,
                   window=window, free_link2=free, s_amp=s_amp)
    rec = rr.RecordingStream("flexarm_mj", recording_id=f"{results[0].case}-{path.stem}")
    reach = results[0].params.L1 + results[0].params.L2
    with atomic_path(path) as tmp:
        rec.save(str(tmp), default_blueprint=bp)
        log_params(rec, results, extra)
        for c in controllers:
            rs = [r for r in results if r.controller == c]
            log_reference(rec, rs[0])
            log_window(rec, c, window, e_amp[c], "e", "rad")
            log_window(rec, c, window, i_amp[c], "i", "A")
            for j, r in enumerate(rs):
                log_errors(rec, r)
                log_state(rec, r)
                log_current(rec, r)
                log_arm(rec, r, fps=arm_fps, offset=(2.4 * reach * (j - 0.5 * (len(rs) - 1)), 0.0, 0.0))
            a = [r for r in rs if r.engine == "analytic"]
            m = [r for r in rs if r.engine == "mujoco"]
            if a and m:
                log_difference(rec, a[0], m[0])
        for c, mp4 in (videos or {}).items():
            log_video(rec, c, Path(mp4))
        rec.flush()
        rec.disconnect()
    if spawn:
        rec2 = rr.RecordingStream("flexarm_mj")
        rec2.spawn(default_blueprint=bp)
        rec2.log_file_from_path(path)
    return path
