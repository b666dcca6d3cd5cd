r"""The state scaling of the exported Riccati solve and the single-precision check.

:func:`solve_scaling` gives the power-of-two scaling ``D`` that the float32 build (and a
double build of an ill-conditioned robot) bakes in; :func:`conditioning` the condition
numbers of the scaled problem; :func:`check_float32` refuses a robot that single
precision cannot serve.
"""

from __future__ import annotations

import numpy as np

from omnihinf.control.tuning import HInfWeights
from omnihinf.errors import ConfigError
from omnihinf.model.equations import OmniModel


def solve_scaling(model: OmniModel, w: HInfWeights) -> np.ndarray:
    r"""State scaling ``D`` of the float32 Riccati solve, from the double solution at rest.

    ``D_i = 2^round(-log2(P_ii) / 2)`` with ``P`` the solution of the controller's
    equation at ``x = 0, u = 0`` in double precision, so that ``P_s = D P D`` has a
    diagonal within a factor ``sqrt(2)`` of one and the scaled equation
    ``A_s = D^-1 A D``, ``S_s = D^-1 S D^-1``, ``Q_s = D Q D`` is balanced (the
    solve's pivots, residual and stopping tests are then relative to every entry, not
    to the largest). Powers of two make the scaling exact in binary floating point.

    Returns
    -------
    ndarray, shape (6,)
        The scaling (dimensionless factors on the state's units).
    """
    from omnihinf.model.linearisation import linearise
    from omnihinf.riccati import solve_hinf_care

    A, B = linearise(model, np.zeros(6), np.zeros(4))
    P = solve_hinf_care(A, B, w.Q, w.r, w.rho, method="schur")
    return np.exp2(np.round(-0.5 * np.log2(np.diag(P))))


#: Largest condition number of the scaled problem that ``float32=True`` accepts.
FLOAT32_COND_MAX = 1e3
#: Condition number of the unscaled problem above which the double build scales too.
DOUBLE_COND_MAX = 1e8


def _lyapunov_operator(Ac: np.ndarray) -> np.ndarray:
    """Matrix of ``X -> Ac' X + X Ac`` on the 21 symmetric unknowns (the C core's)."""
    sym = [(i, j) for i in range(6) for j in range(i, 6)]
    L = np.zeros((len(sym), len(sym)))
    for c, (k, m) in enumerate(sym):
        E = np.zeros((6, 6))
        E[k, m] = E[m, k] = 1.0
        R = Ac.T @ E + E @ Ac
        L[:, c] = [R[i, j] for i, j in sym]
    return L


def conditioning(model: OmniModel, w: HInfWeights, scale) -> dict:
    r"""Condition numbers of the (scaled) Riccati problem the solve works on.

    At rest (``x = 0, u = 0``), in the coordinates ``z = D^{-1} x`` of ``scale``: the
    Hamiltonian ``[[A_s, -S_s], [-Q_s, -A_s']]`` (the cold solve's sign iteration and
    its LU), the Lyapunov operator of ``A_s - S_s P_s`` (every Newton step) and
    ``P_s``. A relative error of about ``kappa * 1.2e-7`` enters each of them in single
    precision.

    Returns
    -------
    dict
        ``hamiltonian``, ``lyapunov``, ``P`` (2-norm condition numbers) and ``worst``.
    """
    from omnihinf.model.linearisation import linearise
    from omnihinf.riccati import solve_hinf_care

    A, B = linearise(model, np.zeros(6), np.zeros(4))
    S = (2.0 / w.r) * B @ B.T - np.eye(6) / w.rho**2
    P = solve_hinf_care(A, B, w.Q, w.r, w.rho, method="schur")
    D, Di = np.diag(scale), np.diag(1.0 / np.asarray(scale))
    As, Ss, Qs, Ps = Di @ A @ D, Di @ S @ Di, D @ w.Q @ D, D @ P @ D
    out = {
        "hamiltonian": float(np.linalg.cond(np.block([[As, -Ss], [-Qs, -As.T]]))),
        "lyapunov": float(np.linalg.cond(_lyapunov_operator(As - Ss @ Ps))),
        "P": float(np.linalg.cond(Ps)),
    }
    out["worst"] = max(out.values())
    return out


def check_float32(model: OmniModel, w: HInfWeights, scale) -> dict:
    """Raise ``ConfigError`` when single precision cannot serve this robot; the figures.

    The refusal names the condition number and the way out (a double build).
    """
    c = conditioning(model, w, scale)
    if not (c["worst"] <= FLOAT32_COND_MAX):
        raise ConfigError(
            f"float32: the scaled Riccati problem of this robot, period and weights has "
            f"condition number {c['worst']:.3g} (> {FLOAT32_COND_MAX:g}); single precision "
            "would not find a gain reliably; generate the double build (float32=False)"
        )
    return c
