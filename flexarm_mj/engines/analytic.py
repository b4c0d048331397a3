"""Analytic engine: the closed loop on the equations of :mod:`flexarm_mj.dynamics`.

Two solvers (option ``solver``): ``"cvodes"`` (default) — CVODES on the compiled closed loop in
tracking-error coordinates (:mod:`flexarm_mj.engines.cvodes`), for the laws and references with a
symbolic form (``pd``, ``pd_ff``, ``pid_ff``, ``gc`` on cases 1 and 2); any other law runs on
``"radau"`` instead, with the reason in ``SimResult.info["fallback"]``. ``"radau"`` — scipy's
``solve_ivp`` (``method``, Radau by default) with the analytic Jacobian, the independent reference.

A sampled (digital) law (:func:`flexarm_mj.control.digital.is_sampled`) runs in
:func:`run_sampled` instead, whatever the solver: the arm is integrated between samples with the
drive's held input (L-stable ROS2 by default, or the exponential Rosenbrock–Euler step
:func:`expo_step`); that path lives in :mod:`flexarm_mj.engines.analytic_sampled`.
"""

from __future__ import annotations

import time

import numpy as np
from scipy.integrate import solve_ivp

from .. import dynamics
from ..cases import Case
from ..control.base import ControlLaw
from ..dynamics import ModelSpec
from ..control.digital import is_sampled
from ..errors import ParameterError
from ..params import ArmParams
from ..result import SimResult
from .analytic_sampled import expo_step, run_sampled  # the sampled (digital) path
from .base import (BudgetExceeded, Option, blowup_event, evaluation_budget, failure, one_of, optional_callable,
                   optional_positive_int, output_grid, positive_float, with_budget, with_progress)
from .base import law_voltages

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
                     controller=law.name, engine=NAME, model=model.name, params=params, info=info,
                     voltage=law_voltages(law, sol.t, x, z, x_ref))
