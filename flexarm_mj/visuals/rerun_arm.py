"""The spatial panels of a Rerun recording: the 3D arm from the MJCF's own geometry (MuJoCo's bodies
posed by its kinematics at the recorded states, each body's geoms logged with their type, size,
local pose and colour), the eye that frames it, and the video (see :mod:`flexarm_mj.visuals.rerun_log` for
the entity layout)."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from flexarm_mj.model.result import SimResult

__all__ = ["log_arm", "geom_archetype", "time_column", "arm_eye", "log_video", "ARM_SPACING"]

#: Distance between the engines' arms in the 3D view, in units of the reach L1 + L2.
ARM_SPACING = 2.4


def time_column(t: np.ndarray):
    """The ``time`` timeline column (duration, ns) of times ``t`` [s]."""
    import rerun as rr

    return rr.TimeColumn("time", duration=np.round(np.asarray(t) * 1e9).astype("timedelta64[ns]"))


def _arm_model(params):
    import mujoco

    from flexarm_mj.model.mjcf import arm_xml

    return mujoco.MjModel.from_xml_string(arm_xml(params))


def _quat_xyzw(q_wxyz: np.ndarray) -> np.ndarray:
    return np.asarray(q_wxyz)[..., [1, 2, 3, 0]]


def geom_archetype(model, g: int):
    """The rerun archetype of MuJoCo geom ``g`` in its own frame (sizes in m), or None (planes)."""
    import mujoco
    import rerun as rr

    T = mujoco.mjtGeom
    typ, size = int(model.geom_type[g]), model.geom_size[g]
    mat = int(model.geom_matid[g])
    rgba = model.mat_rgba[mat] if mat >= 0 else model.geom_rgba[g]
    color = [np.round(255 * np.clip(rgba, 0, 1)).astype(np.uint8)]
    solid = rr.components.FillMode.Solid
    if typ == T.mjGEOM_CAPSULE:   # MuJoCo: centred, half-length size[1]; rerun: from 0 to +length
        return rr.Capsules3D(lengths=[2 * size[1]], radii=[size[0]], translations=[[0, 0, -size[1]]], colors=color)
    if typ == T.mjGEOM_CYLINDER:
        return rr.Cylinders3D(lengths=[2 * size[1]], radii=[size[0]], colors=color, fill_mode=solid)
    if typ == T.mjGEOM_BOX:
        return rr.Boxes3D(half_sizes=[size], colors=color, fill_mode=solid)
    if typ == T.mjGEOM_SPHERE:
        return rr.Ellipsoids3D(half_sizes=[[size[0]] * 3], colors=color, fill_mode=solid)
    if typ == T.mjGEOM_ELLIPSOID:
        return rr.Ellipsoids3D(half_sizes=[size], colors=color, fill_mode=solid)
    return None


def log_arm(rec, r: SimResult, fps: float = 30.0, offset=(0.0, 0.0, 0.0)) -> None:
    """arm/{controller}/{engine}/…: the MJCF arm's bodies posed from the recorded states at ``fps``
    (world poses from MuJoCo's kinematics, m) and each body's geoms as logged shapes, shifted by
    ``offset`` [m] (so that the engines' arms stand side by side)."""
    import mujoco
    import rerun as rr

    from flexarm_mj.model.statemap import StateMap

    model = _arm_model(r.params)
    data = mujoco.MjData(model)
    base = f"arm/{r.controller}/{r.engine}"
    n = int(np.floor(r.t[-1] * fps + 1e-9)) + 1
    t = np.round((r.t[0] + np.arange(n) / fps) * 1e6) / 1e6    # whole µs: readable as datetime.timedelta
    X = np.column_stack([np.interp(t, r.t, r.x[:, k]) for k in range(8)])
    Q = StateMap.from_model(model).qpos(X)
    pos = np.zeros((n, model.nbody, 3))
    quat = np.zeros((n, model.nbody, 4))
    for i in range(n):
        data.qpos[:] = Q[i]
        mujoco.mj_kinematics(model, data)
        pos[i], quat[i] = data.xpos, data.xquat
    rec.log(base, rr.Transform3D(translation=list(offset)), static=True)
    top = pos[0, 1] + [0, 0, 0.2 * (r.params.L1 + r.params.L2)]
    rec.log(f"{base}/label", rr.Points3D([top], radii=0.005, labels=[f"{r.engine}"], show_labels=True), static=True)
    for b in range(1, model.nbody):
        bp = f"{base}/{model.body(b).name}"
        rec.send_columns(bp, indexes=[time_column(t)],
                         columns=rr.Transform3D.columns(translation=pos[:, b], quaternion=_quat_xyzw(quat[:, b])))
        for g in np.nonzero(model.geom_bodyid == b)[0]:
            arch = geom_archetype(model, int(g))
            if arch is None:
                continue
            gp = f"{bp}/{model.geom(int(g)).name or f'geom{g}'}"
            rec.log(gp, rr.Transform3D(translation=model.geom_pos[g], quaternion=_quat_xyzw(model.geom_quat[g])),
                    static=True)
            rec.log(gp, arch, static=True)


def arm_eye(params, wide: bool = False):
    """A 3D-view eye (rerun ``EyeControls3D``, positions in m) that frames the engines' arms side by
    side (:data:`ARM_SPACING` reach apart along x, as :func:`flexarm_mj.visuals.rerun_log.write_recording`
    places them) from the front (−y), slightly above the shoulder; ``wide``: for a view about twice
    as wide as high (the 3D view above the video), closer."""
    import rerun.blueprint as rrb

    from flexarm_mj.model.mjcf import base_height

    reach, z0 = params.L1 + params.L2, base_height(params)
    x = 0.3 * reach      # the arms lean towards +x at the paper's θ1 = π/3
    d = 3.0 if wide else 4.8
    return rrb.EyeControls3D(kind=rrb.Eye3DKind.Orbital, position=(x, -d * reach, z0 + 0.6 * reach),
                             look_target=(x, 0.0, 0.8 * z0), eye_up=(0.0, 0.0, 1.0))


def log_video(rec, controller: str, mp4: Path, t0: float = 0.0) -> None:
    """video/{controller}: the MP4 as an asset and one frame reference per frame on ``time``."""
    import rerun as rr

    asset = rr.AssetVideo(path=str(mp4))
    rec.log(f"video/{controller}", asset, static=True)
    ts = asset.read_frame_timestamps_nanos()
    rec.send_columns(f"video/{controller}",
                     indexes=[rr.TimeColumn("time", duration=(ts + int(t0 * 1e9)).astype("timedelta64[ns]"))],
                     columns=rr.VideoFrameReference.columns_nanos(ts))
