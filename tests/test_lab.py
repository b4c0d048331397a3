"""The lab arm (issue 10): drives, encoders, digital loop, the design within the limits, both engines natively."""

import numpy as np
import pytest

import flexarm_mj as fm
from flexarm_mj.cli import run
from flexarm_mj.model.cases import CASES, quintic_blend, smooth_start
from flexarm_mj.control import make_controller
from flexarm_mj.control.digital import DigitalLoop
from flexarm_mj.hardware.drive import DriveParams
from flexarm_mj.hardware.sensors import Sensors
from flexarm_mj.errors import ParameterError, SimulationError
from flexarm_mj.model.result import SimResult


def _within_limits(r, i_max=30.0, V_max=48.0):
    assert r.voltage is not None and r.measured is not None
    assert np.all(np.abs(r.current) <= i_max + 1e-9), np.abs(r.current).max()
    assert np.all(np.abs(r.voltage) <= V_max + 1e-9), np.abs(r.voltage).max()
    assert np.all(np.asarray(r.info["v_end_max"]) <= V_max + 1e-9)


def test_quintic_blend_derivatives_are_analytic():
    ref = smooth_start(CASES["case2"], 2.0).reference
    t = np.linspace(0.01, 3.99, 397)
    t = t[np.abs(t - 2.0) > 1e-3]
    h = 1e-6
    for k in range(3):
        fd = (ref.angles_at(t + h, k) - ref.angles_at(t - h, k)) / (2 * h)
        assert np.allclose(fd, ref.angles_at(t, k + 1), atol=1e-5), k
    assert np.allclose(ref.values(np.array([0.0]))[0], 0.0)                   # starts at rest
    assert np.allclose(ref.values(np.array([2.5])), CASES["case2"].reference.values(np.array([2.5])))
    assert quintic_blend(np.array([-1.0, 0.0, 1.0, 5.0]), 1.0).tolist() == [0.0, 0.0, 1.0, 1.0]


def test_drive_hold_respects_both_limits():
    d = DriveParams(lag=False)
    om = np.array([30.0, -30.0])                   # back-EMF ±24 V
    i = d.hold(np.array([100.0, -100.0]), om).current(om)
    assert np.all(np.abs(i) <= d.i_max)
    assert np.all(np.abs(d.voltage(i, om)) <= d.V_max + 1e-12)
    assert np.allclose(i, [24.0, -24.0])           # (48 − 24)/1: the voltage limit binds first
    # the current loop (default): a step is cut to what the bridge can drive through L at once
    dl = DriveParams()
    start = np.array([2.0, -2.0])
    h = dl.hold(np.array([100.0, -100.0]), om, start=start)
    Lw = dl.L * 2 * np.pi * dl.bandwidth
    assert np.allclose(h.i0, start + (np.array([48.0, -48.0]) - dl.R * start - dl.ke * om) / Lw)
    for tau in (0.0, 1e-5, 1e-4, 1e-3):        # V(τ) between its two ends, both within ±V_max
        v = dl.voltage(h.actual(om, tau), om, h.rate(om, tau))
        assert np.all(np.abs(v) <= dl.V_max + 1e-9), (tau, v)
    assert np.allclose(dl.voltage(h.actual(om, 0.0), om, h.rate(om, 0.0)), [48.0, -48.0])
    small = dl.hold(np.array([2.5, -2.5]), om, start=start)     # a step within reach is not cut
    assert np.allclose(small.i0, [2.5, -2.5])
    dv = d.replace(mode="voltage")
    hv = dv.hold(np.array([100.0, 0.0]), om)
    assert np.allclose(d.voltage(hv.current(om), om)[0], 48.0)
    with pytest.raises(ParameterError):
        DriveParams(mode="pwm")


