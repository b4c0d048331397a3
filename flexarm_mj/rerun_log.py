"""Rerun recordings of runs: errors, references, states, currents, the 3D arm and the video, with a blueprint.

Entity layout (``{c}`` controller, ``{g}`` engine), all on the ``time`` timeline (duration, s)::

    errors/{c}/{g}/e1..e8       e = x̃ − x                       [rad, rad/s]
    reference/{c}/x1..x8        x̃                               [rad, rad/s]
    state/{c}/{g}/x1..x8        x                                [rad, rad/s]
    current/{c}/{g}/i1, i2      motor currents                   [A]
    arm/{c}/{g}/link1           Transform3D, rotation θ1 about y (child: link2 at L1, rotation θ2)
    arm/{c}/{g}/rotor1          Transform3D, rotation θM1; arm/{c}/{g}/link1/rotor2: θM2
    video/{c}                   AssetVideo + VideoFrameReference (with --render)
    params                      TextDocument (static): parameters and run settings

Open a recording with ``rerun renders/<name>.rrd``.
"""

from __future__ import annotations

import json
import os
from pathlib import Path
from typing import Iterable

import numpy as np

from .fileio import atomic_path
from .result import SimResult

__all__ = ["write_recording", "blueprint", "ENGINE_COLORS"]

ENGINE_COLORS = {"analytic": [31, 119, 180], "mujoco": [255, 127, 14]}
_ERR_NAMES = ["e1 θ1", "e2 θ̇1", "e3 θ2", "e4 θ̇2", "e5 θM1", "e6 θ̇M1", "e7 θM2", "e8 θ̇M2"]


def _time(t: np.ndarray):
    import rerun as rr

    return rr.TimeColumn("time", duration=np.round(np.asarray(t) * 1e9).astype("timedelta64[ns]"))


def _scalars(rec, path: str, t: np.ndarray, values: np.ndarray) -> None:
    import rerun as rr

    rec.send_columns(path, indexes=[_time(t)], columns=rr.Scalars.columns(scalars=np.asarray(values, float)))


def _style(rec, path: str, name: str, color, width: float = 1.5) -> None:
    import rerun as rr

    rec.log(path, rr.SeriesLines(names=name, colors=color, widths=width), static=True)


def log_errors(rec, r: SimResult) -> None:
    """errors/{controller}/{engine}/e1..e8."""
    base = f"errors/{r.controller}/{r.engine}"
    E = r.error
    for k in range(8):
        _style(rec, f"{base}/e{k + 1}", f"{r.engine} {_ERR_NAMES[k]}", ENGINE_COLORS.get(r.engine, [90, 90, 90]))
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
        _style(rec, p, f"{r.engine} x{k + 1}", ENGINE_COLORS.get(r.engine, [90, 90, 90]))
        _scalars(rec, p, r.t, r.x[:, k])


def log_current(rec, r: SimResult) -> None:
    """current/{controller}/{engine}/i1, i2 [A]."""
    for k in range(2):
        p = f"current/{r.controller}/{r.engine}/i{k + 1}"
        _style(rec, p, f"{r.engine} i{k + 1} [A]", ENGINE_COLORS.get(r.engine, [90, 90, 90]))
        _scalars(rec, p, r.t, r.current[:, k])


def _quat_y(theta: np.ndarray) -> np.ndarray:
    """Quaternions (x, y, z, w) of rotations by ``theta`` about +y, shape (N, 4)."""
    h = 0.5 * np.asarray(theta)
    q = np.zeros((h.size, 4))
    q[:, 1] = np.sin(h)
    q[:, 3] = np.cos(h)
    return q


def log_arm(rec, r: SimResult, stride: int = 10) -> None:
    """arm/{controller}/{engine}/…: link and rotor transforms over time, static geometry (m)."""
    import rerun as rr

    p = r.params
    base = f"arm/{r.controller}/{r.engine}"
    color = ENGINE_COLORS.get(r.engine, [90, 90, 90])
    t = r.t[::stride]
    x = r.x[::stride]
    n = t.size
    rec.log(f"{base}/link1/geom", rr.LineStrips3D([[[0, 0, 0], [0, 0, p.L1]]], colors=[color], radii=0.01), static=True)
    rec.log(f"{base}/link1/mass", rr.Points3D([[0, 0, p.L1]], radii=0.03, colors=[color]), static=True)
    rec.log(f"{base}/link1/link2/geom", rr.LineStrips3D([[[0, 0, 0], [0, 0, p.L2]]], colors=[color], radii=0.006),
            static=True)
    rec.log(f"{base}/link1/link2/mass", rr.Points3D([[0, 0, p.L2]], radii=0.025 + 0.02 * min(p.M2, 1.0),
                                                    colors=[[200, 40, 40]]), static=True)
    for rotor in ("rotor1", "link1/rotor2"):
        rec.log(f"{base}/{rotor}/geom", rr.LineStrips3D([[[0, 0, 0], [0, 0, 0.06]]], colors=[[60, 60, 60]],
                                                        radii=0.004), static=True)
    rec.send_columns(f"{base}/link1", indexes=[_time(t)], columns=rr.Transform3D.columns(quaternion=_quat_y(x[:, 0])))
    rec.send_columns(f"{base}/link1/link2", indexes=[_time(t)],
                     columns=rr.Transform3D.columns(translation=np.tile([0.0, 0.0, p.L1], (n, 1)),
                                                    quaternion=_quat_y(x[:, 2])))
    rec.send_columns(f"{base}/rotor1", indexes=[_time(t)], columns=rr.Transform3D.columns(quaternion=_quat_y(x[:, 4])))
    rec.send_columns(f"{base}/link1/rotor2", indexes=[_time(t)],
                     columns=rr.Transform3D.columns(translation=np.tile([0.0, 0.0, p.L1], (n, 1)),
                                                    quaternion=_quat_y(x[:, 6])))


