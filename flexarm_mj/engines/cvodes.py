"""The CVODES stepper: SUNDIALS CVODES (through CasADi) on the compiled closed loop of any plant with
a symbolic form, integrated in tracking-error coordinates.

The state integrated is ``w = [y, z]`` with ``y = x − x̃(t)`` (the tracking error, up to sign) and
``z`` the controller's internal states::

    ẏ = f(x̃(t) + y, u) − dx̃/dt,   u, ż = law(t, x̃(t) + y, z, x̃(t))

``f`` is the plant's (:meth:`symbolic_xdot`: the analytic model on CasADi symbols, or MuJoCo's
``mj_forward`` through a callback); the law and the reference are their own symbolic forms
(:func:`flexarm_mj.model.symbolic.law_form`, :func:`~flexarm_mj.model.symbolic.reference_form`). In these
coordinates the solution is small and smooth, and CVODES' variable-order BDF (Newton, sparse LU)
takes ~2.2k steps for a 20 s case-2 run, where it runs at order 1–2 with tiny steps in x
coordinates. The rates are integrated divided by the plant's ``RATE_SCALE``.

Why CVODES, and the one-time costs (building the integrator, tens of ms, cached in-process per
structure: plant, law kind, reference kind, output grid, tolerances; gains, parameters and
set-points are inputs): ``docs/speed.md``. CasADi costs ~0.2 s to import; this module is
imported only when the stepper runs.
"""

from __future__ import annotations

import re
import time

import casadi as ca
import numpy as np

from flexarm_mj.model import symbolic
from flexarm_mj.model.forms import ARM_FIELDS, arm_vector
from flexarm_mj.errors import ParameterError, SolverFailed, StepBudgetExceeded, compiled_call
from flexarm_mj.engines.base import (DT_OUT, PROGRESS, BLOWUP, Option, Stepper, Trajectory, check_trajectory, optional_positive_float,
                   optional_positive_int, output_grid)

__all__ = ["CvodesStepper", "MAX_STEPS_PER_SAMPLE", "state_scale", "integrator", "run_many", "cache_clear",
           "reference_samples", "bind_buffers", "last_state"]

#: Step budget of CVODES per output interval. A paper run takes ≤ 1 step per 1 ms sample after
#: the start; a run beyond the budget is one BDF handles badly (the printed model on L2 = 0.05,
#: M2 = 0.1 has a lightly damped mode at −3.9e5 ± 4.9e6i 1/s, outside the stability region of BDF
#: orders 3–5), and the engine runs it on Radau (``info["fallback"]``).
MAX_STEPS_PER_SAMPLE = 5000
_CACHE: dict = {}
_MAPS: dict = {}
_CACHE_MAX = 64
_XREF: dict = {}      # (reference, grid) -> (grid, samples): see reference_samples
_XREF_MAX = 8


def state_scale(n_states: int, rate_scale: float) -> np.ndarray:
    """Scale s of the integrated variables ``ŵ = w / s``, shape (8 + n_states,): 1 for the angles [rad]
    and the controller states, ``rate_scale`` for the rates [rad/s]."""
    return np.concatenate([np.tile([1.0, rate_scale], 4), np.ones(n_states)])


def _forms(case, law):
    lf, why = symbolic.law_form(law)
    rf, why_r = symbolic.reference_form(case.reference)
    if lf is None or rf is None:
        raise ParameterError(why or why_r)   # guarded by unsupported() in every caller
    return lf, rf


def closed_loop_function(plant, xdot, law_form, ref_form, scale: np.ndarray):
    """Symbols of the closed loop in scaled error coordinates: ``(t, ŵ, P, dŵ/dt)``; ``xdot`` is the
    plant's symbolic right-hand side, ``P = [arm (13), law values, reference values]``."""
    X = getattr(ca, plant.SYM)
    L = symbolic.law_function(law_form)
    R = symbolic.reference_function(ref_form)
    nz = law_form.n_states
    S = ca.DM(scale)
    t, ws = X.sym("t"), X.sym("w", 8 + nz)
    pa, pl, pr = (X.sym(n, k) for n, k in (("pa", len(ARM_FIELDS)), ("pl", law_form.values.size),
                                           ("pr", ref_form.values.size)))
    w = ws * S
    xr, xrd = R(t, pr)
    x = xr + w[:8]
    u, zd = L(t, x, w[8:], xr, pl)
    rhs = ca.vertcat(xdot(t, x, u, pa) - xrd, zd) / S
    # beyond the blow-up bound the state freezes (CVODES has no terminal event here); the output
    # check then reports the first sample beyond the bound, as every stepper does
    return t, ws, ca.vertcat(pa, pl, pr), ca.if_else(ca.mmax(ca.fabs(x)) >= BLOWUP, ca.DM.zeros(8 + nz), rhs,
                                                     plant.SHORT_CIRCUIT)


