"""MuJoCo's forward dynamics as a CasADi function: the MuJoCo plant's symbolic face for CVODES.

The CVODES stepper (:mod:`flexarm_mj.engines.cvodes`) integrates the closed loop in
tracking-error coordinates on any plant with a symbolic form of its accelerations; on the MuJoCo
plant they come from MuJoCo only: ``mj_forward`` on the bound :class:`MujocoArm`, called from
CVODES through a :class:`casadi.Callback` (:class:`MujocoForward`) on CasADi's copy-free buffer
interface (called with CasADi matrices, a call costs ~40 µs instead of ~6).

**Newton matrix.** CVODES' Newton iteration needs ∂ẇ/∂w. MuJoCo's own Jacobian would cost 8–16
``mj_forward`` calls by finite differences; instead the callback declares as its Jacobian the
analytic model's (:func:`flexarm_mj.model.symbolic.model_function`, by automatic differentiation),
mapped to (qpos, qvel). The Newton matrix only steers the iteration (CVODES' modified Newton
already reuses an old one over many steps); the residual it drives to zero, and the local-error
test, use MuJoCo's ``qacc``, so the solution is MuJoCo's (``tests/test_mujoco.py`` checks this on
an arm whose MuJoCo model differs from the analytic one). Measurements: ``docs/speed.md``.
"""

from __future__ import annotations

import casadi as ca
import mujoco
import numpy as np

from flexarm_mj.model import symbolic
from flexarm_mj.model.forms import ARM_FIELDS
from flexarm_mj.model.dynamics import CORRECTED
from flexarm_mj.errors import ParameterError
from flexarm_mj.engines.base import Progress, budget_message, failure

__all__ = ["MujocoForward"]

_BADQACC = int(mujoco.mjtWarning.mjWARN_BADQACC)


class _Stop(Exception):
    """Why the callback refused to evaluate: the engine's error, raised after CVODES returns."""

    def __init__(self, error: Exception):
        super().__init__(str(error))
        self.error = error


class MujocoForward(ca.Callback):
    """MuJoCo's forward dynamics as a CasADi function ``qacc(a, p)``.

    Inputs: ``a = [qpos (4) [rad], qvel (4) [rad/s], u (2) [A], t [s]]`` and ``p`` (13,), the arm
    parameters in :data:`flexarm_mj.model.forms.ARM_FIELDS` order. Output: ``qacc`` (4,) [rad/s²] from
    ``mj_forward`` of the arm bound by :meth:`bind` (``p`` and ``t`` are not used by the
    evaluation: ``t`` drives progress reports, ``p`` the Jacobian).

    The declared Jacobian is the analytic model's (:func:`flexarm_mj.model.symbolic.model_function` of
    the corrected model at ``p``) in MuJoCo's coordinates through the constant state map ``S``:
    the Newton matrix of the integrator, not a model of the arm.

    A failure inside the evaluation (MuJoCo's BADQACC warning, the evaluation budget) is recorded
    in :attr:`stop`; from then on every evaluation fails (CVODES gives up after a few retries) and
    the CVODES stepper raises the recorded error (:meth:`stop_error`).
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
        return ca.Sparsity.dense((11, len(ARM_FIELDS))[i], 1)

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
        self.progress = Progress(progress, duration)
        self.budget = budget if budget is not None else np.inf
        self.n, self.stop = 0, None

    def has_eval_buffer(self):
        return True

    def eval_buffer(self, arg, res):
        if self.stop is not None:
            return 1
        try:
            return self._eval(arg, res)
        except BaseException as exc:   # noqa: BLE001 - a signal (KeyboardInterrupt, Terminated) mid-evaluation:
            self.stop = _Stop(exc)     # refuse from now on; CVODES returns and errors.compiled_call raises the
            return 1                   # signal (recorded by its handler), not an RHS failure or a fallback

    def _eval(self, arg, res):
        a = np.frombuffer(arg[0], dtype=np.float64)
        self.n += 1
        if self.n > self.budget:
            return self._refuse(a, budget_message(self.budget))
        self.qpos[:] = a[:4]
        self.qvel[:] = a[4:8]
        self.ctrl[self.ci] = a[8:10]
        mujoco.mj_forward(self.m, self.d)
        if self.badqacc.number:       # MuJoCo's guard (|qacc| > 1e10 or NaN): report where it happened
            return self._refuse(a, "MuJoCo warning mjWARN_BADQACC (qacc = "
                                f"{np.array2string(self.qacc, precision=3)})")
        np.frombuffer(res[0], dtype=np.float64)[:] = self.qacc
        self.progress.at(a[10])
        return 0

    def _refuse(self, a, why: str) -> int:
        self.stop = _Stop(failure(why, float(a[10]), self.S @ a[:8], "mujoco"))
        return 1

    # -- the Newton matrix: the analytic model's Jacobian -------------------------------------
    def has_jacobian(self):
        return True

    def get_jacobian(self, name, inames, onames, opts):
        a, p = ca.SX.sym("a", 11), ca.SX.sym("p", len(ARM_FIELDS))
        S, S_inv = ca.DM(self.S), ca.DM(np.linalg.inv(self.S))
        xdot = symbolic.model_function(CORRECTED)(ca.mtimes(S, a[:8]), a[8:10], p)
        qacc = ca.mtimes(S_inv, xdot)[4:]
        out = ca.SX.sym("out", 4)
        return ca.Function(name, [a, p, out], [ca.jacobian(qacc, a), ca.jacobian(qacc, p)], inames, onames, opts)

    def stop_error(self):
        """The error that stopped the last run inside an evaluation, or None."""
        return None if self.stop is None else self.stop.error
