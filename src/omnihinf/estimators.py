r"""State estimators: the paper's H-infinity Kalman filter (Section 5) and an EKF.

Both filters measure ``y = C x + v`` with ``C`` of eq. (29) (x1, x3, x5) and follow the
:class:`omnihinf.simulation.Estimator` protocol (``reset(x0)``, ``update(y) -> x_post``,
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

Time update, propagating the *estimate* (ERRATA.md; the print shows ``x(k)``):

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
from dataclasses import dataclass

import numpy as np
from scipy.linalg import solve_discrete_are

from ._kernels import F_THU
from ._validation import as_array, as_positive, check_psd
from .angles import wrap
from .errors import ConfigError, FilterError
from .linearisation import linearise
from .model import OmniModel
from .params import RobotParams
from .plants import integrate
from .sensors import C as C_MEAS

_F64 = np.dtype(np.float64)
#: Default measurement noise (position std in m, heading std in rad); see README.
DEFAULT_NOISE = (2e-3, 2e-3)
#: Default white-acceleration densities of the filters' process noise, as fractions
#: of the robot's peak linear / angular acceleration (see :func:`default_filter_tuning`).
DEFAULT_ACCEL_FRACTION = 0.02
#: ``on_infeasible="reduce"`` keeps ``theta <= REDUCE_MARGIN * theta_max`` at each step.
REDUCE_MARGIN = 0.1
#: Default theta of the H-infinity filter (dimensionless with the default ``W="auto"``).
DEFAULT_THETA = 0.002

_TAYLOR_ORDER = 12


def expm_small(M: np.ndarray) -> np.ndarray:
    """Matrix exponential by scaling and squaring of a degree-12 Taylor series.

    After scaling ``M / 2^s`` to 1-norm <= 0.5 the truncation error is below
    ``0.5^13 / 13! ~ 2e-14`` (relative); the series stops early once a term is below
    1e-18 (at ``dt = 1 ms`` the 7x7 ZOH matrix has norm ~1e-3, so 5 terms suffice).
    Written in loops numba can compile: the numba backend runs this same function.
    """
    n = M.shape[0]
    norm = 0.0
    for j in range(n):
        col = 0.0
        for i in range(n):
            col += abs(M[i, j])
        norm = max(norm, col)
    s = 0
    while norm > 0.5:
        norm *= 0.5
        s += 1
    X = M / (2.0**s)
    E = np.eye(n)
    term = np.eye(n)
    for k in range(1, _TAYLOR_ORDER + 1):
        term = term @ X / k
        E = E + term
        if np.max(np.abs(term)) < 1e-18:
            break
    for _ in range(s):
        E = E @ E
    return E


def discretise(A: np.ndarray, c: np.ndarray, dt: float,
               method: str = "zoh") -> tuple[np.ndarray, np.ndarray]:
    """``(F, delta)`` of ``xdot = c + A (x - x*)`` over ``dt`` with the input held.

    ``F = e^{A dt}``, ``delta = int_0^dt e^{A s} ds c`` (``"zoh"``) or ``F = I + A dt``,
    ``delta = c dt`` (``"euler"``). ``c`` has the units of ``xdot``; ``delta`` of ``x``.
    """
    n = A.shape[0]
    if method == "zoh":
        Maug = np.zeros((n + 1, n + 1))
        Maug[:n, :n] = A * dt
        Maug[:n, n] = c * dt
        E = expm_small(Maug)
        return E[:n, :n], E[:n, n]
    if method == "euler":
        return np.eye(n) + A * dt, c * dt
    raise ConfigError(f"discretisation: unknown method {method!r}; use 'zoh' or 'euler'")


@dataclass(frozen=True)
class LinearModel:
    """A linear model ``xdot = A x + B u`` usable by the filters (tests, users).

    Parameters
    ----------
    A : (n, n) array
    B : (n, m) array
    """

    A: np.ndarray
    B: np.ndarray

    def dynamics(self, x, u):
        """``A x + B u``."""
        return self.A @ np.asarray(x, float) + self.B @ np.asarray(u, float)

    def linearise(self, x, u):
        """``(A, B)``, independent of the operating point."""
        return self.A, self.B


def _jacobians(model, x, u):
    if hasattr(model, "linearise"):
        return model.linearise(x, u)
    return linearise(model, x, u)


def default_filter_tuning(params: RobotParams, dt: float, noise=DEFAULT_NOISE,
                          accel_fraction: float = DEFAULT_ACCEL_FRACTION,
                          min_std: float = 1e-4) -> tuple[np.ndarray, np.ndarray]:
    r"""Default ``(Q, R)`` of the filters for a robot, period and sensor noise.

    ``R = diag(sp^2, sp^2, sh^2)`` with the sensor's standard deviations ``(sp, sh)``
    (each at least ``min_std``, so that ``R`` is invertible for a noiseless sensor).

    ``Q`` models an unknown acceleration held over each period (piecewise-constant
    white acceleration) with standard deviation ``sa = accel_fraction * a_max`` on x and
    y (``a_max = 2 I u_max / (r M)``, m/s^2, two wheels pushing) and ``sw =
    accel_fraction * alpha_max`` on the heading (``alpha_max = 4 d I u_max / (r J)``,
    rad/s^2); per axis

    .. math:: Q_{axis} = \sigma^2 \begin{bmatrix} dt^4/4 & dt^3/2 \\ dt^3/2 & dt^2
              \end{bmatrix}.
    """
    dt = as_positive(dt, "dt")
    sp, sh = (max(float(v), min_std) for v in noise)
    a_max = 2.0 * params.I * params.u_max / (params.r * params.M)
    al_max = 4.0 * params.d * params.I * params.u_max / (params.r * params.J)
    Q = np.zeros((6, 6))
    for i, sig in ((0, accel_fraction * a_max), (2, accel_fraction * a_max),
                   (4, accel_fraction * al_max)):
        Q[i:i + 2, i:i + 2] = sig**2 * np.array([[dt**4 / 4, dt**3 / 2], [dt**3 / 2, dt**2]])
    R = np.diag([sp**2, sp**2, sh**2])
    return Q, R


@dataclass
class FilterStats:
    """Counters of one filter run."""

    predicts: int = 0
    updates: int = 0
    skipped_updates: int = 0
    theta_reductions: int = 0


class _KalmanBase:
    """Shared model, discretisation and prediction of the two filters."""

    name = "kf"

    def __init__(self, model=None, dt: float = 1e-3, Q=None, R=None, P0=None, C=None,
                 prediction: str = "linear", discretisation: str = "zoh",
                 substeps: int = 4, wrap_index: int | None = 2,
                 backend: str = "auto") -> None:
        self.model = model if model is not None else OmniModel()
        self.dt = as_positive(dt, "dt")
        if prediction not in ("linear", "extended"):
            raise ConfigError(f"prediction: unknown option {prediction!r}; "
                              "use 'linear' or 'extended'")
        if discretisation not in ("zoh", "euler"):
            raise ConfigError(f"discretisation: unknown method {discretisation!r}; "
                              "use 'zoh' or 'euler'")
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
        self.R_inv = np.linalg.inv(self.R)
        self.P0 = None if P0 is None else check_psd(as_array(P0, "P0", (n, n)), "P0",
                                                    strict=True)
        if wrap_index is not None and not 0 <= wrap_index < m:
            raise ConfigError(f"wrap_index: {wrap_index} is not a measurement index "
                              f"(0..{m - 1}); use None for no angle")
        self.wrap_index = wrap_index
        if backend not in ("auto", "numba", "numpy"):
            raise ConfigError(f"backend: unknown option {backend!r}; use auto, numba or numpy")
        omni = isinstance(self.model, OmniModel) and n == 6
        if backend == "numba" and not (_HAVE_NUMBA and omni):
            raise ConfigError("backend: 'numba' needs numba installed and an OmniModel; "
                              "use 'numpy' or 'auto'")
        self.backend = "numba" if (backend != "numpy" and _HAVE_NUMBA and omni) else "numpy"
        self._pv = _omni_param_vector(self.model) if omni else None
        self.Ct = np.ascontiguousarray(self.C.T)
        self._P_ss = None
        self.reset(np.zeros(n))

    # ---------------------------------------------------------------- protocol
    def default_P0(self) -> np.ndarray:
        """Default initial covariance: the Kalman steady state at rest
        (:func:`steady_state_prior`), computed once per filter."""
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

    def update(self, y) -> np.ndarray:
        """Measurement update with ``y`` (``None`` or NaN: no update); returns ``x_post``."""
        z = self._measurement(y)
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
        u = np.asarray(u, dtype=float)
        x = self.x
        if self.backend == "numba":
            self.x, self.P, self.F = _nb_predict(
                x, np.ascontiguousarray(u), self.P, self.Q, self._pv, self.dt,
                self.discretisation == "zoh", self.prediction == "extended", self.substeps)
            self.x_prior, self.P_prior = self.x, self.P
            self.stats.predicts += 1
            return self.x_prior.copy()
        A, _ = _jacobians(self.model, x, u)
        c = self.model.dynamics(x, u)
        F, delta = discretise(A, c, self.dt, self.discretisation)
        if self.prediction == "extended":
            x_new = integrate(self.model, x, u, self.dt, self.substeps)
        else:
            x_new = x + delta
        P_new = F @ self.P @ F.T + self.Q
        self.F = F
        self.x = x_new
        self.P = 0.5 * (P_new + P_new.T)
        self.x_prior, self.P_prior = self.x.copy(), self.P.copy()
        self.stats.predicts += 1
        return self.x_prior.copy()

    def _correct(self, z: np.ndarray) -> None:  # pragma: no cover - abstract
        raise NotImplementedError


class ExtendedKalmanFilter(_KalmanBase):
    r"""Extended Kalman filter on the same model and discretisation.

    Update: ``S = C P^- C^T + R``, ``K = P^- C^T S^{-1}``, ``x = x^- + K wrap(y - C x^-)``,
    ``P = (I - K C) P^- (I - K C)^T + K R K^T`` (Joseph form). Prediction as in the
    module docstring; with ``prediction="extended"`` the state is propagated through
    the nonlinear model (the textbook EKF).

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

    def _correct(self, z: np.ndarray) -> None:
        nu = self.innovation(z)
        upd = _nb_ekf_update if self.backend == "numba" else _py_ekf_update
        self.x_post, self.P_post, self.K = upd(self.P, self.x_prior, nu, self.C, self.R)
        self.y = nu


