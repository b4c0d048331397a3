"""The hardware room: one armature circuit under the drives and the voltage source, its formulas checked
against a simulated circuit, the current loop's interval mean, and hardware independent of the laws."""

import ast
import dataclasses
import math
from pathlib import Path

import numpy as np
import pytest
from scipy.integrate import quad, solve_ivp

import flexarm_mj as fm
from flexarm_mj.hardware import Armature, DCMotorParams, DriveParams, SplitDrive, lag_mean, steady_speed

HARDWARE = Path(__file__).resolve().parents[1] / "flexarm_mj" / "hardware"


def test_voltage_equation_against_a_simulated_circuit_step():
    """A voltage step on an RL armature turning at constant ω: the integrated current satisfies the
    class's voltage equation at every instant and settles at its quasi-static current."""
    arm = Armature(R=1.5, L=3e-3, ke=0.8)
    omega, V, i0 = 12.0, 30.0, -2.0

    def rhs(t, i):                       # L di/dt = V − R i − ke ω, written out here (independent of the class)
        return [(V - 1.5 * i[0] - 0.8 * omega) / 3e-3]

    t = np.linspace(0.0, 20e-3, 401)     # 10 time constants L/R
    sol = solve_ivp(rhs, (0.0, t[-1]), [i0], t_eval=t, rtol=1e-11, atol=1e-12, method="LSODA")
    i = sol.y[0]
    di = np.array([rhs(0.0, [v])[0] for v in i])
    assert np.allclose(arm.terminal_voltage(i, omega, di), V, rtol=0, atol=1e-9)
    assert np.allclose(arm.inductive_voltage(V, i, omega), arm.L * di, rtol=0, atol=1e-9)
    assert np.isclose(i[-1], arm.current(V, omega), rtol=1e-4)            # e^{−10} of the initial gap left
    i0_, slope = arm.current_affine(V)
    assert np.isclose(i0_ + slope * omega, arm.current(V, omega), rtol=1e-15)
    assert arm.back_emf(omega) == pytest.approx(V - arm.R * arm.current(V, omega), rel=1e-15)


def test_drive_and_source_are_one_armature_with_their_own_fields_and_messages():
    d, m = DriveParams(lag=False), DCMotorParams(R=1, ke=0.8, V=30, ramp=40)
    assert isinstance(d, Armature) and isinstance(m, Armature)
    assert [f.name for f in dataclasses.fields(DriveParams)][:3] == ["R", "L", "ke"]
    assert [f.name for f in dataclasses.fields(DCMotorParams)] == ["R", "L", "ke", "V", "ramp", "V_max", "i_max",
                                                                    "profile"]
    assert (DriveParams().L, DCMotorParams().L) == (2e-3, 0.0)
    assert m.voltage(20.0) == 15.0                               # the source's V(t), not the circuit's
    om, i = np.array([3.0, -4.0]), np.array([1.0, 2.0])
    assert np.array_equal(d.voltage(i, om), d.terminal_voltage(i, om))
    split = SplitDrive(DriveParams(), m)
    di = np.array([100.0, 7.0])
    assert np.allclose(split.voltage(i, om, di), [DriveParams().terminal_voltage(1.0, 3.0, 100.0),
                                                  m.terminal_voltage(2.0, -4.0, 0.0)], rtol=1e-15)
    assert d.replace(R=2.0).R == 2.0 and m.replace(ke=0.5).ke == 0.5
    with pytest.raises(fm.ParameterError, match="drive parameter 'R'"):
        DriveParams(R=0.0)
    with pytest.raises(fm.ParameterError, match="motor parameter 'L'"):
        DCMotorParams(L=-1.0)
    with pytest.raises(fm.ParameterError, match="drive parameter 'bandwidth'"):
        DriveParams(bandwidth=0.0)


def test_current_loop_mean_is_the_mean_of_the_exponential():
    wc = 2 * math.pi * 2000.0
    for a, b in ((0.0, 1e-4), (3e-4, 5e-4), (0.0, 1e-3)):
        exact = quad(lambda s: math.exp(-wc * s), a, b, epsabs=0, epsrel=1e-13)[0] / (b - a)
        assert lag_mean(wc, a, b) == pytest.approx(exact, rel=1e-12)
    edges = 1e-4 * np.arange(11)
    steps = lag_mean(wc, edges[:-1], edges[1:])                    # the MuJoCo engine's per-step means
    assert np.allclose(steps, [lag_mean(wc, float(a), float(b)) for a, b in zip(edges[:-1], edges[1:])], rtol=1e-14)
    assert np.isclose(steps.mean(), lag_mean(wc, 0.0, 1e-3), rtol=1e-13)  # means of the steps → mean of the hold
    h = DriveParams().hold(np.array([2.0, -1.0]), np.zeros(2), start=np.array([0.0, 1.0]))
    assert np.allclose(h.over(2e-4, 3e-4).i0, h.i0 + h.jump * lag_mean(h.wc, 2e-4, 3e-4), rtol=1e-15)


def test_steady_speed_balances_motor_torque_and_friction():
    p, m = fm.ArmParams(), DCMotorParams()
    V = np.array([0.0, 5.0, 12.0, 29.0])
    w = steady_speed(p, m, V)
    assert np.allclose(p.kt * m.current(V, w), (p.ka + p.bv) * w, rtol=1e-13, atol=1e-13)
    assert np.allclose(w, p.kt * V / (m.R * (p.ka + p.bv) + p.kt * m.ke), rtol=1e-14)  # the other written form


def test_hardware_does_not_depend_on_the_control_laws():
    for path in HARDWARE.glob("*.py"):
        for node in ast.walk(ast.parse(path.read_text(encoding="utf-8"))):
            if isinstance(node, ast.ImportFrom):
                mod = ("." * node.level) + (node.module or "")
                assert "control" not in mod and "engines" not in mod, (path.name, mod)
