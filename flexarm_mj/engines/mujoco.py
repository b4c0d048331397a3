"""MuJoCo engine: the generated MJCF arm co-simulated with the package's controllers (CVODES or
Radau on mj_forward, or mj_step). The compiled arm itself (names, state map, mass matrix,
Jacobian) is :class:`~flexarm_mj.engines.mujoco_arm.MujocoArm`, re-exported here.

The closed loop is stiff because of the controller: the LQR's gains (~7e5 A/rad, velocity
cross-gains ~855 N m s/rad on ~0.0027 kg m^2) put closed-loop eigenvalues near −7e5 … −2.9e6 1/s,
and a controller writing ``ctrl`` from Python is explicit for every MuJoCo integrator, so
``mj_step`` is stable only at dt ≤ 2e-6 s, first order, ~20 µs per step from Python (≈200 s per
20 s run, ~1e-3 rad error in the start-up transient).

The stiff methods keep MuJoCo as the only model of the arm (``mj_forward`` gives qacc for any
(qpos, qvel, ctrl)) and integrate with error control:

- ``"cvodes"`` (default): CVODES (BDF, via CasADi) in tracking-error coordinates y = x − x̃(t) on
  MuJoCo's qacc, with the analytic Jacobian as Newton matrix; the solution is MuJoCo's
  (:mod:`flexarm_mj.engines.mujoco_fast`, with the measurements). A law without a symbolic form,
  or a run CVODES gives up on, runs on ``"radau"`` (``info["fallback"]``).
- ``"radau"``: y = [qpos, qvel, z] in scipy's Radau IIA (order 5, L-stable). Its Newton matrix is
  ∂F/∂y = ∂qacc/∂(q, v) (central differences of ``mj_forward``) + M⁻¹B·∂u/∂x·S (``mj_solveM`` on
  the actuator gear, the controller's closed-form Jacobian, the constant map x = S y of
  :mod:`flexarm_mj.statemap`), so the controller is implicit.

The simulator choices are the engine's, not the model file's (the arm file ``flexarm.xml`` has
none; ``scene.xml`` has the viewer's): :func:`run` disables contacts (the arm has no collision
geometry) and MuJoCo's auto-reset, and for ``mj_step`` sets ``timestep`` and ``integrator``.
``mj_forward``'s qacc does not depend on the timestep or the integrator (tested).
"""

from __future__ import annotations

import time

import mujoco
import numpy as np
from scipy.integrate import solve_ivp

from ..cases import Case
from ..control.base import ControlLaw
from ..dynamics import ModelSpec, resolve_model
from ..errors import ParameterError, SimulationError
from ..params import ArmParams
from ..result import SimResult
from .base import (BLOWUP, BudgetExceeded, Option, blowup_event, evaluation_budget, failure, one_of,
                   optional_callable, optional_positive_int, output_grid, positive_float, with_budget, with_progress)
from .base import law_voltages
from .mujoco_arm import INTEGRATORS, MujocoArm, mujoco_messages, prepare_arm, qpos_qvel_from_x, x_from_qpos_qvel

__all__ = ["NAME", "MODELS", "OPTIONS", "METHODS", "INTEGRATORS", "MujocoArm", "x_from_qpos_qvel",
           "qpos_qvel_from_x", "closed_loop", "run"]

NAME = "mujoco"
MODELS = ("corrected",)
#: The integration methods (see the module docstring and :func:`run`).
METHODS = ("cvodes", "radau", "mj_step")


def _method(name: str, value):
    return one_of(*METHODS)(name, value.lower() if isinstance(value, str) else value)


def _arm_or_none(name: str, value):
    if value is not None and not isinstance(value, MujocoArm):
        raise ParameterError(f"option {name!r} must be a MujocoArm or None, got {type(value).__name__}")
    return value


def _optional_positive_float(name: str, value):
    return None if value is None else positive_float(name, value)


