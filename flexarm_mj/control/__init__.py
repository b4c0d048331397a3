"""Control laws for the arm: the contract (:mod:`.base`), the laws, the digital loop, and one registry.

==================  ===========================================================
module              what
==================  ===========================================================
``base``            :class:`ControlLaw`, the numbered contract engines rely on
``linear``          the paper's ``pd``, ``pd_ff``, ``pid_ff`` (:class:`Controller`)
``gc``              gravity compensation (:class:`GravityCompensation`)
``flat``            stable-inversion tracking (:class:`FlatTracking`)
``voltage``         voltage-driven motor 2 (:class:`VoltageDrive`)
``saturation``      current limit around any law (:class:`Saturated`)
``digital``         the sampled loop around any law (:class:`DigitalLoop`)
``lab``             the lab controller designed within the limits (:class:`LabLaw`)
``lab_case3``       the lab controller on case 3: link 1 only, motor 2 on its source
``lab_search``      the lab design search, one for every case (:class:`LabDesign`)
``registry``        :data:`REGISTRY`, :func:`make_controller`
==================  ===========================================================

The hardware the laws act through (drives, sensors, the motors' armature circuit, motor 2's
voltage source) is :mod:`flexarm_mj.hardware`.
"""

from .base import ControlLaw, FormLaw, LawBase, is_control_law
from .digital import DigitalLoop, is_sampled
from .lab import LabLaw
from .lab_search import LabDesign
from .flat import FlatTracking
from .gc import GravityCompensation
from .linear import FEEDFORWARDS, Controller
from .registry import (EXTRA_CONTROLLERS, PAPER_CONTROLLERS, REGISTRY, Entry, check_compatible,
                       default_controllers, make_controller, motor_applies, register)
from .saturation import Saturated
from .voltage import NativeVoltageDrive, VoltageDrive

__all__ = [
    "ControlLaw", "LawBase", "FormLaw", "is_control_law", "Controller", "FEEDFORWARDS", "GravityCompensation",
    "FlatTracking", "Saturated", "VoltageDrive", "NativeVoltageDrive", "REGISTRY", "Entry",
    "PAPER_CONTROLLERS", "EXTRA_CONTROLLERS", "make_controller", "check_compatible", "default_controllers",
    "motor_applies", "register", "DigitalLoop", "is_sampled", "LabLaw", "LabDesign",
]
