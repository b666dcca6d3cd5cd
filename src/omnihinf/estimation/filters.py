r"""State estimators: the paper's H-infinity Kalman filter (Section 5) and an EKF.

Both filters measure ``y = C x + v`` with ``C`` of eq. (29) (x1, x3, x5) and follow the
:class:`omnihinf.sim.simulate.Estimator` protocol (``reset(x0)``, ``update(y) -> x_post``,
``predict(u) -> x_prior``) and the filterpy naming (``x``, ``P``, ``x_prior``,
``P_prior``, ``x_post``, ``P_post``, ``K``, ``y`` the innovation, ``F`` the discrete
transition matrix, ``Q``, ``R``).

H-infinity Kalman filter, eqs. (64)-(65)
-----------------------------------------
Measurement update, with the heading component of the innovation wrapped to (-pi, pi]:

.. math::
    D(k) = [I - \theta W P^-(k) + C^T R^{-1} C P^-(k)]^{-1}, \qquad
    K(k) = P^-(k) D(k) C^T R^{-1},

    \hat x(k) = \hat x^-(k) + K(k)\,\mathrm{wrap}(y(k) - C \hat x^-(k)), \qquad
    P(k) = P^-(k) D(k) = (P^-(k)^{-1} - \theta W + C^T R^{-1} C)^{-1}.

Time update, propagating the *estimate* (docs/errata.md; the print shows ``x(k)``):

.. math::
    \hat x^-(k+1) = \Phi(\hat x(k), u(k)), \qquad
    P^-(k+1) = F(k) P^-(k) D(k) F^T(k) + Q .

With ``theta = 0`` this is the ordinary Kalman filter: ``P^- D = (P^{-1} + C^T R^{-1}
C)^{-1}`` and ``K = P^- C^T (C P^- C^T + R)^{-1}`` (tested to rounding).

Feasibility: ``M - theta W > 0`` with ``M = inv(P^-) + C^T inv(R) C`` holds exactly for
``theta < theta_max = 1 / lambda_max(W, M)`` (generalised eigenvalue, via the Cholesky
factor of ``M``), computed at every update. ``on_infeasible="raise"`` raises
:class:`~omnihinf.errors.FilterError` when ``theta >= theta_max``. ``"reduce"``
(default) uses ``theta_k = min(theta, theta_max / 10)`` for that step and counts the
steps where this bites in ``stats.theta_reductions``: then ``M - theta_k W >= 0.9 M``,
so the posterior covariance is at most 1/0.9 times the Kalman one of that step
(merely staying feasible, ``theta -> theta_max``, makes ``P`` arbitrarily large, and
the inflation compounds from step to step). The
user's ``theta`` is never changed; ``theta_used`` and ``theta_max`` hold the last
step's values.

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

so ``F = e^{A dt}`` and the state prediction is ``x_post + Gamma c``.
``discretisation="zoh"`` (default) evaluates this 7x7 exponential exactly (scaling and
squaring of a degree-12 Taylor series; agrees with ``scipy.linalg.expm`` to about
1e-14, which is far slower on this machine); ``"euler"`` uses ``F = I + A dt`` and
``x_post + c dt`` (first order in ``dt``; at ``dt = 1 ms`` the two differ by
``O(|A|^2 dt^2)``, about 1e-4 relative).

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
from collections import deque
from dataclasses import dataclass

import numpy as np

from omnihinf import core as _c
from omnihinf._validation import as_array, as_positive, check_psd
from omnihinf.errors import ConfigError, FilterError
from omnihinf.estimation.core_path import CorePath
from omnihinf.estimation.discretise import _jacobians, discretise
from omnihinf.estimation.tuning import (
    DEFAULT_NOISE,
    default_filter_tuning,
    steady_state_prior,
)
from omnihinf.model.angles import wrap
from omnihinf.model.equations import OmniModel
from omnihinf.model.params import RobotParams
from omnihinf.sim.latency import HISTORY
from omnihinf.sim.plants import integrate
from omnihinf.sim.sensors import C as C_MEAS

_F64 = np.dtype(np.float64)
#: ``on_infeasible="reduce"`` keeps ``theta <= REDUCE_MARGIN * theta_max`` at each step.
REDUCE_MARGIN = 0.1
#: Default theta of the H-infinity filter (dimensionless with the default ``W="auto"``).
DEFAULT_THETA = 0.002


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


class _KalmanBase:
    """Shared model, discretisation and prediction of the two filters."""

    name = "kf"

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
        if backend not in ("auto", "c", "numpy"):
            raise ConfigError(f"backend: unknown option {backend!r}; use auto, c or numpy")
        omni = isinstance(self.model, OmniModel) and n == 6
        if backend == "c" and not (_c.HAVE_CORE and omni):
            raise ConfigError(
                "backend: 'c' needs the compiled core and an OmniModel; use 'numpy' or 'auto'"
            )
        self.backend = "c" if (backend != "numpy" and _c.HAVE_CORE and omni) else "numpy"
        self._pfb: _c.FilterBuffer | None = _c.FilterBuffer() if self.backend == "c" else None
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
        # late measurements: the inputs of the last periods and the anchor (the estimate
        # at the time of the last applied measurement)
        self._k = 0
        self._ring: deque[tuple[int, np.ndarray]] = deque(maxlen=self.history)
        self._xa, self._Pa, self._ta = x0.copy(), self.P.copy(), 0.0
        # the anchor is kept up to date by present-time updates only once a late
        # measurement has been seen (a filter fed only timely ones pays nothing)
        self._late_seen, self._anchor_ok = False, True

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

    #: Periods of input history kept for late measurements.
    history = HISTORY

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
        if z is not None:
            if self._late_seen:
                self._xa, self._Pa, self._ta = self.x.copy(), self.P.copy(), self._k * self.dt
            else:
                self._anchor_ok = False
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
        u = np.asarray(u, dtype=float)
        x = self.x
        if self._pfb is not None:
            return self._c_predict(self._pfb, x, u)
        return self._py_predict(x, u, self.dt)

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

    # ---------------------------------------------------------------- late measurements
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

    def _c_predict(self, fb: _c.FilterBuffer, x, u) -> np.ndarray:
        """:meth:`predict` in the compiled core (the filter's struct ``fb``).

        ``oh_filter_predict``, the same arithmetic as the NumPy path to rounding.
        """
        if u.shape != (4,):
            raise ConfigError(f"u: expected shape (4,), got {u.shape}")
        if self._pfb_key != self._cfg_version:
            fb.configure(
                self.model,
                self.Q,
                np.zeros((6, 6)),
                np.zeros((6, 6)),
                np.zeros((3, 3)),
                0.0,
                self.dt,
                self.discretisation == "zoh",
                self.prediction == "extended",
                self.substeps,
            )
            self._pfb_key = self._cfg_version
        fb.v["x"][:] = x
        fb.v["P"][:] = self.P
        if _c._core.filter_predict(fb.buf, np.ascontiguousarray(u, dtype=float)) != 0:
            raise ConfigError("u: not finite; pass finite torques")
        self.F = fb.v["F"].copy()
        self.x = fb.v["x"].copy()
        self.P = fb.v["P"].copy()
        self.x_prior, self.P_prior = self.x.copy(), self.P.copy()
        self.stats.predicts += 1
        return self.x_prior.copy()

    # ---------------------------------------------------------------- configuration
    # Q, R and dt are the filter's state: assigning them takes effect at the next call
    # on every backend; the arrays are read-only, so an in-place edit is an error
    # instead of a change that one backend would not see.
    _cfg_version = 0
    _pfb_key = -1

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
        self._cfg_version += 1
        self._derive()

    def _derive(self) -> None:
        """Recompute what depends on ``R`` (subclasses)."""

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


class ExtendedKalmanFilter(CorePath, _KalmanBase):
    r"""Extended Kalman filter on the same model and discretisation.

    Update: ``S = C P^- C^T + R``, ``K = P^- C^T S^{-1}``, ``x = x^- + K wrap(y - C x^-)``,
    ``P = (I - K C) P^- (I - K C)^T + K R K^T`` (Joseph form). Prediction as in the
    module docstring; with ``prediction="extended"`` the state is propagated through
    the nonlinear model (the textbook EKF).

    On the compiled core (``backend="auto"`` or ``"c"``, an OmniModel, the default ``C``
    with the heading wrapped) the update runs in the core as the H-infinity KF update
    with ``theta = 0``, ``P = (inv(P^-) + C^T R^{-1} C)^{-1}`` and ``K = P C^T R^{-1}``:
    the same posterior as the Joseph form in exact arithmetic (the two agree to
    rounding, tested); the filter then also runs inside the compiled closed loop
    (``core_filter()``). Every other configuration runs the NumPy Joseph form.

    Parameters
    ----------
    model : OmniModel or LinearModel
        The filter's model (nominal parameters).
    dt : float
        Sampling period, s.
    Q : (6, 6) array, optional
        Discrete process-noise covariance per period (default
        :func:`default_filter_tuning`).
    R : (3, 3) array, optional
        Measurement covariance (m^2, m^2, rad^2).
    P0 : (6, 6) array, optional
        Initial covariance (default :meth:`default_P0`).
    C : (m, n) array, optional
        Measurement matrix (default eq. (29)).
    prediction : {"linear", "extended"}
    discretisation : {"zoh", "euler"}
    substeps : int
        RK4 substeps of the extended prediction.
    wrap_index : int or None
        Measurement component that is an angle (default 2, the heading).
    """

    name = "ekf"
    # the core's update with theta = 0 is the Kalman update (CorePath reads these)
    theta = 0.0
    on_infeasible = "reduce"

    @property
    def W(self) -> np.ndarray:
        """No H-infinity weight: the zero matrix (the core's update with ``theta = 0``)."""
        return np.zeros((self.n, self.n))

    @W.setter
    def W(self, value) -> None:
        raise ConfigError("W: the EKF has no H-infinity weight; use HInfKalmanFilter")

    def _derive(self) -> None:
        self.CtRiC = _frozen(self.C.T @ self.R_inv @ self.C)

    def _correct(self, z: np.ndarray) -> None:
        nu = self.innovation(z)
        self.x_post, self.P_post, self.K = _py_ekf_update(self.P, self.x_prior, nu, self.C, self.R)
        self.y = nu


class HInfKalmanFilter(CorePath, _KalmanBase):
    r"""The paper's H-infinity Kalman filter, eqs. (64)-(65).

    Parameters
    ----------
    model, dt, Q, R, P0, C, prediction, discretisation, substeps, wrap_index
        As :class:`ExtendedKalmanFilter`.
    theta : float
        Attenuation parameter ``theta >= 0`` (units of 1/W; default
        :data:`DEFAULT_THETA`). ``0`` gives the Kalman filter.
    W : (6, 6) array or "auto"
        Weight of the estimation error in the H-infinity criterion, symmetric positive
        semi-definite. ``"auto"`` (default): the Kalman filter's steady-state posterior
        information at rest (:func:`steady_state_weight`), which scales each state
        by its own uncertainty (an identity in SI units would weigh a 1e-4 m position
        error like a 1e-4 rad/s rate error). ``theta`` is then dimensionless, the
        fraction of the typical information removed at each update (the condition
        holds at the Kalman steady state for ``theta < 1``). Applied every period the
        removal compounds: measured on the default robot at ``dt = 1 ms``, ``theta =
        0.002`` (default) widens the steady-state standard deviations by about 5 %,
        ``0.003`` by 12-15 %, and from ``0.01`` the covariance runs up to the
        feasibility limit (estimates barely filtered). Scale ``theta`` with ``dt``.
    backend : {"auto", "c", "numpy"}
        ``"auto"``: the compiled core when it is built and the model is an
        :class:`~omnihinf.model.equations.OmniModel`, else NumPy (same results to rounding).
    on_infeasible : {"reduce", "raise"}
        What to do when ``inv(P^-) - theta W + C^T inv(R) C`` is not positive definite
        (module docstring).
    """

    name = "hinf"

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
        theta=DEFAULT_THETA,
        W="auto",
        on_infeasible: str = "reduce",
        backend: str = "auto",
    ) -> None:
        if on_infeasible not in ("reduce", "raise"):
            raise ConfigError(
                f"on_infeasible: unknown option {on_infeasible!r}; use 'reduce' or 'raise'"
            )
        self.on_infeasible = on_infeasible
        super().__init__(
            model, dt, Q, R, P0, C, prediction, discretisation, substeps, wrap_index, backend
        )
        if isinstance(W, str):
            if W != "auto":
                raise ConfigError(f"W: expected a (6, 6) matrix or 'auto', got {W!r}")
            W = np.linalg.inv(self.default_P0()) + self.CtRiC
            W = 0.5 * (W + W.T)
        self.W = W
        self.theta = theta
        self.theta_used = self.theta
        self.theta_max = np.inf

    def _derive(self) -> None:
        self.CtRiC = _frozen(self.C.T @ self.R_inv @ self.C)

    @property
    def W(self) -> np.ndarray:
        """Weight of the estimation error (read-only array; assign to change)."""
        return self._W

    @W.setter
    def W(self, value) -> None:
        self._W = _frozen(check_psd(as_array(value, "W", (self.n, self.n)), "W"))
        self._cfg_version += 1

    @property
    def theta(self) -> float:
        """Attenuation parameter (``>= 0``); assigning it takes effect at the next update."""
        return self._theta

    @theta.setter
    def theta(self, value) -> None:
        self._theta = as_positive(value, "theta", allow_zero=True)
        self._cfg_version += 1

    def theta_bound(self, P_prior: np.ndarray | None = None) -> float:
        """``theta_max = 1 / lambda_max(W, M)``, ``M = inv(P^-) + C^T inv(R) C``.

        The condition ``M - theta W > 0`` holds exactly for ``theta < theta_max``.
        """
        P = self.P if P_prior is None else P_prior
        return float(_py_theta_bound(np.asarray(P, dtype=float), self.W, self.CtRiC))

    def feasible(self, theta: float, P_prior: np.ndarray | None = None) -> bool:
        """Whether ``inv(P^-) - theta W + C^T inv(R) C`` is positive definite."""
        return theta < self.theta_bound(P_prior)

    def _correct(self, z: np.ndarray) -> None:
        P = self.P
        theta = self.theta
        if theta > 0:
            bound = self.theta_bound(P)
            self.theta_max = bound
            if self.on_infeasible == "raise" and theta >= bound:
                raise FilterError(
                    f"theta: {theta:.4g} violates inv(P-) - theta W + C' inv(R) C > 0 at "
                    f"update {self.stats.updates} (largest feasible theta {bound:.4g}); "
                    "lower theta, scale W down, or use on_infeasible='reduce'"
                )
            if self.on_infeasible == "reduce" and theta > REDUCE_MARGIN * bound:
                theta = REDUCE_MARGIN * bound
                self.stats.theta_reductions += 1
        self.theta_used = theta
        nu = self.innovation(z)
        self.x_post, self.P_post, self.K = _py_hinf_update(
            P, self.x_prior, nu, float(theta), self.W, self.CtRiC, self.Ct, self.R_inv
        )
        self.y = nu


def _frozen(a) -> np.ndarray:
    """A read-only float copy (configuration matrices are changed by assignment)."""
    out = np.array(a, dtype=float)
    out.flags.writeable = False
    return out


def theta_bound(filt: HInfKalmanFilter, P_prior=None) -> float:
    """Largest ``theta`` with ``inv(P^-) - theta W + C^T inv(R) C > 0`` at ``P_prior``.

    ``1 / lambda_max`` of the generalised eigenproblem ``W v = lambda M v`` with ``M =
    inv(P^-) + C^T inv(R) C`` (``P_prior`` defaults to the filter's present ``P``);
    ``inf`` when ``W = 0``.
    """
    P = filt.P if P_prior is None else as_array(P_prior, "P_prior", (filt.n, filt.n))
    Mi = np.linalg.inv(P) + filt.CtRiC
    L = np.linalg.cholesky(0.5 * (Mi + Mi.T))
    Li = np.linalg.inv(L)
    lam = float(np.linalg.eigvalsh(Li @ filt.W @ Li.T).max())
    return np.inf if lam <= 0 else 1.0 / lam


ESTIMATORS = ("none", "hinf", "ekf")


def make_estimator(
    kind: str,
    model: OmniModel,
    dt: float,
    noise=DEFAULT_NOISE,
    theta: float = DEFAULT_THETA,
    prediction: str = "linear",
):
    """Build the named estimator with the default tuning.

    Build the named estimator (``"hinf"``, ``"ekf"``; ``"none"`` gives ``None``) with the default
    tuning of :func:`default_filter_tuning` for the given sensor noise.
    """
    if kind not in ESTIMATORS:
        raise ConfigError(f"estimator: unknown estimator {kind!r}; use none, hinf or ekf")
    if kind == "none":
        return None
    Q, R = default_filter_tuning(model.params, dt, noise)
    if kind == "ekf":
        return ExtendedKalmanFilter(model, dt, Q, R, prediction=prediction)
    return HInfKalmanFilter(model, dt, Q, R, prediction=prediction, theta=theta)


# --------------------------------------------------------------------------- NumPy updates
def _py_theta_bound(P, W, CtRiC):
    Mi = np.linalg.inv(P) + CtRiC
    L = np.linalg.cholesky(0.5 * (Mi + Mi.T))
    Li = np.linalg.inv(L)
    G = Li @ W @ Li.T
    lam = np.linalg.eigvalsh(0.5 * (G + G.T))[-1]
    if lam <= 0.0:
        return np.inf
    return 1.0 / lam


def _py_hinf_update(P, x_prior, nu, theta, W, CtRiC, Ct, Rinv):
    n = P.shape[0]
    D = np.linalg.inv(np.eye(n) - theta * (W @ P) + CtRiC @ P)
    PD = P @ D
    K = PD @ Ct @ Rinv
    x_post = x_prior + K @ nu
    Pp = 0.5 * (PD + PD.T)
    return x_post, Pp, K


def _py_ekf_update(P, x_prior, nu, C, R):
    n = P.shape[0]
    PCt = P @ C.T
    S = C @ PCt + R
    K = PCt @ np.linalg.inv(S)
    IKC = np.eye(n) - K @ C
    Pp = IKC @ P @ IKC.T + K @ R @ K.T
    Pp = 0.5 * (Pp + Pp.T)
    return x_prior + K @ nu, Pp, K
