"""The H-infinity KF's path through the compiled core.

The core's functions are ``oh_filter_update`` and ``oh_filter_predict``.

:class:`CorePath` is mixed into :class:`~omnihinf.estimation.filters.HInfKalmanFilter`:
when :meth:`CorePath._lean` holds (C backend, an OmniModel, the default ``C`` with the
heading wrapped, ``on_infeasible="reduce"``) ``update()`` and ``predict()`` run in C and
the public state (``x``, ``P``, ``x_prior``, ``P_prior``, ``x_post``, ``P_post``, ``K``,
``y``, ``F``, ``theta_used``, ``theta_max``) lives in the core's struct: reading an
attribute copies it out, assigning ``x`` or ``P`` writes it in. Every other
configuration runs the NumPy reference the core is tested equal to.
"""

from __future__ import annotations

from typing import TYPE_CHECKING, cast

import numpy as np

from omnihinf import core as _c
from omnihinf.errors import ConfigError, FilterError
from omnihinf.model.equations import OmniModel
from omnihinf.sim.sensors import C as C_MEAS

if TYPE_CHECKING:  # the filter class this is mixed into, for the type checker only
    from omnihinf.estimation.filters import _KalmanBase as _Mixin
else:
    _Mixin = object

_F64 = np.dtype(np.float64)


