"""Analytic engine: the closed loop on the equations of :mod:`flexarm_mj.dynamics`.

Two solvers (option ``solver``): ``"cvodes"`` (default) — CVODES on the compiled closed loop in
tracking-error coordinates (:mod:`flexarm_mj.engines.cvodes`), for the laws and references with a
symbolic form (``pd``, ``pd_ff``, ``pid_ff``, ``gc`` on cases 1 and 2); any other law runs on
``"radau"`` instead, with the reason in ``SimResult.info["fallback"]``. ``"radau"`` — scipy's
``solve_ivp`` (``method``, Radau by default) with the analytic Jacobian, the independent reference.

A sampled (digital) law (:func:`flexarm_mj.control.digital.is_sampled`) runs in
:func:`run_sampled` instead, whatever the solver: the arm is integrated between samples with the
drive's held input (L-stable ROS2 by default, or the exponential Rosenbrock–Euler step
:func:`expo_step`).
"""

from __future__ import annotations

import math
import time

import numpy as np
from scipy.integrate import solve_ivp
from scipy.linalg import expm

from .. import dynamics
from ..cases import Case
from ..control.base import ControlLaw
from ..dynamics import ModelSpec
from ..control.digital import is_sampled, schedule
from ..errors import ParameterError
from ..params import ArmParams
from ..result import SimResult
from .base import (BudgetExceeded, Option, blowup_event, evaluation_budget, failure, one_of, optional_callable,
                   optional_positive_int, output_grid, positive_float, with_budget, with_progress)

__all__ = ["NAME", "MODELS", "OPTIONS", "closed_loop", "run", "expo_step", "run_sampled"]

NAME = "analytic"
MODELS = ("corrected", "printed")


def _optional_positive_float(name, value):
    return None if value is None else positive_float(name, value)


OPTIONS = {
    "solver": Option("cvodes", one_of("cvodes", "radau"),
                     "'cvodes' (compiled, tracking-error coordinates; falls back to 'radau' for a law without "
                     "a symbolic form, see info['fallback']) or 'radau' (scipy solve_ivp with `method`)"),
    "rtol": Option(None, _optional_positive_float, "relative tolerance (None: radau 1e-6, cvodes 3e-11)"),
    "atol": Option(None, _optional_positive_float, "absolute tolerance [rad, rad/s] (None: radau 1e-6, cvodes 3e-11; "
                   "cvodes applies RATE_SCALE × atol to the rates)"),
    "dt_out": Option(1e-3, positive_float, "output sample interval [s]"),
    "method": Option("Radau", one_of("Radau", "BDF", "LSODA", "RK45", "DOP853"),
                     "scipy solve_ivp method (solver='radau' only)"),
    "progress": Option(None, optional_callable, "callable receiving the fraction of simulated time done"),
    "max_nfev": Option(None, optional_positive_int, "cap on right-hand-side evaluations of the scipy solver "
                       "(default 5e5 + 5e4 per simulated second; CVODES has its own step budget)"),
    "substeps": Option(1, lambda n, v: _positive_int(n, v), "integration steps per base step (sampled laws)"),
    "scheme": Option("ros2", one_of("ros2", "expo"), "between-sample integrator (sampled laws)"),
    "jac_every": Option(10, lambda n, v: _positive_int(n, v), "samples between Jacobian updates (sampled, ros2)"),
}


def _positive_int(name, value):
    if isinstance(value, bool) or not isinstance(value, (int, np.integer)) or value < 1:
        raise ParameterError(f"option {name!r} must be an integer >= 1, got {value!r}")
    return int(value)
_IMPLICIT = ("Radau", "BDF", "LSODA")


def closed_loop(case: Case, law: ControlLaw, params: ArmParams, model: ModelSpec):
    """Closed-loop right-hand side ``F(t, y)`` and Jacobian ``dF/dy`` with ``y = [x (8), z (nz)]``."""
    ref = case.reference
    nz = law.n_states

    def rhs(t, y):
        x, z = y[:8], y[8:]
        xr = ref.value(t)
        dx = dynamics.f(t, x, law.current(t, x, z, xr), params, model)
        if nz:
            return np.concatenate([dx, law.state_derivative(t, x, z, xr)])
        return dx

    def jac(t, y):
        x, z = y[:8], y[8:]
        xr = ref.value(t)
        A, B = dynamics.jacobian(x, law.current(t, x, z, xr), params, model)
        du_dx, du_dz, dzd_dx, dzd_dz = law.jacobians(t, x, z, xr)
        Jm = np.zeros((8 + nz, 8 + nz))
        Jm[:8, :8] = A + B @ du_dx
        if nz:
            Jm[:8, 8:] = B @ du_dz
            Jm[8:, :8] = dzd_dx
            Jm[8:, 8:] = dzd_dz
        return Jm

    return rhs, jac