def test_sensors_quantise_and_noise_is_seeded():
    s = Sensors(counts=1000, noise=2.0, seed=5)
    x = np.array([1.0, 0, 2.0, 0, 1.0, 0, 2.0, 0])
    a = [s.start(np.zeros(8), 1e-3).measure(x) for _ in range(2)]
    assert np.array_equal(a[0], a[1])
    q = 2 * np.pi / 1000
    assert np.allclose(np.round(a[0][[0, 2, 4, 6]] / q), a[0][[0, 2, 4, 6]] / q)
    for bad in (dict(counts=1), dict(counts=2.5), dict(noise=-1.0), dict(counts=None, noise=1.0)):
        with pytest.raises(ParameterError):
            Sensors(**bad)


@pytest.mark.parametrize("structure", [pytest.param("integral", marks=pytest.mark.slow), "static"])
def test_design_reports_margins_and_names_unreachable_limits(structure):
    """(The integral structure's searches over every corner take ~40 s here: slow.)"""
    p = CASES["case1"].default_params()
    law = make_controller("lab", p, reference=CASES["case1"].reference, structure=structure)
    d = law.lab_design
    assert np.all(d.current_bound <= 0.9 * 30 + 1e-9) and np.all(d.voltage_bound <= 0.9 * 48 + 1e-9)
    assert d.planned_current[0] > 21.9                  # holding the case-1 pose needs 21.9 A
    assert min(d.margins()["current"]) >= 0.1 - 1e-6
    with pytest.raises(ParameterError, match=r"i_max = 20 A .* i_max >= 25\.9"):
        make_controller("lab", p, reference=CASES["case1"].reference, i_max=20.0,
                        structure=structure)
    with pytest.raises(ParameterError, match=r"V_max = 20 V"):
        make_controller("lab", p, reference=CASES["case1"].reference, V_max=20.0,
                        structure=structure)
    with pytest.raises(ParameterError, match="i_max"):                 # a coarse encoder: noise needs current
        make_controller("lab", p, reference=CASES["case1"].reference, encoder_counts=64,
                        structure=structure)


@pytest.mark.parametrize("opts", [dict(rate=0), dict(rate=-1.0), dict(encoder_counts=1), dict(i_max=0.0),
                                  dict(V_max=-5.0), dict(start_time=0.0), dict(noise=-0.1),
                                  dict(rate=700.0, structure="static"),
                                  dict(velocity_cutoff=0.0)])
def test_bad_lab_options(opts):
    with pytest.raises(ParameterError):
        fm.simulate("case1", "lab", duration=0.01, **opts)


@pytest.mark.parametrize("engine", ["analytic", "mujoco"])
def test_a_rate_off_the_output_grid_is_refused_before_the_design(monkeypatch, engine):
    """rate = 700 Hz: its period is no multiple of dt_out = 1 ms; refused before the integral design search."""
    import flexarm_mj.control.lab_observer as lab_observer

    def no_search(*a, **k):
        raise AssertionError("the design search ran before the schedule was checked")

    monkeypatch.setattr(lab_observer, "search", no_search)
    match = "multiples of one another" if engine == "analytic" else "must be a multiple of the step"
    with pytest.raises(ParameterError, match=match):
        fm.simulate("case1", "lab", engine=engine, duration=0.01, rate=700.0)


def test_the_run_command_refuses_a_rate_off_the_output_grid_before_the_design(monkeypatch, tmp_path, capsys):
    import flexarm_mj.control.lab_observer as lab_observer

    def no_search(*a, **k):
        raise AssertionError("the design search ran before the schedule was checked")

    monkeypatch.setattr(lab_observer, "search", no_search)
    assert run.main(["case1", "--controller", "lab", "--rate", "700", "--out", str(tmp_path / "o")]) == 2
    assert "multiples of one another" in capsys.readouterr().err


def test_mujoco_step_must_divide_the_period():
    with pytest.raises(ParameterError, match="divide the control period"):
        fm.simulate("case2", "lab", engine="mujoco", duration=0.01, dt=3e-4)