OPTIONS = {
    "method": Option("cvodes", _method, "cvodes (mj_forward in CVODES; else radau, see info['fallback']), radau or mj_step"),
    "dt_out": Option(1e-3, positive_float, "output sample interval [s]"),
    "rtol": Option(None, _optional_positive_float, "relative tolerance (None: cvodes 3e-10, radau 1e-6)"),
    "atol": Option(None, _optional_positive_float, "absolute tolerance [rad, rad/s] (None: cvodes 3e-10, radau 1e-6)"),
    "dt": Option(2e-6, positive_float, "MuJoCo timestep (mj_step) [s]"),
    "integrator": Option("implicitfast", one_of(*INTEGRATORS), "MuJoCo integrator (mj_step)"),
    "arm": Option(None, _arm_or_none, "a compiled MujocoArm to reuse"),
    "progress": Option(None, optional_callable, "callable receiving the fraction of simulated time done"),
    "max_nfev": Option(None, optional_positive_int,
                       "cap on MuJoCo evaluations (cvodes, radau; default 5e5 + 5e4 per simulated second)"),
    "step_tol": Option(1e-2, positive_float,
                       "largest accepted step-doubling error estimate of mj_step on θ1, θ2, θM1, θM2 [rad]"),
}
_BADQACC = int(mujoco.mjtWarning.mjWARN_BADQACC)


def closed_loop(arm: MujocoArm, case: Case, controller: ControlLaw):
    """Closed-loop RHS ``F(t, y)`` and Jacobian ``dF/dy`` on ``y = [qpos (4), qvel (4), z (nz)]``.

    F uses MuJoCo only for the arm: ``qacc`` from ``mj_forward`` with ``ctrl`` = the controller's
    current for the state mapped to x. The Jacobian chains :meth:`MujocoArm.forward_jacobian` with
    :meth:`ControlLaw.jacobians` through the constant map x = S y.
    """
    m, d = arm.model, arm.data
    ref = case.reference
    S = arm.S
    nq, nv, nz = m.nq, m.nv, controller.n_states
    n = nq + nv + nz
    cur, zdot = controller.current, controller.state_derivative
    ci = arm.ctrl_sel
    fwd = mujoco.mj_forward

    def load(t, y):
        """Write the state and the controller's current into MuJoCo; return x, z, x_ref."""
        x = S @ y[:8]
        z = y[8:]
        xr = ref.value(t)
        d.qpos[:] = y[:4]
        d.qvel[:] = y[4:8]
        d.ctrl[ci] = cur(t, x, z, xr)
        return x, z, xr

    badqacc = d.warning[_BADQACC]

    def rhs(t, y):
        x, z, xr = load(t, y)
        fwd(m, d)
        if badqacc.number:      # MuJoCo's guard (|qacc| > 1e10 or NaN): report where it happened
            raise _fail(t, x, f"MuJoCo warning mjWARN_BADQACC (qacc = {np.array2string(d.qacc, precision=3)})")
        res = np.empty(n)
        res[:4] = y[4:8]
        res[4:8] = d.qacc
        if nz:
            res[8:] = zdot(t, x, z, xr)
        return res

    def jac(t, y):
        x, z, xr = load(t, y)
        D, B = arm.forward_jacobian()
        du_dx, du_dz, dzd_dx, dzd_dz = controller.jacobians(t, x, z, xr)
        Jm = np.zeros((n, n))
        Jm[:4, 4:8] = np.eye(4)
        Jm[4:8, :8] = D + B @ (du_dx @ S)
        if nz:
            Jm[4:8, 8:] = B @ du_dz
            Jm[8:, :8] = dzd_dx @ S
            Jm[8:, 8:] = dzd_dz
        return Jm

    return rhs, jac


def _check_model(model: str | ModelSpec) -> ModelSpec:
    spec = resolve_model(model)
    if spec.inverse != "true" or spec.motor_spring_sign != 1 or spec.coriolis != "physical":
        raise ParameterError(
            f"the MuJoCo engine simulates the physical (corrected) model only; model {spec.name!r} has "
            "the paper's printed slips (negated M^-1 diagonal, -ks*x1 in the motor rows, printed "
            "Coriolis), which no rigid-body model can reproduce. Use engine='analytic' for it.")
    return spec


def _fail(t: float, x, why: str) -> SimulationError:
    return failure(f"MuJoCo run failed ({why})", t, x)   # the same words as mujoco_fast


