"""Rerun recordings of runs, with a default blueprint a person reads at a glance.

Entity layout (``{c}`` controller, ``{g}`` engine), all on the ``time`` timeline (duration, s)::

    errors/{c}/{g}/e1..e8       e = x̃ − x                                   [rad, rad/s]
    errors_urad/{c}/{g}/e1, e3  the link errors × 1e6, when they are far below the motor-side ones
                                (a lab run: ~1e-5 rad against a ~0.03 rad spring deflection)  [µrad]
    window/{c}/el_*, em_*       the metric window box of those two panels        [µrad, rad]
    figures/{c}                 TextDocument (static): per run the window maxima, peaks and their times
    window/{c}/e_hi, e_lo       ± steady max |e1,e3,e5,e7| drawn over the metric window  [rad]
    window/{c}/i_hi, i_lo       ± steady max |i| drawn over the metric window            [A]
    diff/{c}/dtheta1..4         θ(analytic) − θ(MuJoCo) of θ1, θ2, θM1, θM2 on the analytic grid  [µrad, or
                                nrad / prad when smaller: :func:`diff_unit`]
    reference/{c}/x1..x8        x̃                                           [rad, rad/s]
    state/{c}/{g}/x1..x8        x                                            [rad, rad/s]
    current/{c}/{g}/i1, i2      motor currents (series name, shown on hover: peak |i| and its time)  [A]
    voltage/{c}/{g}/v1, v2      motor terminal voltages, for runs that have them (lab runs, case 3's
                                ``voltage``; a motor whose voltage is not modelled, NaN, is left out)
                                (series name: peak |V| and its time)  [V]
    window/{c}/u_hi, u_lo       ± steady max |V| drawn over the metric window              [V]
    arm/{c}/{g}/{body}          Transform3D of each MuJoCo body (world pose, m) at the video frame times;
    arm/{c}/{g}/{body}/{geom}   the MJCF's own geoms (type, size, local pose, colour from MuJoCo)
    video/{c}                   AssetVideo (AV1 MP4) + VideoFrameReference (with --render)
    params                      TextDocument (static): parameter table and run settings

Colours: e1/e3/e5/e7 (and e2/e4/e6/e8, i1/i2, Δθ1..4) have one hue each (:data:`HUES`); the
analytic engine is drawn full-colour and thick, MuJoCo lighter and thin on top of it (:func:`series_color`);
the panel titles name the colours (the plots have no legend: :mod:`flexarm_mj.visuals.rerun_blueprint`).
Open a recording with ``rerun renders/<stem>.rrd`` (the names: ``python -m flexarm_mj.run --help``).
"""

from __future__ import annotations

import json
import os
from pathlib import Path

import numpy as np

from flexarm_mj.model.metrics import mean_link2_speed
from flexarm_mj.model.fileio import atomic_path
from flexarm_mj.names import POS, VEL
from flexarm_mj.model.params import BOUNDS
from flexarm_mj.model.result import SimResult
from flexarm_mj.visuals.rerun_arm import ARM_SPACING, arm_eye, log_arm, log_video, time_column
from flexarm_mj.visuals.rerun_blueprint import axis_range, blueprint

__all__ = ["write_recording", "series_color", "steady_band", "engine_difference", "HUES", "ENGINE_STYLE",
           "DIFF_SCALE", "free_link2", "log_errors", "log_difference", "log_current", "log_params", "log_voltage",
           "figures_markdown", "SPLIT_RATIO", "voltage_motors", "diff_unit", "steady_range"]

#: One hue per quantity index 0..3 (θ1, θ2, θM1, θM2 and their velocities; i1, i2 use 0, 1) [RGB].
HUES = ([31, 119, 180], [255, 127, 14], [44, 160, 44], [214, 39, 40])
#: Per engine: (fraction mixed towards white, line width [ui points]).
ENGINE_STYLE = {"analytic": (0.0, 3.0), "mujoco": (0.55, 1.2)}
#: µrad per rad: the unit of the link-error panel of a lab run and of the difference panel.
DIFF_SCALE = 1e6
#: The difference panel's units, coarsest first: the first in which the largest |Δ| is ≥ 1.
DIFF_UNITS = (("µrad", 1e6), ("nrad", 1e9), ("prad", 1e12))
#: The link errors get their own µrad panel when their steady maximum is below this fraction of the
#: motor-side errors' (one shared axis would draw them as a flat line).
SPLIT_RATIO = 0.1
#: Legend names (the viewer's font drops combining dots: dθ/dt, not θ̇).
_ERR_NAMES = ["e1 θ1", "e2 dθ1/dt", "e3 θ2", "e4 dθ2/dt", "e5 θM1", "e6 dθM1/dt", "e7 θM2", "e8 dθM2/dt"]
_THETA = ["θ1", "θ2", "θM1", "θM2"]


