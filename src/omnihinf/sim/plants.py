"""Plants: what the controller drives. The analytic plant integrates the model.

A plant follows :class:`omnihinf.protocols.Plant`: ``reset(x0)``, then
``advance(u, dt)`` holds the motor torques ``u`` constant (zero-order hold) for ``dt``
seconds and returns the new state. A physics-engine plant (MuJoCo) plugs in here with
the same two methods.
"""

from __future__ import annotations

import numpy as np

from omnihinf import core as _c
from omnihinf.errors import ConfigError
from omnihinf.model.equations import OmniModel
from omnihinf.model.integration import integrate, rk4_step
from omnihinf.protocols import Plant

__all__ = ["AnalyticPlant", "Plant", "integrate", "rk4_step"]


class AnalyticPlant:
    """The robot model as the plant (``--plant rigid|paper``).

    Parameters
    ----------
    model : OmniModel
        Plant model; its parameters may differ from the controller's (robustness).
    substeps : int
        RK4 substeps per control period.
    integrator : {"rk4", "adaptive"}
    backend : {"auto", "c", "numpy"}
        RK4 implementation: the compiled core's ``oh_rk4`` or the numpy
        :func:`integrate` (the reference); ``"auto"`` uses the core when it is built
        (``"adaptive"`` always runs scipy).
    u_limit : float, None or "params"
        Actuator limit in N m that :func:`~omnihinf.sim.simulate.simulate` applies when
        it is not given one: ``"params"`` (default) the model's ``u_max``, ``None`` no
        limit.

    Notes
    -----
    ``set_disturbance(force)`` holds a body force ``(Fx, Fy, Tz)`` (N, N, N m,
    inertial frame) as the additive acceleration ``disturbance = [0, Fx/M, 0, Fy/M, 0,
    Tz/J]`` over the following periods.
    """

    def __init__(
        self,
        model: OmniModel,
        substeps: int = 4,
        integrator: str = "rk4",
        backend: str = "auto",
        u_limit: float | str | None = "params",
    ) -> None:
        if int(substeps) < 1:
            raise ConfigError(f"substeps: must be >= 1, got {substeps}")
        if integrator not in ("rk4", "adaptive"):
            raise ConfigError(f"integrator: unknown method {integrator!r}; use 'rk4' or 'adaptive'")
        self.model, self.substeps, self.integrator = model, int(substeps), integrator
        self.name: str = model.form
        self.x = np.zeros(6)
        self.disturbance: np.ndarray | None = None
        self.u_limit = _u_limit(u_limit, model.params.u_max)
        if backend not in ("auto", "c", "numpy"):
            raise ConfigError(f"backend: unknown {backend!r}; use 'auto', 'c' or 'numpy'")
        if backend == "c" and not _c.HAVE_CORE:
            raise ConfigError(
                "backend: 'c' needs the compiled core (omnihinf._core), which "
                "is not built here; use 'numpy'"
            )
        fast = (
            backend != "numpy"
            and _c.HAVE_CORE
            and integrator == "rk4"
            and isinstance(model, OmniModel)
        )
        self.backend = "c" if fast else "numpy"
        if fast:
            self._m = _c.model_block(model)
            self._ws = np.empty(30)

    @property
    def core_model(self):
        """The core's model block of this plant, or ``None``.

        The core's model block of this plant when it integrates in C (the capability the compiled
        loop uses), else ``None``.
        """
        return self._m if self.backend == "c" else None

    @property
    def params(self):
        """The plant's :class:`~omnihinf.model.params.RobotParams` (its model's)."""
        return self.model.params

    def set_disturbance(self, force) -> None:
        """Hold the body force ``(Fx, Fy, Tz)`` (N, N, N m; ``None``: none) from now on."""
        if force is None:
            self.disturbance = None
            return
        F = np.asarray(force, dtype=float)
        p = self.model.params
        self.disturbance = np.array([0.0, F[0] / p.M, 0.0, F[1] / p.M, 0.0, F[2] / p.J])

    def reset(self, x0) -> np.ndarray:
        """Set the state to ``x0`` (``[x, dx, y, dy, theta, dtheta]``); returns a copy."""
        self.x = np.array(x0, dtype=float)
        return self.x.copy()

    def advance(self, u, dt: float) -> np.ndarray:
        """Integrate ``dx/dt = f(x, u) + d`` over ``dt`` (s) with ``u`` (N m) held.

        Returns the new state (a copy). ``d`` is the plant's ``disturbance`` (``None``:
        zero); the step is split into ``substeps`` steps of the plant's integrator (in the
        core for RK4 on an OmniModel).
        """
        if self.backend == "c":
            ext = (
                None
                if self.disturbance is None
                else np.ascontiguousarray(self.disturbance, dtype=float)
            )
            out = np.empty(6)
            _c._core.rk4(
                self._m,
                self.x,
                np.ascontiguousarray(u, dtype=float),
                ext,
                float(dt),
                self.substeps,
                out,
            )
            self.x = out
            return out.copy()
        self.x = integrate(
            self.model, self.x, u, dt, self.substeps, self.integrator, self.disturbance
        )
        return self.x.copy()


def _u_limit(value, u_max: float) -> float | None:
    """A plant's ``u_limit`` from its argument (``"params"``: the parameters' ``u_max``)."""
    if isinstance(value, str) and value == "params":
        return float(u_max)
    if value is None:
        return None
    from omnihinf._validation import as_positive

    return as_positive(value, "u_limit")