def log_video(rec, controller: str, mp4: Path, t0: float = 0.0) -> None:
    """video/{controller}: the MP4 as an asset and one frame reference per frame on ``time``."""
    import rerun as rr

    asset = rr.AssetVideo(path=str(mp4))
    rec.log(f"video/{controller}", asset, static=True)
    ts = asset.read_frame_timestamps_nanos()
    rec.send_columns(f"video/{controller}",
                     indexes=[rr.TimeColumn("time", duration=(ts + int(t0 * 1e9)).astype("timedelta64[ns]"))],
                     columns=rr.VideoFrameReference.columns_nanos(ts))


def log_params(rec, results: list[SimResult], extra: dict | None = None) -> None:
    """params: run parameters as a static markdown text document."""
    import rerun as rr

    r0 = results[0]
    lines = ["# Run", "", f"case: {r0.case}", f"model: {r0.model}",
             f"controllers: {', '.join(sorted({r.controller for r in results}))}",
             f"engines: {', '.join(sorted({r.engine for r in results}))}", "", "# Parameters (SI)", ""]
    lines += [f"- {k} = {v:g}" for k, v in r0.params.as_dict().items()]
    if extra:
        lines += ["", "# Settings", "", "```json", json.dumps(extra, indent=1, default=str), "```"]
    rec.log("params", rr.TextDocument("\n".join(lines), media_type="text/markdown"), static=True)


def blueprint(controllers: Iterable[str], with_video: bool = False):
    """Error panels (one per controller), currents, the 3D arm and the video."""
    import rerun.blueprint as rrb

    controllers = list(controllers)
    errs = [rrb.TimeSeriesView(origin=f"errors/{c}", name=f"errors — {c} [rad, rad/s]") for c in controllers]
    right = [rrb.Spatial3DView(origin="arm", name="arm (3D)")]
    if with_video:
        right += [rrb.Spatial2DView(origin=f"video/{c}", name=f"video — {c}") for c in controllers[:1]]
    right += [rrb.TimeSeriesView(origin="current", name="currents [A]"), rrb.TextDocumentView(origin="params")]
    return rrb.Blueprint(rrb.Horizontal(rrb.Vertical(*errs), rrb.Vertical(*right), column_shares=[3, 2]),
                         collapse_panels=True)


def write_recording(path: str | os.PathLike, results: list[SimResult], videos: dict[str, Path] | None = None,
                    extra: dict | None = None, spawn: bool = False) -> Path:
    """Write one ``.rrd`` holding every run of ``results`` (and ``videos``: controller → mp4), atomically.

    Parameters
    ----------
    path : path-like
        Destination ``.rrd``.
    results : list of SimResult
        Runs of one case (any controllers and engines).
    videos : dict, optional
        Controller name → MP4 path, logged on the same timeline.
    extra : dict, optional
        Settings logged with the parameters.
    spawn : bool
        Also open a viewer (needs a display).
    """
    import rerun as rr

    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    controllers = list(dict.fromkeys(r.controller for r in results))
    bp = blueprint(controllers, with_video=bool(videos))
    rec = rr.RecordingStream("flexarm_mj", recording_id=f"{results[0].case}-{path.stem}")
    with atomic_path(path) as tmp:
        rec.save(str(tmp), default_blueprint=bp)
        log_params(rec, results, extra)
        seen = set()
        for r in results:
            if r.controller not in seen:
                log_reference(rec, r)
                seen.add(r.controller)
            log_errors(rec, r)
            log_state(rec, r)
            log_current(rec, r)
            log_arm(rec, r)
        for c, mp4 in (videos or {}).items():
            log_video(rec, c, Path(mp4))
        rec.flush()
        rec.disconnect()
    if spawn:
        rec2 = rr.RecordingStream("flexarm_mj")
        rec2.spawn(default_blueprint=bp)
        rec2.log_file_from_path(path)
    return path
