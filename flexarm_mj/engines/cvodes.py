"""Fast path of the analytic engine: SUNDIALS CVODES (through CasADi) on the compiled closed loop,
integrated in tracking-error coordinates.

The state integrated is ``w = [y, z]`` with ``y = x − x̃(t)`` (the tracking error, up to sign) and
``z`` the controller's internal states::

    ẏ = f(x̃(t) + y, u) − dx̃/dt,   u, ż = law(x̃(t) + y, z, x̃(t))

In these coordinates the solution is small and smooth, and CVODES' variable-order BDF (Newton with
the Jacobian by automatic differentiation, sparse LU) takes ~2.2k steps for a 20 s case-2 run, where
it runs at order 1–2 with tiny steps in x coordinates. The rates are integrated divided by
:data:`RATE_SCALE` (:func:`state_scale`), i.e. with an absolute tolerance RATE_SCALE times that of
the angles: with one tolerance for both, some runs (``gc``, the Eq. 14 feedforward) took 10⁵ steps
chasing rate errors of ~1e-10 rad/s in lightly damped fast modes. The model, the law and the
reference come from :mod:`flexarm_mj.symbolic` (one definition of the physics with
:mod:`flexarm_mj.dynamics`).

Why CVODES (measured, see ``docs/speed.md`` and ``experiments/bench_engines.py``): ~10× faster than
scipy Radau at ~100× its accuracy on case 2; diffrax/JAX was slower per run (84 ms plus 3–4 s of jit
per setting) for a 623 MB dependency; SUNDIALS with a numpy RHS pays Python per evaluation (76 ms);
CasADi's IDAS fails its initial-condition step here.

One-time costs are counted apart and cached in-process: building the symbolic closed loop and the
integrator (tens of ms, ``info["build_s"]``) happens once per structure (model, law kind,
reference kind, output grid, tolerances); gains, parameters and set-points are inputs, so a new
parameter set or gain reuses the cache. Nothing is written to disk.
"""

from __future__ import annotations

import re
import time

import casadi as ca
import numpy as np

from .. import symbolic
from ..cases import Case
from ..dynamics import ModelSpec
from ..errors import ParameterError, SimulationError
from ..params import ArmParams
from ..result import SimResult
from .base import BLOWUP, failure, law_voltages, output_grid

__all__ = ["bind_buffers", "last_state", "DEFAULT_RTOL", "DEFAULT_ATOL", "RATE_SCALE", "MAX_STEPS_PER_SAMPLE", "state_scale", "StepBudgetExceeded",
           "unsupported", "closed_loop_function", "integrator", "run", "run_many", "cache_clear", "reference_samples"]

#: Default tolerances of the fast path. CVODES integrates ``ŵ = w / s`` (:func:`state_scale`), so
#: ``DEFAULT_ATOL`` bounds the local error of the angles [rad] and controller states, and
#: ``RATE_SCALE · DEFAULT_ATOL`` that of the rates [rad/s] (per-component absolute tolerances, which
#: CasADi's scalar ``abstol`` cannot express otherwise). See ``docs/speed.md`` for the study behind
#: the choice: over the paper's runs (case 1, the five case-2 variants, pd/pd_ff/pid_ff/gc, three
#: model columns) the worst error against CVODES at 1e-12 stays below 3e-8 rad with margin, where
#: equal tolerances on angles and rates made some runs take 10⁵ steps (lightly damped fast modes).
DEFAULT_RTOL = 3e-11
DEFAULT_ATOL = 3e-11
#: Rates [rad/s] are integrated as ``rate / RATE_SCALE``: their absolute tolerance is RATE_SCALE × atol.
RATE_SCALE = 100.0
#: Step budget of CVODES per output interval. A paper run takes ≤ 1 step per 1 ms sample after
#: the start (≤ ~10k steps per 20 s); a run beyond the budget is one BDF handles badly (the printed
#: model on L2 = 0.05, M2 = 0.1 has a lightly damped mode at −3.9e5 ± 4.9e6i 1/s, outside the
#: stability region of BDF orders 3–5: ~3e6 steps per simulated second), and
#: :func:`flexarm_mj.engines.analytic.run` falls back to Radau for it (``info["fallback"]``).
MAX_STEPS_PER_SAMPLE = 5000
_CACHE: dict = {}
_MAPS: dict = {}
_CACHE_MAX = 64
_XREF: dict = {}      # (reference, grid) -> (grid, samples): see reference_samples
_XREF_MAX = 8


