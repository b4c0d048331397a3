"""Off-screen MP4 and still of a run, rendered from its recorded states (never inside the physics loop).

The default frame (1280 × 720) is two views side by side: the whole arm (camera ``overview`` of
scene.xml) and a close-up that follows the elbow (camera ``elbow_closeup`` of the arm file, MuJoCo
``mode="track"``), so that the short unbalanced link 2 (L2 = 0.05 m in case 2) fills half the
picture. An overlay gives the case, controller, time and the live errors e1, e3. The yellow
markers on the rotors turn with θM1, θM2; a line at the foot of each frame says so (:data:`ROTOR_KEY`). The MP4 is AV1 (``libaom-av1`` of the ffmpeg that
imageio-ffmpeg ships), which the Rerun viewer decodes by itself (it decodes H.264 only through a
system ffmpeg).
"""

from __future__ import annotations

import contextlib
import os
from pathlib import Path

import numpy as np

from flexarm_mj.errors import ParameterError, RenderUnavailable
from flexarm_mj.model.fileio import atomic_path, deferred_signals
from flexarm_mj.model.result import SimResult
from flexarm_mj.visuals.rerun_log import voltage_motors
from flexarm_mj.model.statemap import StateMap

__all__ = ["render_run", "frame_times", "GL_HINT", "CODECS", "CLOSEUP_CAMERA", "overlay", "overlay_lines", "ROTOR_KEY",
           "angle_unit", "format_angle", "MICRO_BELOW"]

GL_HINT = "set MUJOCO_GL=egl (software EGL) before starting Python"
#: The arm file's camera that follows the elbow (see :func:`flexarm_mj.model.mjcf.arm_xml`).
CLOSEUP_CAMERA = "elbow_closeup"
#: Video codecs: name → (ffmpeg encoder, rate arguments for mediapy, extra ffmpeg arguments).
CODECS = {
    "av1": ("libaom-av1", {"crf": 34}, ["-usage", "realtime", "-cpu-used", "8", "-row-mt", "1", "-g", "60"]),
    "h264": ("libx264", {"crf": 23}, ["-preset", "veryfast"]),
}


def _stop_encoder(writer) -> None:
    """Close a mediapy writer after an error and make sure its ffmpeg has exited (killed if need be),
    so that no encoder is left writing the temporary file once it has been removed."""
    proc = getattr(writer, "_proc", None)
    with contextlib.suppress(Exception):
        writer.close()
    if proc is not None and proc.poll() is None:
        proc.kill()
        proc.wait()


def frame_times(duration: float, fps: float = 30.0) -> np.ndarray:
    """Frame times for real-time playback at ``fps``: 0, 1/fps, …, up to ``duration`` [s]."""
    n = int(np.floor(duration * fps + 1e-9)) + 1
    return np.arange(n) / fps


def _qpos_at(result: SimResult, model, times: np.ndarray) -> np.ndarray:
    """qpos (n_frames, nq) [rad] of ``model`` at ``times`` [s], from the result's x interpolated
    linearly (the map by joint name of :mod:`flexarm_mj.model.statemap`)."""
    X = np.column_stack([np.interp(times, result.t, result.x[:, k]) for k in range(8)])
    return StateMap.from_model(model).qpos(X)


def _font(size: int):
    from PIL import ImageFont

    for name in ("DejaVuSansMono.ttf", "/usr/share/fonts/truetype/dejavu/DejaVuSansMono.ttf"):
        try:
            return ImageFont.truetype(name, size)
        except OSError:
            pass
    return ImageFont.load_default(size=size)


#: Below this steady |e1|, |e3| [rad] the overlays print the link errors in µrad (a lab run: ~1e-5
#: rad, which "+0.0000 rad" would hide).
MICRO_BELOW = 1e-3


def angle_unit(result: SimResult) -> tuple[str, float]:
    """(name, per rad) of the unit in which the overlays print ``result``'s link errors: µrad when
    the highest |e1|, |e3| (case 3: |e1|; link 2 has no reference) over the run's metric window (:func:`flexarm_mj.model.metrics.metric_window`)
    is below :data:`MICRO_BELOW`, else rad; one unit for the whole run, so that it never switches
    between frames."""
    from flexarm_mj.model.metrics import metric_window
    from flexarm_mj.visuals.rerun_log import free_link2

    links = [0] if free_link2(result.case) else [0, 2]      # case 3: link 2 has no reference
    t0, t1 = metric_window(float(result.t[-1]))
    m = (result.t >= t0) & (result.t <= t1)
    top = float(np.max(np.abs(result.error[m][:, links] if m.any() else result.error[:, links])))
    return ("µrad", 1e6) if top < MICRO_BELOW else ("rad", 1.0)


