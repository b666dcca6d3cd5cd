r"""Allocation of the three body wrenches to the four wheels (pseudo-inverse).

The robot has four motors but only three rigid-body degrees of freedom. With
``F = [F_x, F_y]`` the traction force in the *inertial* frame (N) and ``T_z`` the yaw
torque (N m), the motor torques ``u`` (N m) produce

.. math::
    \begin{bmatrix} F \\ T_z \end{bmatrix} = W(\theta)\,u, \qquad
    W(\theta) = \frac{I}{r}\begin{bmatrix} R(\theta)\,E \\ d\,\mathbf{1}^T \end{bmatrix},
    \qquad
    E = \begin{bmatrix} 0 & -1 & 0 & 1 \\ 1 & 0 & -1 & 0 \end{bmatrix}

(``F_v = (I/r)(u_4 - u_2)``, ``F_vn = (I/r)(u_1 - u_3)``, ``T_z = d (I/r) sum u_i``,
docs/errata.md; ``R(theta)`` rotates body to inertial). The rows of ``E`` and ``1'`` are
mutually orthogonal and ``R`` is orthogonal, so ``W W' = (I/r)^2 diag(2, 2, 4 d^2)`` and
the Moore-Penrose pseudo-inverse is available in closed form:

.. math::
    u = W^+ \begin{bmatrix} F \\ T_z \end{bmatrix}
      = \frac{r}{I}\left(\tfrac12 E^T R(\theta)^T F + \tfrac{1}{4d}\mathbf{1}\,T_z\right).

This is the minimum-norm (minimum ``sum u_i^2``, i.e. minimum copper loss) torque
vector that realises the wrench exactly; the fourth, "internal" direction
``[1, -1, 1, -1]`` (wheels fighting each other) is never excited.

The same map, applied to the acceleration rows of the model ``xdot = f(x) + g(x) u``,
gives the model inverse used by every model-based baseline: the torques that produce
the accelerations ``a = [xddot, yddot, thetaddot]`` from state ``x`` are
``u = W^+ D (a - f_a(x))`` with ``D = diag(M, M, J)`` and ``f_a`` the rows 2, 4, 6 of
``f`` (this equals ``pinv(g_a(x)) (a - f_a(x))``, :func:`omnihinf.control.hinf.
feedforward_torque`, because ``g_a = D^{-1} W`` with ``W`` of full row rank).
"""

from __future__ import annotations

import numpy as np

from omnihinf.model.equations import OmniModel
from omnihinf.model.params import RobotParams

#: Rows 2, 4, 6 of the state (the accelerations xddot, yddot, thetaddot).
ACCEL_ROWS = (1, 3, 5)
_E = np.array([[0.0, -1.0, 0.0, 1.0], [1.0, 0.0, -1.0, 0.0]])


def wrench_matrix(params: RobotParams, theta: float) -> np.ndarray:
    """``W(theta)``, shape ``(3, 4)``: motor torques (N m) -> ``[F_x, F_y, T_z]`` (N, N, N m)."""
    c, s = np.cos(theta), np.sin(theta)
    R = np.array([[c, -s], [s, c]])
    W = np.empty((3, 4))
    W[:2] = R @ _E
    W[2] = params.d
    return (params.I / params.r) * W


def allocate(params: RobotParams, theta, wrench) -> np.ndarray:
    """Minimum-norm motor torques ``u = W(theta)^+ [F_x, F_y, T_z]``.

    Parameters
    ----------
    params : RobotParams
        Uses ``I``, ``r``, ``d``.
    theta : float or ndarray, shape (...)
        Heading, rad.
    wrench : array_like, shape (..., 3)
        ``[F_x, F_y]`` in the inertial frame (N) and ``T_z`` (N m).

    Returns
    -------
    u : ndarray, shape (..., 4)
        Motor torques, N m.
    """
    w = np.asarray(wrench, dtype=float)
    c, s = np.cos(theta), np.sin(theta)
    # body-frame force R' F
    fv = c * w[..., 0] + s * w[..., 1]
    fvn = -s * w[..., 0] + c * w[..., 1]
    tz = w[..., 2] / (4.0 * params.d)
    k = params.r / params.I
    return k * np.stack([0.5 * fvn + tz, -0.5 * fv + tz, -0.5 * fvn + tz, 0.5 * fv + tz], axis=-1)


def inverse_dynamics(model: OmniModel, x, accel) -> np.ndarray:
    """Torques that give the accelerations ``accel`` at state ``x`` (model inverse).

    ``u = W^+ D (a - f_a(x))`` with ``D = diag(M, M, J)``: the friction and (for the
    ``paper`` form) the extra velocity-product terms of ``f`` are cancelled with the
    controller's model, whatever friction law it uses.

    Parameters
    ----------
    model : OmniModel
        The controller's internal model.
    x : array_like, shape (..., 6)
        Present state.
    accel : array_like, shape (..., 3)
        Wanted ``[xddot, yddot, thetaddot]`` (m/s^2, m/s^2, rad/s^2).
    """
    p = model.params
    x = np.asarray(x, dtype=float)
    need = np.asarray(accel, dtype=float) - model.f(x)[..., list(ACCEL_ROWS)]
    D = np.array([p.M, p.M, p.J])
    return allocate(p, x[..., 4], D * need)
