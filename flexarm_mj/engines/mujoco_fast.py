"""The MuJoCo engine's fast stiff path: SUNDIALS CVODES (through CasADi) with MuJoCo's forward
dynamics as the right-hand side, integrated in tracking-error coordinates.

What is integrated is ``w = [y, z]``, ``y = x − x̃(t)`` (as in :mod:`flexarm_mj.engines.cvodes`)::

    ẏ = S·[qvel, qacc_MuJoCo(qpos, qvel, u)] − dx̃/dt,   [qpos, qvel] = S⁻¹ (x̃(t) + y),
    u, ż = law(x̃(t) + y, z, x̃(t))

The arm's accelerations come from MuJoCo only: ``mj_forward`` on the bound :class:`MujocoArm`,
called from CVODES through a :class:`casadi.Callback` (:class:`MujocoForward`) on CasADi's
copy-free buffer interface (called with CasADi matrices, a call costs ~40 µs instead of ~6). The
controller and the reference are the compiled symbolic forms of :mod:`flexarm_mj.symbolic` (the
same as the analytic fast path), evaluated in C.

**Newton matrix.** CVODES' Newton iteration needs ∂ẇ/∂w. MuJoCo's own Jacobian would cost 8–16
``mj_forward`` calls by finite differences; instead the callback declares as its Jacobian the
analytic model's (:func:`flexarm_mj.symbolic.model_function`, by automatic differentiation),
mapped to (qpos, qvel). The Newton matrix only steers the iteration (CVODES' modified Newton
already reuses an old one over many steps); the residual it drives to zero, and the local-error
test, use MuJoCo's ``qacc``, so the solution is MuJoCo's. ``tests/test_mujoco.py`` checks this on
an arm whose MuJoCo model differs from the analytic one (rotor 2 as a body): the fast path agrees
with the MuJoCo Radau path, not with the analytic engine.

**Why this path** (``experiments/bench_mujoco_fast.py``; case 2, L2 = 0.05 m, M2 = 1 kg, ``pd``,
20 s, 1 ms output, median of 5, load average 1.6 on 2 cores): 40 ms per run at 3.3e-9 rad from
the analytic CVODES run at 1e-12, against 207 ms at 9.8e-8 rad for scipy Radau on ``mj_forward``
(rtol = atol = 1e-6; 4275 MuJoCo calls, and ~115 ms of it is scipy's own Python, which no cheaper
evaluation removes). Radau in error coordinates with the analytic Newton matrix took 640 ms (6970
calls) at 1.8e-7 rad. Here CVODES takes ~2.2k steps and 3.1k MuJoCo calls, all of its linear
algebra in C; a call costs ~8 µs in CVODES (of which the Python body 5.6 µs, ``mj_forward``
~3.5 µs), a Jacobian ~18 µs (~300 per run).

One-time costs: ``import casadi`` on first use (0.1–0.4 s), and building the integrator, 20–40 ms
(``info["build_s"]``), cached in-process per structure (law kind, reference kind, output grid,
tolerances, state map, thread); gains and parameters are inputs, so a new parameter set reuses it.
A cached integrator is bound to one arm at a time, so each thread builds its own.
"""

from __future__ import annotations

import threading
import time

import casadi as ca
import mujoco
import numpy as np

from .. import symbolic
from ..cases import Case
from ..dynamics import CORRECTED
from ..errors import ParameterError, SimulationError
from .base import BLOWUP, failure, output_grid
from .cvodes import MAX_STEPS_PER_SAMPLE, StepBudgetExceeded, bind_buffers, last_state, unsupported

__all__ = ["DEFAULT_RTOL", "DEFAULT_ATOL", "MujocoForward", "integrator", "run", "unsupported", "StepBudgetExceeded",
           "SolverFailed", "cache_clear"]

#: Default tolerances on the error coordinates [-, rad and rad/s]. Over cases 1 and 2 × pd, pd_ff,
#: pid_ff × the four parameter points of ``tests/test_mujoco.py`` (24 runs of 20 s;
#: ``experiments/bench_mujoco_fast.py --study``), the worst max |Δθ| against the analytic CVODES
#: run at 1e-12 was 9.4e-7 at 1e-8, 2.6e-7 at 3e-9, 5.9e-8 at 1e-9, 9.9e-9 at 3e-10 and 2.5e-9 at
#: 1e-10, with 1412, 1619, 1852, 2170 and 2489 MuJoCo calls per run on average. 3e-10 is the
#: loosest with a 10× margin to the engines' 1e-7 promise (1e-9 meets it by 1.7× only; on the
#: analytic fast path round-off moved the 1e-9 error between 0.7e-8 and 6e-8), for ~17 % more
#: calls than 1e-9.
DEFAULT_RTOL = 3e-10
DEFAULT_ATOL = 3e-10
_BADQACC = int(mujoco.mjtWarning.mjWARN_BADQACC)
_CACHE: dict = {}
_CACHE_MAX = 32


