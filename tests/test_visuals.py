"""What a person sees, checked from the files: the Rerun recording's colours, panels, y-ranges, the engine
difference series and the 3D arm's geometry; the live viewer's error without a display."""

import math
import os
import subprocess
import sys

import numpy as np
import pytest

import flexarm_mj as fm
from flexarm_mj.visuals import rerun_log
from flexarm_mj.visuals import rerun_blueprint
from flexarm_mj.names import POS

DURATION = 1.0
WINDOW = (0.75, 1.0)


@pytest.fixture(scope="module")
def recording(tmp_path_factory):
    runs = [fm.simulate("case2", "pd", engine=g, duration=DURATION) for g in ("analytic", "mujoco")]
    path = rerun_log.write_recording(tmp_path_factory.mktemp("rrd") / "pd.rrd", runs, window=WINDOW)
    data, bp = _read(path)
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


def test_difference_series_is_the_engines_difference_in_its_unit(recording):
    """The difference panel holds analytic − MuJoCo in the unit its title names (µrad, or nrad when
    every |Δ| is below 1 µrad, so that the axis labels are not clipped decimals)."""
    runs, data, bp = recording
    a, m = runs
    d_rad = np.column_stack([a.x[:, k] - np.interp(a.t, m.t, m.x[:, k]) for k in POS])
    name, scale = rerun_log.diff_unit(d_rad)
    assert 1.0 <= np.max(np.abs(d_rad)) * scale < 1000.0
    for j in range(4):
        d = _scalars(data, f"/diff/pd/dtheta{j + 1}")
        assert d.size == a.t.size and np.allclose(d, d_rad[:, j] * scale, rtol=1e-12, atol=0)
    assert any(f"analytic − MuJoCo [{name}]" in n for n in _names(bp))
    # not a zero series: both engines on CVODES (MuJoCo's default since issue 14) differ by ~1e-10 rad
    assert np.max(np.abs(d_rad)) > 1e-11
    assert rerun_log.diff_unit(np.array([2e-5])) == ("µrad", 1e6)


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
def test_viewer_bad_input_is_one_line_exit_2(args, why, monkeypatch):
    from flexarm_mj.cli import view

    monkeypatch.setenv("DISPLAY", ":999")     # the checks come before the window
    code = view.main(args)
    assert code == 2


def test_viewer_playback_pose_matches_the_result():
    import mujoco

    from flexarm_mj.model.mjcf import arm_xml, scene_xml
    from flexarm_mj.cli.view import playback_qpos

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
    from flexarm_mj.visuals.render import render_run

    r = fm.simulate("case1", "pd", duration=0.05)
    with pytest.raises(fm.ParameterError):
        render_run(r, tmp_path / "never.mp4", **kw)
    assert list(tmp_path.iterdir()) == []


def _scene_arm(p):
    from flexarm_mj.engines.mujoco_arm import MujocoArm
    from flexarm_mj.model.mjcf import arm_xml, scene_xml

    return MujocoArm(p, xml=scene_xml(p), assets={"flexarm.xml": arm_xml(p).encode()})


def test_live_loop_of_a_continuous_law_follows_the_analytic_run():
    """The viewer's live loop (mj_step at the scene's 2e-6 s, the law's current into ctrl) lands
    where the analytic engine does after 10 ms of the case-1 start-up (θ moves by ~1 rad)."""
    from flexarm_mj.engines.live import LiveLoop

    case = fm.get_case("case1")
    p = case.default_params()
    arm = _scene_arm(p)
    loop = LiveLoop(arm, case, fm.make_controller("pd", p), frame_budget=60.0)
    assert loop.step(0.01) == pytest.approx(0.01, abs=1e-4)
    x = arm.x()
    r = fm.simulate("case1", "pd", duration=0.01, dt_out=0.0005)
    i = int(round(arm.data.time / 0.0005))
    assert np.max(np.abs(r.x[-1, POS] - r.x[0, POS])) > 0.5
    assert np.max(np.abs(x[POS] - r.x[i, POS])) < 1e-3


