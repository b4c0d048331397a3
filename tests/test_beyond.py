"""Beyond the paper: gravity compensation, flatness-based tracking, saturation (analytic engine)."""

import numpy as np
import pytest

import flexarm_mj as fm
from flexarm_mj.hardware import steady_speed


def test_gc_removes_the_gravity_sag_case1():
    r = fm.simulate("case1", "gc")
    e = r.max_error()
    assert abs(e[0]) <= 1e-5 and abs(e[2]) <= 1e-5
    pd = fm.simulate("case1", "pd").max_error()
    assert abs(pd[0]) > 1e3 * abs(e[0])


@pytest.mark.parametrize("var", list(fm.VARIANTS))
def test_flat_tracks_100x_better_than_pid_ff(var):
    p = fm.variant(var)
    flat = fm.simulate("case2", "flat", params=p).max_error()
    pid = fm.simulate("case2", "pid_ff", params=p).max_error()
    for k in (0, 2):
        assert abs(flat[k]) * 100 <= abs(pid[k]), (var, k, flat[k], pid[k])


def test_flat_state_is_the_transmission_deflection():
    c = fm.make_controller("flat", fm.variant("L2_0.05_M2_1"), reference=fm.get_case("case2").reference)
    # δ(0) is quasi-static: ks δ = τs*(0)
    tau0 = c.link_torque(0.0)[3]
    assert np.allclose(c.initial_state() * c.params.ks, tau0)
    # the controller Jacobian matches finite differences (z and x)
    x = np.array([1.0, 0.1, 0.3, 1.5, 1.02, 0.0, 0.31, 1.4])
    z = np.array([0.03, -0.002])
    du_dx, du_dz, _, dzd_dz = c.jacobians(1.3, x, z, None)
    fdz = np.column_stack([(c.current(1.3, x, z + e, None) - c.current(1.3, x, z - e, None)) / 2e-7
                           for e in np.eye(2) * 1e-7])
    assert np.allclose(du_dz, fdz, rtol=1e-6, atol=1e-8 * np.abs(du_dz).max())
    fdzz = np.column_stack([(c.state_derivative(1.3, x, z + e, None) - c.state_derivative(1.3, x, z - e, None))
                            / 2e-7 for e in np.eye(2) * 1e-7])
    assert np.allclose(dzd_dz, fdzz, rtol=1e-6)


def test_flat_feedforward_alone_reproduces_the_reference():
    # with the exact model and the state on the reference, the feedforward alone keeps it there:
    # f(x*, u*) = dx*/dt
    p = fm.variant("L2_0.10_M2_1")
    c = fm.make_controller("flat", p, reference=fm.get_case("case2").reference)
    z = c.initial_state() + np.array([0.001, -0.002])
    for t in (0.5, 3.0, 7.2):
        xs, uff = c.full_reference(t, z)
        h = 1e-6
        zp = z + h * c.state_derivative(t, xs, z, None)
        xs2, _ = c.full_reference(t + h, zp)
        assert np.allclose(fm.model.dynamics.f(t, xs, uff, p), (xs2 - xs) / h, rtol=1e-4, atol=1e-3)


def test_saturation_limits_current_and_reports_peak():
    r = fm.simulate("case1", "pd", current_limit=10.0, duration=5.0)
    assert np.all(np.abs(r.current) <= 10.0 + 1e-12)
    assert np.isclose(r.peak_current().max(), 10.0)
    with pytest.raises(fm.ParameterError, match="current limit"):
        fm.make_controller("pd", current_limit=-1.0)


def _mean_speed(r, after=10.0):
    return float(np.mean(r.x[r.t > after, 3]))