def run(case: Case, law: ControlLaw, params: ArmParams, model: ModelSpec, duration: float,
        *, rtol: float | None = None, atol: float | None = None, dt_out: float = 1e-3, method: str = "Radau",
        progress=None, solver: str = "cvodes", max_nfev: int | None = None, substeps: int = 1,
        scheme: str = "ros2", jac_every: int = 10) -> SimResult:
    """Integrate the closed loop from ``case.x0`` over [0, duration] and sample it every ``dt_out``.

    A sampled law goes to :func:`run_sampled` (``substeps``, ``scheme``, ``jac_every`` apply
    there; ``rtol``, ``atol``, ``method``, ``solver`` do not). Otherwise ``solver="cvodes"``
    dispatches to :func:`flexarm_mj.engines.cvodes.run` when the law and the reference have a
    symbolic form, else runs scipy (``info["fallback"]`` says why). ``rtol`` and ``atol`` default
    to 1e-6 for scipy, :data:`~flexarm_mj.engines.cvodes.DEFAULT_RTOL` for CVODES.

    Raises
    ------
    SimulationError
        If the solver fails or the state becomes non-finite (the time and state are in the message).
    """
    if is_sampled(law):
        return run_sampled(case, law, params, model, duration, dt_out=dt_out, progress=progress,
                           substeps=substeps, scheme=scheme, jac_every=jac_every)
    fallback = ""
    if solver == "cvodes":
        from . import cvodes   # imports CasADi (~0.2 s) on first use only

        fallback = cvodes.unsupported(case, law)
        if not fallback:
            try:
                return cvodes.run(case, law, params, model, duration, rtol=rtol, atol=atol, dt_out=dt_out,
                                  progress=progress)
            except cvodes.StepBudgetExceeded as exc:
                fallback = str(exc)
    rtol = 1e-6 if rtol is None else rtol
    atol = 1e-6 if atol is None else atol
    rhs, jac = closed_loop(case, law, params, model)
    budget = max_nfev or evaluation_budget(duration)
    rhs = with_budget(with_progress(rhs, duration, progress), budget)
    y0 = np.concatenate([np.asarray(case.x0, float), law.initial_state()])
    t_eval = output_grid(duration, dt_out)
    t0 = time.perf_counter()
    try:
        sol = solve_ivp(rhs, (0.0, duration), y0, method=method, jac=jac if method in _IMPLICIT else None,
                        t_eval=t_eval, rtol=rtol, atol=atol, events=blowup_event(lambda y: y[:8]))
    except BudgetExceeded as exc:
        raise failure(f"evaluation budget of {exc.n} exceeded: the run would take too long (raise max_nfev "
                      "if it is meant)", float(exc.t), exc.y[:8]) from None
    wall = time.perf_counter() - t0
    if sol.status == 1:
        raise failure("closed loop unstable: |x| exceeded the blow-up bound", float(sol.t_events[0][0]),
                      sol.y_events[0][0][:8])
    if sol.status != 0 or not np.all(np.isfinite(sol.y)):
        t_fail = float(sol.t[-1]) if sol.t.size else 0.0
        raise failure(f"analytic integration failed ({sol.message})", t_fail, sol.y[:8, -1] if sol.y.size else y0[:8])
    Y = sol.y.T
    x, z = Y[:, :8], Y[:, 8:]
    x_ref = case.reference.values(sol.t)
    current = law.currents(sol.t, x, z, x_ref)
    info = {"solver": method, "rtol": rtol, "atol": atol, "dt_out": dt_out, "wall_s": wall,
            "nfev": int(sol.nfev), "njev": int(sol.njev), "nlu": int(sol.nlu)}
    if fallback:
        info["fallback"] = f"{fallback}: ran scipy {method} instead of CVODES"
    return SimResult(t=sol.t, x=x, x_ref=x_ref, current=current, z=z, case=case.name,
                     controller=law.name, engine=NAME, model=model.name, params=params, info=info)


_MV = [5, 7]
_SEL = np.eye(8)[_MV]
_GAMMA = 1.0 + 1.0 / math.sqrt(2.0)


def hold_jacobian(x: np.ndarray, hold, params: ArmParams, model: ModelSpec) -> np.ndarray:
    """∂f/∂x of the arm under a drive hold (8, 8): ∂f/∂x + ∂f/∂u ∂i/∂ω."""
    om = x[_MV]
    A, B = dynamics.jacobian(x, hold.current(om), params, model)
    d = hold.current_jacobian(om)
    return A + (B * d[None, :]) @ _SEL if np.any(d) else A