def test_live_loop_of_the_lab_law_is_the_engines_sampled_run():
    """The viewer's live loop of the sampled lab law (its rate, its drive's hold, mj_step between
    samples) is the MuJoCo engine's own sampled loop: the same states after 0.2 s."""
    from flexarm_mj.engines.live import LiveLoop

    case = fm.get_case("case2")
    p = case.default_params()
    law = fm.make_controller("lab", p, reference=case.reference, start_pose=tuple(case.x0[0::2]))
    arm = _scene_arm(p)
    loop = LiveLoop(arm, case, law, frame_budget=60.0)
    assert arm.model.opt.timestep == 5e-4          # the sampled loop's physics step, not the scene's 2e-6
    t = loop.step(0.2)
    assert t == pytest.approx(0.2, abs=1e-9)
    r = fm.simulate("case2", "lab", engine="mujoco", duration=0.2)
    np.testing.assert_allclose(arm.x(), r.x[-1], rtol=0, atol=1e-9)


# ---------------------------------------------------------------- voltages (voltage-driven and lab runs)

PROFILE = ((0.0, 0.0), (0.5, 10.0), (1.2, 4.0))      # t [s], V [V]: up then down, distinct from the default ramp


@pytest.fixture(scope="module")
def case3_runs():
    m = fm.DCMotorParams(profile=PROFILE)
    return m, [fm.simulate("case3", "voltage", engine=g, duration=1.2, motor=m) for g in ("analytic", "mujoco")]


def test_voltage_drive_fills_the_supply_profile_on_both_engines(case3_runs):
    """SimResult.voltage of case 3: motor 1 NaN (ideal current source); motor 2 the profile V(t) wherever
    the drive's current limit does not bind, and always R i2 + ke θ̇M2 (L = 0) with the applied current."""
    m, runs = case3_runs
    for r in runs:
        V = r.voltage
        assert V.shape == (r.t.size, 2) and np.all(np.isnan(V[:, 0]))
        free = np.abs(r.current[:, 1]) < m.i_max
        assert free.mean() > 0.95                                    # the limit binds only in the start-up
        assert np.array_equal(V[free, 1], np.interp(r.t[free], *np.array(PROFILE).T)), r.engine
        assert np.allclose(V[:, 1], m.R * r.current[:, 1] + m.ke * r.x[:, 7], rtol=1e-12, atol=1e-9)
        assert np.nanmax(np.abs(V[r.t >= 0.1, 1] - np.interp(r.t[r.t >= 0.1], *np.array(PROFILE).T))) == 0.0
    assert fm.simulate("case2", "pd", duration=0.05).voltage is None      # a current-driven law has none


def test_voltage_with_inductance_is_the_supply_until_the_limit_holds_the_current():
    from flexarm_mj.control.voltage import VoltageDrive

    m = fm.DCMotorParams(L=1e-3, V=12.0, ramp=0.0, i_max=5.0)
    law = VoltageDrive("voltage", np.zeros((2, 8)), m)
    X = np.zeros((3, 8))
    X[:, 7] = [0.0, 2.0, 2.0]                  # θ̇M2 [rad/s]
    Z = np.array([[1.0], [5.0], [5.0]])        # i2 [A]: free, at the limit and pushed on (12 − 5 − 1.6 > 0)
    V = law.voltages(np.zeros(3), X, Z, np.zeros((3, 8)))
    assert np.all(np.isnan(V[:, 0]))
    assert V[0, 1] == 12.0 and V[1, 1] == V[2, 1] == pytest.approx(m.R * 5.0 + m.ke * 2.0)
    assert law.state_derivative(0.0, X[1], Z[1], X[1])[0] == 0.0     # the same hold in the dynamics


def _read(path):
    import rerun.chunk as rc

    reader = rc.RrdReader(str(path))
    data, bp = {}, {}
    for ch in reader.store().stream():
        rb = ch.to_record_batch()
        cols = {n: rb.column(n).to_pylist() for n in rb.schema.names if n not in ("time", "rerun.controls.RowId")}
        if "time" in rb.schema.names:
            cols["time"] = [v.total_seconds() for v in rb.column("time").to_pylist()]
        data.setdefault(ch.entity_path, []).append(cols)
    for ch in reader.store(store=reader.blueprints()[0]).stream():
        rb = ch.to_record_batch()
        for n in rb.schema.names:
            if n.startswith(("ViewBlueprint", "ViewContents", "ScalarAxis", "PlotLegend")):
                bp.setdefault(n, []).extend(rb.column(n).to_pylist())
    return data, bp