class CorePath(_Mixin):
    """The C path of the H-infinity KF (see the module docstring)."""

    # update()/predict() in the compiled core (oh_filter_update / oh_filter_predict) when
    # _lean() holds; the code above stays the reference they are tested equal to, and
    # runs every other configuration. On the C path the public state (x, P, x_prior,
    # P_prior, x_post, P_post, K, y, F, theta_used, theta_max) lives in the core's
    # struct: reading an attribute copies it out, assigning x or P writes it in.
    _where = "py"  # where the state lives: "py" (__dict__) or "c" (the core's struct)
    _fb: _c.FilterBuffer | None = None
    _lean_key: tuple | None = None
    _lean_ok = False
    _theta_stale = False
    _theta_max_c = np.inf
    # members of HInfKalmanFilter (the class this is mixed into) that the C path reads
    on_infeasible: str
    W: np.ndarray
    CtRiC: np.ndarray
    theta: float

    def _lean(self) -> bool:
        """Whether the core implements this filter's options.

        Whether the core implements this filter's options (C backend, an OmniModel, the default
        ``C`` with the heading wrapped, ``on_infeasible="reduce"``); (re)writes the core's
        configuration when any of them changed.
        """
        key = (
            self._cfg_version,
            self.on_infeasible,
            self.wrap_index,
            self.backend,
            self.discretisation,
            self.prediction,
            self.substeps,
            id(self.C),
            id(self.model),
        )
        if key != self._lean_key:
            self._lean_key = key
            ok = (
                self.backend == "c"
                and self.on_infeasible == "reduce"
                and self.wrap_index == 2
                and isinstance(self.model, OmniModel)
                and self.C.shape == (3, 6)
                and bool(np.array_equal(self.C, C_MEAS))
            )
            if ok:
                if self._fb is None:
                    self._fb = _c.FilterBuffer()
                self._fb.configure(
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
            self._move("c" if ok else "py")
            self._lean_ok = ok
        return self._lean_ok

    def _move(self, where: str) -> None:
        """Move the public state between ``__dict__`` and the core's struct."""
        if where == self._where:
            return
        if where == "c":
            d = self.__dict__
            for name in _C_STATE:
                if "_s_" + name in d:
                    self._c_set(name, d["_s_" + name])
            self._where = "c"
        else:
            vals = {name: self._c_get(name) for name in _C_STATE}
            self._where = "py"
            self.__dict__["_s_theta_max"] = self.theta_max
            for name, val in vals.items():
                self.__dict__["_s_" + name] = val

    def _c_get(self, name: str):
        fb = cast(_c.FilterBuffer, self._fb)  # the state is in the core: _lean() made it
        if name == "theta_used":
            return float(fb.theta_used[0])
        return fb.v[_C_FIELD.get(name, name)].copy()

    def _c_set(self, name: str, value) -> None:
        fb = cast(_c.FilterBuffer, self._fb)  # the state is in the core: _lean() made it
        if name == "theta_used":
            fb.theta_used[0] = value
        else:
            fb.v[_C_FIELD.get(name, name)][:] = value

    @property
    def theta_max(self) -> float:
        """Last update's ``theta_max`` (on the C path computed on first read)."""
        if self._where == "c":
            if self._theta_stale:
                fb = cast(_c.FilterBuffer, self._fb)  # _where == "c": _lean() made it
                b = _c._core.filter_theta_bound(fb.buf, fb.v["P_upd"].copy())
                self._theta_max_c = np.inf if b >= 1e299 else (b if b > 0 else np.nan)
                self._theta_stale = False
            return self._theta_max_c
        return self.__dict__.get("_s_theta_max", np.inf)

    @theta_max.setter
    def theta_max(self, value: float) -> None:
        if self._where == "c":
            self._theta_max_c = value
            self._theta_stale = False
        else:
            self.__dict__["_s_theta_max"] = value

    def _update_present(self, z) -> np.ndarray:
        """The update at the present time (``z`` checked, ``None``: none).

        Runs ``oh_filter_update`` in the core when :meth:`_lean` holds, else the NumPy
        reference of the base class.
        """
        if not self._lean():
            return super()._update_present(z)
        fb = cast(_c.FilterBuffer, self._fb)  # _lean() holds: it made the struct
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
        """Predict over ``h`` s in the core (``oh_filter_predict_h``) when :meth:`_lean` holds."""
        if not self._lean() or abs(h - self.dt) <= 1e-9 * self.dt:
            super()._predict_h(u, h)
            return
        fb = cast(_c.FilterBuffer, self._fb)  # _lean() holds: it made the struct
        if _c._core.filter_predict_h(fb.buf, np.ascontiguousarray(u, dtype=float), h) != 0:
            raise ConfigError("u: not finite; pass finite torques")
        self.stats.repredicts += 1

    def _predict_step(self, u) -> np.ndarray:
        """Time update over one period with ``u`` held; returns ``x_prior``.

        Runs ``oh_filter_predict`` in the core when :meth:`_lean` holds, else the NumPy
        reference of the base class.
        """
        if not self._lean():
            return super()._predict_step(u)
        if not (type(u) is np.ndarray and u.dtype is _F64 and u.flags.c_contiguous):
            u = np.ascontiguousarray(u, dtype=float)
        if u.shape != (4,):
            raise ConfigError(f"u: expected shape (4,), got {u.shape}")
        fb = cast(_c.FilterBuffer, self._fb)  # _lean() holds: it made the struct
        if _c._core.filter_predict(fb.buf, u) != 0:
            raise ConfigError("u: not finite; pass finite torques")
        self.stats.predicts += 1
        return fb.v["x"].copy()

    def reset(self, x0) -> None:
        """Start at ``x0`` with covariance ``P0``; clear the counters (and the core's struct)."""
        super().reset(x0)
        if self._where == "c":
            self._theta_stale = False
            self._theta_max_c = np.inf

    def core_filter(self):
        """The core's filter struct, or ``None``.

        The core's filter struct (:class:`omnihinf.core.FilterBuffer`) when the C path runs this
        filter, else ``None`` (the capability the compiled loop uses).
        """
        return self._fb if self._lean() else None


#: Public state kept in the core's struct on the C path (``y`` is its ``nu``).
_C_STATE = ("x", "P", "x_prior", "P_prior", "x_post", "P_post", "K", "y", "F", "theta_used")
_C_FIELD = {"y": "nu"}
_NAN3 = np.full(3, np.nan)


def _state_property(name: str) -> property:
    """A public filter attribute that lives in the core's struct on the C path."""
    key = "_s_" + name

    def fget(self):
        if self._where == "c":
            return self._c_get(name)
        try:
            return self.__dict__[key]
        except KeyError:
            raise AttributeError(name) from None

    def fset(self, value) -> None:
        if self._where == "c":
            self._c_set(name, value)
        else:
            self.__dict__[key] = value

    return property(fget, fset, doc=f"``{name}`` (see the class docstring).")


for _name in _C_STATE:
    setattr(CorePath, _name, _state_property(_name))
del _name