class HInfKalmanFilter(_KalmanBase):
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
    backend : {"auto", "numba", "numpy"}
        ``"auto"``: compiled kernels when numba is installed and the model is an
        :class:`~omnihinf.model.OmniModel`, else NumPy (same results to rounding).
    on_infeasible : {"reduce", "raise"}
        What to do when ``inv(P^-) - theta W + C^T inv(R) C`` is not positive definite
        (module docstring).
    """

    name = "hinf"

    def __init__(self, model=None, dt: float = 1e-3, Q=None, R=None, P0=None, C=None,
                 prediction: str = "linear", discretisation: str = "zoh",
                 substeps: int = 4, wrap_index: int | None = 2, theta=DEFAULT_THETA,
                 W="auto", on_infeasible: str = "reduce", backend: str = "auto") -> None:
        if on_infeasible not in ("reduce", "raise"):
            raise ConfigError(f"on_infeasible: unknown option {on_infeasible!r}; "
                              "use 'reduce' or 'raise'")
        self.on_infeasible = on_infeasible
        super().__init__(model, dt, Q, R, P0, C, prediction, discretisation, substeps,
                         wrap_index, backend)
        self.CtRiC = np.ascontiguousarray(self.C.T @ self.R_inv @ self.C)
        self._eig_tol = 1e-12 * float(np.abs(self.CtRiC).max())
        if isinstance(W, str):
            if W != "auto":
                raise ConfigError(f"W: expected a (6, 6) matrix or 'auto', got {W!r}")
            W = np.linalg.inv(self.default_P0()) + self.CtRiC
            W = 0.5 * (W + W.T)
        self.W = np.ascontiguousarray(check_psd(as_array(W, "W", (self.n, self.n)), "W"))
        self.theta = as_positive(theta, "theta", allow_zero=True)
        self.theta_used = self.theta
        self.theta_max = np.inf
        self._lean_key = None

    def theta_bound(self, P_prior: np.ndarray | None = None) -> float:
        """``theta_max = 1 / lambda_max(W, M)``, ``M = inv(P^-) + C^T inv(R) C``: the
        condition ``M - theta W > 0`` holds exactly for ``theta < theta_max``."""
        P = self.P if P_prior is None else P_prior
        fn = _nb_theta_bound if self.backend == "numba" else _py_theta_bound
        return float(fn(P, self.W, self.CtRiC))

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
                    "lower theta, scale W down, or use on_infeasible='reduce'")
            if self.on_infeasible == "reduce" and theta > REDUCE_MARGIN * bound:
                theta = REDUCE_MARGIN * bound
                self.stats.theta_reductions += 1
        self.theta_used = theta
        nu = self.innovation(z)
        upd = _nb_hinf_update if self.backend == "numba" else _py_hinf_update
        self.x_post, self.P_post, self.K = upd(P, self.x_prior, nu, float(theta), self.W,
                                               self.CtRiC, self.Ct, self.R_inv)
        self.y = nu

    # ------------------------------------------------------------ lean kernel path
    # (additive: update()/predict() through omnihinf._kernels.hkf_api_update /
    # hkf_api_predict, the kernels of the compiled loop, when _lean() holds; the code
    # above stays the reference they are tested equal to, and runs every other
    # configuration). After a lean call the public state (x, P, x_prior, P_prior,
    # x_post, P_post, K, y, F, theta_used) stays in the kernel's array and is copied
    # out on first read (the _lazy properties below); setting x or P marks them for
    # loading into the kernel before its next call.
    _pu = False  # the last lean update's outputs are still only in the kernel array
    _pp = False  # the last lean prediction's outputs likewise
    _last_u = False  # the last pending operation was an update (else a prediction)
    _dirty = True  # x / P were set from Python: load them before the next kernel call
    _theta_P = None  # prior P whose theta_max is not computed yet (lean path)

    @property
    def theta_max(self) -> float:
        """Last update's ``theta_max`` (computed on first read after a lean update)."""
        if self._pu or self._pp:
            self._materialise()
        if self._theta_P is not None:
            self._theta_max = float(self.theta_bound(self._theta_P))
            self._theta_P = None
        return self._theta_max

    @theta_max.setter
    def theta_max(self, value: float) -> None:
        self._theta_max = value
        self._theta_P = None

    def _materialise(self) -> None:
        """Copy the pending lean outputs out of the kernel array into the attributes."""
        v = self._fv
        d = self.__dict__
        if self._pu:
            d["_v_x_post"] = v["x_post"].copy()
            d["_v_P_post"] = v["P_post"].copy()
            d["_v_K"] = v["K"].copy()
            d["_v_y"] = v["nu"].copy()
            d["_v_theta_used"] = float(self._fw[F_THU])
            if self.theta > 0:
                self._theta_P = v["P_prior"].copy()
        if self._pp:
            d["_v_F"] = v["F"].copy()
        if self._last_u:
            d["_v_x_prior"] = v["x_prior"].copy()
            d["_v_P_prior"] = v["P_prior"].copy()
            d["_v_x"], d["_v_P"] = d["_v_x_post"], d["_v_P_post"]
        else:
            d["_v_x"] = d["_v_x_prior"] = v["x"].copy()
            d["_v_P"] = d["_v_P_prior"] = v["P"].copy()
        self._pu = self._pp = False

    def _lean(self) -> bool:
        """Whether the lean kernels implement this filter's options: numba backend, the
        default ``C`` with the heading wrapped, ``on_infeasible="reduce"``. Rebuilds the
        kernel configuration when ``theta``, ``dt``, the options or the matrices
        (replaced, not modified in place) change."""
        key = (self.theta, self.dt, self.on_infeasible, self.wrap_index, self.backend,
               self.discretisation, self.prediction, self.substeps, id(self.Q),
               id(self.W), id(self.C), id(self.CtRiC), id(self.R_inv), id(self.model))
        if key != self._lean_key:
            from . import _kernels as _k

            if self._pu or self._pp:
                self._materialise()  # from the kernel array about to be replaced
            self._lean_key = key
            self._lean_ok = (type(self) is HInfKalmanFilter and self.backend == "numba"
                             and _k.HAVE_NUMBA and self.on_infeasible == "reduce"
                             and self.wrap_index == 2 and isinstance(self.model, OmniModel)
                             and self.C.shape == (3, 6) and bool(np.array_equal(self.C, C_MEAS)))
            if self._lean_ok:
                fc = _k.filter_config(self.Q, self.W, self.CtRiC, self.R_inv, self.model,
                                      float(self.theta), self.dt,
                                      self.discretisation == "zoh",
                                      self.prediction == "extended", self.substeps)
                self._fp = _k.make_filter_packed(fc)
                self._fw = self._fp[:_k.FP_C]
                self._fi = np.zeros(_k.FI_END, dtype=np.int64)
                # views of the kernel array, built once (not per call)
                self._fv = _k.filter_views_py(self._fw)
                self._vx, self._vxpost = self._fv["x"], self._fv["x_post"]
                self._dirty = True
        return self._lean_ok

    def _load(self) -> None:
        """Copy ``x``, ``P`` (set from Python) into the kernel array."""
        d = self.__dict__
        self._vx[:] = d["_v_x"]
        self._fv["P"][:] = d["_v_P"]
        self._dirty = False

    def update(self, y) -> np.ndarray:
        if not self._lean():
            return super().update(y)
        st = 1
        z = y
        if not (type(y) is np.ndarray and y.dtype is _F64 and y.shape == (3,)
                and y.flags.c_contiguous):
            z = self._measurement(y)  # None for None / NaN; raises on a wrong shape, inf
            z = None if z is None else np.ascontiguousarray(z)
        if z is not None:
            if self._dirty:
                self._load()
            st = _hkf_api_update(self._fp, z, self._fi)
            if st == 2:
                self._measurement(z)  # raises (infinity)
        if st == 1:  # no update: prior and posterior are the present estimate
            self.stats.skipped_updates += 1
            self.x_prior, self.P_prior = self.x, self.P
            self.x_post, self.P_post = self.x, self.P
            return self.x_post.copy()
        self._pu = True
        self._last_u = True
        self.stats.updates += 1
        if st == 3:
            self.stats.theta_reductions += 1
        return self._vxpost.copy()

    def predict(self, u) -> np.ndarray:
        if not self._lean():
            return super().predict(u)
        if not (type(u) is np.ndarray and u.dtype is _F64 and u.flags.c_contiguous):
            u = np.ascontiguousarray(u, dtype=float)
        if u.shape != (4,):
            raise ConfigError(f"u: expected shape (4,), got {u.shape}")
        if self._dirty:
            self._load()
        _hkf_api_predict(self._fp, u, self._fi)
        self._pp = True
        self._last_u = False
        self.stats.predicts += 1
        return self._vx.copy()


