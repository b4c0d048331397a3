"""The ``mj_step`` stepper: MuJoCo's own fixed-step integrator with a continuous law evaluated before
every physics step (its internal state advanced by explicit Euler), as a naive co-simulation would.

For the paper's stiff gains it is stable only at dt ≤ 2e-6 s (first order, ~20 µs per step from
Python), so it estimates its own error by step doubling over the start-up, where the transient is
fastest (the first max(1 % of the run, 200 steps)): the Richardson estimate 2·max|x_dt − x_dt/2|
on θ1, θ2, θM1, θM2 must stay below ``step_tol`` [rad]. :class:`LiveLoop` is the same loop advanced
to a wall-clock time, for the live viewer.
"""

from __future__ import annotations

import time

import mujoco
import numpy as np

from flexarm_mj.model.budgets import steps_problem
from flexarm_mj.errors import ParameterError
from flexarm_mj.model.mjcf import TIMESTEP
from flexarm_mj.engines.base import DT_OUT, PROGRESS, Option, Progress, Stepper, Trajectory, check_state, failure, output_grid, positive_float
from flexarm_mj.engines.mujoco import INTEGRATOR
from flexarm_mj.engines.mujoco_arm import INTEGRATORS

__all__ = ["MjStepStepper", "LawStepper", "DEFAULT_DT"]

#: Default physics step of a continuous law on mj_step [s]: the largest found stable with the paper's
#: LQR (the value the viewer's ``scene.xml`` carries too).
DEFAULT_DT = TIMESTEP


class LawStepper:
    """The mj_step closed loop of a continuous law on ``data``: ``advance(n)`` takes n steps."""

    def __init__(self, arm, data, reference, law, dt, z0):
        self.m, self.d, self.S = arm.model, data, arm.S
        self.ref, self.law, self.dt = reference, law, dt
        self.z, self.nsteps, self.ci = np.array(z0, float), 0, arm.ctrl_sel
        self.y = np.empty(8)

    def x(self):
        self.y[:4], self.y[4:] = self.d.qpos, self.d.qvel
        return self.S @ self.y

    def advance(self, n):
        law, d, m, ref, dt = self.law, self.d, self.m, self.ref, self.dt
        nz = law.n_states
        for _ in range(n):
            x = self.x()
            tt = self.nsteps * dt
            xr = ref.value(tt)
            d.ctrl[self.ci] = law.current(tt, x, self.z, xr)
            if nz:
                self.z = self.z + dt * law.state_derivative(tt, x, self.z, xr)
            mujoco.mj_step(m, d)
            self.nsteps += 1


def step_error_estimate(arm, case, law, x0, z0, dt, n_window):
    """Richardson estimate of the mj_step error on the positions after ``n_window`` steps of dt:
    2·max|x_dt − x_dt/2| over the window's end points of every 10 % (first order)."""
    m = arm.model
    coarse_d, fine_d = mujoco.MjData(m), mujoco.MjData(m)
    for dd in (coarse_d, fine_d):
        dd.qpos[:], dd.qvel[:] = arm.statemap.qpos_qvel(x0)
    ts = m.opt.timestep
    coarse = LawStepper(arm, coarse_d, case.reference, law, dt, z0)
    fine = LawStepper(arm, fine_d, case.reference, law, dt / 2, z0)
    err = 0.0
    chunk = max(1, n_window // 10)
    try:
        done = 0
        while done < n_window:
            k = min(chunk, n_window - done)
            m.opt.timestep = dt
            coarse.advance(k)
            m.opt.timestep = dt / 2
            fine.advance(2 * k)
            done += k
            diff = np.abs(coarse.x() - fine.x())[[0, 2, 4, 6]]
            err = max(err, 2.0 * float(np.max(diff)) if np.all(np.isfinite(diff)) else np.inf)
            if not np.isfinite(err) or err > 1e6:
                break
    finally:
        m.opt.timestep = ts
    return err


class MjStepStepper(Stepper):
    """MuJoCo's ``mj_step`` with the law before every step (the module docstring)."""

    NAME = "mj_step"
    NEEDS = "mj_step"
    OPTIONS = {
        "dt": Option(DEFAULT_DT, positive_float, f"MuJoCo timestep [s] (default {DEFAULT_DT:g})"),
        "integrator": INTEGRATOR,
        "step_tol": Option(1e-2, positive_float, "largest accepted step-doubling error estimate of mj_step on "
                           "θ1, θ2, θM1, θM2 [rad]"),
        "dt_out": DT_OUT,
        "progress": PROGRESS,
    }

    def run(self, plant, case, law, duration, *, dt=DEFAULT_DT, integrator="implicitfast", step_tol=1e-2,
            dt_out=DT_OUT.default, progress=None, **_plant_options) -> Trajectory:
        problem = steps_problem(duration, dt, "a longer dt or a shorter run")
        if problem:
            raise ParameterError(problem)
        t_eval = output_grid(duration, dt_out)
        every = int(round(dt_out / dt))
        if every < 1 or abs(every * dt - dt_out) > 1e-9 * dt_out:
            raise ParameterError(f"dt_out = {dt_out!r} s must be a multiple of dt = {dt!r} s")
        n_out = t_eval.size
        if abs((n_out - 1) * dt_out - t_eval[-1]) > 1e-9 * max(t_eval[-1], dt_out):
            raise ParameterError(f"duration = {t_eval[-1]!r} s must be a multiple of dt_out = {dt_out!r} s "
                                 "for method='mj_step'")
        arm = plant.arm
        m, d = arm.model, arm.data
        m.opt.timestep = dt
        m.opt.integrator = INTEGRATORS[integrator]
        x0 = np.asarray(case.x0, float)
        z0 = law.initial_state()
        n_total = every * (n_out - 1)
        n_window = min(n_total, max(200, n_total // 100))
        t0 = time.perf_counter()
        est = step_error_estimate(arm, case, law, x0, z0, dt, n_window)
        if not est <= step_tol:
            raise failure(f"mj_step with dt = {dt:g} s ({integrator}) is inaccurate: the step-doubling error estimate "
                          f"over [0, {n_window * dt:g}] s is {est:.3g} rad > step_tol = {step_tol:g} rad; use a "
                          "smaller dt or method='radau'", 0.0, x0, plant.NAME)
        arm.set_x(x0)
        d.time = 0.0
        stepper = LawStepper(arm, d, case.reference, law, dt, z0)
        T, X, Z = np.empty(n_out), np.empty((n_out, 8)), np.empty((n_out, law.n_states))
        badqacc = d.warning[int(mujoco.mjtWarning.mjWARN_BADQACC)]
        report = Progress(progress, duration)
        for k in range(n_out):
            x = stepper.x()
            t = t_eval[k]                      # = k * every * dt up to rounding
            T[k], X[k], Z[k] = t, x, stepper.z
            check_state(t, x, plant.NAME)
            if badqacc.number:
                raise failure("MuJoCo warning mjWARN_BADQACC", t, x, plant.NAME)
            report.at(t)
            if k == n_out - 1:
                break
            stepper.advance(every)
        plant.check_warnings(T[-1], X[-1])
        info = {"solver": f"mj_step ({integrator})", "dt": dt, "integrator": integrator, "nsteps": stepper.nsteps,
                "warnings": {}, "step_error_estimate_rad": est, "step_error_window_s": n_window * dt,
                "wall_s": time.perf_counter() - t0, "dt_out": dt_out}
        return Trajectory(T, X, Z, info)
