"""State estimators: the paper's H-infinity Kalman filter (Section 5) and an EKF.

The public names of the filters, one module each: :mod:`omnihinf.estimation.kalman`
(what both share: configuration, the discrete-time model, the prediction),
:mod:`omnihinf.estimation.late` (late measurements), :mod:`omnihinf.estimation.hinf_kf`
(eqs. (64)-(65)), :mod:`omnihinf.estimation.ekf`, and their C backend
:mod:`omnihinf.estimation.core_path`. Each filter class returns, at construction, the
class of the chosen backend (``backend=``): a NumPy class whose state is plain
attributes, or a C class whose state is the compiled core's struct, with the same
public names. :func:`make_estimator` builds one by name with the default tuning.
"""

from __future__ import annotations

from omnihinf.errors import ConfigError
from omnihinf.estimation.discretise import discretise
from omnihinf.estimation.ekf import (
    CoreExtendedKalmanFilter,
    ExtendedKalmanFilter,
    NumpyExtendedKalmanFilter,
)
from omnihinf.estimation.hinf_kf import (
    DEFAULT_THETA,
    REDUCE_MARGIN,
    CoreHInfKalmanFilter,
    HInfKalmanFilter,
    NumpyHInfKalmanFilter,
    theta_bound,
)
from omnihinf.estimation.kalman import FilterStats
from omnihinf.estimation.late import HISTORY
from omnihinf.estimation.tuning import (
    DEFAULT_NOISE,
    default_filter_tuning,
    steady_state_prior,
)
from omnihinf.model.equations import OmniModel

__all__ = [
    "DEFAULT_NOISE",
    "DEFAULT_THETA",
    "ESTIMATORS",
    "HISTORY",
    "REDUCE_MARGIN",
    "CoreExtendedKalmanFilter",
    "CoreHInfKalmanFilter",
    "ExtendedKalmanFilter",
    "FilterStats",
    "HInfKalmanFilter",
    "NumpyExtendedKalmanFilter",
    "NumpyHInfKalmanFilter",
    "default_filter_tuning",
    "discretise",
    "make_estimator",
    "steady_state_prior",
    "theta_bound",
]

ESTIMATORS = ("none", "hinf", "ekf")


def make_estimator(
    kind: str,
    model: OmniModel,
    dt: float,
    noise=DEFAULT_NOISE,
    theta: float = DEFAULT_THETA,
    prediction: str = "linear",
):
    """Build the named estimator with the default tuning.

    Build the named estimator (``"hinf"``, ``"ekf"``; ``"none"`` gives ``None``) with the default
    tuning of :func:`default_filter_tuning` for the given sensor noise.
    """
    if kind not in ESTIMATORS:
        raise ConfigError(f"estimator: unknown estimator {kind!r}; use none, hinf or ekf")
    if kind == "none":
        return None
    Q, R = default_filter_tuning(model.params, dt, noise)
    if kind == "ekf":
        return ExtendedKalmanFilter(model, dt, Q, R, prediction=prediction)
    return HInfKalmanFilter(model, dt, Q, R, prediction=prediction, theta=theta)