def _lazy(name: str) -> property:
    """A public filter attribute that the lean path keeps in the kernel array until read
    (see :meth:`HInfKalmanFilter._materialise`)."""
    key = "_v_" + name
    load = name in ("x", "P")

    def fget(self):
        if self._pu or self._pp:
            self._materialise()
        try:
            return self.__dict__[key]
        except KeyError:
            raise AttributeError(name) from None

    def fset(self, value) -> None:
        if self._pu or self._pp:
            self._materialise()
        self.__dict__[key] = value
        if load:
            self._dirty = True

    return property(fget, fset, doc=f"``{name}`` (see the class docstring).")


for _name in ("x", "P", "x_prior", "P_prior", "x_post", "P_post", "K", "y", "F",
              "theta_used"):
    setattr(HInfKalmanFilter, _name, _lazy(_name))
del _name


def steady_state_prior(filt: _KalmanBase, x=None) -> np.ndarray:
    """Steady-state prior covariance ``P^-_ss`` of the Kalman filter at rest.

    ``P^-_ss`` solves the filter DARE ``P = F P F^T - F P C^T (C P C^T + R)^{-1} C P F^T
    + Q`` (``scipy.linalg.solve_discrete_are``; a fixed-point iteration if that fails)
    with ``F`` the discrete model at ``x`` (default the origin) and zero input. It is
    the filters' default ``P0`` (the robot starts at rest on a known pose, so the
    filter starts converged rather than from a diffuse covariance).
    """
    x = np.zeros(filt.n) if x is None else as_array(x, "x", (filt.n,))
    B = getattr(filt.model, "B", None)
    u0 = np.zeros(4 if B is None else np.shape(B)[1])
    A, _ = _jacobians(filt.model, x, u0)
    F, _ = discretise(np.asarray(A, float), np.zeros(filt.n), filt.dt, filt.discretisation)
    C, R, Q = filt.C, filt.R, filt.Q
    try:
        P = solve_discrete_are(F.T, C.T, Q, R)
        if not np.all(np.isfinite(P)) or np.linalg.eigvalsh(0.5 * (P + P.T)).min() <= 0:
            raise np.linalg.LinAlgError("DARE solution not positive definite")
    except (np.linalg.LinAlgError, ValueError):
        P = filt.diffuse_P0()
        for _ in range(20000):
            PCt = P @ C.T
            K = np.linalg.solve(C @ PCt + R, PCt.T).T
            Pn = F @ ((np.eye(filt.n) - K @ C) @ P) @ F.T + Q
            Pn = 0.5 * (Pn + Pn.T)
            done = np.allclose(Pn, P, rtol=1e-10, atol=0)
            P = Pn
            if done:
                break
    return 0.5 * (P + P.T)