def integrator(plant, law_form, ref_form, grid: np.ndarray, rtol: float, atol: float):
    """The cached CVODES integrator of a closed-loop structure on ``grid`` [s], the plant's context
    for it (e.g. MuJoCo's callback, which must live as long as the integrator) and the build time
    [s] (0 when it came from the cache)."""
    key = (plant.cvodes_key(), law_form.key, law_form.values.size, law_form.n_states, ref_form.key, grid.size,
           float(grid[-1]), rtol, atol, plant.RATE_SCALE)
    if key in _CACHE:
        return (*_CACHE[key], 0.0)
    t0 = time.perf_counter()
    xdot, context = plant.symbolic_rhs()
    t, w, P, rhs = closed_loop_function(plant, xdot, law_form, ref_form,
                                        state_scale(law_form.n_states, plant.RATE_SCALE))
    # sparse LU (csparse) for the Newton systems: CasADi's default QR takes 40× more steps (every
    # other step rejected) on the printed model with the Eq. 14 feedforward, L2 = 0.1, M2 = 0.1
    opts = {"abstol": atol, "reltol": rtol, "max_num_steps": MAX_STEPS_PER_SAMPLE,
            "disable_internal_warnings": True, "linear_solver": "csparse"}
    with compiled_call():       # a signal during construction is the interrupt, not "internal error"
        integ = ca.integrator(f"{plant.NAME}_closed_loop", "cvodes", {"x": w, "t": t, "p": P, "ode": rhs}, 0.0, grid,
                              opts)
    if len(_CACHE) >= _CACHE_MAX:
        _CACHE.pop(next(iter(_CACHE)))
    _CACHE[key] = (integ, context)
    return integ, context, time.perf_counter() - t0


def cache_clear() -> None:
    """Forget every built integrator (the next run pays the build again)."""
    _CACHE.clear()
    _MAPS.clear()
    _XREF.clear()


def last_state(buf, out: np.ndarray, case, grid: np.ndarray, scale: np.ndarray | None = None):
    """Where a failed CVODES run got to: ``(t, x)``, the solver's time [s] (NaN if unknown) and the
    last state sampled before it (the initial state if none), from the error-coordinate outputs
    ``out`` (multiplied by ``scale`` when given) plus the reference."""
    try:
        t = float(buf.stats().get("tcur", float("nan")))
    except (RuntimeError, TypeError, ValueError):
        t = float("nan")
    k = int(np.searchsorted(grid, t, side="right")) - 1 if np.isfinite(t) else 0
    k = min(max(k, 0), grid.size - 1)
    if not k:
        return t, np.asarray(case.x0, float)
    e = out[k, :8] if scale is None else out[k, :8] * scale[:8]
    return t, e + case.reference.value(float(grid[k]))


def _failure(exc: Exception, stopped, buf, out: np.ndarray, case, grid: np.ndarray, scale: np.ndarray):
    """The error of a CVODES failure: the plant's own reason when it stopped the run, else the
    step budget or CVODES' flag with the time reached and the last state sampled before it."""
    if stopped is not None:
        return stopped
    msg = str(exc).strip().splitlines()[-1]
    flag = re.search(r"CV_[A-Z_]+", msg)
    if flag and flag.group(0) == "CV_TOO_MUCH_WORK":
        return StepBudgetExceeded(f"CVODES needed more than {MAX_STEPS_PER_SAMPLE} steps in one output interval")
    t, x = last_state(buf, out, case, grid, scale)
    return SolverFailed(f"CVODES failed ({flag.group(0) if flag else msg}) at t = {t:.6g} s; "
                        f"state x = {np.array2string(x, precision=4)}")


def bind_buffers(integ, x0: np.ndarray, p: np.ndarray, out: np.ndarray):
    """CasADi's copy-free call of ``integ``: x0 and p (contiguous float arrays) as inputs, the
    output grid written straight into ``out`` (column-major (n_w, n_out), i.e. numpy (n_out, n_w)).
    Returns ``(buf, trigger)``; the arrays must stay alive until ``trigger()`` returns."""
    buf, trigger = integ.buffer()
    buf.set_arg(integ.index_in("x0"), memoryview(x0))
    buf.set_arg(integ.index_in("p"), memoryview(p))
    buf.set_res(integ.index_out("xf"), memoryview(out.reshape(-1)))
    return buf, trigger