class SolverFailed(SimulationError):
    """CVODES itself gave up (error-test or Newton failures, e.g. ``CV_ERR_FAILURE``) on a run that
    MuJoCo evaluated without complaint: a weakness of BDF on that run, not of the arm; the engine
    runs Radau instead (``info["fallback"]``)."""


class _Stop(Exception):
    """Why the callback refused to evaluate: the engine's error, raised after CVODES returns."""

    def __init__(self, error: Exception):
        super().__init__(str(error))
        self.error = error


class MujocoForward(ca.Callback):
    """MuJoCo's forward dynamics as a CasADi function ``qacc(a, p)``.

    Inputs: ``a = [qpos (4) [rad], qvel (4) [rad/s], u (2) [A], t [s]]`` and ``p`` (11,), the arm
    parameters in :data:`flexarm_mj.symbolic.ARM_FIELDS` order. Output: ``qacc`` (4,) [rad/s²] from
    ``mj_forward`` of the arm bound by :meth:`bind` (``p`` and ``t`` are not used by the
    evaluation: ``t`` drives progress reports, ``p`` the Jacobian).

    The declared Jacobian is the analytic model's (:func:`flexarm_mj.symbolic.model_function` of
    the corrected model at ``p``) in MuJoCo's coordinates through the constant state map ``S``:
    the Newton matrix of the integrator, not a model of the arm.

    A failure inside the evaluation (MuJoCo's BADQACC warning, the evaluation budget) is recorded
    in :attr:`stop`; from then on every evaluation fails (CVODES gives up after a few retries) and
    :func:`run` raises the recorded error.
    """

    def __init__(self, S: np.ndarray):
        ca.Callback.__init__(self)
        self.S = np.array(S, float)
        self.arm = None
        self.stop: _Stop | None = None
        self.jac_calls = 0          # CasADi's count of Jacobian calls is cumulative over runs
        self.construct("mujoco_qacc", {"enable_fd": False})

    # -- the CasADi function's signature -------------------------------------------------------
    def get_n_in(self):
        return 2

    def get_n_out(self):
        return 1

    def get_name_in(self, i):
        return ("a", "p")[i]

    def get_name_out(self, i):
        return "qacc"

    def get_sparsity_in(self, i):
        return ca.Sparsity.dense((11, len(symbolic.ARM_FIELDS))[i], 1)

    def get_sparsity_out(self, i):
        return ca.Sparsity.dense(4, 1)

    # -- per run ---------------------------------------------------------------------------------
    def bind(self, arm, duration: float, progress=None, budget: int | None = None) -> None:
        """Evaluate on ``arm`` (a :class:`MujocoArm` whose state map is ``S``) from now on; call
        ``progress(t / duration)`` every 1 % of simulated time; fail after ``budget`` evaluations."""
        if not np.array_equal(arm.S, self.S):
            raise ParameterError("MujocoForward bound to an arm with another state map")
        self.arm, self.m, self.d = arm, arm.model, arm.data
        self.qpos, self.qvel, self.qacc = arm.data.qpos, arm.data.qvel, arm.data.qacc
        self.ctrl, self.ci = arm.data.ctrl, arm.ctrl_sel
        self.badqacc = arm.data.warning[_BADQACC]
        self.duration, self.progress, self.next_report = duration, progress, 0.0
        self.budget = budget if budget is not None else np.inf
        self.n, self.stop = 0, None

    def has_eval_buffer(self):
        return True

    def eval_buffer(self, arg, res):
        if self.stop is not None:
            return 1
        a = np.frombuffer(arg[0], dtype=np.float64)
        self.n += 1
        if self.n > self.budget:
            return self._refuse(a, f"evaluation budget of {self.budget} exceeded: the run would take too long; "
                                "raise max_nfev if it is meant")
        self.qpos[:] = a[:4]
        self.qvel[:] = a[4:8]
        self.ctrl[self.ci] = a[8:10]
        mujoco.mj_forward(self.m, self.d)
        if self.badqacc.number:       # MuJoCo's guard (|qacc| > 1e10 or NaN): report where it happened
            return self._refuse(a, "MuJoCo warning mjWARN_BADQACC (qacc = "
                                f"{np.array2string(self.qacc, precision=3)})")
        np.frombuffer(res[0], dtype=np.float64)[:] = self.qacc
        if self.progress is not None and a[10] >= self.next_report:
            self.progress(min(a[10] / self.duration, 1.0))
            self.next_report = a[10] + 0.01 * self.duration
        return 0

    def _refuse(self, a, why: str) -> int:
        self.stop = _Stop(failure(f"MuJoCo run failed ({why})", float(a[10]), self.S @ a[:8]))
        return 1

    # -- the Newton matrix: the analytic model's Jacobian -------------------------------------
    def has_jacobian(self):
        return True

    def get_jacobian(self, name, inames, onames, opts):
        a, p = ca.SX.sym("a", 11), ca.SX.sym("p", len(symbolic.ARM_FIELDS))
        S, S_inv = ca.DM(self.S), ca.DM(np.linalg.inv(self.S))
        xdot = symbolic.model_function(CORRECTED)(ca.mtimes(S, a[:8]), a[8:10], p)
        qacc = ca.mtimes(S_inv, xdot)[4:]
        out = ca.SX.sym("out", 4)
        return ca.Function(name, [a, p, out], [ca.jacobian(qacc, a), ca.jacobian(qacc, p)], inames, onames, opts)


