"""Measurements ``y = C x + v``: positions x1, x3 and heading x5 (paper eq. (29))."""

from __future__ import annotations

import numpy as np

from omnihinf._validation import as_positive
from omnihinf.model.angles import wrap
from omnihinf.model.equations import MEASURED
from omnihinf.model.measurement import C

__all__ = ["C", "Sensor"]


class Sensor:
    """Seeded Gaussian measurement noise on x, y (m) and heading (rad).

    Parameters
    ----------
    pos_std : float
        Standard deviation of the x and y measurements, m.
    heading_std : float
        Standard deviation of the heading measurement, rad.
    seed : int
        Seed of the sensor's own random generator.
    """

    def __init__(self, pos_std: float = 0.0, heading_std: float = 0.0, seed: int = 0) -> None:
        self.pos_std = as_positive(pos_std, "noise position std", allow_zero=True)
        self.heading_std = as_positive(heading_std, "noise heading std", allow_zero=True)
        self.std = np.array([self.pos_std, self.pos_std, self.heading_std])
        self.seed = seed
        self.reset()

    def reset(self) -> None:
        """Restart the noise generator from ``seed`` (the same noise sequence again)."""
        self.rng = np.random.default_rng(self.seed)

    @property
    def R(self) -> np.ndarray:
        """Measurement noise covariance ``diag(std^2)``."""
        return np.diag(self.std**2)

    def measure(self, x) -> np.ndarray:
        """Noisy ``[x, y, theta]``, the heading wrapped to (-pi, pi]."""
        y = np.asarray(x, dtype=float)[list(MEASURED)] + self.std * self.rng.standard_normal(3)
        y[2] = wrap(y[2])
        return y