def test_case2_lab_both_engines_inside_limits_and_bounds():
    """A representative run (start blend of 3 s + 2 s of rotation); the 20 s figures are in the report
    and in the slow test below."""
    res = {e: fm.simulate("case2", "lab", engine=e, duration=5.0) for e in ("analytic", "mujoco")}
    for r in res.values():
        _within_limits(r)
        e = np.abs(r.error)
        assert e[:, 0].max() <= 2e-3 and e[:, 2].max() <= 5e-3, e[:, [0, 2]].max(axis=0)
        assert r.info["rate"] == 1000.0 and r.info["i_max"] == 30.0 and r.info["V_max"] == 48.0
        assert r.info["drive"]["lag"] is True and r.info["sensors"]["velocity_cutoff"] == 10.0   # the defaults
        step = np.diff(r.current[r.t >= 3.0, 0])        # the command chatter from the encoders (was 8 A RMS)
        assert np.sqrt(np.mean(step ** 2)) <= 0.3 and np.abs(np.diff(r.current[:, 0])).max() <= 1.0
    assert res["mujoco"].info["method"] == "sampled" and res["mujoco"].info["integrator"] == "implicitfast"
    assert np.abs(res["mujoco"].x - res["analytic"].x)[:, [0, 2, 4, 6]].max() <= 1e-3


def test_noise_is_bit_identical_with_a_seed_and_changes_with_another():
    # the static law: on case 1 at σ = 0.5 count the integral design search finds no point of its grid
    # inside i_max with the margins (a ParameterError; docs/lab_integral.md)
    a, b, c = (fm.simulate("case1", "lab", engine="mujoco", duration=0.3, noise=0.5, seed=s, structure="static")
               for s in (7, 7, 8))
    assert np.array_equal(a.x, b.x) and np.array_equal(a.measured, b.measured)
    assert not np.array_equal(a.measured, c.measured)
    assert a.info["sensors"]["noise"] == 0.5 and a.info["sensors"]["seed"] == 7


def test_voltage_mode_and_delay_run_inside_limits():
    for opts in (dict(drive=DriveParams(mode="voltage")), dict(delay=True)):
        r = fm.simulate("case2", "lab", engine="mujoco", duration=1.0, **opts)
        _within_limits(r)


def test_paper_pd_in_the_digital_loop_is_limited_or_fails_clearly():
    case = CASES["case1"]
    loop = DigitalLoop(make_controller("pd", case.default_params()), case.reference, rate=1000.0)
    try:
        r = fm.simulate("case1", loop, duration=0.2)
    except SimulationError as exc:
        assert "t =" in str(exc)
    else:
        _within_limits(r)


def test_npz_keeps_voltage_and_measured_and_old_files_load(tmp_path):
    # case 2: the default design of test_case2_lab_both_engines_inside_limits_and_bounds (cached)
    r = fm.simulate("case2", "lab", engine="mujoco", duration=0.05)
    back = SimResult.load(r.save(tmp_path / "lab.npz"))
    assert np.array_equal(back.voltage, r.voltage) and np.array_equal(back.measured, r.measured)
    old = fm.simulate("case1", "pd", duration=0.05)
    back = SimResult.load(old.save(tmp_path / "pd.npz"))
    assert back.voltage is None and back.measured is None


@pytest.mark.parametrize("args", [["--rate", "0"], ["--encoder-counts", "1"], ["--i-max", "-3"],
                                  ["--i-max", "20"], ["--v-max", "20"], ["--dt", "3e-4"],
                                  pytest.param(["--encoder-counts", "64"], marks=pytest.mark.slow),   # a ~25 s search
                                  ["--velocity-cutoff", "-1"]])
