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
``registry``        :data:`REGISTRY` (each law's :class:`Entry`, its options declared as
                    :class:`Option`), :func:`make_controller`
``design``          the linearisation and the LQR designs (:func:`design_lqr`)
==================  ===========================================================

The hardware the laws act through (drives, sensors, the motors' armature circuit, motor 2's
voltage source) is :mod:`flexarm_mj.hardware`.
"""

from __future__ import annotations

import importlib

#: Public name → the submodule that defines it (imported on first use, PEP 562: importing
#: :mod:`.registry` or :mod:`.design` alone does not load every law).
_EXPORTS = {
    "ControlLaw": "base", "FormLaw": "base", "LawBase": "base", "is_control_law": "base",
    "DigitalLoop": "digital", "is_sampled": "digital", "LabLaw": "lab", "LabDesign": "lab_search",
    "FlatTracking": "flat", "GravityCompensation": "gc", "FEEDFORWARDS": "linear", "Controller": "linear",
    "EXTRA_CONTROLLERS": "registry", "PAPER_CONTROLLERS": "registry", "REGISTRY": "registry",
    "Entry": "registry", "Option": "registry", "check_compatible": "registry", "default_controllers": "registry",
    "make_controller": "registry", "motor_applies": "registry", "register": "registry",
    "Saturated": "saturation", "NativeVoltageDrive": "voltage", "VoltageDrive": "voltage",
}

__all__ = [
    "ControlLaw", "LawBase", "FormLaw", "is_control_law", "Controller", "FEEDFORWARDS", "GravityCompensation",
    "FlatTracking", "Saturated", "VoltageDrive", "NativeVoltageDrive", "REGISTRY", "Entry",
    "Option", "PAPER_CONTROLLERS", "EXTRA_CONTROLLERS", "make_controller", "check_compatible", "default_controllers",
    "motor_applies", "register", "DigitalLoop", "is_sampled", "LabLaw", "LabDesign",
]


def __getattr__(name: str):
    """A public name from its submodule, or a submodule, imported on first use (then cached)."""
    where = _EXPORTS.get(name)
    if where is not None:
        value = getattr(importlib.import_module(f".{where}", __name__), name)
        globals()[name] = value
        return value
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")


def __dir__():
    return sorted({*globals(), *__all__})
