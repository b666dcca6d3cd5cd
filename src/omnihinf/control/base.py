"""The controller protocol every controller in omnihinf follows, and its checker.

A controller is called once per control period by a robot loop or by
:func:`omnihinf.sim.simulate.simulate`::

    controller.reset()
    u = controller.step(t, x_hat, x_ref, dx_ref)   # motor torques, N m, shape (4,)
    controller.applied(u_applied)                 # what the actuators really did

``x_hat`` is the state the controller acts on (measured or estimated), ``x_ref`` the
reference state and ``dx_ref`` its time derivative (used only by controllers with
feed-forward).
"""

from __future__ import annotations

from typing import Protocol, runtime_checkable

import numpy as np

from omnihinf.errors import ConfigError


@runtime_checkable
class Controller(Protocol):
    """Structural type of a controller (see the module docstring)."""

    name: str

    def reset(self) -> None: ...

    def step(
        self, t: float, x_hat: np.ndarray, x_ref: np.ndarray, dx_ref: np.ndarray | None = None
    ) -> np.ndarray: ...

    def applied(self, u: np.ndarray) -> None: ...


def check_controller(controller, n_trials: int = 5, seed: int = 0) -> None:
    """Validate a user-supplied controller against :class:`Controller`.

    Calls ``reset`` and ``step`` on a few seeded random states near rest and checks
    that the output is a finite float array of shape ``(4,)``. Raises
    :class:`ConfigError` naming what is missing or wrong.
    """
    for attr in ("name", "reset", "step", "applied"):
        if not hasattr(controller, attr):
            raise ConfigError(f"controller: missing attribute {attr!r} (see omnihinf.Controller)")
    rng = np.random.default_rng(seed)
    controller.reset()
    for k in range(n_trials):
        x = rng.normal(scale=0.05, size=6)
        x_ref = np.zeros(6)
        u = controller.step(0.001 * k, x, x_ref, np.zeros(6))
        u = np.asarray(u)
        if u.shape != (4,):
            raise ConfigError(f"controller.step: must return shape (4,), got {u.shape}")
        if not np.all(np.isfinite(u)):
            raise ConfigError("controller.step: returned NaN or infinity")
        controller.applied(u)
    controller.reset()