def format_angle(value: float, unit: tuple[str, float]) -> str:
    """``value`` [rad] in ``unit`` (of :func:`angle_unit`): ``"+8.5 µrad"`` or ``"+0.0155 rad"``."""
    name, scale = unit
    return f"{value * scale:+.1f} {name}" if scale != 1.0 else f"{value:+.4f} {name}"


#: The key to the yellow bars, at the foot of every frame (they are not part of the arm's links).
ROTOR_KEY = "yellow bars: the motor rotors (they turn with the motor angles)"


def overlay_lines(result: SimResult, t: float) -> list[str]:
    """The overlay text of the frame at time ``t`` [s]: case, controller, engine and t; the live e1,
    e3 (in :func:`angle_unit`: µrad when small); in case 3 (link 2 has no reference) e1 and dθ2/dt
    [rad/s], then i2 [A] and, when the run has it (``SimResult.voltage``), motor 2's terminal
    voltage V2 [V] (values interpolated at t)."""
    def at(v):
        return float(np.interp(t, result.t, v))

    unit = angle_unit(result)
    head = f"{result.case} · {result.controller} · {result.engine}   t = {t:6.2f} s"
    if result.case != "case3":
        return [head, f"e1 = {format_angle(at(result.error[:, 0]), unit)}  e3 = {format_angle(at(result.error[:, 2]), unit)}"]
    v2 = f"  V2 = {at(result.voltage[:, 1]):5.2f} V" if 1 in voltage_motors(result) else ""
    return [head, f"e1 = {format_angle(at(result.error[:, 0]), unit)}  dθ2/dt = {at(result.x[:, 3]):5.2f} rad/s",
            f"i2 = {at(result.current[:, 1]):5.2f} A" + v2]


def overlay(frame: np.ndarray, lines: list[str], xy=(10, 8), size: int = 20) -> np.ndarray:
    """Draw ``lines`` of text on a dark box at ``xy`` (pixels) of an RGB frame (H, W, 3) uint8."""
    from PIL import Image, ImageDraw

    img = Image.fromarray(frame)
    d = ImageDraw.Draw(img)
    font = _font(size)
    w = max(d.textlength(s, font=font) for s in lines)
    h = int(1.25 * size) * len(lines)
    d.rectangle([xy[0] - 4, xy[1] - 4, xy[0] + w + 6, xy[1] + h + 4], fill=(0, 0, 0))
    for i, s in enumerate(lines):
        d.text((xy[0], xy[1] + i * int(1.25 * size)), s, fill=(255, 255, 255), font=font)
    return np.array(img)


def _renderer(mujoco, model, height, width):
    import warnings

    try:
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")  # glfw's own warnings when there is no display
            return mujoco.Renderer(model, height=height, width=width)
    except Exception as exc:  # mujoco.FatalError and friends: no GL platform
        first = str(exc).split(",")[0].strip()
        raise RenderUnavailable(f"cannot create an OpenGL context with MUJOCO_GL="
                                f"{os.environ.get('MUJOCO_GL')!r}: {first}; {GL_HINT}") from None


