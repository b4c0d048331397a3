"""The compiled MuJoCo arm: model and data, addresses by name, the state map, mass matrix, the
forward-dynamics Jacobian and MuJoCo's warnings. The closed-loop drivers are in
:mod:`flexarm_mj.engines.mujoco`.
"""

from __future__ import annotations

import contextlib
import ctypes
import weakref

import mujoco
import numpy as np

from flexarm_mj.model import mjcf
from flexarm_mj.errors import ParameterError, SimulationError
from flexarm_mj.model.arm_terms import coulomb_terms, has_coulomb
from flexarm_mj.model.forms import MATH
from flexarm_mj.model.params import ArmParams
from flexarm_mj.model.statemap import StateMap

__all__ = ["MujocoArm", "x_from_qpos_qvel", "qpos_qvel_from_x", "WARNINGS", "INTEGRATORS", "mujoco_messages", "prepare_arm",
           "configure_drive", "coulomb_passive"]

#: MuJoCo's integrators by name (``mj_step`` methods of both MuJoCo drivers).
INTEGRATORS = {"euler": mujoco.mjtIntegrator.mjINT_EULER, "implicit": mujoco.mjtIntegrator.mjINT_IMPLICIT,
               "implicitfast": mujoco.mjtIntegrator.mjINT_IMPLICITFAST, "rk4": mujoco.mjtIntegrator.mjINT_RK4}

#: MuJoCo's warning index → name (``mjWARN_BADQACC``, ...).
WARNINGS = {int(getattr(mujoco.mjtWarning, n)): n for n in dir(mujoco.mjtWarning) if n.startswith("mjWARN_")}


#: The arms with Coulomb friction, by the address of their ``mjModel`` (weakly held: an arm that is
#: gone drops out, and with the last one the callback is removed).
_COULOMB_ARMS: "weakref.WeakValueDictionary[int, MujocoArm]" = weakref.WeakValueDictionary()
_CALLBACK_TYPE = ctypes.CFUNCTYPE(None, ctypes.c_void_p, ctypes.c_void_p)


def coulomb_passive(m_address: int, d_address: int) -> None:
    """MuJoCo's passive-force callback (``mjcb_passive``): the link joints' Coulomb friction of an arm.

    MuJoCo's own ``frictionloss`` is a dry-friction *constraint* (solved with the other
    constraints, soft by ``solreffriction``), not the analytic model's smooth torque; so the torque
    of :func:`flexarm_mj.model.arm_terms.coulomb_terms`, the same formula and ω_ε as the analytic
    engine's, is added to ``qfrc_passive`` here, at every evaluation of the passive forces (each
    ``mj_forward``, each stage of ``mj_step``'s integrators, the finite differences of
    :meth:`MujocoArm.forward_jacobian`), from the ``qvel`` of that evaluation: θ̇ = T q̇ (the state
    map's rows of θ1, θ2), qfrc += Tᵀ τf (the same power τf·θ̇). MuJoCo's implicit integrators do
    not differentiate a callback's force: in ``mj_step`` the friction is explicit (its slope fc/ω_ε
    acts like a damping the step must resolve).

    Installed process-wide (MuJoCo has one such callback) while an arm with fc1 or fc2 > 0 exists,
    as a C function pointer (``ctypes``): MuJoCo passes the raw ``mjModel*``/``mjData*``, which the
    Python bindings could not wrap for the models MuJoCo's compiler makes internally. It acts only
    on the arm's own ``(model, data)`` pair of such an arm; every other model, and an arm with fc = 0,
    is computed exactly as without it (it costs ~5 µs a call to other models while installed).
    """
    arm = _COULOMB_ARMS.get(m_address)
    if arm is None or arm.data._address != d_address:
        return
    d = arm.data
    v = d.qvel
    T = arm._link_rows
    f1, f2 = coulomb_terms(float(T[0] @ v), float(T[1] @ v), arm.params, MATH)
    d.qfrc_passive[:] += T[0] * f1 + T[1] * f2


_CALLBACK = _CALLBACK_TYPE(coulomb_passive)


def _register_coulomb(arm: "MujocoArm") -> None:
    current = mujoco.get_mjcb_passive()
    if current is not None and current is not _CALLBACK:
        raise SimulationError("MuJoCo's passive-force callback (mjcb_passive) is set by someone else; the arm's "
                              "Coulomb friction (fc1, fc2 > 0) needs it")
    key = arm.model._address
    _COULOMB_ARMS[key] = arm
    weakref.finalize(arm, _unregister_coulomb, key)
    if current is None:
        mujoco.set_mjcb_passive(_CALLBACK)