def test_cli_bad_lab_input_exit_2_one_line_nothing_written(tmp_path, capsys, args):
    out = tmp_path / "out"
    code = run.main(["case1", "--controller", "lab", "--duration", "1", "--out", str(out), "--quiet", *args])
    err = capsys.readouterr().err
    assert code == 2 and err.count("\n") == 1 and "error" in err
    assert not out.exists()


def test_cli_lab_flags_need_the_lab_controller(tmp_path, capsys):
    assert run.main(["case1", "--controller", "pd", "--rate", "500", "--out", str(tmp_path / "o")]) == 2
    assert "--rate" in capsys.readouterr().err
    assert run.main(["case1", "--controller", "pd", "--ideal-current-loop", "--out", str(tmp_path / "o")]) == 2
    assert "--ideal-current-loop" in capsys.readouterr().err


@pytest.mark.slow
@pytest.mark.parametrize("engine", ["analytic", "mujoco"])
def test_must_show_20s(engine):
    r1 = fm.simulate("case1", "lab", engine=engine)
    _within_limits(r1)
    assert np.all(np.abs(r1.max_error()[[0, 2]]) <= 2e-3)
    r2 = fm.simulate("case2", "lab", engine=engine)
    _within_limits(r2)
    assert np.abs(r2.max_error()[0]) <= 2e-3 and np.abs(r2.max_error()[2]) <= 5e-3
    r3 = fm.simulate("case3", "lab", engine=engine)
    assert np.all(np.abs(r3.current) <= [30.0, 20.0]) and np.all(np.abs(r3.voltage) <= [48.0, 24.0])
    assert np.abs(r3.error[:, 0]).max() <= 2e-3


def test_case3_lab_both_engines_limits_voltage_and_link1():
    """Case 3: motor 2 on its voltage source (V(t) held per sample, in SimResult.voltage), link 1 by the
    lab design within motor 1's limits; both engines agree."""
    from flexarm_mj.hardware.motor import DCMotorParams

    motor = DCMotorParams()
    res = {e: fm.simulate("case3", "lab", engine=e, duration=3.5) for e in ("analytic", "mujoco")}
    for r in res.values():
        assert r.voltage.shape == (r.t.size, 2)
        assert np.all(np.abs(r.current[:, 0]) <= 30.0 + 1e-9) and np.all(np.abs(r.voltage[:, 0]) <= 48.0 + 1e-9)
        assert np.all(np.abs(r.current[:, 1]) <= motor.i_max + 1e-9)
        free = np.abs(r.current[:-1, 1]) < motor.i_max - 1e-9          # motor 2 not current-limited
        assert free.mean() > 0.9
        assert np.allclose(r.voltage[:-1, 1][free], motor.voltages(r.t[:-1] + 5e-4)[free], atol=1e-9)
        assert np.abs(r.error[:, 0]).max() <= 3e-4          # link 1 through the start (1.7e-4: 10 Hz filter lag)
        assert r.info["i_max"] == [30.0, motor.i_max] and r.info["design"]["limited_by"] in ("i_max", "V_max",
                                                                                           "stability", "w_max")
        assert r.x[-1, 7] > 0.5                                           # the source spins link 2
    assert np.abs(res["mujoco"].x - res["analytic"].x)[:, [0, 2, 4, 6]].max() <= 1e-3


def test_case3_lab_bad_options():
    from flexarm_mj.hardware.motor import DCMotorParams

    with pytest.raises(ParameterError, match="L = 0"):
        fm.simulate("case3", "lab", duration=0.01, motor=DCMotorParams(L=1e-3))
    with pytest.raises(ParameterError, match="delay"):
        fm.simulate("case3", "lab", duration=0.01, delay=True)
    with pytest.raises(ParameterError, match="case3 only"):
        fm.simulate("case1", "lab", duration=0.01, motor=DCMotorParams())
    with pytest.raises(ParameterError, match="i_max = 10 A"):
        fm.simulate("case3", "lab", duration=0.01, i_max=10.0)