def unsupported(case: Case, law) -> str:
    """Why the fast path cannot run this law on this case ("" when it can)."""
    _, why = symbolic.law_form(law)
    if why:
        return why
    _, why = symbolic.reference_form(case.reference)
    return why


def state_scale(n_states: int, rate_scale: float | None = None) -> np.ndarray:
    """Scale s of the integrated variables ``ŵ = w / s``, shape (8 + n_states,): 1 for the angles [rad]
    and the controller states, ``rate_scale`` (default :data:`RATE_SCALE`) for the rates [rad/s]."""
    rs = RATE_SCALE if rate_scale is None else rate_scale
    return np.concatenate([np.tile([1.0, rs], 4), np.ones(n_states)])


def closed_loop_function(model: ModelSpec, law_form: symbolic.Form, ref_form: symbolic.Form,
                         scale: np.ndarray | None = None):
    """Symbols of the closed loop in scaled error coordinates: ``(t, ŵ, P, dŵ/dt)`` for :func:`integrator`.

    ``ŵ = w / scale`` (``scale`` (8 + nz,), default :func:`state_scale`); ``P = [arm (11), law values,
    reference values]`` (see :func:`flexarm_mj.symbolic.arm_vector`).
    """
    F = symbolic.model_function(model)
    L = symbolic.law_function(law_form)
    R = symbolic.reference_function(ref_form)
    nz = law_form.n_states
    S = ca.DM(state_scale(nz) if scale is None else np.asarray(scale, float))
    t, ws = ca.SX.sym("t"), ca.SX.sym("w", 8 + nz)
    pa, pl, pr = (ca.SX.sym(n, k) for n, k in (("pa", len(symbolic.ARM_FIELDS)), ("pl", law_form.values.size),
                                                ("pr", ref_form.values.size)))
    w = ws * S
    xr, xrd = R(t, pr)
    x = xr + w[:8]
    u, zd = L(t, x, w[8:], xr, pl)
    rhs = ca.vertcat(F(x, u, pa) - xrd, zd) / S
    # beyond the blow-up bound the state freezes (CVODES has no terminal event here); the output
    # check of run() then reports the first sample beyond the bound, as the Radau path does
    return t, ws, ca.vertcat(pa, pl, pr), ca.if_else(ca.mmax(ca.fabs(x)) >= BLOWUP, ca.DM.zeros(8 + nz), rhs)


def integrator(model: ModelSpec, law_form, ref_form, grid: np.ndarray, rtol: float, atol: float):
    """The cached CasADi CVODES integrator of a closed-loop structure on ``grid`` [s], and its build time [s]
    (0 when it came from the cache)."""
    key = (model, law_form.key, law_form.values.size, law_form.n_states, ref_form.key, grid.size,
           float(grid[-1]), rtol, atol, RATE_SCALE)
    if key in _CACHE:
        return _CACHE[key], 0.0
    t0 = time.perf_counter()
    t, w, P, rhs = closed_loop_function(model, law_form, ref_form, state_scale(law_form.n_states))
    # sparse LU (csparse) for the Newton systems: CasADi's default QR takes 40× more steps (every
    # other step rejected) on the printed model with the Eq. 14 feedforward, L2 = 0.1, M2 = 0.1
    opts = {"abstol": atol, "reltol": rtol, "max_num_steps": MAX_STEPS_PER_SAMPLE,
            "disable_internal_warnings": True, "linear_solver": "csparse"}
    integ = ca.integrator("closed_loop", "cvodes", {"x": w, "t": t, "p": P, "ode": rhs}, 0.0, grid, opts)
    if len(_CACHE) >= _CACHE_MAX:
        _CACHE.pop(next(iter(_CACHE)))
    _CACHE[key] = integ
    return integ, time.perf_counter() - t0


def cache_clear() -> None:
    """Forget every built integrator (the next run pays the build again)."""
    _CACHE.clear()
    _MAPS.clear()
    _XREF.clear()


def _forms(case: Case, law):
    lf, why = symbolic.law_form(law)
    rf, why_r = symbolic.reference_form(case.reference)
    if lf is None or rf is None:
        raise ParameterError(why or why_r)   # guarded by unsupported() in every caller
    return lf, rf


class StepBudgetExceeded(SimulationError):
    """CVODES took more than :data:`MAX_STEPS_PER_SAMPLE` steps within one output interval."""


