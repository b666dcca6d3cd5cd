r"""Computed torque (feedback linearisation) with pseudo-inverse allocation and PD.

With the pose ``p = [x, y, theta]`` the model's acceleration rows read
``pddot = f_a(x) + D^{-1} W(theta) u`` (``D = diag(M, M, J)``, ``W`` the wrench map of
:mod:`omnihinf.control.allocation`). The law cancels ``f_a`` and imposes

.. math::
    \ddot p_d = \ddot p_{ref} - K_d (\dot p - \dot p_{ref}) - K_p (p - p_{ref}),
    \qquad u = W(\theta)^+ D\,(\ddot p_d - f_a(\hat x))

with the heading error wrapped to (-pi, pi]. On the model this gives three decoupled
error dynamics ``e'' + K_d e' + K_p e = 0``; the defaults ``K_p = omega^2``,
``K_d = 2 zeta omega`` with ``zeta = 1`` and ``omega`` the shared target bandwidth
:func:`omnihinf.control.tuning.target_bandwidth` (rad/s), the same speed the H-infinity
tuning aims at.

Friction is cancelled through the *smooth* law ``tanh(v / eps)`` of the internal model
(``model.smooth()``): the exact ``sign`` would switch the cancellation at every
velocity reversal. This is the "global linearisation" class the paper criticises: it
relies on the model's parameters and has no robustness margin of its own beyond the
PD loop.
"""

from __future__ import annotations

import numpy as np

from omnihinf.control.allocation import inverse_dynamics
from omnihinf.control.tuning import target_bandwidth
from omnihinf.model.angles import wrap
from omnihinf.model.equations import OmniModel


def pose_errors(x_hat, x_ref) -> tuple[np.ndarray, np.ndarray]:
    """Pose and pose-rate errors ``(p - p_ref, pdot - pdot_ref)``, heading wrapped.

    Returns two arrays of shape ``(3,)`` in (m, m, rad) and (m/s, m/s, rad/s).
    """
    x_hat = np.asarray(x_hat, dtype=float)
    x_ref = np.asarray(x_ref, dtype=float)
    e = x_hat[0::2] - x_ref[0::2]
    e[2] = wrap(e[2])
    return e, x_hat[1::2] - x_ref[1::2]


class ComputedTorqueController:
    """Computed-torque control (see the module docstring).

    Parameters
    ----------
    model : OmniModel
        Internal model (nominal parameters); friction cancelled through ``tanh``.
    dt : float
        Control period, s (sets the default bandwidth).
    omega : float, optional
        Natural frequency of the imposed error dynamics, rad/s.
    zeta : float
        Damping ratio.
    """

    name = "ctc"

    def __init__(
        self,
        model: OmniModel | None = None,
        dt: float = 1e-3,
        omega: float | None = None,
        zeta: float = 1.0,
    ) -> None:
        self.model = model if model is not None else OmniModel()
        self.inv_model = self.model.smooth()
        self.dt = dt
        self.omega = float(omega) if omega is not None else target_bandwidth(dt)
        self.zeta = float(zeta)
        self.kp = self.omega**2
        self.kd = 2.0 * self.zeta * self.omega
        self.reset()

    def reset(self) -> None:
        """Stateless law; clears the last input."""
        self.u_last = np.zeros(4)

    def step(self, t: float, x_hat, x_ref, dx_ref=None) -> np.ndarray:
        """Motor torques (N m), shape ``(4,)``."""
        e, de = pose_errors(x_hat, x_ref)
        acc_ref = np.zeros(3) if dx_ref is None else np.asarray(dx_ref, float)[1::2]
        acc = acc_ref - self.kd * de - self.kp * e
        u = inverse_dynamics(self.inv_model, x_hat, acc)
        self.u_last = u
        return u

    def applied(self, u) -> None:
        """Record the applied torques (unused by the law)."""
        self.u_last = np.asarray(u, dtype=float)
