"""MuJoCo engine: the generated MJCF arm co-simulated with the package's controllers (Radau on mj_forward, or mj_step).

The closed loop is stiff because of the controller: the LQR's gains (~7e5 A/rad, velocity
cross-gains ~855 N m s/rad on ~0.0027 kg m^2) put closed-loop eigenvalues near −7e5 … −2.9e6 1/s,
and a controller writing ``ctrl`` from Python is explicit for every MuJoCo integrator, so
``mj_step`` is stable only at dt ≤ 2e-6 s, first order, ~20 µs per step from Python (≈200 s per
20 s run, ~1e-3 rad error in the start-up transient).

The default method keeps MuJoCo as the only model of the arm — ``mj_forward`` gives qacc for any
(qpos, qvel, ctrl) — and integrates y = [qpos, qvel, z] with scipy's Radau IIA (order 5,
L-stable, error-controlled). Its Newton matrix is ∂F/∂y = ∂qacc/∂(q, v) (finite differences of
``mj_forward``) + M⁻¹B·∂u/∂x·S (``mj_solveM`` on the actuator gear, the controller's closed-form
Jacobian, the constant map x = S y), so the controller is implicit. Measured on case 2: 0.5 s per
20 s run at ~1e-7 rad from the analytic engine (``experiments/bench_engines.py``).
"""

from __future__ import annotations

import math
import time

import mujoco
import numpy as np
from scipy.integrate import solve_ivp

from .. import mjcf
from ..cases import Case
from ..control.base import ControlLaw as Controller
from ..dynamics import ModelSpec, resolve_model
from ..errors import ParameterError, SimulationError
from ..params import ArmParams
from ..result import SimResult
from .base import BLOWUP, Option, one_of, optional_callable, positive_float, with_progress

__all__ = [
    "METHODS", "INTEGRATORS", "MujocoArm", "x_from_qpos_qvel", "qpos_qvel_from_x", "closed_loop", "run",
]

#: ``"radau"``: MuJoCo's forward dynamics (mj_forward → qacc) inside scipy's error-controlled,
#: L-stable Radau IIA (order 5) with a Newton Jacobian assembled from MuJoCo finite differences
#: and the controller's closed-form Jacobian. ``"mj_step"``: the plain fixed-step loop.
METHODS = ("radau", "mj_step")
INTEGRATORS = {"euler": mujoco.mjtIntegrator.mjINT_EULER, "implicit": mujoco.mjtIntegrator.mjINT_IMPLICIT,
               "implicitfast": mujoco.mjtIntegrator.mjINT_IMPLICITFAST, "rk4": mujoco.mjtIntegrator.mjINT_RK4}
NAME = "mujoco"
MODELS = ("corrected",)


def _arm_or_none(name, value):
    if value is not None and not isinstance(value, MujocoArm):
        raise ParameterError(f"option {name!r} must be a MujocoArm or None, got {type(value).__name__}")
    return value


OPTIONS = {
    "method": Option("radau", lambda n, v: one_of(*METHODS)(n, v.lower() if isinstance(v, str) else v),
                     "radau (mj_forward in scipy Radau) or mj_step"),
    "dt_out": Option(1e-3, positive_float, "output sample interval [s]"),
    "rtol": Option(1e-6, positive_float, "relative tolerance (radau)"),
    "atol": Option(1e-6, positive_float, "absolute tolerance (radau) [rad, rad/s]"),
    "dt": Option(2e-6, positive_float, "MuJoCo timestep (mj_step) [s]"),
    "integrator": Option("implicitfast", one_of(*INTEGRATORS), "MuJoCo integrator (mj_step)"),
    "arm": Option(None, lambda n, v: _arm_or_none(n, v), "a compiled MujocoArm to reuse"),
    "progress": Option(None, optional_callable, "callable receiving the fraction of simulated time done"),
}
_WARNINGS = {int(getattr(mujoco.mjtWarning, n)): n for n in dir(mujoco.mjtWarning) if n.startswith("mjWARN_")}


