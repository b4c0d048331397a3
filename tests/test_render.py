"""End to end: `run case2 --render --rerun --duration 3` → MP4 (decoded, link 2 moving around the elbow site), PNG, .rrd read back against the .npz."""

import math
import os
import subprocess
import sys

import numpy as np
import pytest

import flexarm_mj as fm
from flexarm_mj.statemap import StateMap

NAME = "case2_L2_0.05_M2_1_corrected"


@pytest.fixture(scope="module")
def run_dir(tmp_path_factory):
    out = tmp_path_factory.mktemp("e2e")
    env = dict(os.environ, MUJOCO_GL="egl")
    p = subprocess.run([sys.executable, "-m", "flexarm_mj.run", "case2", "--render", "--rerun", "--duration", "3",
                        "--out", str(out)], capture_output=True, text=True, timeout=600, env=env)
    assert p.returncode == 0, p.stderr
    return out, p


def _frames(path):
    import imageio_ffmpeg

    gen = imageio_ffmpeg.read_frames(str(path))
    meta = next(gen)
    w, h = meta["size"]
    return meta, np.array([np.frombuffer(f, np.uint8).reshape(h, w, 3) for f in gen])


def test_mp4_frames_show_the_rotating_link(run_dir):
    import mujoco

    from flexarm_mj.mjcf import arm_xml, scene_xml

    out, _ = run_dir
    for ctrl in fm.CONTROLLERS:
        mp4 = out / f"{NAME}_{ctrl}.mp4"
        meta, frames = _frames(mp4)
        assert frames.shape[0] == 91  # 3 s at 30 fps, t = 0 … 3 s
        assert abs(meta["fps"] - 30) < 1e-6
        assert (out / f"{NAME}_{ctrl}.png").stat().st_size > 1000
    # where does the second link move? around the elbow site (the joint-2 axis in link 2's plane),
    # read from MuJoCo at the recorded state and projected through the camera
    r = fm.SimResult.load(out / f"{NAME}_pd_mujoco.npz")
    p = r.params
    m = mujoco.MjModel.from_xml_string(scene_xml(p), {"flexarm.xml": arm_xml(p).encode()})
    cam = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_CAMERA, "overview")
    d = mujoco.MjData(m)
    x2 = np.array([np.interp(2.0, r.t, r.x[:, k]) for k in range(8)])
    d.qpos[:] = StateMap.from_model(m).qpos(x2)
    mujoco.mj_forward(m, d)
    elbow, tip = d.site("elbow").xpos.copy(), d.site("link2_tip").xpos.copy()
    assert np.linalg.norm(tip - elbow) == pytest.approx(p.L2)
    h, w = frames.shape[1:3]
    f = (h / 2) / math.tan(math.radians(m.cam_fovy[cam]) / 2)
    campos = d.cam_xpos[cam]
    depth = elbow[1] - campos[1]
    u = w / 2 + f * (elbow[0] - campos[0]) / depth
    v = h / 2 - f * (elbow[2] - campos[2]) / depth
    # frames 1/3 s apart in the steady part: link 2 turned by ~0.5 rad, link 1 did not move
    a, b = frames[60].astype(int), frames[70].astype(int)
    diff = np.abs(a - b).sum(axis=2) > 30
    diff[:40, :] = False  # the time stamp
    ys, xs = np.nonzero(diff)
    assert xs.size > 20, "no pixel changed: link 2 does not visibly move"
    assert np.hypot(xs.mean() - u, ys.mean() - v) < 40, (xs.mean(), ys.mean(), u, v)
    # and the site at the link-2 mass lands on the red mass in the frames (in the changed region)
    sm = StateMap.from_model(m)
    for k in (30, 60, 70):
        xk = np.array([np.interp(k / 30, r.t, r.x[:, j]) for j in range(8)])
        d.qpos[:] = sm.qpos(xk)
        mujoco.mj_forward(m, d)
        P, c = d.site("link2_tip").xpos, d.cam_xpos[cam]
        uk, vk = w / 2 + f * (P[0] - c[0]) / (P[1] - c[1]), h / 2 - f * (P[2] - c[2]) / (P[1] - c[1])
        rgb = frames[k][int(round(vk)), int(round(uk))].astype(int)
        assert rgb[0] > 150 and max(rgb[1], rgb[2]) < 60, (k, uk, vk, rgb)
        if k in (60, 70):
            assert np.min(np.hypot(xs - uk, ys - vk)) < 5


def test_rrd_reads_back_equal_to_npz(run_dir):
    import rerun.chunk as rc

    out, p = run_dir
    store = rc.RrdReader(str(out / f"{NAME}.rrd")).store()
    data = {}
    for ch in store.stream():
        rb = ch.to_record_batch()
        data.setdefault(ch.entity_path, []).append(
            {n: rb.column(n).to_pylist() for n in rb.schema.names if n not in ("time", "rerun.controls.RowId")})

    def scalars(path):
        return np.array([v[0] for b in data[path] for v in b.get("Scalars:scalars", [])])

    for ctrl in fm.CONTROLLERS:
        for eng in ("analytic", "mujoco"):
            r = fm.SimResult.load(out / f"{NAME}_{ctrl}_{eng}.npz")
            for k in range(8):
                e = scalars(f"/errors/{ctrl}/{eng}/e{k + 1}")
                assert e.size == r.t.size and np.array_equal(e, r.error[:, k])
                assert np.array_equal(scalars(f"/state/{ctrl}/{eng}/x{k + 1}"), r.x[:, k])
            for k in range(2):
                assert np.array_equal(scalars(f"/current/{ctrl}/{eng}/i{k + 1}"), r.current[:, k])
            assert f"/arm/{ctrl}/{eng}/link1" in data
        ref = scalars(f"/reference/{ctrl}/x3")
        assert np.array_equal(ref, r.x_ref[:, 2])
        vid = [b for b in data[f"/video/{ctrl}"] if "VideoFrameReference:timestamp" in b]
        assert sum(len(b["VideoFrameReference:timestamp"]) for b in vid) == 91
    assert "/params" in data
    # the blueprint is in the file
    assert len(rc.RrdReader(str(out / f"{NAME}.rrd")).blueprints()) == 1
    assert str(out / f"{NAME}.rrd") in p.stdout


def test_no_gl_exits_2_with_physics_saved(tmp_path):
    env = dict(os.environ, MUJOCO_GL="glfw")
    env.pop("DISPLAY", None)
    p = subprocess.run([sys.executable, "-m", "flexarm_mj.run", "case2", "--render", "--duration", "0.5",
                        "--controller", "pd", "--out", str(tmp_path), "--quiet"], capture_output=True, text=True,
                       timeout=300, env=env)
    assert p.returncode == 2
    assert "MUJOCO_GL=egl" in p.stderr and len(p.stderr.strip().splitlines()) == 1
    assert (tmp_path / f"{NAME}_pd_mujoco.npz").exists() and not list(tmp_path.glob("*.mp4"))
    assert not list(tmp_path.glob(".tmp-*"))