def _call(integ, w0: np.ndarray, P: np.ndarray, case, grid: np.ndarray, rate_scale: float, n: int = 1,
          stopped=lambda: None):
    """Evaluate ``integ`` from ``w0`` (unscaled error coordinates, (8 + nz,) or (8 + nz, n)), writing
    straight into a numpy array (converting CasADi's output to numpy would cost ~8 ms for a 20 s
    run at 1 ms): returns the unscaled outputs, shape (n · n_out, 8 + nz), and the solver
    statistics (dict)."""
    scale = state_scale(w0.shape[0] - 8, rate_scale)
    out = np.full((grid.size * n, w0.shape[0]), np.nan)   # = CasADi's column-major (n_w, n_out)
    w0s = np.asarray(w0, float) / (scale if w0.ndim == 1 else scale[:, None])
    x0 = w0s.ravel(order="F").copy()   # column-major, kept alive until trigger() returns
    p = np.asarray(P, float).ravel(order="F").copy()
    buf, trigger = bind_buffers(integ, x0, p, out)
    # CasADi runs Python's signal handlers inside CVODES and reports their exception as a failed
    # right-hand side (CV_RHSFUNC_FAIL), or CVODES retries the step and the signal vanishes:
    # compiled_call raises the signal itself once the call returns, never a solver failure
    with compiled_call():
        try:
            trigger()
        except RuntimeError as exc:
            raise _failure(exc, stopped(), buf, out, case, grid, scale) from None
    out *= scale
    return out, buf.stats()


def reference_samples(reference, grid: np.ndarray) -> np.ndarray:
    """``reference.values(grid)``, shape (N, 8) [rad, rad/s], cached for the last few (reference, grid)
    pairs and returned as a fresh copy (a copy costs ~0.1 ms for 20001 samples, evaluating ~0.5 ms)."""
    try:
        key = (reference, grid.size, float(grid[0]), float(grid[-1]))
        hash(key)
    except TypeError:       # an unhashable user-written reference: evaluate every time
        return reference.values(grid)
    hit = _XREF.get(key)
    if hit is None or not np.array_equal(hit[0], grid):
        if len(_XREF) >= _XREF_MAX:
            _XREF.pop(next(iter(_XREF)))
        hit = _XREF[key] = (grid.copy(), reference.values(grid))
    return hit[1].copy()


class CvodesStepper(Stepper):
    """CVODES in tracking-error coordinates on a plant's symbolic form (the module docstring)."""

    NAME = "cvodes"
    NEEDS = "symbolic"
    OPTIONS = {
        "rtol": Option(None, optional_positive_float, "relative tolerance on the error coordinates (None: the plant's, "
                       "analytic 3e-11, MuJoCo 3e-10)"),
        "atol": Option(None, optional_positive_float, "absolute tolerance [rad] on the error coordinates (the rates get "
                       "RATE_SCALE × atol on the analytic plant)"),
        "dt_out": DT_OUT,
        "progress": PROGRESS,
    }
    BUDGET = {"max_nfev": Option(None, optional_positive_int, "cap on MuJoCo evaluations (default 5e5 + 5e4 per "
                                 "simulated second)")}

    def options(self, plant_class) -> dict:
        extra = self.BUDGET if plant_class.CVODES_BUDGET else {}
        return {**self.OPTIONS, **extra, **plant_class.OPTIONS}

    def unsupported(self, plant, case, law) -> str:
        _, why = symbolic.law_form(law)
        if why:
            return why
        _, why = symbolic.reference_form(case.reference)
        return why

    def run(self, plant, case, law, duration, *, rtol=None, atol=None, dt_out=DT_OUT.default, progress=None, max_nfev=None,
            **_plant_options) -> Trajectory:
        rtol = plant.CVODES_TOL if rtol is None else rtol
        atol = plant.CVODES_TOL if atol is None else atol
        grid = output_grid(duration, dt_out)
        lf, rf = _forms(case, law)
        integ, context, build = integrator(plant, lf, rf, grid, rtol, atol)
        P = np.concatenate([arm_vector(plant.params), lf.values, rf.values])
        w0 = np.concatenate([np.asarray(case.x0, float) - case.reference.value(0.0), law.initial_state()])
        plant.cvodes_bind(context, duration, progress, max_nfev)
        t0 = time.perf_counter()
        try:
            W, st = _call(integ, w0, P, case, grid, plant.RATE_SCALE, stopped=lambda: plant.cvodes_stopped(context))
        finally:
            plant.cvodes_unbind(context)
        wall = time.perf_counter() - t0
        x_ref = reference_samples(case.reference, grid)
        X, Z = W[:, :8] + x_ref, W[:, 8:]
        check_trajectory(grid, X, plant.NAME)
        info = {"solver": plant.CVODES_SOLVER, "rtol": rtol, "atol": atol, "atol_rates": atol * plant.RATE_SCALE,
                "dt_out": dt_out, "wall_s": wall, "build_s": build, "nsteps": int(st["nsteps"]),
                "nfev": int(st["nfevals"]), "njev": int(st["n_call_jacF"]), "nlu": int(st["nlinsetups"]),
                "coordinates": "tracking error y = x - x_ref(t)"}
        info.update(plant.cvodes_finish(context, st, grid, X))
        if progress is not None:
            progress(1.0)
        return Trajectory(grid, X, Z, info, x_ref=x_ref)