def steady_state_weight(filt: _KalmanBase, x=None) -> np.ndarray:
    """Posterior information ``inv(P^-_ss) + C^T inv(R) C`` of the Kalman filter at rest
    (:func:`steady_state_prior`).

    The default ``W`` of :class:`HInfKalmanFilter`; it makes ``theta`` dimensionless:
    ``theta W`` removes the fraction ``theta`` of the typical information of every
    state.
    """
    P = steady_state_prior(filt, x)
    Mi = np.linalg.inv(P) + filt.C.T @ np.linalg.inv(filt.R) @ filt.C
    return 0.5 * (Mi + Mi.T)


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


def make_estimator(kind: str, model: OmniModel, dt: float, noise=DEFAULT_NOISE,
                   theta: float = DEFAULT_THETA, prediction: str = "linear"):
    """Build the named estimator (``"hinf"``, ``"ekf"``; ``"none"`` gives ``None``) with
    the default tuning of :func:`default_filter_tuning` for the given sensor noise."""
    if kind not in ESTIMATORS:
        raise ConfigError(f"--estimator: unknown estimator {kind!r}; use none, hinf or ekf")
    if kind == "none":
        return None
    Q, R = default_filter_tuning(model.params, dt, noise)
    if kind == "ekf":
        return ExtendedKalmanFilter(model, dt, Q, R, prediction=prediction)
    return HInfKalmanFilter(model, dt, Q, R, prediction=prediction, theta=theta)