def last_state(buf, out: np.ndarray, case: Case, grid: np.ndarray, scale: np.ndarray | None = None):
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


def _cvodes_failure(exc: Exception, buf, out: np.ndarray, case: Case, grid: np.ndarray, scale: np.ndarray):
    """The engine's failure message for a CVODES error: its flag, the time reached, the last state
    sampled before it."""
    msg = str(exc).strip().splitlines()[-1]
    flag = re.search(r"CV_[A-Z_]+", msg)
    t, x = last_state(buf, out, case, grid, scale)
    if flag and flag.group(0) == "CV_TOO_MUCH_WORK":
        return StepBudgetExceeded(f"CVODES needed more than {MAX_STEPS_PER_SAMPLE} steps in one output interval")
    return failure(f"CVODES integration failed ({flag.group(0) if flag else msg})", t, x)


def bind_buffers(integ, x0: np.ndarray, p: np.ndarray, out: np.ndarray):
    """CasADi's copy-free call of ``integ``: x0 and p (contiguous float arrays) as inputs, the
    output grid written straight into ``out`` (column-major (n_w, n_out), i.e. numpy (n_out, n_w)).
    Returns ``(buf, trigger)``; the arrays must stay alive until ``trigger()`` returns."""
    buf, trigger = integ.buffer()
    buf.set_arg(integ.index_in("x0"), memoryview(x0))
    buf.set_arg(integ.index_in("p"), memoryview(p))
    buf.set_res(integ.index_out("xf"), memoryview(out.reshape(-1)))
    return buf, trigger


def _call(integ, w0: np.ndarray, P: np.ndarray, case: Case, grid: np.ndarray, n: int = 1):
    """Evaluate ``integ`` from ``w0`` (unscaled error coordinates, (8 + nz,) or (8 + nz, n)), writing
    straight into a numpy array (converting CasADi's output to numpy would cost ~8 ms for a 20 s
    run at 1 ms): returns the unscaled outputs, shape (n · n_out, 8 + nz), and the solver
    statistics (dict)."""
    scale = state_scale(w0.shape[0] - 8)
    out = np.full((grid.size * n, w0.shape[0]), np.nan)   # = CasADi's column-major (n_w, n_out)
    w0s = np.asarray(w0, float) / (scale if w0.ndim == 1 else scale[:, None])
    x0 = w0s.ravel(order="F").copy()   # column-major, kept alive until trigger() returns
    p = np.asarray(P, float).ravel(order="F").copy()
    buf, trigger = bind_buffers(integ, x0, p, out)
    try:
        trigger()
    except RuntimeError as exc:
        raise _cvodes_failure(exc, buf, out, case, grid, scale) from None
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


def _result(case, law, params, model, grid, W, info, x_ref=None) -> SimResult:
    x_ref = reference_samples(case.reference, grid) if x_ref is None else x_ref.copy()
    x, z = W[:, :8] + x_ref, W[:, 8:]
    # one pass over the samples (NaN fails the comparison); the row search only when it fails
    if not max(x.max(), -x.min()) < BLOWUP:
        big = np.flatnonzero(~np.all(np.isfinite(x), axis=1) | (np.max(np.abs(x), axis=1) >= BLOWUP))
        raise failure("closed loop unstable: |x| exceeded the blow-up bound", float(grid[big[0]]), x[big[0]])
    current = law.currents(grid, x, z, x_ref)
    return SimResult(t=grid, x=x, x_ref=x_ref, current=current, z=z, case=case.name, controller=law.name,
                     engine="analytic", model=model.name, params=params, info=info,
                     voltage=law_voltages(law, grid, x, z, x_ref))