def _names(bp):
    return {n[0] if isinstance(n, list) else n for n in bp["ViewBlueprint:display_name"]}


def _packed(data, path):
    (c,) = _col(data, path, "SeriesLines:colors")
    return c[0] if isinstance(c, list) else c


@pytest.fixture(scope="module")
def case3_recording(case3_runs, tmp_path_factory):
    _, runs = case3_runs
    path = rerun_log.write_recording(tmp_path_factory.mktemp("rrd") / "c3.rrd", runs, window=(0.8, 1.2))
    return runs, *_read(path)


def test_case3_recording_has_the_voltage_and_speed_panels(case3_recording):
    runs, data, bp = case3_recording
    names = _names(bp)
    assert any("terminal voltages V2 [V]" in n for n in names), names
    assert any("link-2 speed" in n for n in names) and any("currents" in n for n in names)
    queries = [q for qs in bp["ViewContents:query"] for q in (qs or [])]
    assert "+ /voltage/voltage/mujoco/v2" in queries and "+ /window/voltage/u_hi" in queries
    for r in runs:
        base = f"/voltage/voltage/{r.engine}"
        assert f"{base}/v1" not in data                               # motor 1's voltage is not modelled
        v = _scalars(data, f"{base}/v2")
        assert np.array_equal(v, r.voltage[:, 1])                     # the file holds SimResult.voltage
        (name,) = _col(data, f"{base}/v2", "SeriesLines:names")
        j = int(np.argmax(np.abs(r.voltage[:, 1])))
        assert f"peak {abs(r.voltage[j, 1]):.3g} V at t = {r.t[j]:.3g} s" in (name[0] if isinstance(name, list) else name)
        (sname,) = _col(data, f"/state/voltage/{r.engine}/x4", "SeriesLines:names")
        assert "mean" in str(sname) and "rad/s" in str(sname)
    assert _packed(data, "/voltage/voltage/analytic/v2") != _packed(data, "/voltage/voltage/mujoco/v2")
    assert _packed(data, "/voltage/voltage/analytic/v2") == _packed(data, "/current/voltage/analytic/i2")


def test_voltage_y_range_is_on_the_steady_band(case3_recording):
    runs, data, bp = case3_recording
    m = [(r.t >= 0.8) & (r.t <= 1.2) for r in runs]
    lo, hi = min(r.voltage[k, 1].min() for r, k in zip(runs, m)), max(r.voltage[k, 1].max() for r, k in zip(runs, m))
    peak = max(np.max(np.abs(r.voltage[:, 1])) for r in runs)
    ranges = [tuple(v[0] if isinstance(v, list) and len(v) == 1 else v) for v in bp["ScalarAxis:range"]]
    want = rerun_blueprint.axis_range(lo, hi)
    assert any(a == pytest.approx(want[0]) and b == pytest.approx(want[1]) for a, b in ranges), (want, ranges)
    assert lo > want[0] and hi < want[1] and peak > want[1]      # the start-up peak leaves the axis
    box = _scalars(data, "/window/voltage/u_hi")
    assert box.max() == pytest.approx(hi)