def run_many(case, laws, params_list, model, duration: float, *, rtol: float | None = None,
             atol: float | None = None, dt_out: float = DT_OUT.default, threads: int = 2):
    """Many analytic runs of one structure at once: CVODES mapped over the parameter sets on ``threads`` threads.

    The engine's own batch primitive, measured against the sweep runner by the benchmarks; the
    package's way to run many points is :mod:`flexarm_mj.sweep` (``sweep.run``, ``sweep.map_tasks``).

    ``laws`` and ``params_list`` are sequences of equal length N (law i runs on params i); every law
    must have the same symbolic structure (same kind, feedforward, internal states). The runs are
    the very computation a single run does (same integrator), so each equals its single run.

    Returns
    -------
    list of SimResult, length N
        ``info["batch"]`` = N, ``wall_s`` the wall time of the whole batch.
    """
    from flexarm_mj.engines.analytic import AnalyticPlant
    from flexarm_mj.engines.base import finish

    laws, params_list = list(laws), list(params_list)
    if len(laws) != len(params_list) or not laws:
        raise ParameterError("laws and params_list must be non-empty and of equal length")
    plant = AnalyticPlant(params_list[0], model)
    rtol = plant.CVODES_TOL if rtol is None else rtol
    atol = plant.CVODES_TOL if atol is None else atol
    grid = output_grid(duration, dt_out)
    forms = [_forms(case, law) for law in laws]
    lf, rf = forms[0]
    if any(f[0].key != lf.key or f[0].values.size != lf.values.size for f in forms):
        raise ParameterError("run_many needs laws of one symbolic structure")
    integ, _, build = integrator(plant, lf, rf, grid, rtol, atol)
    n = len(laws)
    P = np.column_stack([np.concatenate([arm_vector(p), f[0].values, f[1].values])
                         for p, f in zip(params_list, forms)])
    W0 = np.column_stack([np.concatenate([np.asarray(case.x0, float) - case.reference.value(0.0), law.initial_state()])
                          for law in laws])
    threads = max(1, int(threads))
    mkey = (id(integ), n, threads)
    if mkey not in _MAPS:        # building a map costs ~0.1–1 s: once per (structure, n, threads)
        if len(_MAPS) >= _CACHE_MAX:
            _MAPS.pop(next(iter(_MAPS)))
        with compiled_call():
            _MAPS[mkey] = (integ, integ.map(n, "thread", threads))
    mapped = _MAPS[mkey][1]
    t0 = time.perf_counter()
    out, _ = _call(mapped, W0, P, case, grid, plant.RATE_SCALE, n)    # rows: run 0 samples, run 1 samples, …
    wall = time.perf_counter() - t0
    ng = grid.size
    x_ref = reference_samples(case.reference, grid)     # one case, one grid: the same samples for every run
    results = []
    for i, (law, p) in enumerate(zip(laws, params_list)):
        W = out[i * ng:(i + 1) * ng]
        X = W[:, :8] + x_ref
        check_trajectory(grid, X, plant.NAME)
        info = {"solver": "cvodes", "rtol": rtol, "atol": atol, "atol_rates": atol * plant.RATE_SCALE,
                "dt_out": dt_out, "wall_s": wall, "build_s": build, "batch": n, "threads": threads,
                "coordinates": "tracking error y = x - x_ref(t)"}
        results.append(finish(AnalyticPlant(p, model), case, law,
                              Trajectory(grid.copy(), X, W[:, 8:], info, x_ref=x_ref.copy())))
    return results