def test_current_loop_lag_hold_is_the_exact_mean_and_the_voltage_has_L_di_dt():
    d = DriveParams(lag=True, V_max=100.0)          # steps within the bridge's reach (not cut)
    om = np.zeros(2)
    h = d.hold(np.array([2.0, -1.0]), om, start=np.array([0.0, 1.0]))
    wc = 2 * np.pi * d.bandwidth
    i = np.array([h.actual(om, t) for t in np.linspace(0.0, 5e-4, 201)])
    assert np.allclose(i[0], [0.0, 1.0]) and np.allclose(h.actual(om, 1e-3), [2.0, -1.0], atol=1e-4)
    exact = [2.0, -1.0] + (np.array([0.0, 1.0]) - [2.0, -1.0]) * (1 - np.exp(-wc * 5e-4)) / (wc * 5e-4)
    assert np.allclose(h.over(0.0, 5e-4).i0, exact, rtol=1e-12)
    assert np.allclose(d.voltage(i[0], om, h.rate(om, 0.0)), d.R * i[0] + d.L * wc * np.array([2.0, -2.0]))


def test_ideal_current_loop_option_inside_limits():
    """``DriveParams(lag=False)``: the ideal current loop (V = R i + ke ω, no L di/dt) runs inside the limits."""
    drive = DriveParams(lag=False)
    r = fm.simulate("case2", "lab", engine="mujoco", duration=0.5, drive=drive)
    _within_limits(r)
    assert r.info["drive"]["lag"] is False
    assert np.allclose(r.voltage, drive.voltage(r.current, r.x[:, [5, 7]]))


@pytest.mark.parametrize("args", [["--delay"], ["--i-max", "10"], ["--voltage-profile", "0:0,1:30", "--v-max", "24"]])
def test_cli_case3_lab_bad_input_exit_2(tmp_path, capsys, args):
    out = tmp_path / "out"
    code = run.main(["case3", "--controller", "lab", "--duration", "1", "--out", str(out), "--quiet", *args])
    err = capsys.readouterr().err
    assert code == 2 and err.count("\n") == 1 and "error" in err
    assert not out.exists()


@pytest.mark.slow
def test_back_calculation_keeps_the_integrals_from_winding_up_at_the_current_limit():
    """Link 1 starts 0.3 rad (12 500 counts) behind the plan's start: motor 1 saturates at i_max for
    the first samples. With the back-calculation (β = BACK_CALCULATION) the loop leaves the limit and
    its error decays (2300 counts after 1 s, 160 after 6 s on case 2's low-gain design); the same
    design with β = 0 (every internal-model row of Ew zeroed: integrals and resonators; the
    estimator still fed the delivered command) winds up: it stays at the limit and runs away."""
    import dataclasses

    from flexarm_mj.control import lab_observer

    q = 2 * np.pi / 2 ** 18
    case = CASES["case2"]
    law = make_controller("lab", case.default_params(), reference=case.reference, start_pose=(0.3, 0.0, 0.3, 0.0))
    assert law.structure == "integral" and lab_observer.BACK_CALCULATION > 0
    d = law.lab_design
    n_model = lab_observer.internal_model(lab_observer.harmonics_of(case.reference), law.period)[0].shape[0]
    Ew = d.controller.Ew.copy()
    Ew[-n_model:] = 0.0                              # the internal model's back-calculation rows
    law0 = make_controller("lab", case.default_params(), reference=case.reference, start_pose=(0.3, 0.0, 0.3, 0.0))
    law0.lab_design = law0.design = dataclasses.replace(d, controller=dataclasses.replace(d.controller, Ew=Ew))
    out = {}
    for name, lw in (("beta", law), ("none", law0)):
        r = fm.simulate("case2", lw, duration=8.0)
        sat = np.abs(r.current[:, 0]) >= r.info["i_max"] - 1e-9
        e1 = np.abs(r.x[:, 0] - r.x_ref[:, 0])
        out[name] = (sat.mean(), e1[r.t >= 1.0].max() / q, e1[r.t >= 6.0].max() / q)
    assert 0.01 < out["beta"][0] < 0.2, out                # it did reach the limit, and left it
    assert out["beta"][2] <= 0.1 * out["beta"][1], out     # and its error decays
    assert out["none"][0] > 0.5 and out["none"][2] > 100.0 * out["beta"][2], out