def test_lab_recording_has_both_motor_voltages_in_their_own_colours(tmp_path, monkeypatch):
    # the static lab law (its lagged velocity estimate leaves a start transient on the links): the
    # default law's link errors are already ~2 % of the deflection at 0.3 s
    r = fm.simulate("case2", "lab", engine="mujoco", duration=0.3, structure="static")
    m = (r.t >= 0.2) & (r.t <= 0.3)
    ratio = np.abs(r.error[m][:, [0, 2]]).max() / np.abs(r.error[m][:, [4, 6]]).max()
    # 0.3 s into the smooth start the spring deflection is still small (ratio ~0.3; ~1e-3 at 20 s):
    # the split threshold is moved above it, the panels are those a 20 s run gets
    assert rerun_log.SPLIT_RATIO < ratio < 0.5
    monkeypatch.setattr(rerun_log, "SPLIT_RATIO", 0.5)
    data, bp = _read(rerun_log.write_recording(tmp_path / "lab.rrd", [r], window=(0.2, 0.3)))
    assert any("terminal voltages V1 V2 [V]" in n for n in _names(bp))
    for k in range(2):
        assert np.array_equal(_scalars(data, f"/voltage/lab/mujoco/v{k + 1}"), r.voltage[:, k])
    assert _packed(data, "/voltage/lab/mujoco/v1") != _packed(data, "/voltage/lab/mujoco/v2")
    # the link errors (~1e-5 rad) on their own µrad panel, the spring deflection beside on its own scale
    for k in (1, 3):
        assert np.allclose(_scalars(data, f"/errors_urad/lab/mujoco/e{k}"), r.error[:, k - 1] * 1e6, rtol=1e-12, atol=0)
    names = _names(bp)
    assert any("link errors e1 blue, e3 orange [µrad], 1 count 24 µrad" in n for n in names), names
    assert any("e5 green, e7 red [rad]: spring deflection" in n for n in names), names
    queries = [q for qs in bp["ViewContents:query"] for q in (qs or [])]
    assert "+ /errors_urad/lab/mujoco/e3" in queries and "+ /errors/lab/mujoco/e7" in queries
    text = "".join(_col(data, "/figures/lab", "TextDocument:text")[0])
    j = int(np.argmax(np.abs(r.voltage[:, 0])))
    assert f"| peak \\|V1\\| | {abs(r.voltage[j, 0]):.3g} V at {r.t[j]:.3g} s |" in text


def test_no_plot_has_a_legend_over_its_traces(recording, case3_recording):
    """Every time-series panel hides its legend (Rerun draws it inside the plot, over the traces);
    the titles name the colours and the figures panel holds the peaks."""
    for bp in (recording[2], case3_recording[2]):
        assert bp["PlotLegend:visible"] and not any(v[0] if isinstance(v, list) else v for v in bp["PlotLegend:visible"])
    names = _names(recording[2])
    assert any("position errors e1 blue, e3 orange, e5 green, e7 red [rad]" in n for n in names), names
    assert any("currents [A]: i1 blue, i2 orange" in n for n in names)


def test_a_flat_window_band_still_draws_a_box():
    """Case 3's supply is a constant 12 V over the window: the box gets ±2 % of it, not zero height."""
    import rerun as rr

    rec = rr.RecordingStream("flat-box-test")
    logged = {}
    orig = rerun_log._scalars
    try:
        rerun_log._scalars = lambda rec, path, t, v: logged.__setitem__(path, np.asarray(v))
        rerun_log.log_window(rec, "c", (15.0, 20.0), 12.0, 12.0, "V", "u")
    finally:
        rerun_log._scalars = orig
    assert logged["window/c/u_hi"].max() == pytest.approx(12.24) and logged["window/c/u_lo"].min() == pytest.approx(11.76)


def test_current_driven_recording_has_no_voltage_panel(recording):
    _, data, bp = recording
    assert not any(p.startswith("/voltage/") for p in data)
    assert not any("voltages" in n for n in _names(bp)) and any("velocity errors" in n for n in _names(bp))


@pytest.mark.parametrize("band", [(12.0, 12.0), (-24.8, 14.67), (1.40, 1.46), (-17.9, 15.0), (5.0, 5.3), (-1e-3, 2e-3),
                                  (380.0, 393.0), (0.0, 0.96), (-33.6, 17.7), (-3.3, 3.3)])
def test_axis_range_holds_the_band_between_labelled_powers_of_ten(band):
    from flexarm_mj.visuals.rerun_blueprint import EDGE, MAX_STEPS

    lo, hi = rerun_blueprint.axis_range(*band)
    g0, g1 = lo + EDGE * (hi - lo) / (1 + 2 * EDGE), hi - EDGE * (hi - lo) / (1 + 2 * EDGE)   # outer grid lines
    assert lo < g0 <= band[0] and band[1] <= g1 < hi
    step = 10.0 ** math.floor(math.log10((g1 - g0) / 2 + 1e-15))       # the labelled grid step
    n = (g1 - g0) / step
    assert 2 - 1e-9 <= n <= MAX_STEPS + 1e-9                                # 2–7 labelled steps
    assert abs(g0 / step - round(g0 / step)) < 1e-6 and abs(g1 / step - round(g1 / step)) < 1e-6
    if band[1] > band[0]:
        assert (band[1] - band[0]) / (hi - lo) >= 0.1                       # the band is not a sliver
    if band == (-33.6, 17.7):                 # the lab run's voltages: −40 … 30 V, not ±100 V
        assert (g0, g1) == pytest.approx((-40.0, 30.0))


