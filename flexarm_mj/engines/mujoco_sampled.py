"""MuJoCo natively for a sampled (digital) law: plain ``mj_step`` between samples, no scipy.

The lab controller makes the closed loop soft: its fastest mode is the passive transmission
damping bs/J = 2.55e6 1/s, which is joint damping in the MJCF and so implicit in MuJoCo's
``implicitfast`` integrator. The Python law runs once per sample; in between MuJoCo steps the arm
with ``mj_step(model, data, nstep=k)`` at a physics step ``dt`` that divides the control period
(default :data:`DEFAULT_DT`). The drive is MuJoCo's actuator: current mode, ``ctrl`` is the held
current [A] (``ctrlrange`` and ``forcerange`` ±i_max); voltage mode, ``ctrl`` is the held
voltage [V] (``ctrlrange`` ±V_max) with the affine actuator i = V/R − ke θ̇M/R (gain 1/R, velocity
bias −ke/(R kt) on the actuator velocity kt θ̇M, implicit in implicitfast) and ``forcerange``
±i_max. A :class:`~flexarm_mj.control.drive.SplitDrive` (case 3) sets motor 1 by its drive and
motor 2 in voltage mode from its source. With a current-loop lag (``DriveParams(lag=True)``) the
loop steps one physics step at a time, ``ctrl`` the lagged current's exact mean over the step.
Reached from :func:`flexarm_mj.engines.mujoco.run` when the law is sampled.
"""

from __future__ import annotations

import time

import mujoco
import numpy as np

from ..cases import Case
from ..control.digital import is_sampled, schedule
from ..dynamics import ModelSpec, resolve_model
from ..errors import ParameterError
from ..hardware.drive import lag_mean as current_loop_mean
from ..params import ArmParams
from ..result import SimResult
from .base import BLOWUP, failure
from .mujoco_arm import INTEGRATORS, MujocoArm, mujoco_messages, prepare_arm

__all__ = ["DEFAULT_DT", "default_dt", "configure_drive", "run_sampled"]

#: Largest default physics step of the sampled loop [s]: 2 steps per 1 kHz sample. Measured
#: against the analytic engine over 20 s (ideal sensors, ``renders/lab_report.md``): case 2
#: 2.8e-6 rad at 5e-4 s (5.3e-7 at 1e-4), case 1 (L2 = 0.8 m) 6.4e-5 rad over 8 s (1.0e-6 at 1e-4).
DEFAULT_DT = 5e-4


def default_dt(period: float) -> float:
    """The default physics step for a control period [s]: the largest period/n ≤ :data:`DEFAULT_DT`."""
    return period / max(1, int(np.ceil(period / DEFAULT_DT - 1e-9)))


def configure_drive(arm: MujocoArm, drive) -> np.ndarray:
    """Set the motor actuators of ``arm`` to the drive's modes and limits (see the module docstring).

    ``drive`` is a :class:`~flexarm_mj.control.drive.DriveParams` or a
    :class:`~flexarm_mj.control.drive.SplitDrive` (per motor: ``drive.actuators()``). Returns the
    scale (2,) from a hold's ``i0`` [A] to ``ctrl``: 1 (current) or R [Ω] (voltage: ctrl = R i0 = V).
    """
    m = arm.model
    scale = np.ones(2)
    for k, (a, (mode, R, ke, i_max, V_max)) in enumerate(zip(arm.ctrl_idx, drive.actuators())):
        kt = float(m.actuator_gear[a, 0])
        m.actuator_ctrllimited[a] = 1
        m.actuator_forcelimited[a] = 1
        m.actuator_forcerange[a] = (-i_max, i_max)
        m.actuator_gainprm[a, :] = 0.0
        m.actuator_biasprm[a, :] = 0.0
        m.actuator_gaintype[a] = mujoco.mjtGain.mjGAIN_FIXED
        if mode == "current":
            m.actuator_gainprm[a, 0] = 1.0
            m.actuator_biastype[a] = mujoco.mjtBias.mjBIAS_NONE
            m.actuator_ctrlrange[a] = (-i_max, i_max)
        else:
            m.actuator_gainprm[a, 0] = 1.0 / R
            m.actuator_biastype[a] = mujoco.mjtBias.mjBIAS_AFFINE
            m.actuator_biasprm[a, 2] = -ke / (R * kt)
            m.actuator_ctrlrange[a] = (-V_max, V_max)
            scale[k] = R
    return scale