def _closed_loop(cb: MujocoForward, law_form, ref_form):
    """``(t, w, P, ẇ)`` of the closed loop in error coordinates, MuJoCo's qacc through ``cb``;
    ``P = [arm (11), law values, reference values]`` as in :mod:`flexarm_mj.engines.cvodes`."""
    L = symbolic.law_function(law_form)
    R = symbolic.reference_function(ref_form)
    nz = law_form.n_states
    t, w = ca.MX.sym("t"), ca.MX.sym("w", 8 + nz)
    pa, pl, pr = (ca.MX.sym(n, k) for n, k in (("pa", len(symbolic.ARM_FIELDS)), ("pl", law_form.values.size),
                                                ("pr", ref_form.values.size)))
    xr, xrd = R(t, pr)
    x = xr + w[:8]
    u, zd = L(t, x, w[8:], xr, pl)
    S = ca.DM(cb.S)
    qv = ca.mtimes(ca.DM(np.linalg.inv(cb.S)), x)
    qacc = cb(ca.vertcat(qv, u, t), pa)
    rhs = ca.vertcat(ca.mtimes(S, ca.vertcat(qv[4:], qacc)) - xrd, zd)
    # beyond the blow-up bound the state freezes (short-circuit: MuJoCo is not called there); the
    # output check of run() reports the first sample beyond the bound, as the Radau path does
    return t, w, ca.vertcat(pa, pl, pr), ca.if_else(ca.mmax(ca.fabs(x)) >= BLOWUP, ca.DM.zeros(8 + nz), rhs, True)


def integrator(S: np.ndarray, law_form, ref_form, grid: np.ndarray, rtol: float, atol: float):
    """The cached CVODES integrator and its :class:`MujocoForward`, with the build time [s]
    (0 when cached), for a closed-loop structure on ``grid`` [s] and state map ``S`` (8, 8), in
    the calling thread."""
    key = (law_form.key, law_form.values.size, law_form.n_states, ref_form.key, grid.size, float(grid[-1]),
           rtol, atol, np.asarray(S, float).tobytes(), threading.get_ident())   # one bound callback per thread
    if key in _CACHE:
        return (*_CACHE[key], 0.0)
    t0 = time.perf_counter()
    cb = MujocoForward(S)
    t, w, P, rhs = _closed_loop(cb, law_form, ref_form)
    opts = {"abstol": atol, "reltol": rtol, "max_num_steps": MAX_STEPS_PER_SAMPLE,
            "disable_internal_warnings": True, "linear_solver": "csparse"}
    integ = ca.integrator("mujoco_closed_loop", "cvodes", {"x": w, "t": t, "p": P, "ode": rhs}, 0.0, grid, opts)
    if len(_CACHE) >= _CACHE_MAX:
        _CACHE.pop(next(iter(_CACHE)))
    _CACHE[key] = (integ, cb)     # the callback must live as long as the integrator
    return integ, cb, time.perf_counter() - t0


def cache_clear() -> None:
    """Forget every built integrator."""
    _CACHE.clear()


