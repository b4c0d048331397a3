"""flexarm_mj: a two-link flexible-joint arm with DC motors and a rotating unbalanced link (Tusset et al. 2023)."""

from .analysis.loop import LoopAnalysis, analyze
from .api import ENGINES, simulate
from .cases import CASES, Case, get_case
from .control import EXTRA_CONTROLLERS, REGISTRY, ControlLaw, Controller, make_controller
from .control import PAPER_CONTROLLERS as CONTROLLERS
from .design import design_lqr, linearize, lqr
from .dynamics import CORRECTED, PRINTED, ModelSpec
from .errors import (CliError, DesignError, Interrupted, ParameterError, RenderUnavailable, SimulationError,
                     SolverFailed, StepBudgetExceeded, Terminated)
from .hardware import DCMotorParams
from .ident import IdentResult, LabLog, identify, read_log, write_log
from .params import VARIANTS, ArmParams, load_params, variant
from .result import NPZ_KEYS, SimResult

__version__ = "0.1.0"


__all__ = [
    "ArmParams", "ParameterError", "VARIANTS", "variant", "load_params", "ModelSpec", "CORRECTED",
    "PRINTED", "linearize", "lqr", "design_lqr", "DesignError", "Controller", "ControlLaw", "make_controller",
    "CONTROLLERS", "EXTRA_CONTROLLERS", "REGISTRY", "Case", "CASES", "get_case", "simulate", "ENGINES",
    "SimResult", "NPZ_KEYS", "SimulationError", "RenderUnavailable", "DCMotorParams", "StepBudgetExceeded",
    "SolverFailed", "CliError", "Interrupted", "Terminated", "analyze", "LoopAnalysis",
    "write_log", "read_log", "identify", "IdentResult", "LabLog",
]