def test_energy_limited_source_speed_depends_on_load():
    speeds = {}
    for M2 in (0.05, 0.5, 1.0):
        p = fm.ArmParams().replace(L2=0.1, M2=M2)
        r = fm.simulate("case3", "voltage", params=p)
        speeds[M2] = _mean_speed(r)
        assert np.all(np.abs(r.current[:, 1]) <= fm.DCMotorParams().i_max + 1e-9)
        assert abs(r.max_error()[0]) < 5e-3  # link 1 stays regulated
    assert speeds[1.0] < speeds[0.5] < speeds[0.05]
    # the free-running speed follows the motor balance kt(V − ke ω)/R = (ka + bv) ω for a light load
    p, m = fm.ArmParams(), fm.DCMotorParams()
    w0 = steady_speed(p, m, m.V)
    assert abs(speeds[0.05] / w0 - 1) < 0.01


def test_energy_limited_source_voltage_and_current_limits():
    m = fm.DCMotorParams(V=30.0, V_max=12.0, i_max=8.0, L=1e-3)
    assert m.voltage(5.0) == 12.0 and m.voltage(0.5) == 12.0
    r = fm.simulate("case3", "voltage", motor=m, duration=5.0)
    assert np.all(np.abs(r.current[:, 1]) <= 8.0 + 1e-6)
    with pytest.raises(fm.ParameterError, match="'R'"):
        fm.DCMotorParams(R=0.0)
    with pytest.raises(fm.ParameterError, match="case3"):
        fm.simulate("case3", "pd")


def test_flat_batch_currents_equal_pointwise():
    ref = fm.get_case("case2").reference
    c = fm.make_controller("flat", fm.variant("L2_0.10_M2_1"), reference=ref)
    rng = np.random.default_rng(5)
    t = np.array([0.0, 0.7, 3.3, 11.0])
    X, Z = rng.normal(size=(4, 8)), rng.normal(size=(4, 2)) * 0.01
    U = c.currents(t, X, Z, None)
    for i in range(4):
        assert np.allclose(U[i], c.current(t[i], X[i], Z[i], None), rtol=1e-11, atol=1e-6)


# ---- the same claims on the MuJoCo engine, with the same controller objects ----

def test_gc_removes_the_gravity_sag_case1_mujoco():
    e = fm.simulate("case1", "gc", engine="mujoco").max_error()
    assert abs(e[0]) <= 1e-5 and abs(e[2]) <= 1e-5


@pytest.mark.parametrize("var", list(fm.VARIANTS))
def test_flat_tracks_100x_better_than_pid_ff_mujoco(var):
    p = fm.variant(var)
    flat = fm.simulate("case2", "flat", params=p, engine="mujoco").max_error()
    pid = fm.simulate("case2", "pid_ff", params=p, engine="mujoco").max_error()
    for k in (0, 2):
        assert abs(flat[k]) * 100 <= abs(pid[k]), (var, k, flat[k], pid[k])


def test_energy_limited_source_engines_agree():
    speeds = []
    for M2 in (0.05, 1.0):
        p = fm.ArmParams().replace(L2=0.1, M2=M2)
        a = fm.simulate("case3", "voltage", params=p)
        m = fm.simulate("case3", "voltage", params=p, engine="mujoco")
        pos = [0, 2, 4, 6]
        assert np.max(np.abs(a.x[:, pos] - m.x[:, pos])) <= 1e-3   # the cross-validation bound of issue 3
        assert np.all(np.abs(m.current[:, 1]) <= fm.DCMotorParams().i_max + 1e-9)
        speeds.append((_mean_speed(a), _mean_speed(m)))
    assert speeds[1][1] < speeds[0][1] and abs(speeds[0][0] - speeds[0][1]) < 1e-5


def test_native_mujoco_dcmotor_matches_the_cosimulated_motor():
    from flexarm_mj.analysis.validation import native_dcmotor_check

    out = native_dcmotor_check(fm.ArmParams().replace(L2=0.1, M2=1.0), duration=5.0)
    assert np.max(out["max_dtheta"]) < 1e-4
    assert abs(out["mean_speed"][0] - out["mean_speed"][1]) < 1e-5
    # and it is a real check: a different back-EMF constant in MuJoCo's motor changes the speed
    out2 = native_dcmotor_check(fm.ArmParams().replace(L2=0.1, M2=1.0), fm.DCMotorParams(ke=0.4), duration=5.0)
    assert abs(out2["mean_speed"][0] - out["mean_speed"][0]) > 0.03
