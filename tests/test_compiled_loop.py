"""The compiled lab loop (:mod:`flexarm_mj.engines.compiled_loop`, :mod:`flexarm_mj.engines.compiled_mujoco`)
against the Python loop it replaces (``loop="python"``, :class:`~flexarm_mj.engines.sampled.HeldLoop`).

The two loops differ only in the order of floating-point operations, so a reading may land one
encoder count apart at some sample and the runs then differ by about a count: the comparisons are
within one count q = 2π/2^18 (the issue's bound), never bit for bit; a rerun of the compiled loop
with the same seed is bit-identical.
"""

import math

import numpy as np
import pytest

import flexarm_mj as fm
from flexarm_mj.hardware.drive import DriveParams
from flexarm_mj.hardware.sensors import Sensors
from flexarm_mj.names import POS

Q = 2 * math.pi / 2 ** 18          # one count of the default encoders [rad]


def _pair(engine, duration, **kw):
    return (fm.simulate("case2", "lab", engine=engine, duration=duration, loop="python", **kw),
            fm.simulate("case2", "lab", engine=engine, duration=duration, loop="compiled", **kw))


def _same_run(a, b, count_bound=1.0):
    """The two loops' records agree: the same grid and reference, states within a count, and (with
    encoders) the readings equal or one count apart where one flipped."""
    np.testing.assert_array_equal(a.t, b.t)
    np.testing.assert_array_equal(a.x_ref, b.x_ref)
    assert np.abs(a.x[:, POS] - b.x[:, POS]).max() <= count_bound * Q
    if a.info["sensors"]["counts"] is not None:
        assert np.abs(np.round((a.measured[:, POS] - b.measured[:, POS]) / Q)).max() <= 1
        assert np.mean(np.all(a.measured[:, POS] == b.measured[:, POS], axis=1)) >= 0.99


@pytest.mark.parametrize("engine", ["analytic", "mujoco"])
def test_compiled_loop_is_the_python_loop_on_a_short_run(engine):
    a, b = _pair(engine, 0.5, noise=1.0, seed=3)
    assert a.info["loop"] == "python" and b.info["loop"] == "compiled"
    _same_run(a, b)
    same = np.all(a.measured[:, POS] == b.measured[:, POS], axis=1)
    assert same.all()          # over 0.5 s no reading flips (measured): the loops take the same samples
    np.testing.assert_allclose(b.current, a.current, rtol=0, atol=1e-9)
    np.testing.assert_allclose(b.voltage, a.voltage, rtol=0, atol=1e-8)
    np.testing.assert_allclose(b.info["v_end_max"], a.info["v_end_max"], rtol=0, atol=1e-8)


def test_compiled_loop_records_between_samples():
    """dt_out finer than the control period: the states, currents and voltages inside a hold (the
    short run's noisy design, cached in the process: the recording does not depend on the design)."""
    a, b = _pair("analytic", 0.3, dt_out=5e-4, noise=1.0, seed=3)
    assert a.t.size == b.t.size == 601          # two records per sample
    _same_run(a, b)
    np.testing.assert_allclose(b.current, a.current, rtol=0, atol=1e-9)
    np.testing.assert_allclose(b.voltage, a.voltage, rtol=0, atol=1e-8)


@pytest.mark.slow
@pytest.mark.parametrize("engine", ["analytic", "mujoco"])
@pytest.mark.parametrize("kw", [{"delay": True}, {"encoder_counts": None}, {"drive": DriveParams(lag=False)}],
                         ids=["delay", "ideal-sensors", "ideal-current-loop"])
def test_compiled_loop_variants(engine, kw):
    """The structural variants: one-sample delay, ideal sensors, no current-loop lag (each its own design).

    With ideal sensors the design is stiffer and x̂ = x carries the loops' rounding differences
    (the 8 × 8 inverse of ROS2 by QR in the VM, by LU in numpy) into the current: measured 5e-9 A of
    2e-3…18 A, hence 1e-6 of the peak (a wrong limit or mean would be off by far more)."""
    a, b = _pair(engine, 0.3, **kw)
    _same_run(a, b)
    np.testing.assert_allclose(b.current, a.current, rtol=0, atol=1e-6 * np.abs(a.current).max())
    np.testing.assert_allclose(b.voltage, a.voltage, rtol=0, atol=1e-6 * np.abs(a.voltage).max())


def test_compiled_loop_is_bit_identical_per_seed_and_the_seed_matters():
    r = [fm.simulate("case2", "lab", duration=0.5, noise=1.0, seed=s) for s in (7, 7, 8)]
    for name in ("x", "current", "voltage", "measured"):
        np.testing.assert_array_equal(getattr(r[0], name), getattr(r[1], name))
    assert not np.array_equal(r[0].measured, r[2].measured)


