"""omnihinf: nonlinear H-infinity control and robust estimation of four-wheel omni robots.

See ``docs/ARCHITECTURE.md`` for the modules and the data flow.
"""

from omnihinf.control import HInfController
from omnihinf.control.tuning import HInfWeights, tune
from omnihinf.errors import (
    ConfigError,
    DependencyNotInstalled,
    FilterError,
    OmniHinfError,
    RiccatiError,
    SimulationError,
)
from omnihinf.model.equations import OmniModel
from omnihinf.model.params import PRESETS, RobotParams
from omnihinf.planning.plan import plan
from omnihinf.protocols import (
    ContractWarning,
    Controller,
    Estimator,
    Plant,
    check_controller,
    check_estimator,
    check_plant,
)
from omnihinf.provenance import package_version
from omnihinf.sim.experiment import RunConfig, run
from omnihinf.sim.metrics import compute_metrics, rmse
from omnihinf.sim.plants import AnalyticPlant
from omnihinf.sim.references import BUILTIN, PATHS, SETPOINTS, CSVPath, get_reference
from omnihinf.sim.simulate import SimResult, simulate

#: The installed distribution's version; the number itself is written once, in pyproject.toml.
__version__ = package_version()

__all__ = [
    "BUILTIN",
    "PATHS",
    "PRESETS",
    "SETPOINTS",
    "AnalyticPlant",
    "CSVPath",
    "ConfigError",
    "ContractWarning",
    "Controller",
    "DependencyNotInstalled",
    "Estimator",
    "FilterError",
    "HInfController",
    "HInfWeights",
    "OmniHinfError",
    "OmniModel",
    "Plant",
    "RiccatiError",
    "RobotParams",
    "RunConfig",
    "SimResult",
    "SimulationError",
    "check_controller",
    "check_estimator",
    "check_plant",
    "compute_metrics",
    "get_reference",
    "plan",
    "rmse",
    "run",
    "simulate",
    "tune",
]
