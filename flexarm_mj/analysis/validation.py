"""Cross-validation of the engines and models, as functions returning data."""

from __future__ import annotations

import numpy as np

from .. import mjcf
from ..cases import get_case
from ..control.voltage import DCMotorParams, NativeVoltageDrive
from ..control import make_controller
from ..engines import mujoco as mj_engine
from ..errors import ParameterError
from ..names import POS
from ..params import ArmParams

__all__ = ["native_dcmotor_check"]


def native_dcmotor_check(params: ArmParams | None = None, motor: DCMotorParams | None = None,
                         duration: float = 20.0) -> dict:
    """Case 3 on MuJoCo twice: motor 2 co-simulated (our circuit, ctrl = current) and as MuJoCo's
    native ``dcmotor`` (ctrl = voltage). Where the models match — L = 0 and no current limit
    (MuJoCo's dcmotor has no drive current limit in this form) — the runs must agree.

    Returns
    -------
    dict
        ``{"cosim": SimResult, "native": SimResult, "max_dtheta": (4,) rad, "mean_speed": (2,) rad/s}``.
    """
    params = params or ArmParams()
    motor = (motor or DCMotorParams()).replace(i_max=1e12)
    if motor.L != 0:
        raise ParameterError("the native dcmotor cross-check needs L = 0")
    case = get_case("case3")
    base = make_controller("voltage", params, motor=motor)
    cosim = mj_engine.run(case, base, params, "corrected", duration)
    native_ctrl = NativeVoltageDrive("voltage", base.K, motor, params, base.design)
    arm = mj_engine.MujocoArm(params, xml=mjcf.arm_xml(params, motor2=motor))
    native = mj_engine.run(case, native_ctrl, params, "corrected", duration, arm=arm)
    # the native run's "current" column holds the voltage; report the armature current instead
    native.current[:, 1] = (np.array([motor.voltage(t) for t in native.t]) - motor.ke * native.x[:, 7]) / motor.R
    late = cosim.t >= 0.5 * duration
    return {"cosim": cosim, "native": native, "max_dtheta": np.max(np.abs(cosim.x[:, POS] - native.x[:, POS]), axis=0),
            "mean_speed": np.array([cosim.x[late, 3].mean(), native.x[late, 3].mean()])}