def render_run(result: SimResult, mp4: str | os.PathLike, png: str | os.PathLike | None = None, *,
               fps: float = 30.0, width: int = 1280, height: int = 720, shadows: bool = False,
               fancy: bool = False, camera: str = "overview", closeup: str | None = CLOSEUP_CAMERA,
               codec: str = "av1", still_time: float | None = None, start: float = 0.0, progress=None) -> dict:
    """Render ``result`` to an MP4 (real-time playback at ``fps``) and optionally a PNG still.

    The scene is :func:`flexarm_mj.model.mjcf.scene_xml` around :func:`flexarm_mj.model.mjcf.arm_xml` for the
    result's parameters; each frame sets qpos from the recorded state at the frame time. With
    ``closeup`` (a camera name) the frame is the ``camera`` view (left half) beside the close-up
    (right half); with ``closeup=None`` the ``camera`` view fills it. Shadows, reflections, the
    skybox and multisampling are off unless ``shadows``/``fancy`` (software GL renders 2-8× slower
    with them). Frames are streamed to ffmpeg as they are rendered.

    Parameters
    ----------
    width, height : int
        Frame size [px], even, at most 2560 × 1440 (1280 × 720 by default; the scene's off-screen
        buffer is 1280 × 720, so each view of a side-by-side frame is at most that).
    codec : {"av1", "h264"}
        See :data:`CODECS`. AV1 plays in the Rerun viewer with no system ffmpeg.
    still_time : float, optional
        Time of the PNG still [s] (default 60 % of the rendered span).
    start : float
        First frame time [s] (default 0: the whole run; a later start renders the end of a long run).

    Returns
    -------
    dict
        ``{"mp4": Path, "png": Path | None, "frames": int, "fps": fps, "size": (width, height),
        "codec": codec, "views": [(camera, x0, x1), ...]}`` (the pixel columns of each view).

    Raises
    ------
    ParameterError
        Bad size, codec or camera name.
    RenderUnavailable
        If no OpenGL backend works (see :data:`GL_HINT`).
    """
    if codec not in CODECS:
        raise ParameterError(f"codec must be one of {', '.join(CODECS)}, got {codec!r}")
    if width % 2 or height % 2 or not (16 <= width <= 2560 and 16 <= height <= 1440):
        raise ParameterError(f"frame size must be even and within 16..2560 x 16..1440 px, got {width}x{height}")
    if not 0.0 <= start < float(result.t[-1]):
        raise ParameterError(f"start must be in [0, {float(result.t[-1]):g}) s, got {start!r}")
    os.environ.setdefault("MUJOCO_GL", "egl")
    try:
        import mujoco
    except RuntimeError as exc:  # invalid MUJOCO_GL value
        raise RenderUnavailable(f"{exc}; {GL_HINT}") from None
    import imageio_ffmpeg
    import mediapy

    from flexarm_mj.model.mjcf import arm_xml, scene_xml

    model = mujoco.MjModel.from_xml_string(scene_xml(result.params), {"flexarm.xml": arm_xml(result.params).encode()})
    model.vis.global_.offwidth = max(model.vis.global_.offwidth, width)
    model.vis.global_.offheight = max(model.vis.global_.offheight, height)
    if not fancy:
        model.vis.quality.offsamples = 0  # no multisampling: ~2× faster in software GL
    data = mujoco.MjData(model)
    cams = [camera] + ([closeup] if closeup else [])
    ids = []
    for name in cams:
        i = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_CAMERA, name)
        if i < 0:
            raise ParameterError(f"no camera {name!r} in the scene")
        ids.append(i)
    cols = np.linspace(0, width, len(cams) + 1).astype(int)
    views = [(name, int(cols[k]), int(cols[k + 1])) for k, name in enumerate(cams)]
    renderers = [_renderer(mujoco, model, height, int(cols[k + 1] - cols[k])) for k in range(len(cams))]
    mp4, png = Path(mp4), (Path(png) if png is not None else None)
    mp4.parent.mkdir(parents=True, exist_ok=True)
    times = start + frame_times(float(result.t[-1]) - start, fps)
    qpos = _qpos_at(result, model, times)
    F = mujoco.mjtRndFlag
    flags = {F.mjRND_SHADOW: int(shadows), F.mjRND_REFLECTION: int(fancy), F.mjRND_SKYBOX: int(fancy)}
    mediapy.set_ffmpeg(imageio_ffmpeg.get_ffmpeg_exe())
    still_k = (min(times.size - 1, int(times.size * 0.6)) if still_time is None
               else int(np.argmin(np.abs(times - still_time))))
    still = None
    encoder, rate, args = CODECS[codec]
    frame = np.zeros((height, width, 3), np.uint8)
    try:
        with atomic_path(mp4) as tmp:
            writer = None
            try:
                with deferred_signals():  # no half-started encoder left writing after an interrupt
                    writer = mediapy.VideoWriter(tmp, shape=(height, width), fps=fps, codec=encoder,
                                                 ffmpeg_args=args, **rate)
                    writer.__enter__()
                for k, t in enumerate(times):
                    data.qpos[:] = qpos[k]
                    mujoco.mj_forward(model, data)
                    for (name, x0, x1), cam, ren in zip(views, ids, renderers):
                        ren.update_scene(data, camera=cam)
                        for f, v in flags.items():
                            ren.scene.flags[f] = v
                        frame[:, x0:x1] = ren.render()
                    out = overlay(frame, overlay_lines(result, t), size=18)
                    out = overlay(out, [ROTOR_KEY], xy=(10, height - 30), size=16)
                    if len(views) > 1:
                        out = overlay(out, [f"close-up: elbow, link 2 (L2 = {result.params.L2:g} m, "
                                            f"M2 = {result.params.M2:g} kg)"], xy=(views[1][1] + 10, 8), size=18)
                        out[:, views[1][1] - 1:views[1][1] + 1] = 255
                    writer.add_image(out)
                    if k == still_k:
                        still = out
                    if progress is not None and (k % 30 == 0 or k == times.size - 1):
                        progress((k + 1) / times.size)
            except BaseException:
                if writer is not None:    # ffmpeg must have ended before atomic_path removes the file
                    with deferred_signals():
                        _stop_encoder(writer)
                raise
            with deferred_signals():      # finishing the file is not cut in half by a signal
                writer.close()
    finally:
        for ren in renderers:
            ren.close()
    if png is not None:
        with atomic_path(png) as tmp:
            mediapy.write_image(tmp, still)
    return {"mp4": mp4, "png": png, "frames": int(times.size), "fps": fps, "size": (width, height),
            "codec": codec, "views": views}
