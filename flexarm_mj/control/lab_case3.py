"""``controller="lab"`` on case 3: link 1 regulated within motor 1's limits, motor 2 on the voltage source.

Case 3 has no reference for link 2: motor 2 is the energy-limited source (a
:class:`~flexarm_mj.hardware.motor.DCMotorParams` voltage V(t), its armature R, ke, V_max, i_max,
L = 0), and the speed link 2 reaches is what the motor and the arm settle to. The lab version:

- **Motor 2**: the source voltage V(t_k + h/2) (mid-interval, the second-order approximation of
  the continuous ramp) is held over each sample interval by the drive (:class:`SplitDrive`); the
  armature current is i2 = (V − ke θ̇M2)/R clipped to ±i_max.
- **Motor 1**: the 1 kHz digital loop with encoders, the smooth start (quintic blend of θ1 from
  rest into π/3), and the law ``i1 = u* + K (x* − x̂)`` on the link-1/motor-1 states
  [θ1, θ̇1, θM1, θ̇M1].
- **Feedforward (gc of the measured link 2)**: the link-1 transmission torque of the planned link-1
  motion at the *measured* link-2 state, τ* = M11(θ̂2) θ̈1* + c1(θ̂2, θ̇1*, θ̂̇2) + ka θ̇1* + g1(θ1*, θ̂2)
  (link 2's unmeasured acceleration θ̈2 is left out: its M12 θ̈2 is the disturbance the feedback
  rejects). The planned deflection δ obeys ks δ + bs δ̇ = τ* (time constant bs/ks = 1.1 s at
  Table 1, so it is a state of the law, advanced exactly for τ* held over the sample), x* =
  [θ1*, θ̇1*, θ1* + δ, θ̇1* + δ̇] and u* = (J(θ̈1* + δ̈) + bv(θ̇1* + δ̇) + τ*)/kt with δ̈ = −ks δ̇/bs.
- **Design** (:func:`design_link1`): a discrete LQR on the zero-order-hold model of the
  link-1/motor-1 subsystem, the 4 × 4 block of the arm linearised at θ1 = π/3, θ2 = π/2 (link 2's
  states enter as the disturbance), Q = w·diag(1e5, 1, 1e3, 0.01) (the entries of the lab's Q0),
  R = 1. w is the largest value in [1e-3, 1e6] for which the planned current (τ* over the start
  and every θ2, at link 2's steady speed under the source's largest voltage over the horizon,
  :func:`~flexarm_mj.hardware.armature.steady_speed`; a transient overspeed is not in the bound)
  plus the encoders' worst-case feedback stays within (1 − margin) of motor 1's i_max and V_max,
  and the subsystem loop (with the velocity filter) is stable at θ2 = 0, π/2, π, −π/2 and with M2,
  ks or bs off by ±10 %. With the current loop simulated (``DriveParams(lag=True)``, the default)
  the voltage bound includes L ωc × the sensors' per-sample current step. The search is the one of
  :func:`~flexarm_mj.control.lab.design_lab` (:mod:`.lab_search`). Without a one-sample delay only.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from scipy.linalg import expm

from flexarm_mj.model import dynamics
from flexarm_mj.model.cases import quintic_blend
from flexarm_mj.control.design import linearize
from flexarm_mj.errors import ParameterError
from flexarm_mj.hardware.armature import steady_speed
from flexarm_mj.hardware.drive import DriveParams, SplitDrive
from flexarm_mj.hardware.sensors import Sensors
from flexarm_mj.model.params import ArmParams
from flexarm_mj.control.digital import DigitalLoop
from flexarm_mj.control.lab import MISMATCH, deflection_step
from flexarm_mj.control.lab_search import Budget, LabDesign, LoopModel, search_weight

__all__ = ["Q1", "SUBSYSTEM", "design_link1", "LabCase3Law", "link1_start"]

#: The link-1/motor-1 states [θ1, θ̇1, θM1, θ̇M1] in x.
SUBSYSTEM = [0, 1, 4, 5]
#: Relative state weights of the case-3 link-1 LQR (the lab Q0's link-1 and motor-1 entries).
Q1 = np.diag([1e5, 1.0, 1e3, 0.01])
_POSES2 = (0.0, math.pi / 2, math.pi, -math.pi / 2)


def link1_start(reference, order: int, t) -> np.ndarray:
    """k-th time derivative of the blended link-1 reference θ1*(t) (N,) [rad/s^k] (orders 0–3).

    ``reference`` is the :class:`~flexarm_mj.model.cases.BlendedReference` of case 3 (a constant link-1
    set-point): θ1* = a + (θ̃1 − a) s(t) with the quintic blend s, vectorised.
    """
    t = np.atleast_1d(np.asarray(t, float))
    a = float(reference.start[0])
    s = quintic_blend(t, reference.duration, order)
    return (reference.base.link1 - a) * s + (a if order == 0 else 0.0)


def _zoh(params: ArmParams, period: float, theta2: float, theta1: float = math.pi / 3):
    """ZOH model (Ad (4, 4), Bd (4, 1)) of the link-1/motor-1 block at (θ1, θ2): exp of the augmented
    matrix, the same as ``control.c2d(..., "zoh")``."""
    x_op, u_op = dynamics.static_state(theta1, theta2, params)
    A, B = linearize(params, x_op, u_op, include_gravity=True)
    M = np.zeros((5, 5))
    M[:4, :4] = A[np.ix_(SUBSYSTEM, SUBSYSTEM)] * period
    M[:4, 4] = B[SUBSYSTEM, 0] * period
    E = expm(M)
    return E[:4, :4], E[:4, 4:]


def _torque(p, q1, q2, dq1, dq2, ddq1, xp=np):
    """τ* of the module docstring (link 1's transmission torque; θ̈2 = 0), elementwise in ``xp``."""
    m11, _, _ = dynamics.mass_terms(q2, p, xp)
    c1, _ = dynamics.coriolis_terms(q2, dq1, dq2, p, xp)
    g1, _ = dynamics.gravity_terms(q1, q2, p, xp)
    return m11 * ddq1 + c1 + p.ka * dq1 + g1


def design_link1(params: ArmParams, reference, drive: DriveParams, motor, sensors: Sensors, rate: float,
                 margin: float = 0.1, horizon: float = 20.0) -> LabDesign:
    """The largest weight w whose planned + worst-case feedback current fits motor 1's limits (module docstring).

    The search is :func:`~flexarm_mj.control.lab_search.search_weight` on the link-1/motor-1 block.
    Returns a :class:`~flexarm_mj.control.lab_search.LabDesign` whose K (2, 8) acts on θ1, θ̇1, θM1, θ̇M1
    (row 2 is zero: motor 2 is not feedback-controlled); motor 2's entries are its source's worst
    case (the stall current min(V_max/R, i_max) and V_max). Raises :class:`ParameterError` when
    the planned motion alone does not fit, naming the limit and the value it would need.
    """
    h = 1.0 / rate
    p = params
    t = np.arange(0.0, horizon + 0.5 * h, h)
    q1, dq1, ddq1 = (link1_start(reference, k, t) for k in range(3))
    w2 = steady_speed(p, motor, float(np.abs(motor.voltages(t)).max()))
    th2 = np.linspace(-math.pi, math.pi, 73)[:, None]
    tau = np.abs(_torque(p, q1[None], th2, dq1[None], w2, ddq1[None])).max(axis=0)
    uff = (p.J * np.abs(ddq1) + p.bv * np.abs(dq1) + tau) / p.kt
    budget = Budget(current=uff[:, None], emf=drive.back_emf(np.abs(dq1))[:, None], R=drive.R, i_max=drive.i_max,
                    V_max=drive.V_max, margin=margin, step_volts=drive.step_volts, motors=(1,),
                    what="case 3's planned link-1 motion")
    budget.require()        # before the 29 models are built
    Ad, Bd = _zoh(p, h, math.pi / 2)
    checks = [_zoh(p, h, a) for a in _POSES2]
    for name in MISMATCH:
        for f in (0.9, 1.1):
            pp = p.replace(**{name: f * getattr(p, name)})
            checks += [_zoh(pp, h, a) for a in _POSES2]
    loop = LoopModel(Ad, Bd, Q1, tuple(checks), sensors, h, sensors.error_bound(h)[[0, 4]], pos=(0, 2), vel=(1, 3))
    d = search_weight(loop, budget, rate)
    K = np.zeros((2, 8))
    K[0, SUBSYSTEM] = d.K[0]
    stall = min(motor.V_max / motor.R, motor.i_max)
    return LabDesign(K=K, w=d.w, eig=d.eig, planned_current=np.array([d.planned_current[0], stall]),
                     planned_voltage=np.array([d.planned_voltage[0], motor.V_max]),
                     feedback_bound=np.array([d.feedback_bound[0], 0.0]),
                     current_bound=np.array([d.current_bound[0], stall]),
                     voltage_bound=np.array([d.voltage_bound[0], motor.V_max]),
                     margin=margin, limited_by=d.limited_by, i_max=np.array([drive.i_max, motor.i_max]),
                     V_max=np.array([drive.V_max, motor.V_max]))


@dataclass
class LabCase3Law(DigitalLoop):
    """The lab controller on case 3 (module docstring); ``drive`` is a :class:`SplitDrive`.

    Its command is [i1 [A], V2 [V]]; ``run.z`` holds the planned deflection δ [rad].
    """

    params: ArmParams | None = None
    lab_design: LabDesign | None = None
    name: str = "lab"

    def __post_init__(self):
        super().__post_init__()
        if not isinstance(self.drive, SplitDrive):
            raise ParameterError("LabCase3Law needs a SplitDrive (motor 2 on its voltage source)")
        if self.delay:
            raise ParameterError("the case-3 lab design has no one-sample delay variant (delay=False)")
        self.name = "lab"
        self.design = self.lab_design
        p, h = self.params, self.period
        self._k4 = self.lab_design.K[0, SUBSYSTEM].copy()
        self._deflection = deflection_step(p.ks, p.bs, h)
        self._block = (-1, None)

    _BLOCK = 4096

    def _ref(self, k: int) -> tuple:
        """(θ1*, θ̇1* at t_k; θ̇1*, θ̈1* at t_k + h/2) for sample k, from vectorised blocks."""
        b = k // self._BLOCK
        if self._block[0] != b:
            h = self.period
            t = (b * self._BLOCK + np.arange(self._BLOCK)) * h
            cols = [link1_start(self.reference, 0, t), link1_start(self.reference, 1, t),
                    link1_start(self.reference, 1, t + 0.5 * h), link1_start(self.reference, 2, t + 0.5 * h)]
            self._block = (b, np.column_stack(cols))
        return tuple(self._block[1][k - b * self._BLOCK])

    def sample_form(self) -> str:
        """None (why, a str): this law's command is numpy only, and its motor 2 is on the voltage source
        (docs/export.md, "Case 3 and loop="c": what is missing")."""
        return (f"controller {self.name!r} on case 3 ({type(self).__name__}) has no compiled sample form: its law "
                "(the feedforward of link 1's torque at the measured link 2, the planned deflection) has no "
                "sample_form(), and motor 2 runs on its voltage source (SplitDrive), which the compiled loop's "
                "current-mode drive and the C API's two current set-points do not model")

    def initial_state(self) -> np.ndarray:
        x0 = self.reference.start
        return np.array([_torque(self.params, x0[0], x0[1], 0.0, 0.0, 0.0, math) / self.params.ks])

    def setup(self) -> dict:
        out = super().setup()
        out["design"] = self.lab_design.summary()
        out["link1_design"] = "discrete LQR on the link-1/motor-1 ZOH model; gc of the measured link 2"
        return out

    def command(self, k, t, xhat, run):
        p = self.params
        q1, dq1, dq1m, ddq1m = self._ref(k)
        tau = _torque(p, q1, xhat[2], dq1m, xhat[3], ddq1m, math)
        d = float(run.z[0])
        dd = (tau - p.ks * d) / p.bs
        xs = np.array([q1, dq1, q1 + d, dq1 + dd])
        uff = (p.J * (ddq1m - p.ks / p.bs * dd) + p.bv * (dq1m + dd) + tau) / p.kt
        i1 = uff + self._k4 @ (xs - xhat[SUBSYSTEM])
        # δ advanced exactly for τ* held over [t_k, t_k+1)
        run.z = np.array([self._deflection.held(d, tau)])
        return np.array([i1, self.drive.motor.voltage(t + 0.5 * self.period)])
