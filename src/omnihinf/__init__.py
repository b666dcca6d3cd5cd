"""omnihinf: nonlinear H-infinity control and robust estimation of four-wheel omni robots.

See ``docs/ARCHITECTURE.md`` for the modules and the data flow.
"""

from .controllers import Controller, HInfController, check_controller
from .errors import ConfigError, FilterError, OmniHinfError, RiccatiError
from .experiments import RunConfig, run
from .metrics import compute_metrics, rmse
from .model import OmniModel
from .params import PRESETS, RobotParams
from .planning import plan
from .plants import AnalyticPlant, Plant
from .simulation import SimResult, simulate
from .trajectories import BUILTIN, PATHS, SETPOINTS, CSVPath, get_reference
from .tuning import HInfWeights, tune

__version__ = "0.1.0"

__all__ = [
    "BUILTIN", "PATHS", "PRESETS", "SETPOINTS", "AnalyticPlant", "CSVPath", "ConfigError",
    "Controller", "FilterError", "HInfController", "HInfWeights", "OmniHinfError",
    "OmniModel", "Plant", "RiccatiError", "RobotParams", "RunConfig", "SimResult",
    "check_controller", "compute_metrics", "get_reference", "plan", "rmse", "run", "simulate",
    "tune",
]