def run(arm, case: Case, law, duration: float, *, rtol: float | None = None, atol: float | None = None,
        dt_out: float = 1e-3, progress=None, budget: int | None = None):
    """Integrate the closed loop on ``arm`` (prepared by :func:`~flexarm_mj.engines.mujoco_arm.prepare_arm`)
    from ``case.x0`` over [0, duration] [s] (the caller checked :func:`unsupported` is "").

    Parameters
    ----------
    rtol, atol : float, optional
        CVODES tolerances on the error coordinates [-, rad and rad/s] (default
        :data:`DEFAULT_RTOL`, :data:`DEFAULT_ATOL`).
    dt_out : float
        Output sample interval [s].
    progress : callable, optional
        Called with the fraction of simulated time done, every 1 %.
    budget : int, optional
        Cap on MuJoCo evaluations.

    Returns
    -------
    t : ndarray, shape (n,) [s]
    X : ndarray, shape (n, 8) [rad, rad/s]
    Z : ndarray, shape (n, nz)
    info : dict
        solver, rtol, atol, build_s, nsteps, nfev (MuJoCo calls), njev, nlu, coordinates, newton_matrix.

    Raises
    ------
    StepBudgetExceeded, SolverFailed
        CVODES needed more than :data:`~flexarm_mj.engines.cvodes.MAX_STEPS_PER_SAMPLE` steps in one
        output interval, or gave up by itself (the caller falls back to Radau).
    SimulationError
        MuJoCo's BADQACC (or any) warning, the evaluation budget, or a state beyond the blow-up
        bound; the message has the time and the state.
    """
    rtol = DEFAULT_RTOL if rtol is None else rtol
    atol = DEFAULT_ATOL if atol is None else atol
    grid = output_grid(duration, dt_out)
    lf, why = symbolic.law_form(law)
    rf, why_r = symbolic.reference_form(case.reference)
    if lf is None or rf is None:
        raise ParameterError(why or why_r)   # guarded by unsupported() in the caller
    integ, cb, build = integrator(arm.S, lf, rf, grid, rtol, atol)
    P = np.concatenate([symbolic.arm_vector(arm.params), lf.values, rf.values])
    w0 = np.concatenate([np.asarray(case.x0, float) - case.reference.value(0.0), law.initial_state()])
    cb.bind(arm, duration, progress, budget)
    out = np.full((grid.size, w0.size), np.nan)   # = CasADi's column-major (n_w, n_out)
    p = P.copy()
    buf, trigger = bind_buffers(integ, w0, p, out)
    try:
        trigger()
    except RuntimeError as exc:
        raise _failure(exc, cb, buf, out, case, grid) from None
    finally:
        cb.arm = None
    st = buf.stats()
    njev, cb.jac_calls = int(st["n_call_jacF"]) - cb.jac_calls, int(st["n_call_jacF"])
    x_ref = case.reference.values(grid)
    X, Z = out[:, :8] + x_ref, out[:, 8:]
    big = np.flatnonzero(~np.all(np.isfinite(X), axis=1) | (np.max(np.abs(X), axis=1) >= BLOWUP))
    if big.size:
        raise failure(f"MuJoCo run failed (closed loop unstable: |x| exceeded {BLOWUP:g})", float(grid[big[0]]),
                      X[big[0]])
    warn = arm.warnings()
    if warn:
        raise failure(f"MuJoCo run failed (MuJoCo warnings {warn})", float(grid[-1]), X[-1])
    if progress is not None:
        progress(1.0)
    info = {"warnings": warn, "solver": "cvodes (CasADi) on mj_forward", "rtol": rtol, "atol": atol, "build_s": build,
            "nsteps": int(st["nsteps"]), "nfev": cb.n, "njev": njev,
            "nlu": int(st["nlinsetups"]), "coordinates": "tracking error y = x - x_ref(t)",
            "newton_matrix": "analytic model's Jacobian (CasADi AD); residual and error test on MuJoCo's qacc"}
    return grid, X, Z, info


def _failure(exc: RuntimeError, cb: MujocoForward, buf, out, case, grid) -> SimulationError:
    """The engine's error for a CVODES failure: the callback's own reason when it stopped the run."""
    if cb.stop is not None:
        return cb.stop.error
    msg = str(exc).strip().splitlines()[-1]
    if "CV_TOO_MUCH_WORK" in msg:
        return StepBudgetExceeded(f"CVODES needed more than {MAX_STEPS_PER_SAMPLE} steps in one output interval")
    t, x = last_state(buf, out, case, grid)
    flag = next((w for w in msg.replace('"', " ").split() if w.startswith("CV_")), msg)
    return SolverFailed(f"CVODES failed ({flag}) at t = {t:.6g} s; state x = {np.array2string(x, precision=4)}")