def series_color(hue: int, engine: str) -> list[int]:
    """RGB of quantity ``hue`` (0..3) for ``engine``: the hue itself, lightened for MuJoCo."""
    mix = ENGINE_STYLE.get(engine, (0.3, 2.0))[0]
    return [int(round(c + mix * (255 - c))) for c in HUES[hue % len(HUES)]]


def _envelope(engine: str) -> bool | str:
    """Aggregation of dense samples: the analytic engine as its min–max envelope (noise and peaks
    stay visible), the others averaged (a thin line on top, so the engines stay distinguishable)."""
    return "MinMax" if engine == "analytic" else True


def _width(engine: str) -> float:
    return ENGINE_STYLE.get(engine, (0.3, 2.0))[1]


def _scalars(rec, path: str, t: np.ndarray, values: np.ndarray) -> None:
    import rerun as rr

    rec.send_columns(path, indexes=[time_column(t)], columns=rr.Scalars.columns(scalars=np.asarray(values, float)))


def _style(rec, path: str, name: str, color, width: float = 1.5, aggregate: bool | str = True) -> None:
    """Legend name, colour and width of a series; ``aggregate``: True (the viewer's default averaging
    where samples are denser than pixels), False (off) or an AggregationPolicy name ("MinMax": the
    envelope, so that noise and peaks stay visible)."""
    import rerun as rr

    policy = None if aggregate is True else getattr(rr.components.AggregationPolicy, aggregate or "Off")
    rec.log(path, rr.SeriesLines(names=name, colors=color, widths=width, aggregation_policy=policy), static=True)


def steady_range(results: list[SimResult], values, window: tuple[float, float]) -> tuple[float, float]:
    """(min, max) of the finite values over ``window`` [s] across ``results``; ``values(r)`` gives an
    (N, k) array; (0, 0) when the window holds no sample."""
    lo, hi = np.inf, -np.inf
    for r in results:
        v = values(r)[(r.t >= window[0]) & (r.t <= window[1])]
        v = v[np.isfinite(v)]
        if v.size:
            lo, hi = min(lo, float(v.min())), max(hi, float(v.max()))
    return (lo, hi) if lo <= hi else (0.0, 0.0)


def steady_band(results: list[SimResult], values, window: tuple[float, float]) -> float:
    """Largest |value| over ``window`` [s] across ``results``; ``values(r)`` gives an (N, k) array."""
    amp = 0.0
    for r in results:
        m = (r.t >= window[0]) & (r.t <= window[1])
        if m.any():
            amp = max(amp, float(np.max(np.abs(values(r)[m]))))
    return amp


