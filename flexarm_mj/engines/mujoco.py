"""The MuJoCo plant: the MJCF arm generated from the parameters, MuJoCo the only model of the arm.

It offers:

- ``"ivp"``: ``y = [qpos (4), qvel (4), z (nz)]`` with qacc from ``mj_forward`` for the law's
  current, and a Newton matrix ∂qacc/∂(q, v) (central differences of ``mj_forward``) + M⁻¹B·∂u/∂x·S
  (``mj_solveM`` on the actuator gear, the law's Jacobian, the constant map x = S y of
  :mod:`flexarm_mj.model.statemap`), so that the law is implicit in scipy's Radau;
- ``"symbolic"``: MuJoCo's forward dynamics as a CasADi callback
  (:class:`~flexarm_mj.engines.mujoco_forward.MujocoForward`) for CVODES;
- ``"mj_step"``: MuJoCo's own fixed-step integrators (:mod:`flexarm_mj.engines.mj_step`);
- ``"held"``: ``mj_step`` between the samples of a digital law, the drive as MuJoCo's actuator
  (:func:`configure_drive`).

Why the stiff methods: the paper's LQR gains (~7e5 A/rad, velocity cross-gains ~855 N m s/rad on
~0.0027 kg m²) put closed-loop eigenvalues near −7e5 … −2.9e6 1/s, and a controller writing
``ctrl`` from Python is explicit for every MuJoCo integrator, so ``mj_step`` is stable only at
dt ≤ 2e-6 s for them. The simulator choices are the plant's, not the model file's (``scene.xml``
has the viewer's): contacts and MuJoCo's auto-reset are disabled (:func:`prepare_arm`), and the
steppers set ``timestep`` and ``integrator``. ``mj_forward``'s qacc depends on neither (tested).
"""

from __future__ import annotations

import functools
import threading

import mujoco
import numpy as np

from flexarm_mj.errors import ParameterError
from flexarm_mj.hardware.drive import lag_mean as current_loop_mean, pi_response
from flexarm_mj.model.params import ArmParams
from flexarm_mj.engines.base import Option, Plant, failure, positive_float
from flexarm_mj.engines.mujoco_arm import INTEGRATORS, MujocoArm, configure_drive, mujoco_messages, prepare_arm

__all__ = ["MujocoPlant", "DEFAULT_DT", "default_dt"]

_BADQACC = int(mujoco.mjtWarning.mjWARN_BADQACC)
#: Largest default physics step of a sampled (digital) law's loop [s]: 2 steps per 1 kHz sample.
#: Measured against the analytic engine over 20 s (ideal sensors, ``renders/lab_report.md``): case 2
#: 2.8e-6 rad at 5e-4 s (5.3e-7 at 1e-4), case 1 (L2 = 0.8 m) 6.4e-5 rad over 8 s (1.0e-6 at 1e-4).
DEFAULT_DT = 5e-4


def default_dt(period: float) -> float:
    """The default physics step for a control period [s]: the largest period/n ≤ :data:`DEFAULT_DT`."""
    return period / max(1, int(np.ceil(period / DEFAULT_DT - 1e-9)))


def _arm_or_none(name: str, value):
    if value is not None and not isinstance(value, MujocoArm):
        raise ParameterError(f"option {name!r} must be a MujocoArm or None, got {type(value).__name__}")
    return value


def _integrator(name: str, value):
    if value not in INTEGRATORS:
        raise ParameterError(f"option {name!r} must be one of {', '.join(map(repr, INTEGRATORS))}, got {value!r}")
    return value


#: MuJoCo's own integrator, for the steppers that call ``mj_step``.
INTEGRATOR = Option("implicitfast", _integrator, "MuJoCo integrator of mj_step (implicitfast, implicit, euler, rk4)")