# --------------------------------------------------------------------------- fast path
# Optional numba kernels for the OmniModel case (the same equations as model.py,
# linearisation.py and the functions above, written out in scalars; the tests check
# them against the NumPy path). Without numba the NumPy path is used.
try:  # pragma: no cover - exercised when numba is installed
    import numba as _nb
except ImportError:  # pragma: no cover
    _nb = None

_HAVE_NUMBA = _nb is not None


def _omni_param_vector(model: OmniModel) -> np.ndarray:
    p = model.params
    return np.array([p.M, p.J, p.r, p.d, p.I, p.Bv, p.Bvn, p.Bw, p.Cv, p.Cvn, p.Cw,
                     model.eps, 1.0 if model.friction == "tanh" else 0.0,
                     1.0 if model.form == "paper" else 0.0])


def _py_sig(v, tanh_law, eps):
    if tanh_law:
        t = np.tanh(v / eps)
        return t, (1.0 - t * t) / eps
    return float(np.sign(v)), 0.0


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


def _k_fA(x, u, pv, want_A):
    M, J, r, d, I, Bv, Bvn, Bw, Cv, Cvn, Cw, eps, tl, paper = (
        pv[0], pv[1], pv[2], pv[3], pv[4], pv[5], pv[6], pv[7], pv[8], pv[9],
        pv[10], pv[11], pv[12], pv[13])
    c, s = np.cos(x[4]), np.sin(x[4])
    v = c * x[1] + s * x[3]
    vn = -s * x[1] + c * x[3]
    w = x[5]
    sv, dsv = _k_sig(v, tl > 0.5, eps)
    sn, dsn = _k_sig(vn, tl > 0.5, eps)
    sw, dsw = _k_sig(w, tl > 0.5, eps)
    Fv = -Bv * v - Cv * sv
    Fvn = -Bvn * vn - Cvn * sn
    Tw = -Bw * w - Cw * sw
    k = I / (M * r)
    kw = d * I / (J * r)
    xd = np.empty(6)
    xd[0] = x[1]
    xd[1] = (c * Fv - s * Fvn) / M + k * (s * (u[2] - u[0]) + c * (u[3] - u[1]))
    xd[2] = x[3]
    xd[3] = (s * Fv + c * Fvn) / M + k * (c * (u[0] - u[2]) + s * (u[3] - u[1]))
    xd[4] = x[5]
    xd[5] = Tw / J + kw * (u[0] + u[1] + u[2] + u[3])
    if paper > 0.5:
        xd[1] -= x[3] * x[5]
        xd[3] += x[1] * x[5]
    A = np.zeros((6, 6))
    if want_A:
        kv = Bv + Cv * dsv
        kvn = Bvn + Cvn * dsn
        dFv2, dFv4, dFv5 = -kv * c, -kv * s, -kv * vn
        dFn2, dFn4, dFn5 = kvn * s, -kvn * c, kvn * v
        A[0, 1] = 1.0
        A[2, 3] = 1.0
        A[4, 5] = 1.0
        A[1, 1] = (c * dFv2 - s * dFn2) / M
        A[1, 3] = (c * dFv4 - s * dFn4) / M
        A[1, 4] = ((-s * Fv - c * Fvn + c * dFv5 - s * dFn5) / M
                   + k * (-c * u[0] + s * u[1] + c * u[2] - s * u[3]))
        A[3, 1] = (s * dFv2 + c * dFn2) / M
        A[3, 3] = (s * dFv4 + c * dFn4) / M
        A[3, 4] = ((c * Fv - s * Fvn + s * dFv5 + c * dFn5) / M
                   + k * (-s * u[0] - c * u[1] + s * u[2] + c * u[3]))
        A[5, 5] = -(Bw + Cw * dsw) / J
        if paper > 0.5:
            A[1, 3] -= x[5]
            A[1, 5] -= x[3]
            A[3, 1] += x[5]
            A[3, 5] += x[1]
    return xd, A