def run(case: Case, controller: ControlLaw, params: ArmParams, model: str | ModelSpec, duration: float,
        *, method: str = "cvodes", dt_out: float = 1e-3, rtol: float | None = None, atol: float | None = None,
        dt: float = 2e-6, integrator: str = "implicitfast", arm: MujocoArm | None = None,
        progress=None, max_nfev: int | None = None, step_tol: float = 1e-2) -> SimResult:
    """Simulate the closed loop on the MuJoCo arm from ``case.x0`` over [0, duration].

    Parameters
    ----------
    case : Case
    controller : ControlLaw
        Called with the state mapped to the paper's x (:mod:`flexarm_mj.statemap`).
    params : ArmParams
        Plant parameters; the MJCF is generated from them.
    model : "corrected" or ModelSpec
        Only the corrected physics; ``"printed"`` raises :class:`ParameterError`.
    duration : float
        Simulated time [s].
    method : {"cvodes", "radau", "mj_step"}
        ``"cvodes"`` (default): ``mj_forward`` in CVODES, error coordinates
        (:mod:`flexarm_mj.engines.mujoco_fast`; else ``"radau"``, see ``info["fallback"]``).
        ``"radau"``: qacc from ``mj_forward`` inside scipy's Radau IIA with error control
        (``rtol``, ``atol`` on [qpos, qvel, z]) and a MuJoCo + controller Newton Jacobian.
        ``"mj_step"``: MuJoCo's own fixed-step integrator; the controller sets ``ctrl`` before every
        step and its integral state is advanced by explicit Euler.
    dt_out : float
        Output sampling period [s] (a multiple of ``dt`` for ``"mj_step"``).
    rtol, atol : float, optional
        Tolerances [-, rad and rad/s]: on the error coordinates for ``"cvodes"`` (default
        :data:`~flexarm_mj.engines.mujoco_fast.DEFAULT_RTOL` = 3e-10), on [qpos, qvel, z] for
        ``"radau"`` (default 1e-6; also on a fallback when not given).
    dt : float
        ``"mj_step"`` timestep [s]; default 2e-6 (the largest step found stable with the LQR).
    integrator : {"implicitfast", "implicit", "euler", "rk4"}
        ``"mj_step"`` integrator.
    progress : callable, optional
        Called with the fraction of simulated time done, e.g. by the CLI.
    max_nfev : int, optional
        Cap on MuJoCo evaluations for ``"cvodes"`` and ``"radau"`` (default
        :func:`~flexarm_mj.engines.base.evaluation_budget`); beyond it the run fails clearly.
    step_tol : float
        ``"mj_step"`` estimates its own error by step doubling over the first window of the run
        (the start-up, where the transient is fastest: max(1 % of the run, 200 steps)): the
        Richardson estimate 2·max|x_dt − x_dt/2| on θ1, θ2, θM1, θM2 must stay below ``step_tol``
        [rad], else :class:`SimulationError` says which dt to try. The estimate is in ``info``.
    arm : MujocoArm, optional
        Reuse a compiled arm (built from ``params``, e.g. a variant XML). Its ``model.opt`` is
        changed: contacts and autoreset disabled, and for ``"mj_step"`` the timestep and integrator.

    Returns
    -------
    SimResult
        Sampled on :func:`~flexarm_mj.engines.base.output_grid`; same fields as the analytic engine,
        ``engine="mujoco"``; ``info`` has the method, solver, wall time, evaluation counts, MuJoCo
        warnings, and ``fallback`` (why CVODES did not run) when it fell back to Radau.

    Raises
    ------
    SimulationError
        On a MuJoCo warning (BADQACC, ...), a non-finite or diverging state (|x| > 1e6), or a solver
        failure; the message gives the time and the state. A reset run is never returned.
    ParameterError
        For ``model="printed"``, an unknown method or integrator, or bad step sizes.
    """
    spec = _check_model(model)
    from ..control.digital import is_sampled   # a digital law runs natively: mj_step between samples
    if is_sampled(controller):
        from .mujoco_sampled import run_sampled
        return run_sampled(case, controller, params, spec, duration, dt=dt, dt_out=dt_out, integrator=integrator,
                           arm=arm, progress=progress)
    method = _method("method", method)
    arm = prepare_arm(params, arm)
    x0 = np.asarray(case.x0, float)
    z0 = controller.initial_state()
    t_eval = output_grid(duration, dt_out)
    t0 = time.perf_counter()
    fallback = ""
    with mujoco_messages():     # MuJoCo's own text joins a SimulationError
        if method == "cvodes":
            from . import mujoco_fast   # imports CasADi (~0.2 s) on first use only
            fallback = mujoco_fast.unsupported(case, controller)
            try:
                if not fallback:
                    t, X, Z, info = mujoco_fast.run(arm, case, controller, duration, rtol=rtol, atol=atol,
                                                    dt_out=dt_out, progress=progress,
                                                    budget=max_nfev or evaluation_budget(duration))
            except (mujoco_fast.StepBudgetExceeded, mujoco_fast.SolverFailed) as exc:
                fallback = str(exc)
            if fallback:
                method = "radau"
                mujoco.mj_resetData(arm.model, arm.data)
        if method == "radau":
            budget = max_nfev or evaluation_budget(duration)
            rtol = 1e-6 if rtol is None else rtol
            atol = 1e-6 if atol is None else atol
            t, X, Z, info = _run_radau(arm, case, controller, x0, z0, duration, t_eval, rtol, atol, progress, budget)
        elif method == "mj_step":
            t, X, Z, info = _run_mj_step(arm, case, controller, x0, z0, t_eval, dt_out, dt, integrator, progress,
                                         step_tol)
    wall = time.perf_counter() - t0
    x_ref = case.reference.values(t)
    current = controller.currents(t, X, Z, x_ref)
    info.update({"method": method, "dt_out": dt_out, "wall_s": wall, "mujoco_version": mujoco.__version__})
    if fallback:
        info["fallback"] = f"{fallback}: ran mj_forward in scipy Radau instead of CVODES"
    return SimResult(t=t, x=X, x_ref=x_ref, current=current, z=Z, case=case.name, controller=controller.name,
                     engine=NAME, model=spec.name, params=params, info=info,
                     voltage=law_voltages(controller, t, X, Z, x_ref))


