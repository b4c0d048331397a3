"""What a person sees, checked from the files: the Rerun recording's colours, panels, y-ranges, the engine
difference series and the 3D arm's geometry; the live viewer's error without a display."""

import math
import os
import subprocess
import sys

import numpy as np
import pytest

import flexarm_mj as fm
from flexarm_mj import rerun_log
from flexarm_mj.names import POS

DURATION = 1.0
WINDOW = (0.75, 1.0)


@pytest.fixture(scope="module")
def recording(tmp_path_factory):
    import rerun.chunk as rc

    runs = [fm.simulate("case2", "pd", engine=g, duration=DURATION) for g in ("analytic", "mujoco")]
    path = rerun_log.write_recording(tmp_path_factory.mktemp("rrd") / "pd.rrd", runs, window=WINDOW)
    reader = rc.RrdReader(str(path))
    data = {}
    for ch in reader.store().stream():
        rb = ch.to_record_batch()
        cols = {n: rb.column(n).to_pylist() for n in rb.schema.names if n not in ("time", "rerun.controls.RowId")}
        if "time" in rb.schema.names:
            cols["time"] = [v.total_seconds() for v in rb.column("time").to_pylist()]
        data.setdefault(ch.entity_path, []).append(cols)
    bp = {}
    for ch in reader.store(store=reader.blueprints()[0]).stream():
        rb = ch.to_record_batch()
        for n in rb.schema.names:
            if n.startswith(("ViewBlueprint", "ViewContents", "ScalarAxis")):
                bp.setdefault(n, []).extend(rb.column(n).to_pylist())
    return runs, data, bp


def _col(data, path, name):
    return [v for b in data[path] for v in b.get(name, []) if v is not None]


def _scalars(data, path):
    return np.array([v[0] for v in _col(data, path, "Scalars:scalars")])


def test_every_series_has_its_own_colour_and_mujoco_is_lighter(recording):
    _, data, _ = recording
    colours = {}
    for g in ("analytic", "mujoco"):
        for k in range(1, 9):
            (c,) = _col(data, f"/errors/pd/{g}/e{k}", "SeriesLines:colors")
            colours[g, k] = c[0] if isinstance(c, list) else c
    pos = [colours[g, k] for g in ("analytic", "mujoco") for k in (1, 3, 5, 7)]
    assert len(set(pos)) == 8                     # e1 e3 e5 e7 × two engines: eight colours
    for k in (1, 3, 5, 7):                        # same hue, MuJoCo lighter (RGB packed as 0xRRGGBBAA)
        a, m = (np.array([(colours[g, k] >> s) & 255 for s in (24, 16, 8)]) for g in ("analytic", "mujoco"))
        assert np.all(m >= a) and m.sum() > a.sum() + 100
    w = {g: _col(data, f"/errors/pd/{g}/e1", "SeriesLines:widths")[0] for g in ("analytic", "mujoco")}
    assert w["mujoco"] < w["analytic"]


def test_panels_and_entity_paths(recording):
    _, data, bp = recording
    names = {n[0] if isinstance(n, list) else n for n in bp["ViewBlueprint:display_name"]}
    for want in ("position errors", "velocity errors", "analytic − MuJoCo", "currents", "arm (MJCF geoms)",
                 "parameters"):
        assert any(want in n for n in names), (want, names)
    queries = [q for qs in bp["ViewContents:query"] for q in (qs or [])]
    assert "+ /errors/pd/mujoco/e7" in queries and "+ /window/pd/e_hi" in queries
    assert {"/params", "/diff/pd/dtheta1", "/window/pd/e_hi", "/arm/pd/mujoco/link2/link2_mass"} <= set(data)
    text = "".join(_col(data, "/params", "TextDocument:text")[0])
    assert "| L2 | 0.05 | m |" in text


def test_position_error_y_range_is_on_the_steady_band(recording):
    runs, _, bp = recording
    steady = max(np.max(np.abs(r.error[(r.t >= WINDOW[0]) & (r.t <= WINDOW[1])][:, POS])) for r in runs)
    transient = max(np.max(np.abs(r.error[:, POS])) for r in runs)
    ranges = [tuple(v[0] if isinstance(v, list) and len(v) == 1 else v) for v in bp["ScalarAxis:range"]]
    hi = [max(abs(lo), abs(h)) for lo, h in ranges]
    # one of the ranges is the position-error panel's: covers the steady maximum, within 10 × of it
    assert any(steady <= h <= 10 * steady for h in hi), (steady, hi)
    assert transient > 10 * steady      # (so the autoscaled axis would have hidden the steady errors)


def test_difference_series_is_the_engines_difference_in_microrad(recording):
    runs, data, _ = recording
    a, m = runs
    for j, k in enumerate(POS):
        d = _scalars(data, f"/diff/pd/dtheta{j + 1}")
        want = (a.x[:, k] - np.column_stack([np.interp(a.t, m.t, m.x[:, k])])[:, 0]) * 1e6
        assert d.size == a.t.size and np.allclose(d, want, rtol=0, atol=1e-12)
    # not a zero series: both engines on CVODES (MuJoCo's default since issue 14) differ by ~1e-10 rad
    assert np.max(np.abs(_scalars(data, "/diff/pd/dtheta2"))) > 1e-5


