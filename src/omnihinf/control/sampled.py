r"""The paper's H-infinity game designed for the sample period (``design="discrete"``).

The controller holds each torque for one period ``dt``. Linearised at ``(x_hat, u*)``
(eqs. (32)-(33)), the error dynamics ``edot = A e + B u + w`` with ``u`` and the
disturbance ``w`` held over the period are exactly (zero-order hold)

.. math::
    e_{k+1} = F e_k + G u_k + \Gamma w_k, \qquad
    F = e^{A dt}, \quad \Gamma = \int_0^{dt} e^{A s} ds, \quad G = \Gamma B,

from :func:`omnihinf.estimation.discretise.expm_small` of ``[[A, I], [0, 0]] dt``. The
game of eq. (52), ``e'Qe + (r/2)|u|^2 - rho^2 |w|^2`` per unit time, sampled over one
period, is the discrete game with ``Q_d = Q dt``, ``R_u = (r/2) dt I`` and
``R_w = -rho^2 dt I``. Its Riccati equation (:func:`omnihinf.riccati.solve_hinf_dare`)

.. math::
    P = Q_d + F^T P (I + S_d P)^{-1} F, \qquad
    S_d = G R_u^{-1} G^T + \Gamma R_w^{-1} \Gamma^T = \Gamma S \Gamma^T / dt,

with ``S = (2/r) B B' - (1/rho^2) I`` of the continuous equation, has a solution only
for ``rho^2 I - L_d' P L_d > 0`` (``L_d = \Gamma / \sqrt{dt}``): the discrete ``rho_min``
(:func:`rho_min_sampled`) is the smallest such ``rho``. The law is the game's
saddle-point torque

.. math::
    u = -K e, \qquad K = R_u^{-1} G^T P F_c = \tfrac{2}{r\,dt} G^T P F_c, \quad
    F_c = (I + S_d P)^{-1} F.

As ``dt -> 0`` (``Gamma -> dt I``, ``F_c -> I``) ``P`` tends to the solution of eq. (52)
and ``K`` to ``(2/r) B' P``, the continuous game's saddle point; the paper's law (53)
applies half of it, ``(1/r) B' P``. The same ``Q``, ``r``, ``rho`` therefore give about
twice the continuous design's gain; the default tuning
(:func:`omnihinf.control.tuning.tune`) calibrates each design to the same bandwidth.
The paper's half gain is not kept here: with it the sampled loop's poles cannot move
past ``|z| = 1/2`` however large ``Q`` is (``omega dt <= ln 2``), which caps the bandwidth
at 50 Hz to 35 rad/s. The state is weighted at the sampling instants (where the tracking
error is measured); the intersample (Van Loan) weighting is not used.
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np

from omnihinf.errors import ConfigError, RiccatiError
from omnihinf.estimation.discretise import expm_small
from omnihinf.riccati import (
    NewtonStats,
    bisect_rho_min,
    dare_closed_loop,
    riccati_S,
    solve_hinf_dare,
)

#: Controller designs of :class:`omnihinf.control.HInfController`.
DESIGNS = ("discrete", "continuous")
#: The default design.
DEFAULT_DESIGN = "continuous"


def check_design(design: str) -> str:
    """``design`` if it is one of :data:`DESIGNS`, else a :class:`ConfigError`."""
    if design not in DESIGNS:
        raise ConfigError(f"design: unknown {design!r}; use 'discrete' or 'continuous'")
    return design


def zoh(A: np.ndarray, dt: float) -> tuple[np.ndarray, np.ndarray]:
    """``(F, Gamma)``: ``e^{A dt}`` and ``int_0^dt e^{As} ds`` (exact zero-order hold)."""
    n = A.shape[0]
    M = np.zeros((2 * n, 2 * n))
    M[:n, :n] = A * dt
    M[:n, n:] = np.eye(n) * dt
    E = expm_small(M)
    return E[:n, :n], E[:n, n:]


class SampledGame(NamedTuple):
    """The discrete game of one period (module docstring)."""

    F: np.ndarray
    Gamma: np.ndarray
    Sd: np.ndarray
    Qd: np.ndarray
    Ld: np.ndarray


def sampled_game(A, B, Q, r: float, rho: float, dt: float) -> SampledGame:
    """``F``, ``Gamma``, ``S_d``, ``Q_d``, ``L_d`` of the linearisation ``(A, B)`` over ``dt``."""
    F, Gam = zoh(np.asarray(A, dtype=float), dt)
    S = riccati_S(np.asarray(B, dtype=float), r, rho)
    Sd = Gam @ S @ Gam.T / dt
    return SampledGame(F, Gam, 0.5 * (Sd + Sd.T), np.asarray(Q, float) * dt, Gam / np.sqrt(dt))


def sampled_gain(game: SampledGame, B, P, r: float, dt: float) -> np.ndarray:
    """``K = R_u^{-1} G' P F_c = (2/(r dt)) G' P F_c``, ``G = Gamma B``; shape (m, n)."""
    G = game.Gamma @ np.asarray(B, dtype=float)
    Fc = dare_closed_loop(game.F, game.Sd, P)
    return (2.0 / (r * dt)) * (G.T @ P @ Fc)


def solve_sampled(
    A,
    B,
    Q,
    r: float,
    rho: float,
    dt: float,
    method: str = "newton",
    P0=None,
    stats: NewtonStats | None = None,
) -> tuple[np.ndarray, np.ndarray]:
    """``(P, K)`` of the discrete game at ``(A, B)``; :class:`RiccatiError` when infeasible."""
    game = sampled_game(A, B, Q, r, rho, dt)
    dmethod = "newton" if method == "newton" else "sda"
    P = solve_hinf_dare(game.F, game.Sd, game.Qd, rho, game.Ld, dmethod, P0, stats=stats)
    return P, sampled_gain(game, B, P, r, dt)


def sampled_feasible(A, B, Q, r: float, rho: float, dt: float) -> bool:
    """True when the discrete game at ``rho`` has its stabilising solution."""
    try:
        game = sampled_game(A, B, Q, r, rho, dt)
        solve_hinf_dare(game.F, game.Sd, game.Qd, rho, game.Ld, "sda")
        return True
    except (RiccatiError, np.linalg.LinAlgError):
        return False


def rho_min_sampled(A, B, Q, r: float, dt: float, rtol: float = 1e-3) -> float:
    """Smallest feasible ``rho`` of the discrete game (bracketing, then bisection in log rho).

    Raises
    ------
    RiccatiError
        When no ``rho`` up to 1e8 is feasible.
    """
    return bisect_rho_min(lambda rho: sampled_feasible(A, B, Q, r, rho, dt), rtol)
