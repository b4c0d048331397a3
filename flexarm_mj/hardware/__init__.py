"""The arm's hardware beside the control laws: the motors' armature circuit, the drives, the sensors.

============  ======================================================================================
module        what
============  ======================================================================================
``armature``  the armature circuit V = R i + L di/dt + ke ω (:class:`Armature`), :func:`steady_speed`
``drive``     the lab drives: limits, current/voltage mode, the current loop (:class:`DriveParams`,
              :class:`SplitDrive`, :class:`Hold`)
``motor``     motor 2 on a voltage source, V(t) a ramp or a profile (:class:`DCMotorParams`)
``sensors``   encoders, noise, velocity estimate (:class:`Sensors`)
============  ======================================================================================

The control laws (:mod:`flexarm_mj.control`) read the sensors and command the drives; nothing
here depends on a law.
"""

from flexarm_mj.hardware.armature import Armature, steady_speed
from flexarm_mj.hardware.drive import DRIVE_MODES, DriveParams, Hold, SplitDrive, lag_mean
from flexarm_mj.hardware.motor import DCMotorParams, check_profile
from flexarm_mj.hardware.sensors import DEFAULT_COUNTS, DEFAULT_CUTOFF, Sensors

__all__ = ["Armature", "steady_speed", "DriveParams", "SplitDrive", "Hold", "DRIVE_MODES", "lag_mean",
           "DCMotorParams", "check_profile", "Sensors", "DEFAULT_COUNTS", "DEFAULT_CUTOFF"]
