r"""Late measurements: applying ``y`` at the time it was taken.

A measurement taken ``age`` s ago is applied at its own time ``t_m = t - age``: from
the estimate at the last applied measurement (the anchor, ``t_a <= t_m``) the filter
predicts with the stored inputs to ``t_m`` (a partial period ``h`` with ``Q h / dt``),
updates, and predicts forward to now. :class:`LateMeasurements` is the machinery the
filters (:mod:`omnihinf.estimation.kalman`) share; it keeps the inputs of the last
:data:`HISTORY` periods and the anchor, and works on the filter's public ``x``, ``P``
whatever backend holds them.
"""

from __future__ import annotations

import math
from collections import deque
from typing import TYPE_CHECKING

import numpy as np

from omnihinf._validation import as_positive

if TYPE_CHECKING:  # the members of the filter this is mixed into
    from omnihinf.estimation.kalman import FilterStats

#: Periods of input history kept for late measurements (the C core's ``OH_LAT_N``).
HISTORY = 64


class LateMeasurements:
    """Input history, anchor and the late update of a filter (module docstring)."""

    #: Periods of input history kept for late measurements.
    history = HISTORY
    # members of the filter class this is mixed into
    dt: float
    x: np.ndarray
    P: np.ndarray
    x_prior: np.ndarray
    P_prior: np.ndarray
    F: np.ndarray
    stats: FilterStats

    def _measurement(self, z) -> np.ndarray | None:  # pragma: no cover - the filter's
        raise NotImplementedError

    def _update_present(self, z) -> np.ndarray:  # pragma: no cover - the filter's
        raise NotImplementedError

    def _predict_step(self, u) -> np.ndarray:  # pragma: no cover - the filter's
        raise NotImplementedError

    def _py_predict(self, x, u, h: float) -> np.ndarray:  # pragma: no cover - the filter's
        raise NotImplementedError

    def _reset_late(self, x0: np.ndarray) -> None:
        """Clear the history; the anchor is the start."""
        self._k = 0
        self._ring: deque[tuple[int, np.ndarray]] = deque(maxlen=self.history)
        self._xa, self._Pa, self._ta = x0.copy(), self.P.copy(), 0.0
        # the anchor is kept up to date by present-time updates only once a late
        # measurement has been seen (a filter fed only timely ones pays nothing)
        self._late_seen, self._anchor_ok = False, True

    def _after_present_update(self, applied: bool) -> None:
        """Move the anchor to now after a present-time update that applied a measurement."""
        if not applied:
            return
        if self._late_seen:
            self._xa, self._Pa, self._ta = self.x.copy(), self.P.copy(), self._k * self.dt
        else:
            self._anchor_ok = False

    def _predict_h(self, u, h: float) -> None:
        """Predict over ``h`` s (a full period or part of one); not counted in ``predicts``."""
        n = self.stats.predicts
        if abs(h - self.dt) <= 1e-9 * self.dt:
            self._predict_step(u)
        else:
            self._py_predict(self.x, np.asarray(u, dtype=float), h)
        self.stats.predicts = n
        self.stats.repredicts += 1

    def _remember(self, u) -> None:
        """Store the input of the period just predicted; keep the anchor inside the history."""
        ring = self._ring
        if len(ring) == ring.maxlen:
            k0, u0 = ring[0]
            end = (k0 + 1) * self.dt
            if self._anchor_ok and self._ta < end - 1e-9 * self.dt:  # none for the history
                keep = (self.x, self.P, self.x_prior, self.P_prior, self.F)
                self.x, self.P = self._xa, self._Pa
                self._predict_h(u0, end - self._ta)
                self._xa, self._Pa, self._ta = self.x.copy(), self.P.copy(), end
                self.x, self.P, self.x_prior, self.P_prior, self.F = keep
        ring.append((self._k, np.array(u, dtype=float)))
        self._k += 1

    def _propagate(self, t0: float, t1: float) -> None:
        """Predict the present ``x``, ``P`` from ``t0`` to ``t1`` with the stored inputs."""
        dt, tol = self.dt, 1e-9 * self.dt
        ring = self._ring
        k0 = ring[0][0] if ring else self._k
        t = t0
        while t < t1 - tol:
            j = int(math.floor(t / dt + 1e-9))
            end = min((j + 1) * dt, t1)
            self._predict_h(ring[j - k0][1], end - t)
            t = end

    def _late_update(self, y, age) -> np.ndarray:
        """The update of a measurement taken ``age`` s ago (module docstring)."""
        a = as_positive(age, "age", allow_zero=True)
        z = self._measurement(y)
        if z is None:
            self.stats.skipped_updates += 1
            return self.x.copy()
        dt, tol = self.dt, 1e-9 * self.dt
        tnow = self._k * dt
        tm = tnow - a
        self._late_seen = True
        if not self._anchor_ok:  # timely updates came first: everything so far is in x, P
            self._xa, self._Pa, self._ta, self._anchor_ok = self.x.copy(), self.P.copy(), tnow, True
        oldest = self._ring[0][0] * dt if self._ring else tnow
        if a > self.history * dt or tm < oldest - tol:
            self.stats.dropped_old += 1
            return self.x.copy()
        if tm < self._ta - tol:
            self.stats.dropped_order += 1
            return self.x.copy()
        self.x, self.P = self._xa, self._Pa
        self._propagate(self._ta, tm)
        self._update_present(z)
        self._xa, self._Pa, self._ta = self.x.copy(), self.P.copy(), max(tm, self._ta)
        self._propagate(self._ta, tnow)
        self.stats.late_updates += 1
        return self.x.copy()
