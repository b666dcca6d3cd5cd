r"""Default tuning of the filters: process and measurement noise, the start covariance.

:func:`default_filter_tuning` gives ``(Q, R)`` for a robot, period and sensor;
:func:`steady_state_prior` the Kalman steady-state prior at rest (the filters' default
``P0``) and :func:`steady_state_weight` the H-infinity filter's default ``W``.
"""

from __future__ import annotations

import numpy as np
from scipy.linalg import solve_discrete_are

from omnihinf._validation import as_array, as_positive
from omnihinf.estimation.discretise import _jacobians, discretise
from omnihinf.model.params import RobotParams

#: Default measurement noise (position std in m, heading std in rad).
DEFAULT_NOISE = (2e-3, 2e-3)
#: Default white-acceleration densities of the filters' process noise, as fractions
#: of the robot's peak linear / angular acceleration (see :func:`default_filter_tuning`).
DEFAULT_ACCEL_FRACTION = 0.02


def default_filter_tuning(
    params: RobotParams,
    dt: float,
    noise=DEFAULT_NOISE,
    accel_fraction: float = DEFAULT_ACCEL_FRACTION,
    min_std: float = 1e-4,
) -> tuple[np.ndarray, np.ndarray]:
    r"""Default ``(Q, R)`` of the filters for a robot, period and sensor noise.

    ``R = diag(sp^2, sp^2, sh^2)`` with the sensor's standard deviations ``(sp, sh)``
    (each at least ``min_std``, so that ``R`` is invertible for a noiseless sensor).

    ``Q`` models an unknown acceleration held over each period (piecewise-constant
    white acceleration) with standard deviation ``sa = accel_fraction * a_max`` on x and
    y (``a_max = 2 I u_max / (r M)``, m/s^2, two wheels pushing) and ``sw =
    accel_fraction * alpha_max`` on the heading (``alpha_max = 4 d I u_max / (r J)``,
    rad/s^2); per axis

    .. math:: Q_{axis} = \sigma^2 \begin{bmatrix} dt^4/4 & dt^3/2 \\ dt^3/2 & dt^2
              \end{bmatrix}.
    """
    dt = as_positive(dt, "dt")
    sp, sh = (max(float(v), min_std) for v in noise)
    a_max = 2.0 * params.I * params.u_max / (params.r * params.M)
    al_max = 4.0 * params.d * params.I * params.u_max / (params.r * params.J)
    Q = np.zeros((6, 6))
    for i, sig in (
        (0, accel_fraction * a_max),
        (2, accel_fraction * a_max),
        (4, accel_fraction * al_max),
    ):
        Q[i : i + 2, i : i + 2] = sig**2 * np.array([[dt**4 / 4, dt**3 / 2], [dt**3 / 2, dt**2]])
    R = np.diag([sp**2, sp**2, sh**2])
    return Q, R


def steady_state_prior(filt, x=None) -> np.ndarray:
    """Steady-state prior covariance ``P^-_ss`` of the Kalman filter at rest.

    ``P^-_ss`` solves the filter DARE ``P = F P F^T - F P C^T (C P C^T + R)^{-1} C P F^T
    + Q`` (``scipy.linalg.solve_discrete_are``; a fixed-point iteration if that fails)
    with ``F`` the discrete model at ``x`` (default the origin) and zero input. It is
    the filters' default ``P0`` (the robot starts at rest on a known pose, so the
    filter starts converged rather than from a diffuse covariance).
    """
    x = np.zeros(filt.n) if x is None else as_array(x, "x", (filt.n,))
    B = getattr(filt.model, "B", None)
    u0 = np.zeros(4 if B is None else np.shape(B)[1])
    A, _ = _jacobians(filt.model, x, u0)
    F, _ = discretise(np.asarray(A, float), np.zeros(filt.n), filt.dt, filt.discretisation)
    C, R, Q = filt.C, filt.R, filt.Q
    try:
        P = solve_discrete_are(F.T, C.T, Q, R)
        if not np.all(np.isfinite(P)) or np.linalg.eigvalsh(0.5 * (P + P.T)).min() <= 0:
            raise np.linalg.LinAlgError("DARE solution not positive definite")
    except (np.linalg.LinAlgError, ValueError):
        P = filt.diffuse_P0()
        for _ in range(20000):
            PCt = P @ C.T
            K = np.linalg.solve(C @ PCt + R, PCt.T).T
            Pn = F @ ((np.eye(filt.n) - K @ C) @ P) @ F.T + Q
            Pn = 0.5 * (Pn + Pn.T)
            done = np.allclose(Pn, P, rtol=1e-10, atol=0)
            P = Pn
            if done:
                break
    return 0.5 * (P + P.T)


def steady_state_weight(filt, x=None) -> np.ndarray:
    """Posterior information of the Kalman filter at rest.

    Posterior information ``inv(P^-_ss) + C^T inv(R) C`` of the Kalman filter at rest
    (:func:`steady_state_prior`).

    The default ``W`` of :class:`HInfKalmanFilter`; it makes ``theta`` dimensionless:
    ``theta W`` removes the fraction ``theta`` of the typical information of every
    state.
    """
    P = steady_state_prior(filt, x)
    Mi = np.linalg.inv(P) + filt.C.T @ np.linalg.inv(filt.R) @ filt.C
    return 0.5 * (Mi + Mi.T)
