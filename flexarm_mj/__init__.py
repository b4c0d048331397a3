"""flexarm_mj: a two-link flexible-joint arm with DC motors and a rotating unbalanced link (Tusset et al. 2023).

The public names (:data:`__all__`) are imported on first use (PEP 562 ``__getattr__``): importing
the package costs almost nothing, so that the command-line tools install their signal and error
boundary (:mod:`flexarm_mj.cli.boundary`) and print ``--help`` before SciPy, CasADi or MuJoCo
load. ``from flexarm_mj import simulate`` and ``flexarm_mj.simulate`` work as with eager imports;
a submodule (``flexarm_mj.control``) is imported when its attribute is first read.
"""

from __future__ import annotations

import importlib

__version__ = "0.1.0"

#: Public name → the module that defines it (and the name there, when it differs).
_EXPORTS = {
    "LoopAnalysis": "analysis.loop", "analyze": "analysis.loop",
    "ENGINES": "api", "simulate": "api",
    "CASES": "model.cases", "Case": "model.cases", "get_case": "model.cases",
    "EXTRA_CONTROLLERS": "control", "REGISTRY": "control", "ControlLaw": "control", "Controller": "control",
    "make_controller": "control", "CONTROLLERS": ("control", "PAPER_CONTROLLERS"),
    "design_lqr": "control.design", "linearize": "control.design", "lqr": "control.design",
    "CORRECTED": "model.dynamics", "PRINTED": "model.dynamics", "ModelSpec": "model.dynamics",
    "CliError": "errors", "DesignError": "errors", "Interrupted": "errors", "ParameterError": "errors",
    "RenderUnavailable": "errors", "SimulationError": "errors", "SolverFailed": "errors",
    "StepBudgetExceeded": "errors", "Terminated": "errors", "IncompleteSweep": "errors",
    "DCMotorParams": "hardware",
    "VARIANTS": "model.params", "ArmParams": "model.params", "load_params": "model.params", "variant": "model.params",
    "NPZ_KEYS": "model.result", "SimResult": "model.result",
    "write_log": "ident", "read_log": "ident", "identify": "ident", "IdentResult": "ident", "LabLog": "ident",
}

__all__ = [
    "ArmParams", "ParameterError", "VARIANTS", "variant", "load_params", "ModelSpec", "CORRECTED",
    "PRINTED", "linearize", "lqr", "design_lqr", "DesignError", "Controller", "ControlLaw", "make_controller",
    "CONTROLLERS", "EXTRA_CONTROLLERS", "REGISTRY", "Case", "CASES", "get_case", "simulate", "ENGINES",
    "SimResult", "NPZ_KEYS", "SimulationError", "RenderUnavailable", "DCMotorParams", "StepBudgetExceeded",
    "SolverFailed", "CliError", "Interrupted", "Terminated", "IncompleteSweep", "analyze", "LoopAnalysis",
    "write_log", "read_log", "identify", "IdentResult", "LabLog",
]


def __getattr__(name: str):
    """A public name from its module, or a submodule, imported on first use (then cached)."""
    where = _EXPORTS.get(name)
    if where is not None:
        module, attr = where if isinstance(where, tuple) else (where, name)
        value = getattr(importlib.import_module(f".{module}", __name__), attr)
        globals()[name] = value
        return value
    if not name.startswith("__"):
        try:
            return importlib.import_module(f".{name}", __name__)
        except ModuleNotFoundError as exc:
            if exc.name != f"{__name__}.{name}":
                raise
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")


def __dir__():
    return sorted({*globals(), *__all__})
