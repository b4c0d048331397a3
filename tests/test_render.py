"""End to end: `run case2 --controller pd --render --rerun --duration 2` → AV1 MP4 of 1280 × 720 (overview
beside the elbow close-up; link 2 and its mass where MuJoCo's cameras project them), PNG, .rrd read back
against the .npz."""

import math
import os
import subprocess
import sys

import numpy as np
import pytest

import flexarm_mj as fm
from flexarm_mj.model.statemap import StateMap

NAME = "case2_L2_0.05_M2_1_T2_corrected"


@pytest.fixture(scope="module")
def run_dir(tmp_path_factory):
    out = tmp_path_factory.mktemp("e2e")
    env = dict(os.environ, MUJOCO_GL="egl")
    p = subprocess.run([sys.executable, "-m", "flexarm_mj.run", "case2", "--controller", "pd", "--render", "--rerun",
                        "--duration", "2", "--out", str(out)], capture_output=True, text=True, timeout=600, env=env)
    assert p.returncode == 0, p.stderr
    return out, p


def _frames(path):
    import imageio_ffmpeg

    gen = imageio_ffmpeg.read_frames(str(path))
    meta = next(gen)
    w, h = meta["size"]
    return meta, np.array([np.frombuffer(f, np.uint8).reshape(h, w, 3) for f in gen])


@pytest.fixture(scope="module")
def video(run_dir):
    import mujoco

    from flexarm_mj.model.mjcf import arm_xml, scene_xml

    out, _ = run_dir
    meta, frames = _frames(out / f"{NAME}_pd.mp4")
    r = fm.SimResult.load(out / f"{NAME}_pd_mujoco.npz")
    m = mujoco.MjModel.from_xml_string(scene_xml(r.params), {"flexarm.xml": arm_xml(r.params).encode()})
    return meta, frames, r, m


def project(m, d, cam_name, point, w, h):
    """Pixel (u, v) of a world point [m] in camera ``cam_name`` of a w × h view (MuJoCo's pinhole)."""
    import mujoco

    cam = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_CAMERA, cam_name)
    R = d.cam_xmat[cam].reshape(3, 3)
    pc = R.T @ (np.asarray(point) - d.cam_xpos[cam])       # camera frame: looks along −z, y up
    f = (h / 2) / math.tan(math.radians(m.cam_fovy[cam]) / 2)
    return w / 2 + f * pc[0] / -pc[2], h / 2 - f * pc[1] / -pc[2]


def _pose(m, r, t):
    import mujoco

    d = mujoco.MjData(m)
    d.qpos[:] = StateMap.from_model(m).qpos(np.array([np.interp(t, r.t, r.x[:, k]) for k in range(8)]))
    mujoco.mj_forward(m, d)
    return d


def _red(img):
    img = img.astype(int)
    return (img[..., 0] > 150) & (img[..., 1] < 60) & (img[..., 2] < 60)


def test_mp4_is_av1_1280x720_real_time(run_dir, video):
    out, _ = run_dir
    meta, frames, _, _ = video
    assert meta["codec"] == "av1"          # decodes in the Rerun viewer without a system ffmpeg
    assert frames.shape == (61, 720, 1280, 3)  # 2 s at 30 fps, t = 0 … 2 s
    assert abs(meta["fps"] - 30) < 1e-6
    assert (out / f"{NAME}_pd.png").stat().st_size > 1000


def test_overview_shows_link2_moving_around_the_elbow(video):
    _, frames, r, m = video
    left = frames[:, :, :640]
    d = _pose(m, r, 1.5)
    elbow, tip = d.site("elbow").xpos.copy(), d.site("link2_tip").xpos.copy()
    assert np.linalg.norm(tip - elbow) == pytest.approx(r.params.L2)
    u, v = project(m, d, "overview", elbow, 640, 720)
    # frames 1/3 s apart (t = 1.33, 1.67 s): link 2 turned by ~0.6 rad, link 1 did not move
    diff = np.abs(left[40].astype(int) - left[50].astype(int)).sum(axis=2) > 30
    diff[:70, :] = False  # the overlay
    ys, xs = np.nonzero(diff)
    assert xs.size > 20, "no pixel changed: link 2 does not visibly move"
    assert np.hypot(xs.mean() - u, ys.mean() - v) < 40, (xs.mean(), ys.mean(), u, v)