def _run_radau(arm, case, controller, x0, z0, duration, t_eval, rtol, atol, progress, budget):
    rhs, jac = closed_loop(arm, case, controller)
    rhs = with_budget(with_progress(rhs, duration, progress), budget)
    q0, v0 = arm.statemap.qpos_qvel(x0)
    y0 = np.concatenate([q0, v0, z0])
    S = arm.S
    try:
        sol = solve_ivp(rhs, (0.0, duration), y0, method="Radau", jac=jac, t_eval=t_eval, rtol=rtol, atol=atol,
                        events=blowup_event(lambda y: S @ y[:8]))
    except BudgetExceeded as exc:
        raise _fail(exc.t, S @ exc.y[:8], f"evaluation budget of {exc.n} exceeded: the run would take too long; "
                    "raise max_nfev if it is meant") from None
    Y = sol.y.T
    X = Y[:, :8] @ S.T if Y.size else np.zeros((0, 8))
    if sol.status == 1:
        te, ye = float(sol.t_events[0][0]), sol.y_events[0][0]
        raise _fail(te, S @ ye[:8], f"closed loop unstable: |x| exceeded {BLOWUP:g}")
    if sol.status != 0 or not np.all(np.isfinite(Y)):
        tf = float(sol.t[-1]) if sol.t.size else 0.0
        raise _fail(tf, X[-1] if X.size else x0, f"Radau failed: {sol.message}")
    warn = arm.warnings()
    if warn:
        raise _fail(float(sol.t[-1]), X[-1], f"MuJoCo warnings {warn}")
    info = {"solver": "Radau (scipy) on mj_forward", "rtol": rtol, "atol": atol, "nfev": int(sol.nfev),
            "njev": int(sol.njev), "nlu": int(sol.nlu), "warnings": warn}
    return sol.t, X, Y[:, 8:], info