def run(case: Case, law, params: ArmParams, model: ModelSpec, duration: float, *, rtol: float | None = None,
        atol: float | None = None, dt_out: float = 1e-3, progress=None) -> SimResult:
    """One closed-loop run on the fast path (the caller checked :func:`unsupported` is "").

    Parameters
    ----------
    rtol, atol : float, optional
        CVODES tolerances on the error coordinates (default :data:`DEFAULT_RTOL`, :data:`DEFAULT_ATOL`).
    dt_out : float
        Output sample interval [s].
    progress : callable, optional
        Called with 0.0 before and 1.0 after the integration (one call into C, ~10 ms for 20 s).

    Returns
    -------
    SimResult
        ``info``: solver "cvodes", rtol, atol, dt_out, wall_s (integration), build_s (one-time
        cost, 0 when cached), nsteps, nfev, njev, nlu (Newton-matrix factorisations), coordinates.

    Raises
    ------
    SimulationError
        CVODES failed (its message, the time it reached) or the state left the blow-up bound.
    """
    rtol = DEFAULT_RTOL if rtol is None else rtol
    atol = DEFAULT_ATOL if atol is None else atol
    grid = output_grid(duration, dt_out)
    lf, rf = _forms(case, law)
    integ, build = integrator(model, lf, rf, grid, rtol, atol)
    P = np.concatenate([symbolic.arm_vector(params), lf.values, rf.values])
    w0 = np.concatenate([np.asarray(case.x0, float) - case.reference.value(0.0), law.initial_state()])
    if progress is not None:
        progress(0.0)
    t0 = time.perf_counter()
    W, st = _call(integ, w0, P, case, grid)
    wall = time.perf_counter() - t0
    if progress is not None:
        progress(1.0)
    info = {"solver": "cvodes", "rtol": rtol, "atol": atol, "atol_rates": atol * RATE_SCALE, "dt_out": dt_out,
            "wall_s": wall, "build_s": build, "nsteps": int(st["nsteps"]), "nfev": int(st["nfevals"]),
            "njev": int(st["n_call_jacF"]), "nlu": int(st["nlinsetups"]),
            "coordinates": "tracking error y = x - x_ref(t)"}
    return _result(case, law, params, model, grid, W, info)


def run_many(case: Case, laws, params_list, model: ModelSpec, duration: float, *, rtol: float | None = None,
             atol: float | None = None, dt_out: float = 1e-3, threads: int = 2) -> list[SimResult]:
    """Many runs of one structure at once: CVODES mapped over the parameter sets on ``threads`` threads.

    ``laws`` and ``params_list`` are sequences of equal length N (law i runs on params i); every law
    must have the same symbolic structure (same kind, feedforward, internal states). The runs are
    the very computation :func:`run` does (same integrator), so each equals its single run.

    Returns
    -------
    list of SimResult, length N
        ``info["batch"]`` = N, ``wall_s`` the wall time of the whole batch.
    """
    rtol = DEFAULT_RTOL if rtol is None else rtol
    atol = DEFAULT_ATOL if atol is None else atol
    laws, params_list = list(laws), list(params_list)
    if len(laws) != len(params_list) or not laws:
        raise ParameterError("laws and params_list must be non-empty and of equal length")
    grid = output_grid(duration, dt_out)
    forms = [_forms(case, law) for law in laws]
    lf, rf = forms[0]
    if any(f[0].key != lf.key or f[0].values.size != lf.values.size for f in forms):
        raise ParameterError("run_many needs laws of one symbolic structure")
    integ, build = integrator(model, lf, rf, grid, rtol, atol)
    n = len(laws)
    P = np.column_stack([np.concatenate([symbolic.arm_vector(p), f[0].values, f[1].values])
                         for p, f in zip(params_list, forms)])
    W0 = np.column_stack([np.concatenate([np.asarray(case.x0, float) - case.reference.value(0.0), law.initial_state()])
                          for law in laws])
    threads = max(1, int(threads))
    mkey = (id(integ), n, threads)
    if mkey not in _MAPS:        # building a map costs ~0.1–1 s: once per (structure, n, threads)
        if len(_MAPS) >= _CACHE_MAX:
            _MAPS.pop(next(iter(_MAPS)))
        _MAPS[mkey] = (integ, integ.map(n, "thread", threads))
    mapped = _MAPS[mkey][1]
    t0 = time.perf_counter()
    out, _ = _call(mapped, W0, P, case, grid, n)    # rows: run 0 samples, run 1 samples, …
    wall = time.perf_counter() - t0
    ng = grid.size
    x_ref = reference_samples(case.reference, grid)     # one case, one grid: the same samples for every run
    results = []
    for i, (law, p) in enumerate(zip(laws, params_list)):
        W = out[i * ng:(i + 1) * ng]
        info = {"solver": "cvodes", "rtol": rtol, "atol": atol, "atol_rates": atol * RATE_SCALE, "dt_out": dt_out,
                "wall_s": wall, "build_s": build, "batch": n, "threads": threads,
                "coordinates": "tracking error y = x - x_ref(t)"}
        results.append(_result(case, law, p, model, grid.copy(), W, info, x_ref))
    return results