def test_closeup_follows_the_elbow_and_the_mass_moves_tens_of_pixels(video):
    """The right half is the elbow camera: the unbalanced mass lands where MuJoCo projects the
    link2_tip site, and between two frames a quarter turn of θ2 apart it moves by tens of pixels."""
    _, frames, r, m = video
    right = frames[:, :, 640:]
    times = np.arange(frames.shape[0]) / 30
    th2 = np.interp(times, r.t, r.x[:, 2])
    b = frames.shape[0] - 1
    a = int(np.argmin(np.abs(th2 - (th2[b] - math.pi / 2))))
    assert abs(th2[b] - th2[a] - math.pi / 2) < 0.05, "no frame pair a quarter turn apart in the run"
    px = []
    for k in (a, b):
        d = _pose(m, r, times[k])
        ue, ve = project(m, d, "elbow_closeup", d.site("elbow").xpos, 640, 720)
        assert abs(ue - 320) < 2 and abs(ve - 360) < 2          # the camera follows the elbow
        u, v = project(m, d, "elbow_closeup", d.site("link2_tip").xpos, 640, 720)
        rgb = right[k][int(round(v)), int(round(u))].astype(int)
        assert rgb[0] > 150 and max(rgb[1], rgb[2]) < 60, (k, u, v, rgb)  # the red mass M2 is there
        px.append((u, v))
    moved = math.hypot(px[1][0] - px[0][0], px[1][1] - px[0][1])
    assert moved > 50, moved
    # measured in the pixels: red that appeared and red that vanished, one centroid each
    ra, rb = _red(right[a]), _red(right[b])
    ya, xa = np.nonzero(ra & ~rb)
    yb, xb = np.nonzero(rb & ~ra)
    assert xa.size > 100 and xb.size > 100
    assert math.hypot(xb.mean() - xa.mean(), yb.mean() - ya.mean()) > 40
    assert math.hypot(xb.mean() - px[1][0], yb.mean() - px[1][1]) < 25


def test_rrd_reads_back_equal_to_npz(run_dir):
    import rerun.chunk as rc

    out, p = run_dir
    store = rc.RrdReader(str(out / f"{NAME}_pd.rrd")).store()
    data = {}
    for ch in store.stream():
        rb = ch.to_record_batch()
        data.setdefault(ch.entity_path, []).append(
            {n: rb.column(n).to_pylist() for n in rb.schema.names if n not in ("time", "rerun.controls.RowId")})

    def scalars(path):
        return np.array([v[0] for b in data[path] for v in b.get("Scalars:scalars", [])])

    for eng in ("analytic", "mujoco"):
        r = fm.SimResult.load(out / f"{NAME}_pd_{eng}.npz")
        for k in range(8):
            e = scalars(f"/errors/pd/{eng}/e{k + 1}")
            assert e.size == r.t.size and np.array_equal(e, r.error[:, k])
            assert np.array_equal(scalars(f"/state/pd/{eng}/x{k + 1}"), r.x[:, k])
        for k in range(2):
            assert np.array_equal(scalars(f"/current/pd/{eng}/i{k + 1}"), r.current[:, k])
        assert f"/arm/pd/{eng}/link1" in data
    assert np.array_equal(scalars("/reference/pd/x3"), r.x_ref[:, 2])
    vid = [b for b in data["/video/pd"] if "VideoFrameReference:timestamp" in b]
    assert sum(len(b["VideoFrameReference:timestamp"]) for b in vid) == 61
    assert "/params" in data
    assert len(rc.RrdReader(str(out / f"{NAME}_pd.rrd")).blueprints()) == 1
    assert str(out / f"{NAME}_pd.rrd") in p.stdout


def test_no_gl_exits_2_with_physics_saved(tmp_path):
    env = dict(os.environ, MUJOCO_GL="glfw")
    env.pop("DISPLAY", None)
    p = subprocess.run([sys.executable, "-m", "flexarm_mj.run", "case2", "--render", "--duration", "0.5",
                        "--controller", "pd", "--out", str(tmp_path), "--quiet"], capture_output=True, text=True,
                       timeout=300, env=env)
    assert p.returncode == 2
    assert "MUJOCO_GL=egl" in p.stderr and len(p.stderr.strip().splitlines()) == 1
    assert (tmp_path / "case2_L2_0.05_M2_1_T0.5_corrected_pd_mujoco.npz").exists() and not list(tmp_path.glob("*.mp4"))
    assert not list(tmp_path.glob(".tmp-*"))
