r"""The filters' discrete-time model: exact zero-order hold of the linearisation.

Every ``predict(u)`` linearises the filter's model at ``(x_post, u)`` (eqs. (32)-(33)):
``A = df/dx + sum_i dg_i/dx u_i``, and uses the affine Taylor model about that point,
``xdot ~ c + A (x - x_post)`` with ``c = f(x_post) + g(x_post) u``. Over one period
``dt`` with ``u`` held:

.. math::
    \exp\!\left(\begin{bmatrix} A & c \\ 0 & 0 \end{bmatrix} dt\right)
    = \begin{bmatrix} F & \Gamma c \\ 0 & 1 \end{bmatrix}, \qquad
    \Gamma = \int_0^{dt} e^{A s} ds,

so ``F = e^{A dt}`` and the state prediction is ``x_post + Gamma c``
(:func:`discretise`, :func:`expm_small`).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from omnihinf.errors import ConfigError
from omnihinf.model.linearisation import linearise

_TAYLOR_ORDER = 12


def expm_small(M: np.ndarray) -> np.ndarray:
    """Matrix exponential by scaling and squaring of a degree-12 Taylor series.

    After scaling ``M / 2^s`` to 1-norm <= 0.5 the truncation error is below
    ``0.5^13 / 13! ~ 2e-14`` (relative); the series stops early once a term is below
    1e-18 (at ``dt = 1 ms`` the 7x7 ZOH matrix has norm ~1e-3, so 5 terms suffice).
    The compiled core runs the same algorithm (``oh_filter_predict``).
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


def discretise(
    A: np.ndarray, c: np.ndarray, dt: float, method: str = "zoh"
) -> tuple[np.ndarray, np.ndarray]:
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