def run_sampled(case: Case, law, params: ArmParams, model: str | ModelSpec, duration: float, *,
                dt: float | None = None, dt_out: float = 1e-3, integrator: str = "implicitfast",
                arm: MujocoArm | None = None, progress=None, **_ignored) -> SimResult:
    """Run a sampled law on the MuJoCo arm with ``mj_step`` (see the module docstring).

    Parameters
    ----------
    case : Case
    law : sampled law (:func:`flexarm_mj.control.digital.is_sampled`)
    params : ArmParams
        Plant parameters (the MJCF is generated from them).
    model : "corrected" or ModelSpec
    duration : float
        [s], a multiple of dt_out.
    dt : float, optional
        Physics step [s]; must divide the control period and dt_out. Default :func:`default_dt`.
    dt_out : float
        Output interval [s].
    integrator : str
        MuJoCo integrator (default implicitfast).
    arm : MujocoArm, optional
        A compiled arm to reuse (its actuators and options are changed).
    progress : callable, optional

    Raises
    ------
    ParameterError
        Bad step sizes (dt not dividing the period or dt_out), a model other than corrected.
    SimulationError
        A MuJoCo warning or a diverging state (time and state in the message).
    """
    if not is_sampled(law):
        raise ParameterError("run_sampled needs a sampled (digital) law")
    spec = resolve_model(model)
    if spec.name != "corrected":
        raise ParameterError(f"the MuJoCo engine simulates the corrected model only, not {spec.name!r}")
    if integrator not in INTEGRATORS:
        raise ParameterError(f"unknown integrator {integrator!r}; choose from {', '.join(INTEGRATORS)}")
    dt = default_dt(law.period) if dt is None else dt
    sch = schedule(duration, law.period, dt_out, step=dt)
    arm = prepare_arm(params, arm)
    m, d = arm.model, arm.data
    m.opt.timestep = dt
    m.opt.integrator = INTEGRATORS[integrator]
    scale = configure_drive(arm, law.drive)
    x = np.asarray(case.x0, float)
    arm.set_x(x)
    d.time = 0.0
    runner = law.start(x)
    n_out = sch.n_out
    T, X = np.empty(n_out), np.empty((n_out, 8))
    I, V, XH = np.empty((n_out, 2)), np.empty((n_out, 2)), np.empty((n_out, 8))
    S, ci, y = arm.S, arm.ctrl_sel, np.empty(8)
    lag = getattr(law.drive, "lag_mask", None) is not None
    chunk = int(np.gcd(sch.sample_every, sch.out_every))
    if lag:     # Hold.over's mean over physics step s of a sample: i0 + (start − i0) lag_mean[s]
        wc = 2.0 * np.pi * law.drive.bandwidth
        edges = dt * np.arange(sch.sample_every + 1)
        lag_mean = current_loop_mean(wc, edges[:-1], edges[1:])
    step = mujoco.mj_step
    t0 = time.perf_counter()
    nxt = 0.0
    with mujoco_messages():     # MuJoCo's own text joins a SimulationError
        for j in range(0, sch.n + 1, chunk):
            y[:4] = d.qpos
            y[4:] = d.qvel
            x = S @ y
            t = j * dt
            if j % sch.sample_every == 0 and j < sch.n:
                hold = runner.sample(j // sch.sample_every, t, x)
                d.ctrl[ci] = hold.i0 * scale
            if j % sch.out_every == 0:
                o = j // sch.out_every
                T[o], X[o], XH[o] = t, x, runner.xhat
                I[o], V[o] = runner.outputs(x, (j % sch.sample_every or sch.sample_every) * dt)
                if not np.max(np.abs(x)) <= BLOWUP:          # also catches NaN
                    raise failure("MuJoCo sampled loop: non-finite or diverging state", t, x)
                if o % 100 == 0 or j == sch.n:
                    warn = arm.warnings()
                    if warn:
                        raise failure(f"MuJoCo warnings {warn}", t, x)
                if progress is not None and t >= nxt:
                    progress(min(t / duration, 1.0))
                    nxt = t + 0.01 * duration
            if j < sch.n:
                if lag:         # ctrl: the lagged current's exact mean over each physics step
                    k0 = j % sch.sample_every
                    if k0 == 0:     # every physics step's ctrl of this sample (sample_every, 2), at once
                        ctrls = (hold.i0 * scale) + lag_mean[:, None] * (hold.jump * scale)
                    for s in range(k0, k0 + chunk):
                        d.ctrl[ci] = ctrls[s]
                        step(m, d)
                else:
                    step(m, d, chunk)
    wall = time.perf_counter() - t0
    info = dict(law.setup())
    info.update({"method": "mj_step", "solver": f"mj_step ({integrator}), {sch.sample_every} steps per sample",
                 "dt": dt, "integrator": integrator, "nsteps": sch.n, "dt_out": dt_out, "wall_s": wall,
                 "mujoco_version": mujoco.__version__, "warnings": arm.warnings(),
                 "v_end_max": runner.v_end.tolist()})
    return SimResult(t=T, x=X, x_ref=law.reference.values(T), current=I, z=np.zeros((n_out, 0)), case=case.name,
                     controller=law.name, engine="mujoco", model=spec.name, params=params, info=info, voltage=V,
                     measured=XH)
