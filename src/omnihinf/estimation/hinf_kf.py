r"""The paper's H-infinity Kalman filter, eqs. (64)-(65) (Section 5).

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

Prediction as in :mod:`omnihinf.estimation.kalman`.
"""

from __future__ import annotations

import numpy as np

from omnihinf._backends import arguments
from omnihinf._validation import as_array, as_positive, check_psd
from omnihinf.errors import ConfigError, FilterError
from omnihinf.estimation.core_path import CoreFilter
from omnihinf.estimation.kalman import _frozen, _KalmanBase, filter_backend

#: ``on_infeasible="reduce"`` keeps ``theta <= REDUCE_MARGIN * theta_max`` at each step.
REDUCE_MARGIN = 0.1
#: Default theta of the H-infinity filter (dimensionless with the default ``W="auto"``).
DEFAULT_THETA = 0.002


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
    backend : {"auto", "c", "numpy"}
        ``"auto"``: the compiled core when it is built, the model is an
        :class:`~omnihinf.model.equations.OmniModel` and ``C`` the default, else NumPy
        (same results to rounding). ``HInfKalmanFilter(...)`` returns the class of the
        chosen backend: :class:`NumpyHInfKalmanFilter` or :class:`CoreHInfKalmanFilter`.
    on_infeasible : {"reduce", "raise"}
        What to do when ``inv(P^-) - theta W + C^T inv(R) C`` is not positive definite
        (module docstring).
    """

    name = "hinf"

    def __new__(cls, *args, **kwargs):
        """Return an instance of the backend's class (``backend`` above)."""
        if cls is HInfKalmanFilter:
            a = arguments(HInfKalmanFilter.__init__, args, kwargs)
            chosen = filter_backend(a["backend"], a["model"], a["C"], a["wrap_index"])
            cls = CoreHInfKalmanFilter if chosen == "c" else NumpyHInfKalmanFilter
        return super().__new__(cls)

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


class NumpyHInfKalmanFilter(HInfKalmanFilter):
    """The H-infinity KF in NumPy (the reference path); its state plain attributes."""

    backend = "numpy"


class CoreHInfKalmanFilter(CoreFilter, HInfKalmanFilter):
    """The H-infinity KF in the compiled core (:mod:`omnihinf.estimation.core_path`)."""

    def __init__(self, *args, **kwargs) -> None:
        a = arguments(HInfKalmanFilter.__init__, args, kwargs)
        filter_backend("c", a["model"], a["C"], a["wrap_index"])
        super().__init__(*args, **kwargs)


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