class _Stepper:
    """The mj_step closed loop: the controller sets ``ctrl`` before each step, its state z is
    advanced by explicit Euler. ``advance(n)`` takes n steps from the current (data, z, step count)."""

    def __init__(self, arm, data, case, controller, dt, z0):
        self.m, self.d, self.S = arm.model, data, arm.S
        self.ref, self.law, self.dt = case.reference, controller, dt
        self.z, self.nsteps, self.ci = z0.copy(), 0, arm.ctrl_sel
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


def _step_error_estimate(arm, case, controller, x0, z0, dt, n_window):
    """Richardson estimate of the mj_step error on the positions after ``n_window`` steps of dt:
    2·max|x_dt − x_dt/2| over the window's end points of every 10 % (first order)."""
    m = arm.model
    coarse_d, fine_d = mujoco.MjData(m), mujoco.MjData(m)
    for dd in (coarse_d, fine_d):
        dd.qpos[:], dd.qvel[:] = arm.statemap.qpos_qvel(x0)
    ts = m.opt.timestep
    coarse = _Stepper(arm, coarse_d, case, controller, dt, z0)
    fine = _Stepper(arm, fine_d, case, controller, dt / 2, z0)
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


def _run_mj_step(arm, case, controller, x0, z0, t_eval, dt_out, dt, integrator, progress, step_tol):
    if integrator not in INTEGRATORS:
        raise ParameterError(f"unknown integrator {integrator!r}; choose from {', '.join(INTEGRATORS)}")
    dt = positive_float("dt", dt)
    every = int(round(dt_out / dt))
    if every < 1 or abs(every * dt - dt_out) > 1e-9 * dt_out:
        raise ParameterError(f"dt_out = {dt_out!r} s must be a multiple of dt = {dt!r} s")
    n_out = t_eval.size
    if abs((n_out - 1) * dt_out - t_eval[-1]) > 1e-9 * max(t_eval[-1], dt_out):
        raise ParameterError(f"duration = {t_eval[-1]!r} s must be a multiple of dt_out = {dt_out!r} s "
                             "for method='mj_step'")
    m, d = arm.model, arm.data
    m.opt.timestep = dt
    m.opt.integrator = INTEGRATORS[integrator]
    n_total = every * (n_out - 1)
    n_window = min(n_total, max(200, n_total // 100))
    est = _step_error_estimate(arm, case, controller, x0, z0, dt, n_window)
    if not est <= step_tol:
        raise _fail(0.0, x0, f"mj_step with dt = {dt:g} s ({integrator}) is inaccurate: the step-doubling "
                    f"error estimate over [0, {n_window * dt:g}] s is {est:.3g} rad > step_tol = {step_tol:g} "
                    "rad; use a smaller dt or method='radau'")
    arm.set_x(x0)
    d.time = 0.0
    stepper = _Stepper(arm, d, case, controller, dt, z0)
    T = np.empty(n_out)
    X = np.empty((n_out, 8))
    Z = np.empty((n_out, controller.n_states))
    badqacc = d.warning[_BADQACC]
    for k in range(n_out):
        x = stepper.x()
        t = t_eval[k]                      # = k * every * dt up to rounding
        T[k], X[k], Z[k] = t, x, stepper.z
        if not np.all(np.isfinite(x)) or np.max(np.abs(x)) > BLOWUP:
            raise _fail(t, x, "non-finite or diverging state (|x| > %g)" % BLOWUP)
        if badqacc.number:
            raise _fail(t, x, "MuJoCo warning mjWARN_BADQACC")
        if progress is not None and k % max(1, n_out // 100) == 0:
            progress(k / (n_out - 1))
        if k == n_out - 1:
            break
        stepper.advance(every)
    warn = arm.warnings()
    if warn:
        raise _fail(T[-1], X[-1], f"MuJoCo warnings {warn}")
    info = {"solver": f"mj_step ({integrator})", "dt": dt, "integrator": integrator, "nsteps": stepper.nsteps,
            "warnings": warn, "step_error_estimate_rad": est, "step_error_window_s": n_window * dt}
    return T, X, Z, info
