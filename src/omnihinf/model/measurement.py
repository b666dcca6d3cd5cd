"""The measurement matrix of eq. (29): positions x1, x3 and heading x5.

``y = C x + v``; the sensor (:mod:`omnihinf.sim.sensors`, which re-exports ``C``) and
the filters (:mod:`omnihinf.estimation`) share it.
"""

from __future__ import annotations

import numpy as np

from omnihinf.model.equations import MEASURED, N_STATES

__all__ = ["C"]

#: Measurement matrix of eq. (29), (3, 6): ones at the measured states.
C = np.zeros((len(MEASURED), N_STATES))
C[np.arange(len(MEASURED)), list(MEASURED)] = 1.0