class MujocoPlant(Plant):
    """The MuJoCo arm for ``params`` (corrected model only); ``arm`` reuses a compiled one."""

    NAME = "mujoco"
    MODELS = ("corrected",)
    OPTIONS = {"arm": Option(None, _arm_or_none, "a compiled MujocoArm to reuse (built from params)")}
    CAPABILITIES = ("ivp", "symbolic", "mj_step", "held")
    #: The compiled arm the run steps (set by ``__init__``; :class:`~flexarm_mj.engines.base.MjStepPlant`).
    arm: MujocoArm
    #: Default CVODES tolerances on the error coordinates [-, rad and rad/s]; the study behind the
    #: choice (3e-10: the loosest with a 10× margin to the engines' 1e-7 agreement) is in ``docs/speed.md``.
    CVODES_TOL = 3e-10
    #: Options of the sampled stepper on this plant (the physics step divides the control period).
    HELD_OPTIONS = {
        "dt": Option(lambda law: default_dt(law.period), positive_float,
                     "MuJoCo physics step between samples [s] (default: the largest period/n <= 5e-4 s)",
                     computed=True),
        "integrator": INTEGRATOR,
    }

    def __init__(self, params: ArmParams, model, arm: MujocoArm | None = None):
        self.params, self.model = params, model
        if arm is not None and getattr(arm, "current_loop", None) is not None:
            raise ParameterError("option 'arm': an arm built with current_loop= filters ctrl through its actuators; "
                                 "the engine's paths write the current into ctrl (pass an arm without it)")
        self.arm = prepare_arm(params, arm)

    MODEL_HINT = ("; the printed model's slips (negated M^-1 diagonal, -ks*x1 in the motor rows, printed "
                  "Coriolis) are not a rigid-body model: use engine='analytic' for it")

    @classmethod
    def on_arm(cls, arm: MujocoArm, model) -> "MujocoPlant":
        """The plant on a compiled arm as it is (the live viewer's: not reset, its options kept)."""
        plant = cls.__new__(cls)
        plant.params, plant.model, plant.arm = arm.params, model, arm
        return plant

    def info(self) -> dict:
        return {"mujoco_version": mujoco.__version__}

    def messages(self):
        """Context manager: MuJoCo's own warning text joins a SimulationError raised inside."""
        return mujoco_messages()

    def check_warnings(self, t: float, x) -> None:
        warn = self.arm.warnings()
        if warn:
            raise failure(f"MuJoCo warnings {warn}", t, x, self.NAME)

    def reset(self) -> None:
        mujoco.mj_resetData(self.arm.model, self.arm.data)

    # -- ivp -------------------------------------------------------------------------------------------
    def ivp_system(self, case, law):
        """``(y0, rhs, jac, x_of)`` on ``y = [qpos, qvel, z]`` (see the module docstring)."""
        arm = self.arm
        m, d = arm.model, arm.data
        ref = case.reference
        S = arm.S
        nq, nv, nz = m.nq, m.nv, law.n_states
        n = nq + nv + nz
        cur, zdot = law.current, law.state_derivative
        ci = arm.ctrl_sel
        fwd = mujoco.mj_forward
        badqacc = d.warning[_BADQACC]

        def load(t, y):
            x = S @ y[:8]
            z = y[8:]
            xr = ref.value(t)
            d.qpos[:] = y[:4]
            d.qvel[:] = y[4:8]
            d.ctrl[ci] = cur(t, x, z, xr)
            return x, z, xr

        def rhs(t, y):
            x, z, xr = load(t, y)
            fwd(m, d)
            if badqacc.number:      # MuJoCo's guard (|qacc| > 1e10 or NaN): report where it happened
                raise failure(f"MuJoCo warning mjWARN_BADQACC (qacc = {np.array2string(d.qacc, precision=3)})", t, x,
                              self.NAME)
            res = np.empty(n)
            res[:4] = y[4:8]
            res[4:8] = d.qacc
            if nz:
                res[8:] = zdot(t, x, z, xr)
            return res

        def jac(t, y):
            x, z, xr = load(t, y)
            D, B = arm.forward_jacobian()
            du_dx, du_dz, dzd_dx, dzd_dz = law.jacobians(t, x, z, xr)
            Jm = np.zeros((n, n))
            Jm[:4, 4:8] = np.eye(4)
            Jm[4:8, :8] = D + B @ (du_dx @ S)
            if nz:
                Jm[4:8, 8:] = B @ du_dz
                Jm[8:, :8] = dzd_dx @ S
                Jm[8:, 8:] = dzd_dz
            return Jm

        q0, v0 = arm.statemap.qpos_qvel(np.asarray(case.x0, float))
        y0 = np.concatenate([q0, v0, law.initial_state()])
        return y0, rhs, jac, lambda Y: Y[..., :8] @ S.T

    # -- symbolic (CVODES) ---------------------------------------------------------------------------
    SYM = "MX"
    RATE_SCALE = 1.0
    SHORT_CIRCUIT = True            # beyond the blow-up bound MuJoCo is not called at all
    CVODES_BUDGET = True            # max_nfev caps the MuJoCo evaluations
    CVODES_SOLVER = "cvodes (CasADi) on mj_forward"

    def cvodes_key(self):
        # a cached integrator's callback is bound to one arm at a time: one per thread
        return ("mujoco", np.asarray(self.arm.S, float).tobytes(), threading.get_ident())

    def symbolic_rhs(self):
        """``(xdot(t, x, u, p), callback)``: S·[qvel, qacc_MuJoCo(qpos, qvel, u)] with
        [qpos, qvel] = S⁻¹ x, through a new :class:`MujocoForward` (kept alive with the integrator)."""
        import casadi as ca

        from flexarm_mj.engines.mujoco_forward import MujocoForward

        cb = MujocoForward(self.arm.S)
        S, S_inv = ca.DM(cb.S), ca.DM(np.linalg.inv(cb.S))

        def xdot(t, x, u, pa):
            qv = ca.mtimes(S_inv, x)
            return ca.mtimes(S, ca.vertcat(qv[4:], cb(ca.vertcat(qv, u, t), pa)))

        return xdot, cb

    def cvodes_bind(self, cb, duration, progress, budget) -> None:
        from flexarm_mj.engines.base import evaluation_budget

        cb.bind(self.arm, duration, progress, budget or evaluation_budget(duration))

    def cvodes_stopped(self, cb):
        return cb.stop_error()

    def cvodes_unbind(self, cb) -> None:
        cb.arm = None

    def cvodes_finish(self, cb, stats, grid, X) -> dict:
        self.check_warnings(float(grid[-1]), X[-1])
        njev, cb.jac_calls = int(stats["n_call_jacF"]) - cb.jac_calls, int(stats["n_call_jacF"])
        return {"nfev": cb.n, "njev": njev, "warnings": {},
                "newton_matrix": "analytic model's Jacobian (CasADi AD); residual and error test on MuJoCo's qacc"}

    # -- held (sampled laws) ---------------------------------------------------------------------------
    def held_stepper(self, law, sch, options):
        return _HeldMujoco(self, law, sch, **options)

    def compiled_unsupported(self, law, sch, options) -> str:
        """Why the sampled run has no compiled law here ("" when it has one)."""
        from flexarm_mj.engines.compiled_loop import compiled_unsupported

        why = compiled_unsupported(law)
        if not why and (sch.n % sch.sample_every or sch.out_every % sch.sample_every):
            why = "the duration and dt_out must be whole numbers of control periods"
        if not why and (list(self.arm.ctrl_idx) != [0, 1] or self.arm.model.nu != 2):
            why = "the arm's motor actuators are not ctrl[0:2]"
        return why

    def compiled_run(self, law, sch, x0, options, controller=None):
        """The compiled law between ``mj_step`` calls
        (:class:`~flexarm_mj.engines.compiled_mujoco.CompiledMujocoLoop`) and the run's info;
        ``controller`` (option ``loop="c"``, the exported C) in place of the law."""
        from flexarm_mj.engines.compiled_mujoco import CompiledMujocoLoop

        integrator = options.get("integrator", "implicitfast")
        arm = self.arm
        lag = law.drive.lag_mask is not None
        if lag and getattr(arm, "current_loop", None) != law.drive.bandwidth:
            # the drive's current loop as the actuators' filter dynamics: one mj_step call a sample
            arm = prepare_arm(self.params, _filtered_arm(self.params, law.drive.bandwidth, threading.get_ident()))
        loop = CompiledMujocoLoop(arm, law, sch.step, sch.sample_every, x0, integrator, controller=controller)
        out = loop.run(sch.n // sch.sample_every)
        rec = out["rec"]
        run = {"structure": loop.st, "Y": rec, "base": 8 + 2 * (sch.sample_every - 1), "acc": loop.acc[loop.k % 2],
               "X_samples": np.vstack([rec[:, :8], out["x_end"][None]])}
        warn = arm.warnings()
        if warn:
            raise failure(f"MuJoCo warnings {warn}", sch.n * sch.step, out["x_end"], self.NAME)
        info = {"solver": f"mj_step ({integrator}), {sch.sample_every} steps per sample, "
                          + ("the exported C controller" if controller is not None else "law compiled")
                          + (", current loop as actuator filter dynamics" if loop.filtered else ""),
                "dt": sch.step, "integrator": integrator, "nsteps": sch.n, "mujoco_version": mujoco.__version__,
                "warnings": warn}
        return run, info


class _HeldMujoco:
    """The MuJoCo arm advanced between samples with ``mj_step`` (the sampled stepper's plant side).

    With a current-loop lag (``DriveParams(lag=True)``) each physics step gets ``ctrl`` = the
    lagged current's exact mean over that step."""

    def __init__(self, plant, law, sch, dt, integrator="implicitfast"):
        arm = self.arm = plant.arm
        if arm.model.na:
            raise ParameterError("the Python sampled loop writes the current into ctrl; this arm's actuators "
                                 "have dynamics (MujocoArm(current_loop=...)): use an arm without them")
        self.plant, self.sch, self.dt, self.integrator = plant, sch, dt, integrator
        m = arm.model
        m.opt.timestep = dt
        m.opt.integrator = INTEGRATORS[integrator]
        self.scale = configure_drive(arm, law.drive)
        self.lag = getattr(law.drive, "lag_mask", None) is not None
        if self.lag:     # Hold.over's mean over physics step s of a sample: i0 + (start − i0) lag_mean[s]
            edges = dt * np.arange(sch.sample_every + 1)
            self.lag_mean = current_loop_mean(2.0 * np.pi * law.drive.bandwidth, edges[:-1], edges[1:])
        self.y = np.empty(8)
        self.n_out = 0
        #: the PI current loop's back-EMF response (DriveParams(current_loop="pi")), or None
        self.pi = pi_response(law, dt)
        self.i_max = getattr(law.drive, "i_max", None)

    def start(self, x0):
        self.arm.set_x(np.asarray(x0, float))
        self.arm.data.time = 0.0

    def state(self):
        d = self.arm.data
        self.y[:4] = d.qpos
        self.y[4:] = d.qvel
        return self.arm.S @ self.y

    def apply(self, k, hold):
        self.hold = hold
        self.arm.data.ctrl[self.arm.ctrl_sel] = hold.i0 * self.scale

    def check(self, t, x):
        self.n_out += 1
        if self.n_out % 100 == 1:
            self.plant.check_warnings(t, x)

    def advance(self, j, n):
        m, d, ci = self.arm.model, self.arm.data, self.arm.ctrl_sel
        if self.lag:         # ctrl: the lagged current's exact mean over each physics step
            k0 = j % self.sch.sample_every
            if k0 == 0:      # every physics step's ctrl of this sample (sample_every, 2), at once
                self.ctrls = (self.hold.i0 * self.scale) + self.lag_mean[:, None] * (self.hold.jump * self.scale)
            for s in range(k0, k0 + n):
                if self.pi is None:
                    d.ctrl[ci] = self.ctrls[s]
                else:        # + the PI loop's back-EMF response, ω held over the step (current mode: scale 1)
                    d.ctrl[ci] = self.pi.applied(self.ctrls[s], self.state()[5::2], self.i_max)
                mujoco.mj_step(m, d)
        else:
            mujoco.mj_step(m, d, n)

    def info(self):
        return {"solver": f"mj_step ({self.integrator}), {self.sch.sample_every} steps per sample", "dt": self.dt,
                "integrator": self.integrator, "nsteps": self.sch.n, "mujoco_version": mujoco.__version__,
                "warnings": self.arm.warnings()}


@functools.lru_cache(maxsize=8)
def _filtered_arm(params: ArmParams, bandwidth: float, thread: int) -> MujocoArm:
    """The arm with the drive's current loop as actuator dynamics, compiled once per parameters and
    thread (``prepare_arm`` resets it for each run; a thread's runs are sequential)."""
    return MujocoArm(params, current_loop=bandwidth)
