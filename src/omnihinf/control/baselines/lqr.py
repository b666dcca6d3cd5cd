r"""LQR at one fixed operating point: the local-linearisation baseline.

The model is linearised once, at rest at heading ``theta0`` with zero input
(``A = df/dx``, ``B = g`` at ``x* = [0, 0, 0, 0, theta0, 0]``, ``u* = 0``), and the
continuous-time LQR gain of the cost

.. math::
    J = \int_0^\infty \left(e^T Q e + r\,u^T u\right) dt

is computed once from ``A'P + PA + Q - (1/r) P B B' P = 0``, ``K = (1/r) B' P``
(units: N m per unit of state error). The law is ``u = -K e``, ``e = x_hat - x_ref``
with the heading error wrapped, plus, optionally, the model-inverse feed-forward of
:func:`omnihinf.control.allocation.inverse_dynamics` at the reference.

``Q`` and ``r`` default to the H-infinity controller's (:func:`omnihinf.control.tuning.tune`),
so LQR and H-infinity share their weights; the cost is the H-infinity cost without the
disturbance term (the H-infinity equation has ``2/r`` and the law ``1/r``, the paper's
convention; LQR uses the textbook ``R = r I``).

Known limitation (the point of this baseline): ``g(x)`` rotates with the heading. A
gain computed at ``theta0`` mis-directs the traction force by ``theta - theta0``: the
component of the corrective force along the error falls as ``cos(theta - theta0)`` and
changes sign beyond 90 degrees, so paths that turn the robot far from ``theta0`` are
not tracked (``path3`` spins the robot continuously).
"""

from __future__ import annotations

import numpy as np
import scipy.linalg as sla

from omnihinf.control.allocation import inverse_dynamics
from omnihinf.control.tuning import HInfWeights, tune
from omnihinf.model.angles import state_error
from omnihinf.model.equations import OmniModel
from omnihinf.model.linearisation import linearise


class LQRController:
    """Fixed-gain LQR (gain computed once at rest).

    Parameters
    ----------
    model : OmniModel
        Internal model (nominal parameters).
    dt : float
        Control period, s (used only by the default weights).
    weights : HInfWeights, optional
        ``Q`` and ``r``; default :func:`omnihinf.control.tuning.tune` (``rho`` unused).
    theta0 : float
        Heading of the operating point, rad.
    feedforward : bool
        Add the model-inverse torques at the reference (off by default: the textbook
        regulator-on-the-error form).
    """

    name = "lqr"

    def __init__(
        self,
        model: OmniModel | None = None,
        dt: float = 1e-3,
        weights: HInfWeights | None = None,
        theta0: float = 0.0,
        feedforward: bool = False,
    ) -> None:
        self.model = model if model is not None else OmniModel()
        self.dt = dt
        self.weights = (
            weights if weights is not None else tune(self.model.params, dt, self.model.form)
        )
        self.feedforward = feedforward
        if feedforward:
            self.name = "lqr-ff"
        x_star = np.zeros(6)
        x_star[4] = theta0
        A, B = linearise(self.model, x_star, np.zeros(4))
        R = self.weights.r * np.eye(4)
        P = sla.solve_continuous_are(A, B, self.weights.Q, R)
        #: the fixed gain, shape (4, 6)
        self.K = np.linalg.solve(R, B.T @ P)
        self.P = P
        self.reset()

    def reset(self) -> None:
        """Nothing to forget (static gain)."""
        self.u_last = np.zeros(4)

    def step(self, t: float, x_hat, x_ref, dx_ref=None) -> np.ndarray:
        """``u = -K e (+ u_ff)``, motor torques in N m, shape ``(4,)``."""
        x_hat = np.asarray(x_hat, dtype=float)
        x_ref = np.asarray(x_ref, dtype=float)
        u = -self.K @ state_error(x_hat, x_ref)
        if self.feedforward and dx_ref is not None:
            u = u + inverse_dynamics(self.model, x_ref, np.asarray(dx_ref, float)[1::2])
        self.u_last = u
        return u

    def applied(self, u) -> None:
        """Record the applied torques (unused by the law)."""
        self.u_last = np.asarray(u, dtype=float)
