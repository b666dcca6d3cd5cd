"""Innovation gating and failure recovery around a state estimator.

:class:`GuardedEstimator` wraps a filter (it needs the filter's ``x``, ``P``, ``C``,
``R``): a non-finite measurement is treated as missing, the innovation
``nu = wrap(y - C x^-)`` is rejected when ``nu' (C P^- C' + R)^{-1} nu`` exceeds the
``1 - alpha`` quantile of chi-square(3) (:func:`gate_threshold`), after ``reset_after``
consecutive rejections the next sample is accepted anyway, and a failed update or
prediction restores the prior (each counted).
"""

from __future__ import annotations

import math

import numpy as np

from omnihinf.errors import FilterError
from omnihinf.model.angles import wrap

#: Default gate: reject innovations beyond the 1 - 1e-4 quantile of chi-square(3).
DEFAULT_GATE_ALPHA = 1e-4
#: Accept a sample after this many consecutive rejections.
DEFAULT_GATE_RESET = 100


def gate_threshold(alpha: float, dof: int = 3) -> float:
    """The ``1 - alpha`` quantile of chi-square with ``dof`` degrees of freedom."""
    from scipy.stats import chi2

    return float(chi2.ppf(1.0 - alpha, dof))


class GuardedEstimator:
    """Wraps an estimator with missing-sample handling, innovation gating and recovery.

    Needs the filter attributes ``x``, ``P``, ``C``, ``R`` (both filters of
    :mod:`omnihinf.estimation.filters` have them); other attributes are forwarded.
    """

    def __init__(
        self,
        estimator,
        gate: bool = True,
        alpha: float = DEFAULT_GATE_ALPHA,
        reset_after: int = DEFAULT_GATE_RESET,
    ) -> None:
        self.inner = estimator
        self.name = getattr(estimator, "name", "estimator")
        self.gate = gate
        self.threshold = gate_threshold(alpha)
        self.reset_after = int(reset_after)
        self._clear()

    def _clear(self) -> None:
        self.rejected_run = 0
        self.counts = {
            "missing": 0,
            "outliers_rejected": 0,
            "gate_resets": 0,
            "filter_failures": 0,
            "predict_failures": 0,
        }

    def __getattr__(self, item):
        return getattr(self.__dict__["inner"], item)

    def reset(self, x0) -> None:
        """Reset the filter and the counters."""
        self.inner.reset(x0)
        self._clear()

    def nis(self, y: np.ndarray) -> float:
        """Normalised innovation squared ``nu' (C P C' + R)^{-1} nu`` at the prior."""
        f = self.inner
        nu = y - f.C @ f.x
        wi = getattr(f, "wrap_index", 2)
        if wi is not None:
            nu[wi] = wrap(nu[wi])
        S = f.C @ f.P @ f.C.T + f.R
        return float(nu @ np.linalg.solve(S, nu))

    def update(self, y) -> np.ndarray:
        """Measurement update; missing, rejected or failed samples give a predict-only step.

        Returns the posterior estimate.
        """
        f = self.inner
        if y is None or not np.all(np.isfinite(y)):
            self.counts["missing"] += 1
            return f.update(None)
        y = np.asarray(y, dtype=float)
        if self.gate:
            try:
                d2 = self.nis(y)
            except np.linalg.LinAlgError:
                d2 = math.inf
            if not d2 <= self.threshold:
                if self.rejected_run < self.reset_after:
                    self.rejected_run += 1
                    self.counts["outliers_rejected"] += 1
                    return f.update(None)
                self.counts["gate_resets"] += 1
            self.rejected_run = 0
        out, x0, P0 = self._attempt(f.update, y)
        if out is not None:
            return out
        self.counts["filter_failures"] += 1
        f.x, f.P = x0, P0
        return f.update(None)

    def _attempt(self, step, arg):
        """Run ``step(arg)`` on the inner filter.

        Return ``(out, x0, P0)`` with ``out`` None when it raised a numerical error or left a
        non-finite estimate (``x0``, ``P0``: the estimate before the call, to restore).
        """
        f = self.inner
        x0, P0 = f.x.copy(), f.P.copy()
        try:
            out = step(arg)
            if np.all(np.isfinite(out)) and np.all(np.isfinite(f.P)):
                return out, x0, P0
        except (FilterError, np.linalg.LinAlgError, FloatingPointError):
            pass
        return None, x0, P0

    def predict(self, u) -> np.ndarray:
        """Time update; on a failure the estimate is kept (counted)."""
        f = self.inner
        out, x0, P0 = self._attempt(f.predict, u)
        if out is not None:
            return out
        self.counts["predict_failures"] += 1
        f.x, f.P = x0, P0
        f.x_prior, f.P_prior = x0.copy(), P0.copy()
        return x0.copy()