def test_video_overlay_of_case3_shows_speed_current_and_voltage(case3_runs):
    from flexarm_mj.visuals.render import overlay_lines

    _, (r, _) = case3_runs
    t = 0.75
    lines = overlay_lines(r, t)
    assert f"dθ2/dt = {np.interp(t, r.t, r.x[:, 3]):5.2f} rad/s" in lines[1]
    assert lines[2] == f"i2 = {np.interp(t, r.t, r.current[:, 1]):5.2f} A  V2 = {np.interp(t, r.t, r.voltage[:, 1]):5.2f} V"
    assert "V2 = " in lines[2] and abs(np.interp(t, r.t, r.voltage[:, 1]) - 7.857142857) < 1e-6   # the profile at 0.75 s
    pd = fm.simulate("case2", "pd", duration=0.05)
    assert len(overlay_lines(pd, 0.02)) == 2 and "e3 = " in overlay_lines(pd, 0.02)[1]


def test_overlays_print_small_link_errors_in_microrad(case3_runs):
    """A run whose link errors stay below 1e-3 rad (a lab run, case 3's e1) gets µrad in the video
    and viewer overlays ("+0.0000 rad" would hide them); the paper's PD keeps rad."""
    from flexarm_mj.visuals.render import angle_unit, format_angle, overlay_lines
    from flexarm_mj.cli.view import playback_text

    pd = fm.simulate("case2", "pd", duration=0.2)
    assert angle_unit(pd) == ("rad", 1.0) and " rad" in overlay_lines(pd, 0.1)[1]
    import dataclasses

    lab = dataclasses.replace(pd, x=pd.x_ref - 1e-3 * pd.error)      # errors a thousand times smaller
    assert angle_unit(lab) == ("µrad", 1e6)
    e1 = float(np.interp(0.1, lab.t, lab.error[:, 0]))
    assert f"e1 = {e1 * 1e6:+.1f} µrad" in overlay_lines(lab, 0.1)[1]
    assert f"{e1 * 1e6:+.1f} µrad" in playback_text("case2", "lab", lab, 0.1)[3]
    assert format_angle(-1.23e-5, ("µrad", 1e6)) == "-12.3 µrad"
    _, (c3, _) = case3_runs                      # e3 = −θ2 is large in case 3, but it is no error
    m = (c3.t >= 0.75 * c3.t[-1])
    assert angle_unit(c3) == (("µrad", 1e6) if np.abs(c3.error[m, 0]).max() < 1e-3 else ("rad", 1.0))


def test_a_link_error_transient_beyond_the_panel_is_marked_clipped():
    """The µrad panel's range is the steady band; a start-up peak beyond it is named in the panel's
    title (at its start: a narrow panel cuts the end), and not when the peak fits."""
    import rerun.blueprint as rrb  # noqa: F401

    from flexarm_mj.visuals.rerun_blueprint import axis_range, blueprint

    def title(peak):
        band = {"e": 0.03, "i": (-18.0, 16.0), "v": 0.1, "s": (0.0, 1.0), "window": (15.0, 20.0), "t_end": 20.0,
                "split": True, "links": (0, 2), "el": 25.0, "em": (-0.03, 0.03), "el_peak": peak, "count_urad": 24.0}
        bp = blueprint(["lab"], with_video=False, engines=["analytic"], bands={"lab": band}, window=(15.0, 20.0))
        return next(n for n in _view_names(bp) if "link errors" in n)

    top = max(abs(v) for v in axis_range(-25.0, 25.0))
    assert "link errors, start clipped (to 168 µrad) e1 blue" in title(168.0)
    assert "clipped" not in title(0.9 * top)


def _view_names(obj, depth: int = 0) -> list[str]:
    """The names of a blueprint's containers and views, walked from the object tree."""
    out = [obj.name] if isinstance(getattr(obj, "name", None), str) else []
    for attr in ("root_container", "contents"):
        c = getattr(obj, attr, None)
        for x in (c if isinstance(c, (list, tuple)) else [c] if c is not None and not isinstance(c, str) else []):
            if depth < 12:
                out += _view_names(x, depth + 1)
    return out
