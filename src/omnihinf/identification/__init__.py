"""Identify the robot's parameters from logged poses and torques.

:mod:`.logs` reads and checks logs (CSV, ``trajectory.csv``, ROS 2 bags), :mod:`.fit`
fits mass, inertia and friction (equation-error start, output-error multiple-shooting
fit, standard errors, excitation check), :mod:`.validate` measures a model's prediction
errors on held-out logs, :mod:`.excite` makes excitation references, :mod:`.shooting`
is the batched open-loop prediction they share. ``docs/identify.md`` is the workflow.
"""

from omnihinf.identification.excite import Excitation, excitation_reference
from omnihinf.identification.fit import FIT_KEYS, FitResult, equation_error, fit
from omnihinf.identification.logs import PoseLog, check_log, read_log, split_gaps
from omnihinf.identification.validate import Validation, validate

__all__ = [
    "FIT_KEYS",
    "Excitation",
    "FitResult",
    "PoseLog",
    "Validation",
    "check_log",
    "equation_error",
    "excitation_reference",
    "fit",
    "read_log",
    "split_gaps",
    "validate",
]
