"""The filters' C backend: their state in the compiled core's filter struct.

:class:`CoreFilter` is the C half of
:class:`~omnihinf.estimation.hinf_kf.CoreHInfKalmanFilter` and
:class:`~omnihinf.estimation.ekf.CoreExtendedKalmanFilter`: the public state (``x``,
``P``, ``x_prior``, ``P_prior``, ``x_post``, ``P_post``, ``K``, ``y``, ``F``,
``theta_used``) lives in the core's struct (:class:`omnihinf.core.FilterBuffer`):
reading an attribute copies it out, assigning one writes it in. ``predict()`` runs
``oh_filter_predict`` (``oh_filter_predict_h`` for a part of a period) and ``update()``
``oh_filter_update``; with ``on_infeasible="raise"``, which the core does not
implement, the update runs the NumPy reference on the struct's state. The core
measures x, y, theta (the default ``C``) with the heading wrapped, on an OmniModel.
"""

from __future__ import annotations

from typing import TYPE_CHECKING

import numpy as np

from omnihinf import core as _c
from omnihinf.errors import ConfigError, FilterError
from omnihinf.estimation.kalman import core_runs

if TYPE_CHECKING:  # the filter class this is mixed into, for the type checker only
    from omnihinf.estimation.kalman import _KalmanBase as _Mixin
else:
    _Mixin = object

_F64 = np.dtype(np.float64)
_NAN3 = np.full(3, np.nan)


class _Field:
    """A public filter attribute kept in the core's struct (its field ``key``)."""

    def __init__(self, key: str) -> None:
        self.key = key

    def __set_name__(self, owner, name: str) -> None:
        self.__doc__ = f"``{name}``, in the core's struct (field ``{self.key}``)."

    def __get__(self, obj, owner=None):
        if obj is None:
            return self
        return obj._fb.v[self.key].copy()

    def __set__(self, obj, value) -> None:
        obj._fb.v[self.key][:] = value


class _ThetaUsed:
    """``theta_used`` of the last update, in the core's struct."""

    def __get__(self, obj, owner=None):
        if obj is None:
            return self
        return float(obj._fb.theta_used[0])

    def __set__(self, obj, value) -> None:
        obj._fb.theta_used[0] = value


class CoreFilter(_Mixin):
    """The C backend of a filter (module docstring); mixed in before the filter's class."""

    backend = "c"
    x = _Field("x")
    P = _Field("P")
    x_prior = _Field("x_prior")
    P_prior = _Field("P_prior")
    x_post = _Field("x_post")
    P_post = _Field("P_post")
    K = _Field("K")
    y = _Field("nu")
    F = _Field("F")
    theta_used = _ThetaUsed()
    # members of the filter class this is mixed into that the C path reads
    on_infeasible: str
    W: np.ndarray
    theta: float

    def __init__(self, *args, **kwargs) -> None:
        self._fb = _c.FilterBuffer()
        self._fb_key: tuple | None = None
        self._theta_stale = False
        self._theta_max = np.inf
        super().__init__(*args, **kwargs)

    def _configured(self) -> _c.FilterBuffer:
        """The core's struct, its configuration rewritten when a setting changed."""
        key = (
            self._cfg_version,
            self.discretisation,
            self.prediction,
            self.substeps,
            self.wrap_index,
            id(self.C),
            id(self.model),
        )
        fb = self._fb
        if key != self._fb_key:
            if not core_runs(self.model, self.C, self.wrap_index):
                raise ConfigError(
                    "C, wrap_index, model: the C backend needs an OmniModel and the default C "
                    "(x, y, theta, wrap_index=2); build the filter with backend='numpy'"
                )
            fb.configure(
                self.model,
                self.Q,
                self.W,
                self.CtRiC,
                self.R_inv,
                float(self.theta),
                self.dt,
                self.discretisation == "zoh",
                self.prediction == "extended",
                self.substeps,
            )
            self._fb_key = key
        return fb

    @property
    def theta_max(self) -> float:
        """Last update's ``theta_max`` (computed on first read)."""
        if self._theta_stale:
            fb = self._fb
            b = _c._core.filter_theta_bound(fb.buf, fb.v["P_upd"].copy())
            self._theta_max = np.inf if b >= 1e299 else (b if b > 0 else np.nan)
            self._theta_stale = False
        return self._theta_max

    @theta_max.setter
    def theta_max(self, value: float) -> None:
        self._theta_max = value
        self._theta_stale = False

    def _lean(self) -> bool:
        """Whether the update and the prediction both run in the core."""
        return self.on_infeasible == "reduce"

    def _update_present(self, z) -> np.ndarray:
        """The update at the present time (``z`` checked, ``None``: none).

        ``oh_filter_update``; with ``on_infeasible="raise"`` the NumPy reference.
        """
        fb = self._configured()
        if not self._lean():
            return super()._update_present(z)
        st = _c._core.filter_update(fb.buf, _NAN3 if z is None else np.ascontiguousarray(z))
        if st == _c.ERR_NONFINITE:
            self.stats.skipped_updates += 1
        elif st < 0:
            raise FilterError(
                f"filter update failed: {_c.STATUS.get(st, st)} at update "
                f"{self.stats.updates}; check Q, R and P0"
            )
        else:
            self.stats.updates += 1
            if st == _c.WARN_THETA:
                self.stats.theta_reductions += 1
            self._theta_stale = self.theta > 0
        return fb.v["x_post"].copy()

    def _predict_h(self, u, h: float) -> None:
        """Predict over ``h`` s in the core (``oh_filter_predict_h`` for a part of a period)."""
        if abs(h - self.dt) <= 1e-9 * self.dt:
            super()._predict_h(u, h)
            return
        fb = self._configured()
        if _c._core.filter_predict_h(fb.buf, np.ascontiguousarray(u, dtype=float), h) != 0:
            raise ConfigError("u: not finite; pass finite torques")
        self.stats.repredicts += 1

    def _predict_step(self, u) -> np.ndarray:
        """One period with ``u`` held in the core (``oh_filter_predict``); returns ``x_prior``."""
        if not (type(u) is np.ndarray and u.dtype is _F64 and u.flags.c_contiguous):
            u = np.ascontiguousarray(u, dtype=float)
        if u.shape != (4,):
            raise ConfigError(f"u: expected shape (4,), got {u.shape}")
        fb = self._configured()
        if _c._core.filter_predict(fb.buf, u) != 0:
            raise ConfigError("u: not finite; pass finite torques")
        self.stats.predicts += 1
        return fb.v["x"].copy()

    def reset(self, x0) -> None:
        """Start at ``x0`` with covariance ``P0``; clear the counters (in the core's struct)."""
        super().reset(x0)
        self._theta_stale = False
        self._theta_max = np.inf

    def core_filter(self):
        """The core's filter struct (:class:`omnihinf.core.FilterBuffer`), or ``None``.

        ``None`` when a part of the step runs in NumPy (``on_infeasible="raise"``); the
        capability the compiled loop uses.
        """
        return self._configured() if self._lean() else None
