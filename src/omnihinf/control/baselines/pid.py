r"""PID per axis (x, y, heading) in the inertial frame, pseudo-inverse allocation.

Each pose axis gets an independent PID on the error ``e_i = p_ref,i - p_i`` (heading
wrapped) and ``edot_i = pdot_ref,i - pdot_i`` (the velocity estimates of ``x_hat``,
no numerical differentiation), producing a body wrench:

.. math::
    w_i = D_i \left(K_p e_i + K_i \int e_i\,dt + K_d \dot e_i\right), \qquad
    u = W(\hat\theta)^+ w,

with ``D = diag(M, M, J)`` (nominal mass and inertia: only a unit scaling, so the gains
are in 1/s^2, 1/s^3, 1/s and shared by the three axes) and ``W^+`` the pseudo-inverse
allocation of :mod:`omnihinf.control.allocation` (the heading enters only there).
No model inverse, no feed-forward and no friction compensation: the integral absorbs
the Coulomb and viscous forces.

Default gains place the three closed-loop poles of each axis (on the double integrator
``D_i pddot = w_i``) at ``-omega``: ``K_p = 3 omega^2``, ``K_i = omega^3``, ``K_d = 3
omega``; :class:`PIDController` takes ``omega`` and the ratios ``alpha_i``, ``alpha_d``
(``K_i = alpha_i omega^3``, ``K_d = 3 alpha_d omega``) that :mod:`omnihinf.experiments.compare`
tunes by a seeded search. Anti-windup: conditional integration, the integral of an axis
is frozen while the last applied torques differed from the commanded ones
(saturation).
"""

from __future__ import annotations

import numpy as np

from omnihinf.control.allocation import allocate
from omnihinf.control.baselines.ctc import pose_errors
from omnihinf.control.tuning import target_bandwidth
from omnihinf.model.equations import OmniModel


class PIDController:
    """Per-axis PID with pseudo-inverse allocation (see the module docstring).

    Parameters
    ----------
    model : OmniModel
        Supplies ``M``, ``J`` (unit scaling) and ``I``, ``r``, ``d`` (allocation).
    dt : float
        Control period, s (integration step and default bandwidth).
    omega : float, optional
        Pole location, rad/s; default ``target_bandwidth(dt) / 2``.
    alpha_i, alpha_d : float
        Integral and derivative ratios, see the module docstring.
    """

    name = "pid"

    def __init__(
        self,
        model: OmniModel | None = None,
        dt: float = 1e-3,
        omega: float | None = None,
        alpha_i: float = 1.0,
        alpha_d: float = 1.0,
    ) -> None:
        self.model = model if model is not None else OmniModel()
        self.dt = float(dt)
        self.omega = float(omega) if omega is not None else 0.5 * target_bandwidth(dt)
        w = self.omega
        self.kp = 3.0 * w * w
        self.ki = float(alpha_i) * w**3
        self.kd = 3.0 * float(alpha_d) * w
        p = self.model.params
        self.D = np.array([p.M, p.M, p.J])
        self.reset()

    def reset(self) -> None:
        """Clear the integral and the saturation flag."""
        self.integral = np.zeros(3)
        self.u_last = np.zeros(4)
        self.u_cmd = np.zeros(4)
        self.saturated = False

    def step(self, t: float, x_hat, x_ref, dx_ref=None) -> np.ndarray:
        """Motor torques (N m), shape ``(4,)``."""
        e, de = pose_errors(x_hat, x_ref)
        e, de = -e, -de  # reference minus measurement
        if not self.saturated:
            self.integral += e * self.dt
        acc = self.kp * e + self.ki * self.integral + self.kd * de
        u = allocate(self.model.params, float(np.asarray(x_hat)[4]), self.D * acc)
        self.u_cmd = u
        self.u_last = u
        self.saturated = False
        return u

    def applied(self, u) -> None:
        """Record the applied torques; a clipped command freezes the next integration."""
        u = np.asarray(u, dtype=float)
        self.saturated = bool(np.any(np.abs(u - self.u_cmd) > 1e-12))
        self.u_last = u