_POSE = np.array([0.05, 0, 0.05, 0, 0.05, 0, 0.05, 0])
_KM = np.zeros((2, 8))
_KM[0, 4], _KM[0, 5], _KM[1, 6], _KM[1, 7] = 20.0, 1.0, 10.0, 0.5


class _Pose:
    def value(self, t):
        return _POSE.copy()

    def values(self, t):
        return np.tile(_POSE, (np.size(t), 1))


class _MotorPD(DigitalLoop):
    """A PD on the motor angles toward a fixed pose (no design to make: cheap), ideal sensors."""

    def initial_state(self):
        return np.zeros(0)

    def command(self, k, t, xhat, run):
        return _KM @ (_POSE - xhat)


def test_pi_drive_both_engines_agree_on_its_effect():
    """The PI current loop's back-EMF response (``current_loop="pi"``), each engine's run minus its
    lag-drive run on case 2 (the engines' own integration errors cancel): the two engines' effects on
    the angles and on the recorded currents agree, at one step of 0.5 ms (the analytic engine's
    2 substeps, MuJoCo's default). Measured: 0.9 % (angles), 4.6 % (currents)."""
    name = type("_", (), {"name": "motor_pd"})()
    effect, di = {}, {}
    for engine, kw in (("analytic", dict(substeps=2)), ("mujoco", {})):
        r = {d: fm.simulate("case2", _MotorPD(name, _Pose(), drive=DriveParams(current_loop=d),
                                              sensors=Sensors(counts=None)), engine=engine, duration=0.2,
                            loop="python", **kw) for d in ("lag", "pi")}
        assert r["pi"].info["loop"] == "python" and len(r["pi"].info["drive_commands"]) == 200
        effect[engine] = (r["pi"].x - r["lag"].x)[:, [0, 2, 4, 6]]
        di[engine] = r["pi"].current - r["lag"].current
    size = np.abs(effect["mujoco"]).max(0)
    assert size.min() > 1e-7                                      # the back-EMF response moved the arm
    assert np.all(np.abs(effect["analytic"] - effect["mujoco"]).max(0) < 0.02 * size)
    assert np.all(np.abs(di["analytic"] - di["mujoco"]).max(0) < 0.1 * np.abs(di["mujoco"]).max(0))


def test_pi_drive_lab_log_declares_the_drive_and_its_commands(tmp_path):
    """A lab log of a PI-drive run: header ``drive = pi``, and the commands are the drive's set-points
    the run recorded (the PI loop's current carries its back-EMF response, so the lag's recovery from
    the currents would be off)."""
    from flexarm_mj.ident.log import commanded_currents

    r = fm.simulate("case2", "lab", engine="mujoco", duration=0.1, drive=DriveParams(current_loop="pi"))
    log = fm.read_log(fm.write_log(r, tmp_path / "pi.csv"))
    assert log.drive == "pi" and r.info["loop"] == "python"
    cmd = np.array(r.info["drive_commands"])
    np.testing.assert_allclose(log.i_cmd[:-1], cmd, rtol=0, atol=1e-15)
    lagged = commanded_currents(r.current, log.rate, log.current_loop_hz)
    assert np.abs(lagged[:-1] - cmd).max() > 1e-5                # measured 4.5e-5 A over 0.1 s
    lag = fm.read_log(fm.write_log(fm.simulate("case2", "lab", engine="mujoco", duration=0.1), tmp_path / "lag.csv"))
    assert lag.drive == "lag"