class MujocoArm:
    """The compiled arm: a ``(model, data)`` pair with every quantity looked up by name.

    Parameters
    ----------
    params : ArmParams, optional
        Parameters the MJCF is generated from (:func:`flexarm_mj.mjcf.arm_xml`); default Table 1.
    xml : str, optional
        MJCF text to compile instead (must use the names of :mod:`flexarm_mj.mjcf`).

    Attributes
    ----------
    model, data : mujoco.MjModel, mujoco.MjData
    qadr, vadr : dict[str, int]
        qpos / qvel address of each joint of :data:`flexarm_mj.mjcf.JOINTS`.
    S : ndarray, shape (8, nq + nv)
        x = S @ [qpos, qvel] (the map is linear; see :func:`x_from_qpos_qvel`).
    S_inv : ndarray, shape (nq + nv, 8)
        [qpos, qvel] = S_inv @ x.
    """

    def __init__(self, params: ArmParams | None = None, xml: str | None = None) -> None:
        self.params = params or ArmParams()
        self.model = mujoco.MjModel.from_xml_string(xml if xml is not None else mjcf.arm_xml(self.params))
        self.data = mujoco.MjData(self.model)
        m = self.model
        self.qadr = {n: int(m.joint(n).qposadr[0]) for n in mjcf.JOINTS}
        self.vadr = {n: int(m.joint(n).dofadr[0]) for n in mjcf.JOINTS}
        self.act = {n: int(m.actuator(n).id) for n in mjcf.ACTUATORS}
        nq, nv = m.nq, m.nv
        if (nq, nv) != (4, 4):
            raise ParameterError(f"the arm model must have 4 hinge joints, got nq={nq}, nv={nv}")
        S = np.zeros((8, nq + nv))
        for k in (1, 2):
            mo, li = self.qadr[f"motor{k}_joint"], self.qadr[f"link{k}_joint"]
            vm, vl = nq + self.vadr[f"motor{k}_joint"], nq + self.vadr[f"link{k}_joint"]
            r = 0 if k == 1 else 2       # rows θk, θ̇k: x1, x2 or x3, x4
            S[r, [mo, li]] = 1.0                  # θk = q_motor + q_link (deflection)
            S[r + 1, [vm, vl]] = 1.0
            S[4 + r, mo] = 1.0                    # θMk = q_motor
            S[4 + r + 1, vm] = 1.0
        self.S = S
        self.S_inv = np.linalg.inv(S)
        #: ctrl indices of the currents u = [i1, i2] (actuators motor1, motor2)
        self.ctrl_idx = np.array([self.act[n] for n in mjcf.ACTUATORS])
        # the same selection as a slice when the actuators are in order (faster in the hot loops)
        self.ctrl_sel = slice(0, 2) if list(self.ctrl_idx) == [0, 1] and m.nu == 2 else self.ctrl_idx
        # generalized force per ampere of u = [i1, i2]: the gear kt on each motor dof, (nv, 2)
        self.B_gen = np.zeros((nv, 2))
        for j, n in enumerate(mjcf.ACTUATORS):
            if m.actuator(n).trnid[0] != m.joint(f"motor{j + 1}_joint").id:
                raise ParameterError(f"actuator {n!r} must drive joint motor{j + 1}_joint")
            self.B_gen[self.vadr[f"motor{j + 1}_joint"], j] = m.actuator(n).gear[0]

    # -- state mapping ---------------------------------------------------------------------------
    def x(self) -> np.ndarray:
        """The paper's state x (8,) of the current ``data``."""
        return x_from_qpos_qvel(self, self.data.qpos, self.data.qvel)

    def set_x(self, x: np.ndarray) -> None:
        """Write the paper's state x (8,) into ``data.qpos``/``data.qvel``."""
        self.data.qpos[:], self.data.qvel[:] = qpos_qvel_from_x(self, x)

    def set_current(self, u: np.ndarray) -> None:
        """Motor currents u = [i1, i2] [A], shape (2,) (``ctrl`` of actuators motor1, motor2)."""
        self.data.ctrl[self.ctrl_sel] = u

    # -- dynamics --------------------------------------------------------------------------------
    def qacc(self, qpos: np.ndarray, qvel: np.ndarray, u: np.ndarray) -> np.ndarray:
        """MuJoCo's forward dynamics (mj_forward): qacc (nv,) [rad/s²] for qpos (nq,), qvel (nv,), currents u (2,) [A]."""
        d = self.data
        d.qpos[:] = qpos
        d.qvel[:] = qvel
        d.ctrl[self.ctrl_sel] = u
        mujoco.mj_forward(self.model, d)
        return d.qacc.copy()

    def mass_matrix(self) -> np.ndarray:
        """Dense joint-space inertia of the current ``data`` (call mj_forward first), (nv, nv) [kg m^2]."""
        M = np.zeros((self.model.nv, self.model.nv))
        mujoco.mj_fullM(self.model, self.data, M)
        return M

    def mass_matrix_x(self) -> np.ndarray:
        """Mass matrix in the paper's coordinates [θ1, θ2, θM1, θM2], (4, 4): blockdiag(M(θ2), J I)."""
        Mq = self.mass_matrix()
        T = self.S[0::2, : self.model.nq]           # [θ1, θ2, θM1, θM2] = T q
        Ti = np.linalg.inv(T)
        return Ti.T @ Mq @ Ti

    def forward_jacobian(self) -> tuple[np.ndarray, np.ndarray]:
        """∂qacc/∂[qpos, qvel] (nv, nq+nv) by forward differences and ∂qacc/∂u (nv, 2) exactly.

        Evaluated at the state and control currently in ``data`` (restored on return). The control
        derivative is M⁻¹·B (qacc is affine in ctrl: the motors' gear kt is constant).
        """
        m, d = self.model, self.data
        nq, nv = m.nq, m.nv
        mujoco.mj_forward(m, d)
        a0 = d.qacc.copy()
        q0, v0 = d.qpos.copy(), d.qvel.copy()
        D = np.empty((nv, nq + nv))
        for j in range(nq):
            h = 1e-7 * (1.0 + abs(q0[j]))
            d.qpos[j] = q0[j] + h
            mujoco.mj_forward(m, d)
            D[:, j] = (d.qacc - a0) / h
            d.qpos[j] = q0[j]
        mujoco.mj_forward(m, d)
        for j in range(nv):
            h = 1e-6 * (1.0 + abs(v0[j]))
            d.qvel[j] = v0[j] + h
            mujoco.mj_forwardSkip(m, d, mujoco.mjtStage.mjSTAGE_POS, 1)
            D[:, nq + j] = (d.qacc - a0) / h
            d.qvel[j] = v0[j]
        mujoco.mj_forwardSkip(m, d, mujoco.mjtStage.mjSTAGE_POS, 1)
        B = np.empty((nv, 2))
        for j in range(2):
            col = np.ascontiguousarray(self.B_gen[:, j].reshape(1, nv))
            out = np.empty((1, nv))
            mujoco.mj_solveM(m, d, out, col)
            B[:, j] = out[0]
        return D, B

    def warnings(self) -> dict[str, int]:
        """MuJoCo warnings raised so far (name → count), e.g. ``{"mjWARN_BADQACC": 1}``."""
        return {name: int(self.data.warning[i].number) for i, name in _WARNINGS.items()
                if self.data.warning[i].number}