def test_loop_option_is_checked_and_says_what_ran():
    # the lab runs with the short run's noisy design (cached in the process; the options are refused after it)
    with pytest.raises(fm.ParameterError, match="loop"):
        fm.simulate("case2", "lab", duration=0.01, loop="fast", noise=1.0)
    # a paper law in the digital loop has no compiled form: asked for by name, refused; auto: Python
    from flexarm_mj.control.digital import DigitalLoop

    case = fm.get_case("case1")
    loop = DigitalLoop(fm.make_controller("pd", case.default_params()), case.reference, rate=1000.0)
    with pytest.raises(fm.ParameterError, match="loop='compiled'"):
        fm.simulate("case1", loop, duration=0.01, loop="compiled")
    assert fm.simulate("case1", loop, duration=0.01).info["loop"] == "python"
    with pytest.raises(fm.ParameterError, match="loop='compiled'"):
        fm.simulate("case2", "lab", duration=0.01, loop="compiled", scheme="expo", noise=1.0)
    with pytest.raises(fm.ParameterError):          # not an option of a continuous law's path
        fm.simulate("case2", "pd", duration=0.01, loop="python")


def test_symbolic_drive_limits_are_the_drive_hold_where_they_bind():
    """:func:`hold_form` against :meth:`DriveParams.hold` at commands, speeds and start currents
    that hit every limit (the lab runs never reach them)."""
    import casadi as ca

    from flexarm_mj.hardware.drive import hold_form

    rng = np.random.default_rng(0)
    for d in (DriveParams(), DriveParams(lag=False), DriveParams(L=0.0)):
        i_c, om, st = ca.SX.sym("i", 2), ca.SX.sym("w", 2), ca.SX.sym("s", 2)
        lag = d.lag_mask is not None
        f = ca.Function("h", [i_c, om, st], [hold_form(lag and d.step_volts > 0, i_c, om, st, d.R, d.L, d.ke,
                                                       d.V_max, d.i_max, d.step_volts, ca)])
        for _ in range(200):
            i_cmd, w, s = rng.uniform(-60, 60, 2), rng.uniform(-80, 80, 2), rng.uniform(-30, 30, 2)
            h = d.hold(i_cmd, w, w, s if lag else None)
            np.testing.assert_allclose(np.asarray(f(i_cmd, w, s)).ravel(), h.i0, rtol=0, atol=1e-12)


def test_symbolic_sensors_are_the_sensor_run():
    import casadi as ca

    from flexarm_mj.hardware.sensors import measure_form

    s = Sensors(noise=2.0, seed=4)
    h = 1e-3
    x0 = np.zeros(8)
    run = s.start(x0, h)
    x, prev, vel, noise, first = (ca.SX.sym(n, k) for n, k in (("x", 8), ("p", 4), ("v", 4), ("n", 4), ("f", 1)))
    alpha = math.exp(-2 * math.pi * s.velocity_cutoff * h)
    f = ca.Function("m", [x, prev, vel, noise, first],
                    list(measure_form(False, x, prev, vel, noise, first, s.quantum, alpha, (1 - alpha) / h, ca)))
    rng = np.random.default_rng(1)
    draws = np.random.default_rng(4)
    p, v = np.zeros(4), x0[1::2].copy()
    for k in range(300):
        xt = rng.uniform(-3, 3, 8)
        ref = run.measure(xt)
        xh, p, v = (np.asarray(o).ravel() for o in f(xt, p, v, 2.0 * draws.standard_normal(4), float(k == 0)))
        np.testing.assert_array_equal(xh[POS], ref[POS])
        np.testing.assert_allclose(xh, ref, rtol=1e-12, atol=1e-9)


@pytest.mark.slow
@pytest.mark.parametrize("engine", ["analytic", "mujoco"])
def test_compiled_20s_lab_run_has_the_python_loops_figures_within_one_count(engine):
    """max |e1|, |e3| over [15, 20] within one count of the Python loop, peak |i| within 1 % and peak
    |V| within what one count on each encoder makes of a sample's voltage (4.9 V on case 2: the law's
    gain on the readings times L ωc + R), every sample inside i_max and V_max.

    The two loops compute the same law: until the first sample where a reading differs (a state a
    fraction of 1e-5 count from a count boundary, the two integrations' difference), their states
    agree to 1e-3 count. After it, the states are not bounded by a count: the link-error integrals
    sum the readings' differences, and the integral law on quantised readings has no single steady
    state (any state whose readings average to the plan within the quantisation is one), so the two
    runs settle a fraction of a count to a count apart (1.07 counts on case 2, analytic).
    """
    a, b = _pair(engine, 20.0)
    ea, eb = np.abs(a.max_error((15.0, 20.0))), np.abs(b.max_error((15.0, 20.0)))
    assert abs(ea[0] - eb[0]) <= Q and abs(ea[2] - eb[2]) <= Q
    differ = np.any(a.measured[:, POS] != b.measured[:, POS], axis=1)
    first = int(np.argmax(differ)) if differ.any() else differ.size
    assert first > 0
    assert np.abs(a.x[:first, POS] - b.x[:first, POS]).max() <= 1e-3 * Q
    ia, ib = np.abs(a.current).max(), np.abs(b.current).max()
    va, vb = np.abs(a.voltage).max(), np.abs(b.voltage).max()
    # what one count on each encoder makes of a sample's command (Dc on the readings) and of its
    # voltage through the current loop (L ωc + R per ampere of command step)
    from flexarm_mj.control import make_controller
    from flexarm_mj.model.cases import get_case

    case = get_case("case2")
    law = make_controller("lab", case.default_params(), reference=case.reference)
    di = float(np.max(np.abs(law.lab_design.controller.Dc[:, list(POS)]).sum(axis=1))) * law.sensors.quantum
    dv = (law.drive.step_volts + law.drive.R) * di
    assert abs(ia - ib) <= 0.01 * ia and abs(va - vb) <= dv, (ia, ib, va, vb, dv)
    assert ib <= b.info["i_max"] and vb <= b.info["V_max"]
    assert max(b.info["v_end_max"]) <= b.info["V_max"]


