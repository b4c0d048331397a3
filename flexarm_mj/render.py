"""Off-screen MP4 and still of a run, rendered from its recorded states (never inside the physics loop)."""

from __future__ import annotations

import os
from pathlib import Path

import numpy as np

from .errors import RenderUnavailable
from .fileio import atomic_path, deferred_signals
from .result import SimResult
from .statemap import StateMap

__all__ = ["RenderUnavailable", "render_run", "frame_times", "GL_HINT"]

GL_HINT = "set MUJOCO_GL=egl (software EGL) before starting Python"


def frame_times(duration: float, fps: float = 30.0) -> np.ndarray:
    """Frame times for real-time playback at ``fps``: 0, 1/fps, …, up to ``duration`` [s]."""
    n = int(np.floor(duration * fps + 1e-9)) + 1
    return np.arange(n) / fps


def _qpos_at(result: SimResult, model, times: np.ndarray) -> np.ndarray:
    """qpos (n_frames, nq) [rad] of ``model`` at ``times`` [s], from the result's x interpolated
    linearly (the map by joint name of :mod:`flexarm_mj.statemap`)."""
    X = np.column_stack([np.interp(times, result.t, result.x[:, k]) for k in range(8)])
    return StateMap.from_model(model).qpos(X)


def _stamp(frame: np.ndarray, text: str) -> np.ndarray:
    """Draw ``text`` in the top-left corner of an RGB frame."""
    from PIL import Image, ImageDraw

    img = Image.fromarray(frame)
    d = ImageDraw.Draw(img)
    d.rectangle([6, 6, 14 + 8 * len(text), 28], fill=(0, 0, 0))
    d.text((10, 10), text, fill=(255, 255, 255))
    return np.asarray(img)


def render_run(result: SimResult, mp4: str | os.PathLike, png: str | os.PathLike | None = None, *,
               fps: float = 30.0, width: int = 640, height: int = 480, shadows: bool = False,
               fancy: bool = False, camera: str = "overview", progress=None) -> dict:
    """Render ``result`` to an MP4 (real-time playback at ``fps``) and optionally a PNG still.

    The scene is :func:`flexarm_mj.mjcf.scene_xml` around :func:`flexarm_mj.mjcf.arm_xml` for the
    result's parameters; each frame sets qpos from the recorded state at the frame time. Shadows,
    reflections, the skybox and multisampling are off unless ``shadows``/``fancy`` (software GL
    renders 2-8× slower with them). Frames are streamed to ffmpeg as they are rendered, so the
    encoding runs in parallel with the rendering.

    Returns
    -------
    dict
        ``{"mp4": Path, "png": Path | None, "frames": int, "fps": fps, "size": (width, height)}``.

    Raises
    ------
    RenderUnavailable
        If no OpenGL backend works (see :data:`GL_HINT`).
    """
    os.environ.setdefault("MUJOCO_GL", "egl")
    try:
        import mujoco
    except RuntimeError as exc:  # invalid MUJOCO_GL value
        raise RenderUnavailable(f"{exc}; {GL_HINT}") from None
    import imageio_ffmpeg
    import mediapy

    from .mjcf import arm_xml, scene_xml

    model = mujoco.MjModel.from_xml_string(scene_xml(result.params), {"flexarm.xml": arm_xml(result.params).encode()})
    if not fancy:
        model.vis.quality.offsamples = 0  # no multisampling: ~2× faster in software GL
    data = mujoco.MjData(model)
    import warnings

    try:
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")  # glfw's own warnings when there is no display
            renderer = mujoco.Renderer(model, height=height, width=width)
    except Exception as exc:  # mujoco.FatalError and friends: no GL platform
        first = str(exc).split(",")[0].strip()
        raise RenderUnavailable(f"cannot create an OpenGL context with MUJOCO_GL="
                                f"{os.environ.get('MUJOCO_GL')!r}: {first}; {GL_HINT}") from None
    mp4, png = Path(mp4), (Path(png) if png is not None else None)
    mp4.parent.mkdir(parents=True, exist_ok=True)
    times = frame_times(float(result.t[-1]), fps)
    qpos = _qpos_at(result, model, times)
    cam = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_CAMERA, camera)
    F = mujoco.mjtRndFlag
    flags = {F.mjRND_SHADOW: int(shadows), F.mjRND_REFLECTION: int(fancy), F.mjRND_SKYBOX: int(fancy)}
    mediapy.set_ffmpeg(imageio_ffmpeg.get_ffmpeg_exe())
    still_k = min(times.size - 1, int(times.size * 0.6))
    still = None
    try:
        with atomic_path(mp4) as tmp:
            with deferred_signals():      # no half-started encoder writing after an interrupt
                writer = mediapy.VideoWriter(tmp, shape=(height, width), fps=fps)
                writer.__enter__()
            try:
                for k, t in enumerate(times):
                    data.qpos[:] = qpos[k]
                    mujoco.mj_forward(model, data)
                    renderer.update_scene(data, camera=cam)
                    for f, v in flags.items():
                        renderer.scene.flags[f] = v
                    frame = _stamp(renderer.render(), f"{result.case} {result.controller}  t = {t:6.2f} s")
                    writer.add_image(frame)
                    if k == still_k:
                        still = frame
                    if progress is not None and (k % 30 == 0 or k == times.size - 1):
                        progress((k + 1) / times.size)
            finally:
                with deferred_signals():  # let ffmpeg finish (or fail) before the file is removed
                    writer.close()
    finally:
        renderer.close()
    if png is not None:
        with atomic_path(png) as tmp:
            mediapy.write_image(tmp, still)
    return {"mp4": mp4, "png": png, "frames": int(times.size), "fps": fps, "size": (width, height)}
