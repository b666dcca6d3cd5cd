r"""Sliding-mode control with a boundary layer, per pose axis, model-based.

For each pose axis ``i`` in ``(x, y, theta)`` with error ``e_i = p_i - p_ref,i``
(heading wrapped) the sliding surface is

.. math::
    s_i = \dot e_i + \lambda e_i \qquad (\text{m/s or rad/s}),

on which the error decays as ``exp(-lambda t)``. The control imposes

.. math::
    \ddot p_d = \ddot p_{ref} - \lambda \dot e - k \odot \mathrm{sat}(s / \phi),
    \qquad u = W(\theta)^+ D\,(\ddot p_d - f_a(\hat x)),

the equivalent control (model inverse with the smooth friction law, as in
:mod:`omnihinf.control.baselines.ctc`) plus a switching term of amplitude ``k_i``
(m/s^2, rad/s^2), allocated by the pseudo-inverse. With an unmodelled acceleration
``|Delta_i| < k_i`` the reaching condition ``s_i sdot_i < 0`` holds outside the
boundary layer ``|s_i| <= phi_i``; inside it, ``sat`` is linear and the loop is a PD
with gains ``K_p = lambda k/phi``, ``K_d = lambda + k/phi``, so there is no chattering
and the steady error is bounded by ``phi_i / lambda`` times ``|Delta_i| / k_i``.

Parameters ``lambda`` (1/s), ``eta = k / phi`` (1/s, the boundary-layer gain) and
``k`` (per axis) are the tuning knobs; :mod:`omnihinf.experiments.compare` sets them by a seeded
search on a training path. Defaults: ``lambda = eta = omega_c / 2`` and ``k = [0.5,
0.5, 2.0]`` (m/s^2, m/s^2, rad/s^2), about twice the default robot's Coulomb
decelerations ``C_v/M = 0.2 m/s^2`` and ``C_w/J = 1.1 rad/s^2``, the largest model error
the smooth friction law leaves near zero velocity.
"""

from __future__ import annotations

import numpy as np

from omnihinf.control.allocation import inverse_dynamics
from omnihinf.control.baselines.ctc import pose_errors
from omnihinf.control.tuning import target_bandwidth
from omnihinf.model.equations import OmniModel

DEFAULT_K = (0.5, 0.5, 2.0)


class SlidingModeController:
    """Boundary-layer sliding-mode controller (see the module docstring).

    Parameters
    ----------
    model : OmniModel
        Internal model (nominal parameters).
    dt : float
        Control period, s (sets the default rates).
    lam : float, optional
        Surface slope ``lambda``, 1/s.
    eta : float, optional
        Boundary-layer gain ``k / phi``, 1/s.
    k : sequence of 3 floats, optional
        Switching amplitude per axis, (m/s^2, m/s^2, rad/s^2).
    """

    name = "smc"

    def __init__(
        self,
        model: OmniModel | None = None,
        dt: float = 1e-3,
        lam: float | None = None,
        eta: float | None = None,
        k=None,
    ) -> None:
        self.model = model if model is not None else OmniModel()
        self.inv_model = self.model.smooth()
        self.dt = dt
        wc = target_bandwidth(dt)
        self.lam = float(lam) if lam is not None else 0.5 * wc
        self.eta = float(eta) if eta is not None else 0.5 * wc
        self.k = np.asarray(DEFAULT_K if k is None else k, dtype=float)
        #: boundary-layer thickness per axis, (m/s, m/s, rad/s)
        self.phi = self.k / self.eta
        self.reset()

    def reset(self) -> None:
        """Stateless law; clears the last input."""
        self.u_last = np.zeros(4)

    def surface(self, x_hat, x_ref) -> np.ndarray:
        """Sliding variables ``s = e' + lambda e``, shape ``(3,)``."""
        e, de = pose_errors(x_hat, x_ref)
        return de + self.lam * e

    def step(self, t: float, x_hat, x_ref, dx_ref=None) -> np.ndarray:
        """Motor torques (N m), shape ``(4,)``."""
        e, de = pose_errors(x_hat, x_ref)
        s = de + self.lam * e
        acc_ref = np.zeros(3) if dx_ref is None else np.asarray(dx_ref, float)[1::2]
        acc = acc_ref - self.lam * de - self.k * np.clip(s / self.phi, -1.0, 1.0)
        u = inverse_dynamics(self.inv_model, x_hat, acc)
        self.u_last = u
        return u

    def applied(self, u) -> None:
        """Record the applied torques (unused by the law)."""
        self.u_last = np.asarray(u, dtype=float)