@pytest.mark.slow
def test_engines_agree_within_one_count_with_encoders():
    """With encoders, MuJoCo within one count of the analytic engine on the [15, 20] figures
    (``docs/speed.md``, engine agreement), and over the whole run with σ = 1 count of noise.

    Without noise the whole run is not bounded by a count: the link-error integrals on quantised
    readings have no single steady state (any state whose readings average to the plan within the
    quantisation is one), and the engines' integration difference (0.03 count at the first sample
    where a reading differs, 0.05 s) moves the two runs to states 1.09 counts apart. The noise
    dithers the quantiser and the runs stay together (0.34 count). What holds without noise: the
    states within the engines' ideal-sensor agreement (0.12 count, ``engines.mujoco.DEFAULT_DT``)
    until the readings first differ."""
    for kw in ({}, {"noise": 1.0}):
        a = fm.simulate("case2", "lab", engine="analytic", **kw)
        m = fm.simulate("case2", "lab", engine="mujoco", **kw)
        d = np.abs(a.x[:, POS] - m.x[:, POS]).max(axis=1)
        if kw:
            assert d.max() <= Q, (kw, d.max() / Q)
        else:
            differ = np.any(a.measured[:, POS] != m.measured[:, POS], axis=1)
            first = int(np.argmax(differ)) if differ.any() else differ.size
            assert first > 0 and d[:first].max() <= 0.12 * Q, (first, d[:first].max() / Q)
        # the figures are max |e| (a signed maximum flips sign between runs a fraction of a count apart)
        ea, em = np.abs(a.max_error((15.0, 20.0))), np.abs(m.max_error((15.0, 20.0)))
        assert abs(ea[0] - em[0]) <= Q and abs(ea[2] - em[2]) <= Q


def test_the_viewers_arm_carries_the_current_loop_and_runs_the_engines_loop():
    """The live viewer's scene for the lab law has the drive's current loop as actuator filter
    dynamics (one mj_step call a sample); its live loop lands where the MuJoCo engine's run does (with
    the short run's noisy design, cached in the process: the same noise draws too)."""
    from flexarm_mj.engines.live import LiveLoop, viewer_arm

    case = fm.get_case("case2")
    p = case.default_params()
    law = fm.make_controller("lab", p, reference=case.reference, start_pose=tuple(case.x0[0::2]), noise=1.0)
    arm = viewer_arm(p, law)
    assert arm.model.na == 2 and viewer_arm(p).model.na == 0
    loop = LiveLoop(arm, case, law, frame_budget=60.0)
    assert loop.loop.filtered and "compiled" in loop.label
    assert loop.step(0.2) == pytest.approx(0.2, abs=1e-9)
    r = fm.simulate("case2", "lab", engine="mujoco", duration=0.2, noise=1.0)
    assert "filter" in r.info["solver"]
    np.testing.assert_allclose(arm.x(), r.x[-1], rtol=0, atol=1e-9)
    with pytest.raises(fm.ParameterError, match="current_loop"):      # the engine's paths write ctrl
        fm.simulate("case2", "pd", engine="mujoco", duration=0.01, arm=arm)


def test_a_law_with_its_command_overridden_runs_the_python_loop():
    """The compiled form is LabLaw.command's formula: a law whose command is replaced (as the margin
    tests of tests/test_loop_analysis.py do) must not run it."""
    import copy

    case = fm.get_case("case2")
    law = fm.make_controller("lab", case.default_params(), reference=case.reference, start_pose=tuple(case.x0[0::2]),
                             noise=1.0)     # the short run's design, cached in the process
    s = copy.copy(law)
    s.command = lambda k, t, xhat, run: np.zeros(2)
    assert fm.simulate("case2", s, duration=0.01).info["loop"] == "python"
    with pytest.raises(fm.ParameterError, match="overridden"):
        fm.simulate("case2", s, duration=0.01, loop="compiled")
