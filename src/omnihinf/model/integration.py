"""Integration of the model over one control period with the input held.

``integrate`` is the primitive the analytic plant (:mod:`omnihinf.sim.plants`, which
re-exports it) and the extended prediction of the filters
(:mod:`omnihinf.estimation`) share.
"""

from __future__ import annotations

import numpy as np
from scipy.integrate import solve_ivp

from omnihinf.errors import ConfigError
from omnihinf.model.equations import OmniModel

__all__ = ["integrate", "rk4_step"]


def rk4_step(fun, x: np.ndarray, u: np.ndarray, h: float) -> np.ndarray:
    """One classical Runge-Kutta step of ``xdot = fun(x, u)`` with ``u`` held."""
    k1 = fun(x, u)
    k2 = fun(x + 0.5 * h * k1, u)
    k3 = fun(x + 0.5 * h * k2, u)
    k4 = fun(x + h * k3, u)
    return x + (h / 6.0) * (k1 + 2.0 * k2 + 2.0 * k3 + k4)


def integrate(
    model: OmniModel, x, u, dt: float, substeps: int = 4, method: str = "rk4", external=None
) -> np.ndarray:
    """Integrate the model over one control period with ``u`` held constant.

    ``method="rk4"``: ``substeps`` fixed RK4 steps. ``method="adaptive"``: scipy's
    RK45 with ``rtol=1e-9, atol=1e-12``. ``external`` is an optional constant additive
    acceleration (disturbance), shape ``(6,)``.
    """
    x = np.asarray(x, dtype=float)
    u = np.asarray(u, dtype=float)
    if external is None:
        fun = model.dynamics
    else:
        ext = np.asarray(external, dtype=float)

        def fun(xx, uu):
            return model.dynamics(xx, uu) + ext

    if method == "rk4":
        h = dt / substeps
        for _ in range(substeps):
            x = rk4_step(fun, x, u, h)
        return x
    if method == "adaptive":
        sol = solve_ivp(lambda _t, xx: fun(xx, u), (0.0, dt), x, rtol=1e-9, atol=1e-12)
        return sol.y[:, -1]
    raise ConfigError(f"integrator: unknown method {method!r}; use 'rk4' or 'adaptive'")
