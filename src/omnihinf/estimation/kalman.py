r"""What the two filters share: configuration, the discrete-time model, the prediction.

Both filters measure ``y = C x + v`` with ``C`` of eq. (29) (x1, x3, x5) and follow the
:class:`omnihinf.protocols.Estimator` protocol (``reset(x0)``, ``update(y) -> x_post``,
``predict(u) -> x_prior``) and the filterpy naming (``x``, ``P``, ``x_prior``,
``P_prior``, ``x_post``, ``P_post``, ``K``, ``y`` the innovation, ``F`` the discrete
transition matrix, ``Q``, ``R``).

The discrete-time model
-----------------------
Every ``predict(u)`` linearises the filter's model at ``(x_post, u)`` (eqs. (32)-(33)):
``A = df/dx + sum_i dg_i/dx u_i``, and uses the affine Taylor model about that point,
``xdot ~ c + A (x - x_post)`` with ``c = f(x_post) + g(x_post) u``. Over one period
``dt`` with ``u`` held (zero-order hold):

.. math::
    \exp\!\left(\begin{bmatrix} A & c \\ 0 & 0 \end{bmatrix} dt\right)
    = \begin{bmatrix} F & \Gamma c \\ 0 & 1 \end{bmatrix}, \qquad
    \Gamma = \int_0^{dt} e^{A s} ds,

so ``F = e^{A dt}`` and the state prediction is ``x_post + Gamma c``; the covariance
``P^-(k+1) = F P(k) F^T + Q``. ``discretisation="zoh"`` (default) evaluates this 7x7
exponential exactly (scaling and squaring of a degree-12 Taylor series; agrees with
``scipy.linalg.expm`` to about 1e-14, which is far slower on this machine);
``"euler"`` uses ``F = I + A dt`` and ``x_post + c dt`` (first order in ``dt``; at
``dt = 1 ms`` the two differ by ``O(|A|^2 dt^2)``, about 1e-4 relative).

This is the paper's ``A x_hat + B u`` written in deviations from the operating point:
in absolute coordinates the linear model drops the Taylor constant ``f(x*) - A x*``,
whose heading terms grow with the (unbounded) heading of a spinning robot, so the
literal form is only exact for a linear model (:class:`LinearModel`, where both agree).

``prediction="extended"`` replaces the state prediction by an RK4 integration of the
full nonlinear model over ``dt`` (``substeps`` steps); ``F`` and the covariance are the
same. This is the usual "extended" filter.

Process noise ``Q`` (discrete, per period) and measurement noise ``R`` are given
directly, or built by :func:`default_filter_tuning` (white acceleration noise).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from omnihinf import core as _c
from omnihinf._validation import as_array, as_positive, check_psd
from omnihinf.errors import ConfigError
from omnihinf.estimation.discretise import _jacobians, discretise
from omnihinf.estimation.late import LateMeasurements
from omnihinf.estimation.tuning import default_filter_tuning, steady_state_prior
from omnihinf.model.angles import wrap
from omnihinf.model.equations import OmniModel
from omnihinf.model.integration import integrate
from omnihinf.model.measurement import C as C_MEAS
from omnihinf.model.params import RobotParams

BACKENDS = ("auto", "c", "numpy")


@dataclass
class FilterStats:
    """Counters of one filter run."""

    predicts: int = 0
    updates: int = 0
    skipped_updates: int = 0
    theta_reductions: int = 0
    late_updates: int = 0
    dropped_old: int = 0
    dropped_order: int = 0
    repredicts: int = 0


def core_runs(model, C, wrap_index) -> bool:
    """Whether the compiled core implements a filter on ``model`` measuring ``C``.

    The core's filter is the OmniModel's, measuring x, y, theta (the default ``C``) with
    the heading (measurement 2) wrapped.
    """
    return (
        isinstance(model, OmniModel)
        and wrap_index == 2
        and np.shape(C) == C_MEAS.shape
        and bool(np.array_equal(C, C_MEAS))
    )


def filter_backend(backend: str, model, C, wrap_index) -> str:
    """``"c"`` or ``"numpy"`` for a requested ``backend`` and the filter's model and ``C``."""
    if backend not in BACKENDS:
        raise ConfigError(f"backend: unknown option {backend!r}; use auto, c or numpy")
    if backend == "numpy":
        return "numpy"
    model = model if model is not None else OmniModel()
    C = C_MEAS if C is None else C
    ok = _c.HAVE_CORE and core_runs(model, C, wrap_index)
    if backend == "c" and not ok:
        raise ConfigError(
            "backend: 'c' needs the compiled core, an OmniModel and the default C "
            "(x, y, theta, wrap_index=2); use 'numpy' or 'auto'"
        )
    return "c" if ok else "numpy"