def test_window_box_spans_the_metric_window_at_the_steady_maximum(recording):
    runs, data, _ = recording
    t = _col(data, "/window/pd/e_hi", "time")
    v = _scalars(data, "/window/pd/e_hi")
    steady = max(np.max(np.abs(r.error[(r.t >= WINDOW[0]) & (r.t <= WINDOW[1])][:, POS])) for r in runs)
    assert min(t) == pytest.approx(WINDOW[0]) and max(t) == pytest.approx(WINDOW[1])
    assert v.max() == pytest.approx(steady)


def test_3d_arm_poses_are_the_kinematics_of_the_recorded_state(recording):
    """The elbow body (rotor2) sits at L1 (sin θ1, 0, cos θ1) from the shoulder (angles from the upward
    vertical, rotation about +y), at every logged frame."""
    runs, data, _ = recording
    for r in runs:
        tr = np.array(_col(data, f"/arm/pd/{r.engine}/rotor2", "Transform3D:translation")).reshape(-1, 3)
        sh = np.array(_col(data, f"/arm/pd/{r.engine}/rotor1", "Transform3D:translation")).reshape(-1, 3)
        t = np.array(_col(data, f"/arm/pd/{r.engine}/rotor2", "time"))
        assert t.size == int(DURATION * 30) + 1
        th1 = np.interp(t, r.t, r.x[:, 0])
        want = sh + r.params.L1 * np.column_stack([np.sin(th1), 0 * th1, np.cos(th1)])
        assert np.allclose(tr, want, rtol=0, atol=1e-6)      # float32 in the file: ~1e-7 m


def test_series_color_is_distinct_per_quantity():
    cols = {tuple(rerun_log.series_color(k, g)) for k in range(4) for g in ("analytic", "mujoco")}
    assert len(cols) == 8


def test_viewer_without_display_is_one_line_exit_2(tmp_path):
    env = {k: v for k, v in os.environ.items() if k not in ("DISPLAY", "WAYLAND_DISPLAY")}
    p = subprocess.run([sys.executable, "-m", "flexarm_mj.view", "case2", "--controller", "pd"],
                       capture_output=True, text=True, timeout=120, env=env, cwd=tmp_path)
    assert p.returncode == 2
    lines = p.stderr.strip().splitlines()
    assert len(lines) == 1 and "no display" in lines[0] and "xvfb-run" in lines[0], p.stderr
    assert list(tmp_path.iterdir()) == []


@pytest.mark.parametrize("args,why", [(["case9"], "invalid choice"), (["case2", "--speed", "0"], "--speed"),
                                      (["case2", "--controller", "voltage"], "case")])
def test_viewer_bad_input_is_one_line_exit_2(args, why):
    from flexarm_mj import view

    env_display = os.environ.get("DISPLAY")
    try:
        os.environ["DISPLAY"] = ":999"           # the checks come before the window
        code = view.main(args)
    finally:
        if env_display is None:
            os.environ.pop("DISPLAY", None)
        else:
            os.environ["DISPLAY"] = env_display
    assert code == 2


def test_viewer_playback_pose_matches_the_result():
    import mujoco

    from flexarm_mj.mjcf import arm_xml, scene_xml
    from flexarm_mj.view import playback_qpos

    r = fm.simulate("case1", "pd", duration=0.2)
    p = r.params
    m = mujoco.MjModel.from_xml_string(scene_xml(p), {"flexarm.xml": arm_xml(p).encode()})
    d = mujoco.MjData(m)
    d.qpos[:] = playback_qpos(r, m, 0.1)
    mujoco.mj_kinematics(m, d)
    th1 = np.interp(0.1, r.t, r.x[:, 0])
    elbow = d.body("rotor2").xpos - d.body("rotor1").xpos
    assert elbow == pytest.approx(p.L1 * np.array([math.sin(th1), 0.0, math.cos(th1)]), abs=1e-9)


def test_case3_has_no_link2_errors_in_the_position_panel():
    assert rerun_log.free_link2("case3") and not rerun_log.free_link2("case2")


@pytest.mark.parametrize("kw", [{"codec": "mpeg1"}, {"width": 641}, {"height": 4000}, {"start": -1.0}])
def test_render_bad_settings_are_parameter_errors(kw, tmp_path):
    from flexarm_mj.render import render_run

    r = fm.simulate("case1", "pd", duration=0.05)
    with pytest.raises(fm.ParameterError):
        render_run(r, tmp_path / "never.mp4", **kw)
    assert list(tmp_path.iterdir()) == []


def test_live_mj_step_loop_follows_the_analytic_run():
    """The live hook's closed loop (mj_step at the scene's 2e-6 s, the law's current into ctrl) lands
    where the analytic engine does after 10 ms of the case-1 start-up (θ moves by ~1 rad)."""
    import mujoco

    from flexarm_mj.mjcf import arm_xml, scene_xml
    from flexarm_mj.statemap import StateMap
    from flexarm_mj.view import mj_step_live

    case = fm.get_case("case1")
    p = case.default_params()
    m = mujoco.MjModel.from_xml_string(scene_xml(p), {"flexarm.xml": arm_xml(p).encode()})
    d = mujoco.MjData(m)
    step = mj_step_live("pd", frame_budget=60.0)(m, d, case, p)
    assert step(d, 0.01) == pytest.approx(0.01, abs=3e-6)
    x = StateMap.from_model(m).x(d.qpos, d.qvel)
    r = fm.simulate("case1", "pd", duration=0.01, dt_out=0.0005)
    assert np.max(np.abs(r.x[-1, POS] - r.x[0, POS])) > 0.5
    assert np.max(np.abs(x[POS] - r.x[-1, POS])) < 1e-3
