"""Control laws for the arm: the contract (:mod:`.base`), the laws, and one registry.

==================  ===========================================================
module              what
==================  ===========================================================
``base``            :class:`ControlLaw`, the numbered contract engines rely on
``linear``          the paper's ``pd``, ``pd_ff``, ``pid_ff`` (:class:`Controller`)
``gc``              gravity compensation (:class:`GravityCompensation`)
``flat``            stable-inversion tracking (:class:`FlatTracking`)
``voltage``         voltage-driven motor 2 (:class:`VoltageDrive`, :class:`DCMotorParams`)
``saturation``      current limit around any law (:class:`Saturated`)
``drive``           the lab drives: limits, current/voltage mode (:class:`DriveParams`)
``sensors``         encoders, noise, velocity estimate (:class:`Sensors`)
``digital``         the sampled loop around any law (:class:`DigitalLoop`)
``lab``             the lab controller designed within the limits (:class:`LabLaw`)
``registry``        :data:`REGISTRY`, :func:`make_controller`
==================  ===========================================================
"""

from .base import ControlLaw, FormLaw, LawBase, is_control_law
from .digital import DigitalLoop, is_sampled
from .drive import DriveParams
from .lab import LabDesign, LabLaw
from .flat import FlatTracking
from .gc import GravityCompensation
from .linear import FEEDFORWARDS, Controller
from .registry import (EXTRA_CONTROLLERS, PAPER_CONTROLLERS, REGISTRY, Entry, check_compatible,
                       default_controllers, make_controller, motor_applies)
from .saturation import Saturated
from .sensors import Sensors
from .voltage import DCMotorParams, NativeVoltageDrive, VoltageDrive

__all__ = [
    "ControlLaw", "LawBase", "FormLaw", "is_control_law", "Controller", "FEEDFORWARDS", "GravityCompensation",
    "FlatTracking", "Saturated", "DCMotorParams", "VoltageDrive", "NativeVoltageDrive", "REGISTRY", "Entry",
    "PAPER_CONTROLLERS", "EXTRA_CONTROLLERS", "make_controller", "check_compatible", "default_controllers",
    "motor_applies", "DriveParams", "Sensors", "DigitalLoop", "is_sampled", "LabLaw", "LabDesign",
]