def _unregister_coulomb(key: int) -> None:
    _COULOMB_ARMS.pop(key, None)
    if not len(_COULOMB_ARMS) and mujoco.get_mjcb_passive() is _CALLBACK:
        mujoco.set_mjcb_passive(None)


class MujocoArm:
    """The compiled arm: a ``(model, data)`` pair with every quantity looked up by name.

    Contacts are disabled in ``model.opt`` (the arm has no collision geometry); timestep and
    integrator keep MuJoCo's defaults until :func:`flexarm_mj.engines.mujoco.run` sets them for
    ``mj_step``.

    Parameters
    ----------
    params : ArmParams, optional
        Parameters the MJCF is generated from (:func:`flexarm_mj.model.mjcf.arm_xml`); default Table 1.
    xml : str, optional
        MJCF text to compile instead (must use the names of :mod:`flexarm_mj.model.mjcf`).
    assets : dict, optional
        Files the MJCF includes, name → bytes (the viewer's ``scene.xml`` includes the arm file).
    current_loop : float, optional
        Bandwidth f [Hz] of a first-order current loop given to the motor actuators as MuJoCo's
        exact filter dynamics (``dyntype="filterexact"``, τ = 1/(2π f); the force follows the
        activation, not ``ctrl``): the compiled lab loop's drive (:mod:`flexarm_mj.engines.compiled_mujoco`).
        Default None: ``ctrl`` is the current.

    The link joints' Coulomb friction (``params.fc1``, ``fc2`` > 0) is not in the MJCF: it is added
    to the passive forces by :func:`coulomb_passive` (MuJoCo's ``mjcb_passive``).

    Attributes
    ----------
    model, data : mujoco.MjModel, mujoco.MjData
    statemap : StateMap
        x ↔ (qpos, qvel) by joint name (:mod:`flexarm_mj.model.statemap`).
    qadr, vadr : dict[str, int]
        qpos / qvel address of each joint of :data:`flexarm_mj.model.mjcf.JOINTS`.
    S : ndarray, shape (8, nq + nv)
        x = S @ [qpos, qvel] (``statemap.S``).
    S_inv : ndarray, shape (nq + nv, 8)
        [qpos, qvel] = S_inv @ x.
    ctrl_idx : ndarray, shape (2,)
        ``ctrl`` indices of the currents u = [i1, i2] (actuators motor1, motor2).
    B_gen : ndarray, shape (nv, 2)
        Generalized force per ampere of u [N m/A]: the gear kt on each motor dof.
    """

    def __init__(self, params: ArmParams | None = None, xml: str | None = None, assets: dict | None = None,
                 current_loop: float | None = None) -> None:
        self.params = params or ArmParams()
        self.current_loop = current_loop
        text = xml if xml is not None else mjcf.arm_xml(self.params)
        try:
            if current_loop is None:
                self.model = mujoco.MjModel.from_xml_string(text, assets or {})
            else:
                spec = mujoco.MjSpec.from_string(text, include=assets or None)
                for name in mjcf.ACTUATORS:
                    a = spec.actuator(name)
                    a.dyntype = mujoco.mjtDyn.mjDYN_FILTEREXACT
                    a.dynprm[0] = 1.0 / (2.0 * np.pi * float(current_loop))
                self.model = spec.compile()
        except ValueError as exc:   # MuJoCo's compiler refused the model
            raise ParameterError(f"MuJoCo cannot compile the arm for these parameters: {' '.join(str(exc).split())}") \
                from None
        self.data = mujoco.MjData(self.model)
        m = self.model
        if (m.nq, m.nv) != (4, 4):
            raise ParameterError(f"the arm model must have 4 hinge joints, got nq={m.nq}, nv={m.nv}")
        # the arm has no collision geometry (contype 0): skip collision detection. The MJCF files
        # leave simulator choices to the scene; the engine sets them (flexarm_mj.engines.mujoco)
        m.opt.disableflags |= int(mujoco.mjtDisableBit.mjDSBL_CONTACT)
        self.statemap = StateMap.from_model(m)
        self.qadr, self.vadr = self.statemap.qadr, self.statemap.vadr
        self.S, self.S_inv = self.statemap.S, self.statemap.S_inv
        self.act = {n: int(m.actuator(n).id) for n in mjcf.ACTUATORS}
        self.ctrl_idx = np.array([self.act[n] for n in mjcf.ACTUATORS])
        # the same selection as a slice when the actuators are in order (faster in the hot loops)
        self.ctrl_sel = slice(0, 2) if list(self.ctrl_idx) == [0, 1] and m.nu == 2 else self.ctrl_idx
        self.B_gen = np.zeros((m.nv, 2))
        for j, n in enumerate(mjcf.ACTUATORS):
            joint = f"motor{j + 1}_joint"
            if m.actuator(n).trnid[0] != m.joint(joint).id:
                raise ParameterError(f"actuator {n!r} must drive joint {joint}")
            self.B_gen[self.vadr[joint], j] = m.actuator(n).gear[0]
        if has_coulomb(self.params):        # the link joints' Coulomb friction: coulomb_passive
            self._link_rows = np.array(self.statemap.T[:2], float)
            _register_coulomb(self)

    # -- state mapping ---------------------------------------------------------------------------
    def x(self) -> np.ndarray:
        """The paper's state x (8,) [rad, rad/s] of the current ``data``."""
        return self.statemap.x(self.data.qpos, self.data.qvel)

    def set_x(self, x: np.ndarray) -> None:
        """Write the paper's state x (8,) [rad, rad/s] into ``data.qpos``/``data.qvel``."""
        self.data.qpos[:], self.data.qvel[:] = self.statemap.qpos_qvel(x)

    def set_current(self, u: np.ndarray) -> None:
        """Motor currents u = [i1, i2] [A], shape (2,) (``ctrl`` of actuators motor1, motor2)."""
        self.data.ctrl[self.ctrl_sel] = u

    # -- dynamics --------------------------------------------------------------------------------
    def qacc(self, qpos: np.ndarray, qvel: np.ndarray, u: np.ndarray) -> np.ndarray:
        """MuJoCo's forward dynamics (mj_forward): qacc (nv,) [rad/s²] for qpos (nq,) [rad],
        qvel (nv,) [rad/s], currents u (2,) [A]."""
        d = self.data
        d.qpos[:] = qpos
        d.qvel[:] = qvel
        d.ctrl[self.ctrl_sel] = u
        mujoco.mj_forward(self.model, d)
        return d.qacc.copy()

    def mass_matrix(self) -> np.ndarray:
        """Dense joint-space inertia of the current ``data`` (call mj_forward first), (nv, nv) [kg m²]."""
        M = np.zeros((self.model.nv, self.model.nv))
        mujoco.mj_fullM(self.model, self.data, M)
        return M

    def mass_matrix_x(self) -> np.ndarray:
        """Mass matrix in the paper's coordinates [θ1, θ2, θM1, θM2], (4, 4) [kg m²]:
        blockdiag(M(θ2), J I) for the paper's model."""
        Ti = np.linalg.inv(self.statemap.T)          # [θ1, θ2, θM1, θM2] = T q
        return Ti.T @ self.mass_matrix() @ Ti

    #: Relative step of :meth:`forward_jacobian`'s central differences: h_j = FD_STEP · (1 + |y_j|).
    FD_STEP = 3e-4

    def forward_jacobian(self) -> tuple[np.ndarray, np.ndarray]:
        """∂qacc/∂[qpos, qvel] (nv, nq+nv) [1/s², 1/s] by central differences and ∂qacc/∂u (nv, 2)
        [rad/(s² A)] exactly.

        Evaluated at the state and control currently in ``data`` (restored on return). The step of
        each variable y_j is scaled to it, h_j = :attr:`FD_STEP` · (1 + |y_j|): the error of a
        central difference is O(h²) (zero in qvel, in which qacc is quadratic) plus rounding
        ~ ε|qacc|/h, and the measured optimum against the analytic Jacobian is near h = 3e-4
        (1e-4: 2× larger errors, 3e-3: 10× larger). Over 300 random states (|x| ≤ 2, |u| ≤ 50 A) the
        worst error is 0.35 of the tolerance 1e-6·|A| + 1e-7·max|A| of ``tests/test_mujoco.py``;
        the former forward differences (h = 1e-7 in qpos, 1e-6 in qvel) were rounding-dominated,
        up to 1.3e3 times that tolerance (296 of 300 states beyond it). The control
        derivative is M⁻¹·B (qacc is affine in ctrl: the motors' gear kt is constant).
        """
        m, d = self.model, self.data
        nq, nv = m.nq, m.nv
        q0, v0 = d.qpos.copy(), d.qvel.copy()
        D = np.empty((nv, nq + nv))
        for j in range(nq):
            h = self.FD_STEP * (1.0 + abs(q0[j]))
            d.qpos[j] = q0[j] + h
            mujoco.mj_forward(m, d)
            a_plus = d.qacc.copy()
            d.qpos[j] = q0[j] - h
            mujoco.mj_forward(m, d)
            D[:, j] = (a_plus - d.qacc) / (2.0 * h)
            d.qpos[j] = q0[j]
        mujoco.mj_forward(m, d)
        for j in range(nv):
            h = self.FD_STEP * (1.0 + abs(v0[j]))
            d.qvel[j] = v0[j] + h
            mujoco.mj_forwardSkip(m, d, mujoco.mjtStage.mjSTAGE_POS, 1)
            a_plus = d.qacc.copy()
            d.qvel[j] = v0[j] - h
            mujoco.mj_forwardSkip(m, d, mujoco.mjtStage.mjSTAGE_POS, 1)
            D[:, nq + j] = (a_plus - d.qacc) / (2.0 * h)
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
        return {name: int(self.data.warning[i].number) for i, name in WARNINGS.items()
                if self.data.warning[i].number}