def _k_predict(x, u, P, Q, pv, dt, zoh, extended, substeps):
    xd, A = _k_fA(x, u, pv, True)
    if zoh:
        Mx = np.zeros((7, 7))
        Mx[:6, :6] = A * dt
        Mx[:6, 6] = xd * dt
        E = _k_expm(Mx)
        F = E[:6, :6].copy()
        delta = E[:6, 6].copy()
    else:
        F = np.eye(6) + A * dt
        delta = xd * dt
    if extended:
        h = dt / substeps
        xn = x.copy()
        for _ in range(substeps):
            k1, _a = _k_fA(xn, u, pv, False)
            k2, _a = _k_fA(xn + 0.5 * h * k1, u, pv, False)
            k3, _a = _k_fA(xn + 0.5 * h * k2, u, pv, False)
            k4, _a = _k_fA(xn + h * k3, u, pv, False)
            xn = xn + (h / 6.0) * (k1 + 2.0 * k2 + 2.0 * k3 + k4)
    else:
        xn = x + delta
    Pn = F @ P @ F.T + Q
    Pn = 0.5 * (Pn + Pn.T)
    return xn, Pn, F


_k_sig = _py_sig
_k_expm = expm_small

if _HAVE_NUMBA:  # pragma: no cover - compiled
    # module-level functions (no closures), so that numba's on-disk cache works; the
    # globals are rebound before the first (lazy) compilation
    _jit = _nb.njit(cache=True)
    _k_sig = _jit(_py_sig)
    _k_expm = _jit(expm_small)
    _k_fA = _jit(_k_fA)
    _k_predict = _jit(_k_predict)
    _nb_predict = _k_predict
    _nb_theta_bound = _jit(_py_theta_bound)
    _nb_hinf_update = _jit(_py_hinf_update)
    _nb_ekf_update = _jit(_py_ekf_update)
    from ._kernels import hkf_api_predict as _hkf_api_predict
    from ._kernels import hkf_api_update as _hkf_api_update

