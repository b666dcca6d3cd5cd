r"""The extended Kalman filter, on the filters' shared model and prediction.

Update (Joseph form): ``S = C P^- C^T + R``, ``K = P^- C^T S^{-1}``,
``x = x^- + K wrap(y - C x^-)``, ``P = (I - K C) P^- (I - K C)^T + K R K^T``. Prediction
as in :mod:`omnihinf.estimation.kalman`.
"""

from __future__ import annotations

import numpy as np

from omnihinf._backends import arguments
from omnihinf.errors import ConfigError
from omnihinf.estimation.core_path import CoreFilter
from omnihinf.estimation.kalman import _KalmanBase, filter_backend


class ExtendedKalmanFilter(_KalmanBase):
    r"""Extended Kalman filter on the same model and discretisation.

    Update: ``S = C P^- C^T + R``, ``K = P^- C^T S^{-1}``, ``x = x^- + K wrap(y - C x^-)``,
    ``P = (I - K C) P^- (I - K C)^T + K R K^T`` (Joseph form). Prediction as in the
    module docstring; with ``prediction="extended"`` the state is propagated through
    the nonlinear model (the textbook EKF).

    Calling ``ExtendedKalmanFilter(...)`` returns the class of the chosen backend:
    :class:`NumpyExtendedKalmanFilter` (the Joseph form) or, on the compiled core
    (``backend="auto"`` or ``"c"``, an OmniModel, the default ``C`` with the heading
    wrapped), :class:`CoreExtendedKalmanFilter`, whose update is the H-infinity KF
    update with ``theta = 0``, ``P = (inv(P^-) + C^T R^{-1} C)^{-1}`` and ``K = P C^T
    R^{-1}``: the same posterior as the Joseph form in exact arithmetic (the two agree
    to rounding, tested); that filter also runs inside the compiled closed loop
    (``core_filter()``).

    Parameters
    ----------
    model : OmniModel or LinearModel
        The filter's model (nominal parameters).
    dt : float
        Sampling period, s.
    Q : (6, 6) array, optional
        Discrete process-noise covariance per period (default
        :func:`default_filter_tuning`).
    R : (3, 3) array, optional
        Measurement covariance (m^2, m^2, rad^2).
    P0 : (6, 6) array, optional
        Initial covariance (default :meth:`default_P0`).
    C : (m, n) array, optional
        Measurement matrix (default eq. (29)).
    prediction : {"linear", "extended"}
    discretisation : {"zoh", "euler"}
    substeps : int
        RK4 substeps of the extended prediction.
    wrap_index : int or None
        Measurement component that is an angle (default 2, the heading).
    backend : {"auto", "c", "numpy"}
        ``"auto"``: the compiled core when it implements the options, else NumPy.
    """

    name = "ekf"
    # the core's update with theta = 0 is the Kalman update (the C backend reads these)
    theta = 0.0
    on_infeasible = "reduce"
    theta_max = np.inf

    def __new__(cls, *args, **kwargs):
        """Return an instance of the backend's class (class docstring)."""
        if cls is ExtendedKalmanFilter:
            a = arguments(ExtendedKalmanFilter.__init__, args, kwargs)
            chosen = filter_backend(a["backend"], a["model"], a["C"], a["wrap_index"])
            cls = CoreExtendedKalmanFilter if chosen == "c" else NumpyExtendedKalmanFilter
        return super().__new__(cls)

    @property
    def W(self) -> np.ndarray:
        """No H-infinity weight: the zero matrix (the core's update with ``theta = 0``)."""
        return np.zeros((self.n, self.n))

    @W.setter
    def W(self, value) -> None:
        raise ConfigError("W: the EKF has no H-infinity weight; use HInfKalmanFilter")

    def _correct(self, z: np.ndarray) -> None:
        nu = self.innovation(z)
        self.x_post, self.P_post, self.K = _py_ekf_update(self.P, self.x_prior, nu, self.C, self.R)
        self.y = nu


class NumpyExtendedKalmanFilter(ExtendedKalmanFilter):
    """The EKF in NumPy (the Joseph form); its state plain attributes."""

    backend = "numpy"


class CoreExtendedKalmanFilter(CoreFilter, ExtendedKalmanFilter):
    """The EKF in the compiled core (:mod:`omnihinf.estimation.core_path`)."""

    def __init__(self, *args, **kwargs) -> None:
        a = arguments(ExtendedKalmanFilter.__init__, args, kwargs)
        filter_backend("c", a["model"], a["C"], a["wrap_index"])
        super().__init__(*args, **kwargs)


def _py_ekf_update(P, x_prior, nu, C, R):
    n = P.shape[0]
    PCt = P @ C.T
    S = C @ PCt + R
    K = PCt @ np.linalg.inv(S)
    IKC = np.eye(n) - K @ C
    Pp = IKC @ P @ IKC.T + K @ R @ K.T
    Pp = 0.5 * (Pp + Pp.T)
    return x_prior + K @ nu, Pp, K
