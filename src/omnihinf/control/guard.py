"""A controller guard: a failed step reuses the last good gain (counted)."""

from __future__ import annotations

import numpy as np

from omnihinf.errors import RiccatiError
from omnihinf.model.angles import state_error


class GuardedController:
    """Wraps a controller: a failed step reuses the last good gain (counted).

    ``fail_rate`` injects failures (a fraction of the steps, drawn from ``rng``). The
    last good gain needs the controller's ``K`` (the H-infinity controller has it); a
    controller without ``K`` is passed through unguarded.
    """

    def __init__(
        self, controller, rng: np.random.Generator | None = None, fail_rate: float = 0.0
    ) -> None:
        self.inner = controller
        self.name = getattr(controller, "name", type(controller).__name__)
        self.rng = rng if rng is not None else np.random.default_rng(0)
        self.fail_rate = float(fail_rate)
        self._clear()

    def _clear(self) -> None:
        self.K_good: np.ndarray | None = None
        self.counts = {"riccati_failures": 0, "riccati_failures_injected": 0}

    def __getattr__(self, item):
        return getattr(self.__dict__["inner"], item)

    def reset(self) -> None:
        """Reset the controller and the counters."""
        self.inner.reset()
        self._clear()

    def applied(self, u) -> None:
        """Forward what the actuators applied."""
        self.inner.applied(u)

    def step(self, t, x_hat, x_ref, dx_ref=None) -> np.ndarray:
        """One control step; on a failure ``u = -K_good e`` (clipped when saturating)."""
        c = self.inner
        inject = self.rng.random() < self.fail_rate
        if not hasattr(c, "K"):
            return c.step(t, x_hat, x_ref, dx_ref)
        if not inject or self.K_good is None:
            try:
                u = c.step(t, x_hat, x_ref, dx_ref)
                if np.all(np.isfinite(u)):
                    self.K_good = np.array(c.K, dtype=float)
                    return u
            except (RiccatiError, np.linalg.LinAlgError, FloatingPointError):
                if self.K_good is None:
                    raise RiccatiError(
                        f"Riccati solve failed at t = {t:.4g} s before any "
                        "good gain existed; check Q, r, rho"
                    ) from None
            self.counts["riccati_failures"] += 1
        else:
            self.counts["riccati_failures_injected"] += 1
        if self.K_good is None:  # the first step returned a non-finite torque
            raise RiccatiError(
                f"controller step at t = {t:.4g} s gave a non-finite torque before any "
                "good gain existed; check Q, r, rho and the initial state"
            )
        u = -self.K_good @ state_error(x_hat, x_ref)
        mask = getattr(c, "wheel_mask", None)
        if mask is not None:
            u = u * mask
        if getattr(c, "saturate", False):
            lim = c.model.params.u_max
            u = np.clip(u, -lim, lim)
        c.applied(u)
        return u