def x_from_qpos_qvel(arm: MujocoArm, qpos: np.ndarray, qvel: np.ndarray) -> np.ndarray:
    """Map MuJoCo's qpos, qvel to the paper's x.

    Parameters
    ----------
    arm : MujocoArm
    qpos : array_like, shape (4,) or (N, 4)
        [rad], joint order of the compiled model (addresses looked up by name).
    qvel : array_like, shape (4,) or (N, 4)
        [rad/s].

    Returns
    -------
    ndarray, shape (8,) or (N, 8)
        x = [θ1, θ̇1, θ2, θ̇2, θM1, θ̇M1, θM2, θ̇M2] with θk = q[motork] + q[linkk], θMk = q[motork].
    """
    y = np.concatenate([np.asarray(qpos, float), np.asarray(qvel, float)], axis=-1)
    return y @ arm.S.T


def qpos_qvel_from_x(arm: MujocoArm, x: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Inverse of :func:`x_from_qpos_qvel`: x (8,) or (N, 8) → (qpos, qvel), each (4,) or (N, 4)."""
    y = np.asarray(x, float) @ arm.S_inv.T
    nq = arm.model.nq
    return y[..., :nq], y[..., nq:]


def closed_loop(arm: MujocoArm, case: Case, controller: Controller):
    """Closed-loop RHS ``F(t, y)`` and Jacobian ``dF/dy`` on ``y = [qpos (4), qvel (4), z (nz)]``.

    F uses MuJoCo only for the arm: ``qacc`` from ``mj_forward`` with ``ctrl`` = the controller's
    current for the state mapped to x. The Jacobian chains :meth:`MujocoArm.forward_jacobian` with
    :meth:`Controller.jacobians` through the constant map x = S y.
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

    def rhs(t, y):
        x, z, xr = load(t, y)
        fwd(m, d)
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


def _fail(arm: MujocoArm, t: float, x: np.ndarray, why: str) -> SimulationError:
    return SimulationError(f"MuJoCo run failed at t = {t:.6g} s ({why}); "
                           f"state x = {np.array2string(np.asarray(x), precision=4)}")


def run(case: Case, controller: Controller, params: ArmParams, model: str | ModelSpec, duration: float,
        *, method: str = "radau", dt_out: float = 1e-3, rtol: float = 1e-6, atol: float = 1e-6,
        dt: float = 2e-6, integrator: str = "implicitfast", arm: MujocoArm | None = None,
        progress=None) -> SimResult:
    """Simulate the closed loop on the MuJoCo arm from ``case.x0`` over [0, duration].

    Parameters
    ----------
    case : Case
    controller : Controller
        Called with the state mapped to the paper's x (:func:`x_from_qpos_qvel`).
    params : ArmParams
        Plant parameters; the MJCF is generated from them.
    model : "corrected" or ModelSpec
        Only the corrected physics; ``"printed"`` raises :class:`ParameterError`.
    duration : float
        Simulated time [s].
    method : {"radau", "mj_step"}
        ``"radau"`` (default): qacc from ``mj_forward`` inside scipy's Radau IIA with error control
        (``rtol``, ``atol`` on [qpos, qvel, z]) and a MuJoCo + controller Newton Jacobian.
        ``"mj_step"``: MuJoCo's own fixed-step integrator; the controller sets ``ctrl`` before every
        step and its integral state is advanced by explicit Euler.
    dt_out : float
        Output sampling period [s] (a multiple of ``dt`` for ``"mj_step"``).
    rtol, atol : float
        Radau tolerances.
    dt : float
        ``"mj_step"`` timestep [s]; default 2e-6 (the largest step found stable with the LQR).
    integrator : {"implicitfast", "implicit", "euler", "rk4"}
        ``"mj_step"`` integrator.
    progress : callable, optional
        Called with the fraction of simulated time done (``"radau"`` only), e.g. by the CLI.
    arm : MujocoArm, optional
        Reuse a compiled arm (built from ``params``, e.g. a variant XML). Its ``model.opt`` is
        changed: autoreset disabled, and for ``"mj_step"`` the timestep and integrator.

    Returns
    -------
    SimResult
        Same fields as the analytic engine, ``engine="mujoco"``; ``info`` has the method, wall time,
        evaluation counts and MuJoCo warnings.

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
    method = method.lower() if isinstance(method, str) else method
    if method not in METHODS:
        raise ParameterError(f"unknown MuJoCo method {method!r}; choose from {', '.join(METHODS)}")
    if arm is None:
        arm = MujocoArm(params)
    elif arm.params != params:
        raise ParameterError("the MujocoArm passed as arm= was built from other parameters than params=")
    m, d = arm.model, arm.data
    mujoco.mj_resetData(m, d)
    # never let MuJoCo reset the state behind our back: keep the bad state and raise ourselves
    m.opt.disableflags |= int(mujoco.mjtDisableBit.mjDSBL_AUTORESET)
    x0 = np.asarray(case.x0, float)
    z0 = controller.initial_state()
    n_out = int(round(duration / dt_out)) + 1
    t_eval = np.linspace(0.0, duration, n_out)
    t0 = time.perf_counter()
    # collect MuJoCo's warning texts for the error message (instead of MUJOCO_LOG.TXT in the cwd)
    previous = mujoco.get_mju_user_warning()
    messages: list[str] = []
    mujoco.set_mju_user_warning(messages.append)
    try:
        if method == "radau":
            t, X, Z, info = _run_radau(arm, case, controller, x0, z0, duration, t_eval, rtol, atol, progress)
        else:
            t, X, Z, info = _run_mj_step(arm, case, controller, x0, z0, t_eval, dt_out, dt, integrator)
    except SimulationError as exc:
        if messages:
            raise SimulationError(f"{exc}; MuJoCo said: {messages[0]}") from None
        raise
    finally:
        mujoco.set_mju_user_warning(previous)
    wall = time.perf_counter() - t0
    x_ref = case.reference.values(t)
    current = controller.currents(t, X, Z, x_ref)
    info.update({"method": method, "dt_out": dt_out, "wall_s": wall, "mujoco_version": mujoco.__version__})
    return SimResult(t=t, x=X, x_ref=x_ref, current=current, z=Z, case=case.name, controller=controller.name,
                     engine="mujoco", model=spec.name, params=params, info=info)


def _run_radau(arm, case, controller, x0, z0, duration, t_eval, rtol, atol, progress=None):
    rhs, jac = closed_loop(arm, case, controller)
    rhs = with_progress(rhs, duration, progress)
    q0, v0 = qpos_qvel_from_x(arm, x0)
    y0 = np.concatenate([q0, v0, z0])
    S = arm.S

    def blowup(t, y):
        return BLOWUP - np.max(np.abs(S @ y[:8]))

    blowup.terminal = True
    sol = solve_ivp(rhs, (0.0, duration), y0, method="Radau", jac=jac, t_eval=t_eval, rtol=rtol, atol=atol,
                    events=blowup)
    Y = sol.y.T
    X = Y[:, :8] @ S.T if Y.size else np.zeros((0, 8))
    if sol.status == 1:
        te, ye = float(sol.t_events[0][0]), sol.y_events[0][0]
        raise _fail(arm, te, S @ ye[:8], f"closed loop unstable: |x| exceeded {BLOWUP:g}")
    if sol.status != 0 or not np.all(np.isfinite(Y)):
        tf = float(sol.t[-1]) if sol.t.size else 0.0
        raise _fail(arm, tf, X[-1] if X.size else x0, f"Radau failed: {sol.message}")
    # MuJoCo's own guard: |qacc| > 1e10 or NaN at any evaluated state
    warn = arm.warnings()
    if warn:
        raise _fail(arm, float(sol.t[-1]), X[-1], f"MuJoCo warnings {warn}")
    info = {"solver": "Radau (scipy) on mj_forward", "rtol": rtol, "atol": atol, "nfev": int(sol.nfev),
            "njev": int(sol.njev), "nlu": int(sol.nlu), "warnings": warn}
    return sol.t, X, Y[:, 8:], info


def _run_mj_step(arm, case, controller, x0, z0, t_eval, dt_out, dt, integrator):
    if integrator not in INTEGRATORS:
        raise ParameterError(f"unknown integrator {integrator!r}; choose from {', '.join(INTEGRATORS)}")
    if not (isinstance(dt, (int, float)) and math.isfinite(dt) and dt > 0):
        raise ParameterError(f"dt must be a finite number > 0 [s], got {dt!r}")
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
    arm.set_x(x0)
    d.time = 0.0
    S = arm.S
    ref = case.reference
    cur, zdot = controller.current, controller.state_derivative
    nz = controller.n_states
    z = z0.copy()
    T = np.empty(n_out)
    X = np.empty((n_out, 8))
    Z = np.empty((n_out, nz))
    y = np.empty(8)
    step = mujoco.mj_step
    qpos, qvel, ctrl = d.qpos, d.qvel, d.ctrl
    ci = arm.ctrl_sel
    nsteps = 0
    for k in range(n_out):
        y[:4] = qpos
        y[4:] = qvel
        x = S @ y
        t = t_eval[k]                      # = k * every * dt up to rounding
        T[k], X[k], Z[k] = t, x, z
        if not np.all(np.isfinite(x)) or np.max(np.abs(x)) > BLOWUP:
            raise _fail(arm, t, x, "non-finite or diverging state (|x| > %g)" % BLOWUP)
        warn = arm.warnings()
        if warn:
            raise _fail(arm, t, x, f"MuJoCo warnings {warn}")
        if k == n_out - 1:
            break
        for _ in range(every):
            y[:4] = qpos
            y[4:] = qvel
            x = S @ y
            tt = nsteps * dt
            xr = ref.value(tt)
            ctrl[ci] = cur(tt, x, z, xr)
            if nz:
                z = z + dt * zdot(tt, x, z, xr)
            step(m, d)
            nsteps += 1
    info = {"solver": f"mj_step ({integrator})", "dt": dt, "integrator": integrator, "nsteps": nsteps,
            "warnings": arm.warnings()}
    return T, X, Z, info
