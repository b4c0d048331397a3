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


def test_pi_drive_current_against_a_simulated_pi_loop_and_its_closed_form():
    """The PI current loop (Kp = L ωc, Ki = R ωc, back-EMF not fed forward) written out as a circuit
    and integrated: its current is the lag of the command plus the closed form of the back-EMF
    response, and :class:`PIResponse` steps that response exactly (ω held), its step means too."""
    from flexarm_mj.hardware.drive import PIResponse, pi_coefficients

    R, L, ke, f = 1.0, 2e-3, 0.8, 2000.0
    wc = 2 * math.pi * f
    c, omega = 3.0, 40.0                 # a command step and a motor speed step at t = 0, drive at rest

    def rhs(t, y):                       # [i, ∫(c − i)]: V = Kp (c − i) + Ki ξ, L di/dt = V − R i − ke ω
        i, xi = y
        V = L * wc * (c - i) + R * wc * xi
        return [(V - R * i - ke * omega) / L, c - i]

    h = 1e-4
    t = h * np.arange(31)                # 3 ms: 1.5 L/R, 38 / ωc
    sol = solve_ivp(rhs, (0.0, t[-1]), [0.0, 0.0], t_eval=t, rtol=1e-12, atol=1e-14, method="LSODA")
    k, p = ke / L, R / L

    def delta(s):                        # −ke s/((Ls + R)(s + ωc)) of a step ω: its closed form
        return -k * omega * (np.exp(-p * s) - np.exp(-wc * s)) / (wc - p)

    closed = c * (1 - np.exp(-wc * t)) + delta(t)
    assert np.allclose(sol.y[0], closed, rtol=0, atol=1e-9 * c)
    assert np.abs(delta(t)).max() > 0.05          # the back-EMF response is there (−ke ω/(L ωc) ≈ −1.3 A at its peak)
    pi = PIResponse(pi_coefficients(R, L, ke, wc), h)
    for j in range(30):
        mean = pi.step(np.array([omega, -omega]))
        exact = quad(delta, t[j], t[j + 1], epsabs=0, epsrel=1e-12)[0] / h
        assert np.allclose(mean, [exact, -exact], rtol=1e-9, atol=1e-12)
        assert np.allclose(pi.delta(), [delta(t[j + 1]), -delta(t[j + 1])], rtol=1e-9, atol=1e-12)
    d_rate = -k * omega * (-p * np.exp(-p * t[-1]) + wc * np.exp(-wc * t[-1])) / (wc - p)
    assert np.allclose(pi.rate(np.array([omega, -omega])), [d_rate, -d_rate], rtol=1e-8)


def test_pi_drive_option_refused_where_it_does_not_apply():
    """``current_loop="pi"``: a model of the current-mode loop with its lag and L > 0; the compiled
    loops, the C loop and case 3's split drive refuse it by name; an unknown model is refused."""
    pi = DriveParams(current_loop="pi")
    for bad in (dict(mode="voltage"), dict(lag=False), dict(L=0.0)):
        with pytest.raises(fm.ParameterError, match="current_loop='pi'"):
            DriveParams(current_loop="pi", **bad)
    with pytest.raises(fm.ParameterError, match="current_loop must be one of lag, pi"):
        DriveParams(current_loop="PI")
    with pytest.raises(fm.ParameterError, match="current_loop='pi'.*split drive"):
        SplitDrive(pi, DCMotorParams())
    from flexarm_mj.control.digital import DigitalLoop
    from flexarm_mj.model.cases import CASES

    case = CASES["case2"]                # a sampled law in the PI drive's loop (no lab design: cheap)
    law = DigitalLoop(fm.make_controller("pd", case.default_params()), case.reference, rate=1000.0, drive=pi)
    for loop in ("compiled", "c"):
        for engine in ("analytic", "mujoco"):
            with pytest.raises(fm.ParameterError, match=f"loop='{loop}' cannot run this: .*current_loop='pi'"):
                fm.simulate("case2", law, engine=engine, duration=0.01, loop=loop)
