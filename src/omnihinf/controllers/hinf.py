r"""The paper's nonlinear H-infinity controller (Sections 3-4).

Every step:

1. linearise the internal model at the present state ``x_hat`` and the last applied
   input ``u*``: ``A = df/dx + sum_i dg_i/dx u*_i``, ``B = g(x_hat)`` (eqs. (32)-(33));
2. solve ``A'P + PA + Q - P((2/r) B B' - (1/rho^2) I) P = 0`` (eq. (52)) for a
   symmetric positive definite ``P``;
3. apply ``u = -(1/r) B' P e`` with ``e = x_hat - x_ref``, heading error wrapped to
   (-pi, pi] (eq. (53)).

Options beyond the paper (all off by default, so the default is the faithful law):

``feedforward``
    Adds ``u_ff = pinv(g_d) (dx_ref - f(x_ref))`` restricted to the acceleration rows
    (2, 4, 6): the minimum-norm torques that make the model follow the reference
    exactly (the pseudo-inverse allocates the three body wrenches to four wheels).
``saturate``
    Clips each torque to ``[-u_max, u_max]``.

When a Riccati solve fails, the last good ``P`` is reused and the event counted in
``stats.fallbacks``.
"""

from __future__ import annotations

import warnings
from dataclasses import dataclass, field

import numpy as np

from ..angles import state_error
from ..errors import RiccatiError
from ..linearisation import linearise
from ..model import OmniModel
from ..riccati import NewtonStats, solve_hinf_care
from ..tuning import HInfWeights, check_bandwidth, tune

ACCEL_ROWS = (1, 3, 5)


@dataclass
class ControllerStats:
    """Counters a run reports (``metrics.json``)."""

    steps: int = 0
    fallbacks: int = 0
    newton: NewtonStats = field(default_factory=NewtonStats)


def feedforward_torque(model: OmniModel, x_ref, dx_ref) -> np.ndarray:
    """Minimum-norm torques with ``f(x_ref) + g(x_ref) u = dx_ref`` on rows 2, 4, 6."""
    rows = list(ACCEL_ROWS)
    need = np.asarray(dx_ref, dtype=float)[rows] - model.f(x_ref)[rows]
    G = model.g(x_ref)[rows, :]
    return np.linalg.pinv(G) @ need


class HInfController:
    """Nonlinear H-infinity tracking controller.

    Parameters
    ----------
    model : OmniModel
        Internal model (its ``form`` is the controller's ``--model``).
    dt : float
        Control period, s; used by the default tuning and the bandwidth check.
    weights : HInfWeights, optional
        ``Q``, ``r``, ``rho``; by default :func:`omnihinf.tuning.tune` of the model's
        parameters and ``dt``.
    method : str
        Riccati backend (``"newton"``: warm-started Newton-Kleinman with a Schur
        fallback; ``"schur"``, ``"scipy"``, ``"slycot"``: cold solve every step).
    feedforward, saturate : bool
        Options beyond the paper (see the module docstring).
    smooth_friction : bool
        Linearise the Coulomb terms through ``tanh`` instead of ``sign``.
    """

    name = "hinf"

    def __init__(
        self,
        model: OmniModel | None = None,
        dt: float = 1e-3,
        weights: HInfWeights | None = None,
        method: str = "newton",
        feedforward: bool = False,
        saturate: bool = False,
        smooth_friction: bool = False,
    ) -> None:
        self.model = model if model is not None else OmniModel()
        self.lin_model = self.model.smooth() if smooth_friction else self.model
        self.dt = dt
        self.weights = weights if weights is not None else tune(self.model.params, dt, self.model.form)
        self.method = method
        self.feedforward = feedforward
        self.saturate = saturate
        if feedforward:
            self.name = "hinf-ff"
        if weights is not None:
            check_bandwidth(self.model, self.weights, dt)
        self.reset()

    def reset(self) -> None:
        """Forget the last input and the warm start."""
        self.u_last = np.zeros(4)
        self.P = None
        self.K = None
        self.stats = ControllerStats()

    def gain(self, x_hat) -> np.ndarray:
        """Linearise at ``(x_hat, u_last)``, solve (52), return ``K = (1/r) B' P``."""
        w = self.weights
        A, B = linearise(self.lin_model, x_hat, self.u_last)
        try:
            P = solve_hinf_care(A, B, w.Q, w.r, w.rho, method=self.method, P0=self.P,
                                stats=self.stats.newton)
        except (RiccatiError, np.linalg.LinAlgError) as exc:
            if self.P is None:
                raise RiccatiError(f"first Riccati solve failed: {exc}") from exc
            self.stats.fallbacks += 1
            P = self.P
        self.P = P
        self.K = (B.T @ P) / w.r
        return self.K

    def step(self, t: float, x_hat, x_ref, dx_ref=None) -> np.ndarray:
        """One control step; returns the motor torques (N m), shape ``(4,)``."""
        x_hat = np.asarray(x_hat, dtype=float)
        K = self.gain(x_hat)
        u = -K @ state_error(x_hat, x_ref)
        if self.feedforward:
            if dx_ref is None:
                warnings.warn("feedforward needs dx_ref; skipped", stacklevel=2)
            else:
                u = u + feedforward_torque(self.model, np.asarray(x_ref, float), dx_ref)
        if self.saturate:
            lim = self.model.params.u_max
            u = np.clip(u, -lim, lim)
        self.stats.steps += 1
        self.u_last = u
        return u

    def applied(self, u) -> None:
        """Tell the controller what the actuators applied (the next linearisation point)."""
        self.u_last = np.asarray(u, dtype=float)