class _KalmanBase(LateMeasurements):
    """Shared model, discretisation and prediction of the two filters."""

    name = "kf"
    #: The backend this class implements (``"numpy"`` or ``"c"``).
    backend = "numpy"

    def __init__(
        self,
        model=None,
        dt: float = 1e-3,
        Q=None,
        R=None,
        P0=None,
        C=None,
        prediction: str = "linear",
        discretisation: str = "zoh",
        substeps: int = 4,
        wrap_index: int | None = 2,
        backend: str = "auto",
    ) -> None:
        self.model = model if model is not None else OmniModel()
        self.dt = as_positive(dt, "dt")
        if prediction not in ("linear", "extended"):
            raise ConfigError(
                f"prediction: unknown option {prediction!r}; use 'linear' or 'extended'"
            )
        if discretisation not in ("zoh", "euler"):
            raise ConfigError(
                f"discretisation: unknown method {discretisation!r}; use 'zoh' or 'euler'"
            )
        if prediction == "extended" and not isinstance(self.model, OmniModel):
            raise ConfigError("prediction: 'extended' needs an OmniModel; use 'linear'")
        self.prediction, self.discretisation = prediction, discretisation
        self.substeps = int(substeps)
        self.C = C_MEAS.copy() if C is None else as_array(C, "C", (None, None))
        n, m = self.C.shape[1], self.C.shape[0]
        self.n, self.m = n, m
        if Q is None or R is None:
            params = getattr(self.model, "params", RobotParams())
            Qd, Rd = default_filter_tuning(params, self.dt)
        self.Q = check_psd(Qd if Q is None else as_array(Q, "Q", (n, n)), "Q")
        self.R = check_psd(Rd if R is None else as_array(R, "R", (m, m)), "R", strict=True)
        self.P0 = None if P0 is None else check_psd(as_array(P0, "P0", (n, n)), "P0", strict=True)
        if wrap_index is not None and not 0 <= wrap_index < m:
            raise ConfigError(
                f"wrap_index: {wrap_index} is not a measurement index "
                f"(0..{m - 1}); use None for no angle"
            )
        self.wrap_index = wrap_index
        if backend not in BACKENDS:
            raise ConfigError(f"backend: unknown option {backend!r}; use auto, c or numpy")
        if backend == "c" and self.backend != "c":
            raise ConfigError(
                f"backend: 'c' is the C classes'; {type(self).__name__} runs NumPy "
                "(subclass the filter's Core class to run on the core, or use backend='auto')"
            )
        self.Ct = np.ascontiguousarray(self.C.T)
        self._P_ss: np.ndarray | None = None
        self.reset(np.zeros(n))

    # ---------------------------------------------------------------- protocol
    def default_P0(self) -> np.ndarray:
        """Default initial covariance.

        The Kalman steady state at rest (:func:`steady_state_prior`), computed once per filter.
        """
        if self._P_ss is None:
            self._P_ss = steady_state_prior(self)
        return self._P_ss.copy()

    def diffuse_P0(self) -> np.ndarray:
        """A diffuse start: ``R`` on the measured states, (0.05 units/s)^2 elsewhere."""
        P0 = np.eye(self.n) * 0.05**2
        for j in range(self.m):
            i = int(np.argmax(np.abs(self.C[j])))
            P0[i, i] = self.R[j, j]
        return P0

    def reset(self, x0) -> None:
        """Start at ``x0`` with covariance ``P0``; clear the counters."""
        x0 = as_array(x0, "x0", (self.n,))
        self.x = x0.copy()
        self.P = (self.P0 if self.P0 is not None else self.default_P0()).copy()
        self.x_prior, self.P_prior = self.x.copy(), self.P.copy()
        self.x_post, self.P_post = self.x.copy(), self.P.copy()
        self.F = np.eye(self.n)
        self.K = np.zeros((self.n, self.m))
        self.y = np.zeros(self.m)
        self.stats = FilterStats()
        self._reset_late(x0)

    def innovation(self, z: np.ndarray) -> np.ndarray:
        """``z - C x_prior`` with the angle component wrapped to (-pi, pi]."""
        nu = z - self.C @ self.x_prior
        if self.wrap_index is not None:
            nu[self.wrap_index] = wrap(nu[self.wrap_index])
        return nu

    def _measurement(self, z) -> np.ndarray | None:
        if z is None:
            return None
        z = np.asarray(z, dtype=float)
        if z.shape != (self.m,):
            raise ConfigError(f"y: expected shape ({self.m},), got {z.shape}")
        if not math.isfinite(float(z.sum())):
            if np.isnan(z).any():
                return None
            raise ConfigError("y: measurement contains infinity; pass finite values or NaN")
        return z

    def update(self, y, age: float = 0.0) -> np.ndarray:
        r"""Measurement update with ``y`` taken ``age`` s ago; returns the present estimate.

        ``y`` ``None`` or NaN: no update (counted in ``stats.skipped_updates``). With
        ``age = 0`` this is the update of eqs. (64)-(65) at the present time. With
        ``age > 0`` the measurement is applied at its own time ``t_m = t - age``: from
        the estimate at the last applied measurement (the anchor, ``t_a <= t_m``) the
        filter predicts with the stored inputs to ``t_m`` (a partial period ``h`` with
        ``Q h / dt``), updates, and predicts forward to now; the result is the present
        ``x``, ``P``. A measurement older than the anchor (out of order) or than the
        :attr:`history` periods of stored inputs is dropped and counted
        (``stats.dropped_order``, ``stats.dropped_old``). A filter fed only timely
        measurements keeps no anchor; after such updates the first late measurement is
        taken as out of order (the estimate already holds everything up to now) and
        every later one is applied at its time.
        """
        if age:
            return self._late_update(y, age)
        z = self._measurement(y)
        out = self._update_present(z)
        self._after_present_update(z is not None)
        return out

    def _update_present(self, z) -> np.ndarray:
        """The update at the present time (``z`` checked; ``None``: none)."""
        # arrays are never modified in place, so the attributes may share them
        self.x_prior, self.P_prior = self.x, self.P
        if z is None:
            self.stats.skipped_updates += 1
            self.x_post, self.P_post = self.x, self.P
            return self.x_post.copy()
        self._correct(z)
        self.stats.updates += 1
        self.x, self.P = self.x_post, self.P_post
        return self.x_post.copy()

    def predict(self, u) -> np.ndarray:
        """Time update over one period with the input ``u`` held; returns ``x_prior``."""
        out = self._predict_step(u)
        self._remember(u)
        return out

    def _predict_step(self, u) -> np.ndarray:
        """The time update of :meth:`predict` (without the input history)."""
        return self._py_predict(self.x, np.asarray(u, dtype=float), self.dt)

    def _py_predict(self, x, u, h: float) -> np.ndarray:
        A, _ = _jacobians(self.model, x, u)
        c = self.model.dynamics(x, u)
        F, delta = discretise(A, c, h, self.discretisation)
        if self.prediction == "extended":
            x_new = integrate(self.model, x, u, h, self.substeps)
        else:
            x_new = x + delta
        Q = self.Q if h == self.dt else self.Q * (h / self.dt)
        P_new = F @ self.P @ F.T + Q
        self.F = F
        self.x = x_new
        self.P = 0.5 * (P_new + P_new.T)
        self.x_prior, self.P_prior = self.x.copy(), self.P.copy()
        self.stats.predicts += 1
        return self.x_prior.copy()

    def _lean(self) -> bool:
        """Whether the update and the prediction both run in the compiled core."""
        return False

    def core_filter(self):
        """The core's filter struct (:class:`omnihinf.core.FilterBuffer`), or ``None``.

        The capability the compiled loop uses: ``None`` unless the core runs this filter.
        """
        return None

    # ---------------------------------------------------------------- configuration
    # Q, R and dt are the filter's state: assigning them takes effect at the next call
    # on every backend; the arrays are read-only, so an in-place edit is an error
    # instead of a change that one backend would not see.
    _cfg_version = 0

    @property
    def Q(self) -> np.ndarray:
        """Discrete process-noise covariance per period (read-only array; assign to change)."""
        return self._Q

    @Q.setter
    def Q(self, value) -> None:
        self._Q = _frozen(check_psd(as_array(value, "Q", (self.n, self.n)), "Q"))
        self._cfg_version += 1

    @property
    def R(self) -> np.ndarray:
        """Measurement covariance (read-only array; assign to change)."""
        return self._R

    @R.setter
    def R(self, value) -> None:
        R = check_psd(as_array(value, "R", (self.m, self.m)), "R", strict=True)
        self._R = _frozen(R)
        self.R_inv = _frozen(np.linalg.inv(R))
        self.CtRiC = _frozen(self.C.T @ self.R_inv @ self.C)
        self._cfg_version += 1

    @property
    def dt(self) -> float:
        """Sampling period, s."""
        return self._dt

    @dt.setter
    def dt(self, value) -> None:
        self._dt = as_positive(value, "dt")
        self._cfg_version += 1

    def _correct(self, z: np.ndarray) -> None:  # pragma: no cover - abstract
        raise NotImplementedError


def _frozen(a) -> np.ndarray:
    """A read-only float copy (configuration matrices are changed by assignment)."""
    out = np.array(a, dtype=float)
    out.flags.writeable = False
    return out
