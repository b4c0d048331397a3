"""The one map between the paper's state x and MuJoCo's qpos/qvel, by joint name.

The MJCF arm (:mod:`flexarm_mj.model.mjcf`) has one hinge per rotor and one per transmission::

    motor1_joint  θM1             (rotor 1, from the world)
    link1_joint   θ1 − θM1        (spring deflection of transmission 1)
    motor2_joint  θM2             (rotor 2, relative to link 1, as the paper's θM2)
    link2_joint   θ2 − θM2        (spring deflection of transmission 2)

so θk = q[motork_joint] + q[linkk_joint] and θMk = q[motork_joint], and the same for the
velocities. The map is linear and is written once here (:data:`JOINT_SUM`); the MuJoCo engine, the
renderer and the MJCF keyframes all use it. Addresses are looked up by name, so it works for any
compiled model holding these joints (the arm alone, the scene, a scene with more bodies: the other
coordinates keep the model's ``qpos0`` and zero velocity).

State x (:mod:`flexarm_mj.names`): [θ1, θ̇1, θ2, θ̇2, θM1, θ̇M1, θM2, θ̇M2] [rad, rad/s].
"""

from __future__ import annotations

from typing import Mapping

import numpy as np

from flexarm_mj.errors import ParameterError
from flexarm_mj.names import POS, VEL

__all__ = ["JOINTS", "JOINT_SUM", "StateMap", "GENERATED"]

#: Joint names of the arm (the API of the MJCF files), in the order the generator writes them.
JOINTS = ("motor1_joint", "link1_joint", "motor2_joint", "link2_joint")
#: Each paper angle [θ1, θ2, θM1, θM2] (x1, x3, x5, x7) as a sum of joint coordinates; the
#: velocities (x2, x4, x6, x8) are the same sums of joint velocities.
JOINT_SUM = (("motor1_joint", "link1_joint"), ("motor2_joint", "link2_joint"), ("motor1_joint",), ("motor2_joint",))


class StateMap:
    """x ↔ (qpos, qvel) for a model whose arm joints sit at the given addresses.

    Parameters
    ----------
    qadr, vadr : mapping str → int
        qpos and qvel address of each joint of :data:`JOINTS` (one coordinate each: hinges).
    nq, nv : int
        Sizes of the model's qpos and qvel (≥ 4; other coordinates are left alone).
    qpos0 : array_like, shape (nq,), optional
        Values of the non-arm qpos entries when a qpos is built from x (default zeros).

    Attributes
    ----------
    S : ndarray, shape (8, nq + nv)
        x = S @ [qpos, qvel].
    S_inv : ndarray, shape (nq + nv, 8)
        The arm entries of [qpos, qvel] = S_inv @ x (a right inverse: S @ S_inv = I₈); equal to
        inv(S) when the model has only the arm's joints.
    T : ndarray, shape (4, nq)
        [θ1, θ2, θM1, θM2] = T @ qpos.
    """

    def __init__(self, qadr: Mapping[str, int], vadr: Mapping[str, int], nq: int, nv: int, qpos0=None) -> None:
        missing = [n for n in JOINTS if n not in qadr or n not in vadr]
        if missing:
            raise ParameterError(f"the model has no joint(s) {', '.join(missing)} (names of flexarm_mj.model.mjcf.JOINTS)")
        self.qadr = {n: int(qadr[n]) for n in JOINTS}
        self.vadr = {n: int(vadr[n]) for n in JOINTS}
        self.nq, self.nv = int(nq), int(nv)
        self.qpos0 = np.zeros(self.nq) if qpos0 is None else np.array(qpos0, float).reshape(self.nq)
        T = np.zeros((4, self.nq))
        Tv = np.zeros((4, self.nv))
        for row, joints in enumerate(JOINT_SUM):
            for n in joints:
                T[row, self.qadr[n]] = 1.0
                Tv[row, self.vadr[n]] = 1.0
        self.T = T
        S = np.zeros((8, self.nq + self.nv))
        S[POS, : self.nq] = T
        S[VEL, self.nq:] = Tv
        self.S = S
        # right inverse on the arm's own coordinates (4 positions + 4 velocities, invertible)
        cols = [self.qadr[n] for n in JOINTS] + [self.nq + self.vadr[n] for n in JOINTS]
        S_inv = np.zeros((self.nq + self.nv, 8))
        S_inv[cols] = np.linalg.inv(S[:, cols])
        self.S_inv = S_inv
        self._rest = np.zeros(self.nq + self.nv)
        self._rest[: self.nq] = self.qpos0
        self._rest[cols] = 0.0

    @classmethod
    def from_model(cls, model) -> "StateMap":
        """The map of a compiled ``mujoco.MjModel`` (addresses looked up by joint name).

        Raises
        ------
        ParameterError
            If a joint of :data:`JOINTS` is missing or is not a hinge.
        """
        import mujoco

        qadr, vadr = {}, {}
        for n in JOINTS:
            jid = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_JOINT, n)
            if jid < 0:
                continue
            if int(model.jnt_type[jid]) != int(mujoco.mjtJoint.mjJNT_HINGE):
                raise ParameterError(f"joint {n!r} must be a hinge")
            qadr[n], vadr[n] = int(model.jnt_qposadr[jid]), int(model.jnt_dofadr[jid])
        return cls(qadr, vadr, model.nq, model.nv, model.qpos0)

    # -- x from MuJoCo ---------------------------------------------------------------------------
    def x(self, qpos, qvel) -> np.ndarray:
        """The paper's x from qpos (nq,) or (N, nq) [rad] and qvel (nv,) or (N, nv) [rad/s].

        Returns
        -------
        ndarray, shape (8,) or (N, 8)
            [θ1, θ̇1, θ2, θ̇2, θM1, θ̇M1, θM2, θ̇M2] [rad, rad/s].
        """
        y = np.concatenate([np.asarray(qpos, float), np.asarray(qvel, float)], axis=-1)
        return y @ self.S.T

    def angles(self, qpos) -> np.ndarray:
        """[θ1, θ2, θM1, θM2] (4,) or (N, 4) [rad] from qpos (nq,) or (N, nq) [rad]."""
        return np.asarray(qpos, float) @ self.T.T

    # -- MuJoCo from x ---------------------------------------------------------------------------
    def qpos_qvel(self, x) -> tuple[np.ndarray, np.ndarray]:
        """(qpos, qvel) for x (8,) or (N, 8) [rad, rad/s]: shapes (nq,), (nv,) or (N, nq), (N, nv).

        Coordinates of other joints take ``qpos0`` and zero velocity.
        """
        y = np.asarray(x, float) @ self.S_inv.T + self._rest
        return y[..., : self.nq], y[..., self.nq:]

    def qpos(self, x) -> np.ndarray:
        """qpos (nq,) or (N, nq) [rad] for x (8,) or (N, 8) (only its angles are used)."""
        return self.qpos_qvel(x)[0]


#: The map of the generated arm file (:func:`flexarm_mj.model.mjcf.arm_xml`): the joints of
#: :data:`JOINTS` in order at qpos/qvel addresses 0…3 (used to write its keyframes).
GENERATED = StateMap({n: i for i, n in enumerate(JOINTS)}, {n: i for i, n in enumerate(JOINTS)}, 4, 4)
