"""flexarm_mj: a two-link flexible-joint arm with DC motors and a rotating unbalanced link (Tusset et al. 2023)."""

from .api import ENGINES, simulate
from .cases import CASES, Case, get_case
from .controllers import CONTROLLERS, Controller, make_controller
from .design import DesignError, design_lqr, linearize, lqr
from .dynamics import CORRECTED, PRINTED, ModelSpec
from .engines.analytic import SimulationError
from .params import VARIANTS, ArmParams, ParameterError, load_params, variant
from .result import NPZ_KEYS, SimResult
from .sources import DCMotorParams

__version__ = "0.1.0"

__all__ = [
    "ArmParams", "ParameterError", "VARIANTS", "variant", "load_params", "ModelSpec", "CORRECTED",
    "PRINTED", "linearize", "lqr", "design_lqr", "DesignError", "Controller", "make_controller",
    "CONTROLLERS", "Case", "CASES", "get_case", "simulate", "ENGINES", "SimResult", "NPZ_KEYS",
    "SimulationError", "DCMotorParams",
]