def expo_step(x: np.ndarray, hold, h: float, params: ArmParams, model: ModelSpec) -> np.ndarray:
    """One exponential Rosenbrock–Euler step under a drive :class:`~flexarm_mj.control.drive.Hold` over h [s].

    x⁺ = x + h φ1(hJ) f(x) with the exact Jacobian J at x (one 9×9 ``expm``): exact for linear
    dynamics with a constant input. Accurate (≈2e-9 rad on case 2 at 1 kHz) but ~0.3 ms per step;
    the reference for :func:`ros2_step`.
    """
    f0 = dynamics.f(0.0, x, hold.current(x[_MV]), params, model)
    Mx = np.zeros((9, 9))
    Mx[:8, :8] = h * hold_jacobian(x, hold, params, model)
    Mx[:8, 8] = h * f0
    return x + expm(Mx)[:8, 8]


def ros2_step(x: np.ndarray, hold, h: float, Winv, params: ArmParams, model: ModelSpec) -> np.ndarray:
    """One ROS2 step (Verwer et al. 1999; γ = 1 + 1/√2) with ``Winv`` = (I − γhJ)⁻¹ (8, 8).

    (I − γhJ) k1 = f(x);  (I − γhJ) k2 = f(x + h k1) − 2 k1;  x⁺ = x + h(3 k1 + k2)/2.
    Second order for any J (a W-method, so J may be a few samples old) and L-stable with the
    exact J: the passive mode bs/J = 2.55e6 1/s is damped, not resolved. The explicit 8×8 inverse
    (a matrix product per solve) is used because scipy's ``lu_solve`` costs ~0.2 ms per call here.
    """
    f = dynamics.f
    k1 = Winv @ f(0.0, x, hold.current(x[_MV]), params, model)
    y = x + h * k1
    k2 = Winv @ (f(0.0, y, hold.current(y[_MV]), params, model) - 2.0 * k1)
    return x + h * (1.5 * k1 + 0.5 * k2)


def run_sampled(case: Case, law, params: ArmParams, model: ModelSpec, duration: float, *, dt_out: float = 1e-3,
                progress=None, substeps: int = 1, scheme: str = "ros2", jac_every: int = 10) -> SimResult:
    """A sampled law on the analytic arm: sample, hold, integrate, repeat.

    The base step is min(control period, dt_out), split into ``substeps`` steps of ``scheme``:
    ``"ros2"`` (:func:`ros2_step`, its Jacobian refreshed every ``jac_every`` samples) or
    ``"expo"`` (:func:`expo_step`). Measured on case 2 (lab, ideal sensors, 1 kHz, first 1 s,
    against scipy Radau per hold at rtol 1e-9): ros2 3.1e-7 rad, 2 substeps 1.3e-7, expo 1.9e-9;
    ros2 is ~25× faster than expo. Outputs every ``dt_out``: the state, the present hold's current
    and voltage, the last measured state. Raises :class:`SimulationError` when |x| exceeds
    :data:`BLOWUP`.
    """
    from .base import BLOWUP

    sch = schedule(duration, law.period, dt_out)
    h = sch.step / substeps
    x = np.asarray(case.x0, float).copy()
    runner = law.start(x)
    n_out = sch.n_out
    T, X = np.empty(n_out), np.empty((n_out, 8))
    I, V, XH = np.empty((n_out, 2)), np.empty((n_out, 2)), np.empty((n_out, 8))
    t0 = time.perf_counter()
    nxt = 0.0
    hold = lu = None
    for j in range(sch.n + 1):
        t = j * sch.step
        if j % sch.sample_every == 0 and j < sch.n:
            k = j // sch.sample_every
            hold = runner.sample(k, t, x)
            if scheme == "ros2" and (lu is None or k % jac_every == 0 or np.any(hold.slope)):
                lu = np.linalg.inv(np.eye(8) - _GAMMA * h * hold_jacobian(x, hold, params, model))
        if j % sch.out_every == 0:
            o = j // sch.out_every
            T[o], X[o], XH[o] = t, x, runner.xhat
            I[o], V[o] = runner.outputs(x)
            if progress is not None and t >= nxt:
                progress(min(t / duration, 1.0))
                nxt = t + 0.01 * duration
        if j == sch.n:
            break
        for _ in range(substeps):
            x = ros2_step(x, hold, h, lu, params, model) if scheme == "ros2" else expo_step(x, hold, h, params, model)
        if not np.all(np.isfinite(x)) or np.max(np.abs(x)) > BLOWUP:
            raise failure("sampled closed loop unstable: |x| exceeded the blow-up bound", t + sch.step, x)
    wall = time.perf_counter() - t0
    info = dict(law.setup())
    info.update({"solver": f"{scheme} between samples (analytic Jacobian)", "step": h, "substeps": substeps,
                 "jac_every": jac_every, "dt_out": dt_out, "wall_s": wall, "v_end_max": runner.v_end.tolist()})
    return SimResult(t=T, x=X, x_ref=law.reference.values(T), current=I, z=np.zeros((n_out, 0)), case=case.name,
                     controller=law.name, engine=NAME, model=model.name, params=params, info=info, voltage=V,
                     measured=XH)