def log_errors(rec, r: SimResult, urad: tuple[int, ...] = ()) -> None:
    """errors/{controller}/{engine}/e1..e8 [rad, rad/s]; the state indices ``urad`` also as
    errors_urad/{controller}/{engine}/e{k+1} [µrad]."""
    base = f"errors/{r.controller}/{r.engine}"
    E = r.error
    for k in range(8):
        _style(rec, f"{base}/e{k + 1}", f"{_ERR_NAMES[k]} · {r.engine}", series_color(k // 2, r.engine),
               _width(r.engine))
        _scalars(rec, f"{base}/e{k + 1}", r.t, E[:, k])
    for k in urad:
        p = f"errors_urad/{r.controller}/{r.engine}/e{k + 1}"
        _style(rec, p, f"{_ERR_NAMES[k]} · {r.engine} [µrad]", series_color(k // 2, r.engine), _width(r.engine))
        _scalars(rec, p, r.t, E[:, k] * DIFF_SCALE)


def log_reference(rec, r: SimResult) -> None:
    """reference/{controller}/x1..x8 (logged once per controller)."""
    for k in range(8):
        _style(rec, f"reference/{r.controller}/x{k + 1}", f"x̃{k + 1}", [120, 120, 120], 1.0)
        _scalars(rec, f"reference/{r.controller}/x{k + 1}", r.t, r.x_ref[:, k])


def log_state(rec, r: SimResult, names: dict | None = None) -> None:
    """state/{controller}/{engine}/x1..x8; ``names`` (index 0..7 → series name) replaces "x{k} · engine"."""
    for k in range(8):
        p = f"state/{r.controller}/{r.engine}/x{k + 1}"
        _style(rec, p, (names or {}).get(k, f"x{k + 1} · {r.engine}"), series_color(k // 2, r.engine),
               _width(r.engine))
        _scalars(rec, p, r.t, r.x[:, k])


def log_current(rec, r: SimResult) -> None:
    """current/{controller}/{engine}/i1, i2 [A]; the series names (shown on hover) carry the peak |i| and its time (where
    samples are denser than pixels: :func:`_envelope`)."""
    for k in range(2):
        p = f"current/{r.controller}/{r.engine}/i{k + 1}"
        j = int(np.argmax(np.abs(r.current[:, k])))
        _style(rec, p, f"i{k + 1} · {r.engine} (peak {abs(r.current[j, k]):.3g} A at t = {r.t[j]:.3g} s)",
               series_color(k, r.engine), _width(r.engine), _envelope(r.engine))
        _scalars(rec, p, r.t, r.current[:, k])


def voltage_motors(r: SimResult) -> list[int]:
    """Motors (0, 1) of ``r`` with a modelled voltage: columns of ``r.voltage`` that are not all NaN
    ([] when the run has no voltages)."""
    V = r.voltage
    if V is None or not np.size(V):
        return []
    return [k for k in range(2) if np.isfinite(V[:, k]).any()]


def log_voltage(rec, r: SimResult) -> None:
    """voltage/{controller}/{engine}/v1, v2 [V] of the motors in :func:`voltage_motors`; the series
    names carry the peak |V| and its time (the hues of i1, i2)."""
    for k in voltage_motors(r):
        p = f"voltage/{r.controller}/{r.engine}/v{k + 1}"
        v = r.voltage[:, k]
        j = int(np.nanargmax(np.abs(v)))
        _style(rec, p, f"V{k + 1} · {r.engine} (peak {abs(v[j]):.3g} V at t = {r.t[j]:.3g} s)",
               series_color(k, r.engine), _width(r.engine), _envelope(r.engine))
        _scalars(rec, p, r.t, v)


def log_window(rec, controller: str, window: tuple[float, float], lo: float, hi: float, label: str,
               tag: str) -> None:
    """window/{controller}/{tag}_hi, _lo: the metric window drawn as a light box from ``lo`` to ``hi``
    (the steady band) over ``window`` [s]: edges at t0 and t1, top at hi and bottom at lo (a flat
    band, e.g. a constant supply voltage, gets ±2 % of its magnitude, the pad of :func:`axis_range`,
    so that the box stays visible); the top edge is named "metric window [t0, t1] s, ``label``"."""
    eps = 1e-4 * (window[1] - window[0])    # distinct times: the viewer averages samples at one time
    t = np.array([window[0], window[0] + eps, window[1] - eps, window[1]], float)
    mid = 0.5 * (lo + hi)
    if hi - lo < 1e-9 * max(abs(mid), 1e-12):
        lo, hi = mid - max(0.02 * abs(mid), 1e-12), mid + max(0.02 * abs(mid), 1e-12)
    for side, edge in (("hi", hi), ("lo", lo)):
        p = f"window/{controller}/{tag}_{side}"
        _style(rec, p, f"metric window [{window[0]:g}, {window[1]:g}] s, {label}" if side == "hi"
               else f"metric window [{window[0]:g}, {window[1]:g}] s, bottom edge", [200, 200, 200], 1.5, aggregate=False)
        _scalars(rec, p, t, np.array([mid, edge, edge, mid]))


def engine_difference(a: SimResult, m: SimResult) -> np.ndarray:
    """θ1, θ2, θM1, θM2 of ``a`` minus those of ``m`` (interpolated onto ``a.t``), shape (N, 4) [rad]."""
    if a.t.shape == m.t.shape and np.array_equal(a.t, m.t):
        return a.x[:, POS] - m.x[:, POS]
    return a.x[:, POS] - np.column_stack([np.interp(a.t, m.t, m.x[:, k]) for k in POS])


def diff_unit(d_rad: np.ndarray) -> tuple[str, float]:
    """(name, per rad) of the difference panel's unit for differences ``d_rad`` [rad]: µrad, or
    nrad / prad when the largest |Δ| is below 1 µrad / 1 nrad (so that the axis reads 3.3, not
    0.0033, whose labels the viewer clips)."""
    top = float(np.max(np.abs(d_rad))) if np.size(d_rad) else 0.0
    for name, scale in DIFF_UNITS:
        if top * scale >= 1.0:
            return name, scale
    return DIFF_UNITS[-1]


def log_difference(rec, a: SimResult, m: SimResult, unit: tuple[str, float] | None = None) -> np.ndarray:
    """diff/{controller}/dtheta1..4 = (analytic − MuJoCo) in ``unit`` (name, per rad; default
    :func:`diff_unit` of the difference); returns it (N, 4) in that unit."""
    d = engine_difference(a, m)
    name, scale = unit or diff_unit(d)
    d = d * scale
    for k in range(4):
        p = f"diff/{a.controller}/dtheta{k + 1}"
        _style(rec, p, f"Δ{_THETA[k]} = {a.engine} − {m.engine} (max |Δ| {np.max(np.abs(d[:, k])):.3g} {name})",
               HUES[k], 3.0 if k < 2 else 1.2)   # θM1, θM2 thin over θ1, θ2 (they nearly coincide)
        _scalars(rec, p, a.t, d[:, k])
    return d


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


def figures_markdown(results: list[SimResult], window: tuple[float, float]) -> str:
    """The ``figures/{controller}`` panel (markdown): per run, the highest errors e1, e3, e5, e7 in
    ``window`` (signed, e = x̃ − x [rad]), the peak |i| and |V| per motor over the run with their
    times, and case 3's mean link-2 speed over the window: the numbers a legend would carry."""
    def peak(v, t, unit):
        j = int(np.nanargmax(np.abs(v)))
        return f"{abs(v[j]):.3g} {unit} at {t[j]:.3g} s"

    r0 = results[0]
    lines = [f"## {r0.controller}: figures", "", f"Highest error in [{window[0]:g}, {window[1]:g}] s, "
             "e = x̃ − x [rad]; peaks over the whole run.", "",
             "| | " + " | ".join(r.engine for r in results) + " |", "|---|" + "---:|" * len(results)]
    for k in POS:
        lines.append(f"| e{k + 1} | " + " | ".join(f"{r.max_error(window)[k]:.3g}" for r in results) + " |")
    for k in range(2):
        lines.append(f"| peak \\|i{k + 1}\\| | " + " | ".join(peak(r.current[:, k], r.t, "A") for r in results) + " |")
    for k in range(2):
        lines.append(f"| i{k + 1} in the window | " + " | ".join(
            "{:.3g} … {:.3g} A".format(*steady_range([r], lambda r, k=k: r.current[:, [k]], window)) for r in results) + " |")
    for k in range(2):
        if any(k in voltage_motors(r) for r in results):
            lines.append(f"| peak \\|V{k + 1}\\| | " + " | ".join(peak(r.voltage[:, k], r.t, "V") if k in voltage_motors(r)
                                                               else "—" for r in results) + " |")
    if free_link2(r0.case):
        lines.append("| mean dθ2/dt | " + " | ".join(f"{mean_link2_speed(r, window):.4g} rad/s" for r in results) + " |")
    counts = (r0.info.get("sensors") or {}).get("counts")
    if counts:
        lines += ["", f"Encoders: {counts} counts per revolution, 1 count = {2e6 * np.pi / counts:.3g} µrad."]
    return "\n".join(lines)


def log_params(rec, results: list[SimResult], extra: dict | None = None) -> None:
    """params: run description, parameter table and settings as a static markdown document."""
    import rerun as rr

    rec.log("params", rr.TextDocument(params_markdown(results, extra), media_type="text/markdown"), static=True)


def free_link2(case: str) -> bool:
    """True if link 2 has no reference in ``case`` (case 3: e3, e7 are −θ2, −θM2, not errors)."""
    from flexarm_mj.model.cases import RegulateLink1Reference, get_case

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
        Controller name → MP4 path (AV1, as :func:`flexarm_mj.visuals.render.render_run` writes), on the same timeline.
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
    free = free_link2(results[0].case)
    pos, vel = ([0, 4], [1, 5]) if free else (POS, VEL)
    bands = {}
    for c in controllers:
        rs = [r for r in results if r.controller == c]
        b = bands[c] = {"e": steady_band(rs, lambda r: r.error[:, pos], window),
                        "i": steady_range(rs, lambda r: r.current, window),
                        "v": steady_band(rs, lambda r: r.error[:, vel], window),
                        "s": steady_range(rs, lambda r: r.x[:, [3]], window),
                        "window": window, "t_end": t_end}
        links, motor_side = pos[:len(pos) // 2], pos[len(pos) // 2:]
        el = steady_band(rs, lambda r: r.error[:, links], window)
        em = steady_band(rs, lambda r: r.error[:, motor_side], window)
        if 0 < el < SPLIT_RATIO * em:          # the link errors get their own µrad panel
            b.update(split=True, links=tuple(links), el=el * DIFF_SCALE,
                     em=steady_range(rs, lambda r: r.error[:, motor_side], window),
                     el_peak=float(max(np.abs(r.error[:, links]).max() for r in rs)) * DIFF_SCALE)
            counts = (rs[0].info.get("sensors") or {}).get("counts")
            if counts:
                b["count_urad"] = 2 * np.pi / counts * DIFF_SCALE
        a = [r for r in rs if r.engine == "analytic"]
        m = [r for r in rs if r.engine == "mujoco"]
        if a and m:
            d = engine_difference(a[0], m[0])
            b["diff_unit"] = diff_unit(d)
            b["diff"] = tuple(float(v) * b["diff_unit"][1] for v in (d.min(), d.max()))
        motors = sorted({k for r in rs for k in voltage_motors(r)})
        if motors:
            b["motors"] = motors
            b["u"] = steady_range(rs, lambda r: r.voltage[:, motors], window)
    bp = blueprint(controllers, with_video=bool(videos), engines=engines, bands=bands, window=window,
                   free_link2=free, eye=arm_eye(results[0].params, wide=bool(videos)))
    rec = rr.RecordingStream("flexarm_mj", recording_id=f"{results[0].case}-{path.stem}")
    reach = results[0].params.L1 + results[0].params.L2
    with atomic_path(path) as tmp:
        rec.save(str(tmp), default_blueprint=bp)
        log_params(rec, results, extra)
        for c in controllers:
            rs = [r for r in results if r.controller == c]
            log_reference(rec, rs[0])
            b = bands[c]
            log_window(rec, c, window, -b["e"], b["e"], f"max |e| = {b['e']:.4g} rad", "e")
            if b.get("split"):
                log_window(rec, c, window, -b["el"], b["el"], f"max |e| = {b['el']:.4g} µrad", "el")
                log_window(rec, c, window, *b["em"], f"e in [{b['em'][0]:.4g}, {b['em'][1]:.4g}] rad", "em")
            rec.log(f"figures/{c}", rr.TextDocument(figures_markdown(rs, window), media_type="text/markdown"),
                    static=True)
            log_window(rec, c, window, *b["i"], f"i in [{b['i'][0]:.4g}, {b['i'][1]:.4g}] A", "i")
            if "motors" in b:
                log_window(rec, c, window, *b["u"], f"V in [{b['u'][0]:.4g}, {b['u'][1]:.4g}] V", "u")
            for j, r in enumerate(rs):
                log_errors(rec, r, b.get("links", ()))
                log_state(rec, r, {3: f"dθ2/dt · {r.engine} ({window[0]:g}–{window[1]:g} s mean "
                                      f"{mean_link2_speed(r, window):.4g} rad/s)"} if free else None)
                log_current(rec, r)
                log_voltage(rec, r)
                log_arm(rec, r, fps=arm_fps, offset=(ARM_SPACING * reach * (j - 0.5 * (len(rs) - 1)), 0.0, 0.0))
            a = [r for r in rs if r.engine == "analytic"]
            m = [r for r in rs if r.engine == "mujoco"]
            if a and m:
                log_difference(rec, a[0], m[0], b["diff_unit"])
        for c, mp4 in (videos or {}).items():
            log_video(rec, c, Path(mp4))
        rec.flush()
        rec.disconnect()
    if spawn:
        rec2 = rr.RecordingStream("flexarm_mj")
        rec2.spawn(default_blueprint=bp)
        rec2.log_file_from_path(path)
    return path