def x_from_qpos_qvel(arm: MujocoArm, qpos: np.ndarray, qvel: np.ndarray) -> np.ndarray:
    """The paper's x (8,) or (N, 8) [rad, rad/s] from qpos, qvel (4,) or (N, 4): ``arm.statemap.x``."""
    return arm.statemap.x(qpos, qvel)


def qpos_qvel_from_x(arm: MujocoArm, x: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Inverse of :func:`x_from_qpos_qvel`: x (8,) or (N, 8) → (qpos, qvel), each (4,) or (N, 4)."""
    return arm.statemap.qpos_qvel(x)


@contextlib.contextmanager
def mujoco_messages():
    """Collect MuJoCo's warning texts inside the block (instead of MUJOCO_LOG.TXT in the cwd) and add
    the first one to a :class:`SimulationError` raised there; the previous handler is restored."""
    previous = mujoco.get_mju_user_warning()
    messages: list[str] = []
    mujoco.set_mju_user_warning(messages.append)
    try:
        yield messages
    except SimulationError as exc:
        if messages:
            raise SimulationError(f"{exc}; MuJoCo said: {messages[0]}") from None
        raise
    finally:
        mujoco.set_mju_user_warning(previous)


def prepare_arm(params: ArmParams, arm: "MujocoArm | None" = None) -> "MujocoArm":
    """The arm a run uses: ``arm`` (checked to be built from ``params``) or a new one, reset, with
    MuJoCo's auto-reset disabled (a bad state is kept and reported, never silently reset) and no
    collision detection (the arm has no collision geometry)."""
    if arm is None:
        arm = MujocoArm(params)
    elif arm.params != params:
        raise ParameterError("the MujocoArm passed as arm= was built from other parameters than params=")
    mujoco.mj_resetData(arm.model, arm.data)
    arm.model.opt.disableflags |= int(mujoco.mjtDisableBit.mjDSBL_AUTORESET) | int(mujoco.mjtDisableBit.mjDSBL_CONTACT)
    return arm


def configure_drive(arm: "MujocoArm", drive) -> np.ndarray:
    """Set the motor actuators of ``arm`` to the drive's modes and limits.

    Current mode: ``ctrl`` is the held current [A] (``ctrlrange`` and ``forcerange`` ±i_max).
    Voltage mode: ``ctrl`` is the held voltage [V] (``ctrlrange`` ±V_max) with the affine actuator
    i = V/R − ke θ̇M/R (gain 1/R, velocity bias −ke/(R kt) on the actuator velocity kt θ̇M,
    implicit in implicitfast) and ``forcerange`` ±i_max. ``drive`` gives per motor
    ``drive.actuators()``. Returns the scale (2,) from a hold's ``i0`` [A] to ``ctrl``: 1 (current)
    or R [Ω] (voltage: ctrl = R i0 = V).
    """
    m = arm.model
    scale = np.ones(2)
    for k, (a, (mode, R, ke, i_max, V_max)) in enumerate(zip(arm.ctrl_idx, drive.actuators())):
        kt = float(m.actuator_gear[a, 0])
        m.actuator_ctrllimited[a] = 1
        m.actuator_forcelimited[a] = 1
        m.actuator_forcerange[a] = (-i_max, i_max)
        m.actuator_gainprm[a, :] = 0.0
        m.actuator_biasprm[a, :] = 0.0
        m.actuator_gaintype[a] = mujoco.mjtGain.mjGAIN_FIXED
        if mode == "current":
            m.actuator_gainprm[a, 0] = 1.0
            m.actuator_biastype[a] = mujoco.mjtBias.mjBIAS_NONE
            m.actuator_ctrlrange[a] = (-i_max, i_max)
        else:
            m.actuator_gainprm[a, 0] = 1.0 / R
            m.actuator_biastype[a] = mujoco.mjtBias.mjBIAS_AFFINE
            m.actuator_biasprm[a, 2] = -ke / (R * kt)
            m.actuator_ctrlrange[a] = (-V_max, V_max)
            scale[k] = R
    return scale
