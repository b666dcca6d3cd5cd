r"""Levenberg-Marquardt for multiple shooting: shared parameters, per-window states.

The unknowns are ``z = [p, s_1, ..., s_W]``: ``n_p`` shared parameters and six initial
states per window. A residual row of window ``w`` depends on ``p`` and ``s_w`` only, so
the Jacobian is ``J = [J_p | blockdiag(J_{s,w})]`` and the Gauss-Newton matrix has an
arrow shape. Each step solves

.. math::
    (H + \lambda\,\mathrm{diag}\,H)\,\delta = -J^T r

by eliminating every window's ``6 x 6`` block (Schur complement):

.. math::
    S = H_{pp} - \sum_w H_{ps,w} A_w^{-1} H_{sp,w}, \qquad
    A_w = H_{ss,w} (+\lambda\,\mathrm{diag}),

an ``n_p x n_p`` system, so a step costs ``O(m (n_p + 6)^2)`` instead of the
``O(m n^2)`` of a dense factorisation of all ``n = n_p + 6 W`` columns. ``S^{-1}``
at ``lambda = 0`` is ``(J^T J)^{-1}`` restricted to the parameters: their covariance
up to the residual variance, marginal over the states.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

import numpy as np


@dataclass
class LMResult:
    """Solution of :func:`block_lm`.

    Attributes
    ----------
    z : ndarray
        Unknowns at the optimum.
    r : ndarray
        Residual there.
    cov_p : (n_p, n_p)
        ``S^{-1}``: the parameters' block of ``(J^T J)^{-1}``.
    nfev, iterations : int
        Residual evaluations (the Jacobians' counted apart) and accepted steps.
    """

    z: np.ndarray
    r: np.ndarray
    cov_p: np.ndarray
    nfev: int
    iterations: int


def _normal(Jp, Js, r, starts):
    """The arrow blocks of ``J'J`` and ``J'r`` (rows of window ``w`` from ``starts[w]``)."""
    Hpp = Jp @ Jp.T
    gp = Jp @ r
    Hps = np.add.reduceat(Jp[:, None, :] * Js[None, :, :], starts, axis=2).transpose(2, 0, 1)
    Hss = np.add.reduceat(Js[:, None, :] * Js[None, :, :], starts, axis=2).transpose(2, 0, 1)
    gs = np.add.reduceat(Js * r, starts, axis=1).T
    return Hpp, Hps, Hss, gp, gs


def _schur(Hpp, Hps, Hss, lam: float):
    """``(S, A^{-1}, H_ps A^{-1})`` at damping ``lam``."""
    eye6 = np.eye(6)
    dss = np.einsum("wii->wi", Hss)
    floor = 1e-12 * max(float(dss.max(initial=0.0)), 1e-300)
    A = Hss + (lam * dss + floor)[:, :, None] * eye6
    Ainv = np.linalg.inv(A)
    HA = np.einsum("wpj,wjk->wpk", Hps, Ainv)
    S = Hpp - np.einsum("wpk,wqk->pq", HA, Hps)
    if Hpp.size:
        dp = np.diag(Hpp)
        S = S + np.diag(lam * dp + 1e-12 * max(float(dp.max()), 1e-300))
    return S, Ainv, HA


def block_lm(
    residual: Callable[[np.ndarray], np.ndarray],
    jacobian: Callable[[np.ndarray], tuple[np.ndarray, np.ndarray]],
    z0: np.ndarray,
    npar: int,
    starts: np.ndarray,
    max_iter: int = 60,
    ftol: float = 1e-10,
) -> LMResult:
    """Minimise ``|residual(z)|^2`` with the arrow-shaped Jacobian of the module docstring.

    Parameters
    ----------
    residual : callable
        ``z -> r`` (m,).
    jacobian : callable
        ``z -> (J_p, J_s)``: ``J_p`` (n_p, m) the parameters' columns, ``J_s`` (6, m) the
        derivative of each row by state ``j`` of its own window.
    z0 : ndarray
        Start, ``[p, s_1, ..., s_W]``.
    npar : int
        ``n_p``.
    starts : ndarray of int
        First residual row of every window (rows of a window are contiguous).
    max_iter : int
        Cap on accepted plus rejected steps.
    ftol : float
        Stop when a step lowers the cost by less than ``ftol`` relatively.
    """
    z = np.asarray(z0, dtype=float).copy()
    r = residual(z)
    cost = float(r @ r)
    nfev, accepted, lam = 1, 0, 1e-3
    nwin = len(starts)
    Jp, Js = jacobian(z)
    blocks = _normal(Jp, Js, r, starts)
    for _ in range(max_iter):
        Hpp, Hps, Hss, gp, gs = blocks
        S, Ainv, HA = _schur(Hpp, Hps, Hss, lam)
        dp = np.linalg.solve(S, -gp + np.einsum("wpk,wk->p", HA, gs)) if npar else np.zeros(0)
        ds = np.einsum("wjk,wk->wj", Ainv, -gs - np.einsum("wpj,p->wj", Hps, dp))
        trial = z + np.concatenate([dp, ds.reshape(6 * nwin)])
        rt = residual(trial)
        nfev += 1
        ct = float(rt @ rt) if np.all(np.isfinite(rt)) else np.inf
        if ct < cost:
            done = (cost - ct) <= ftol * cost
            z, r, cost = trial, rt, ct
            accepted += 1
            lam = max(lam / 3.0, 1e-9)
            if done:
                break
            Jp, Js = jacobian(z)
            blocks = _normal(Jp, Js, r, starts)
        else:
            lam *= 4.0
            if lam > 1e8:
                break
    Jp, Js = jacobian(z)
    Hpp, Hps, Hss, _, _ = _normal(Jp, Js, r, starts)
    S = _schur(Hpp, Hps, Hss, 0.0)[0]
    cov = np.linalg.pinv(S, rcond=1e-12, hermitian=True) if npar else np.zeros((0, 0))
    return LMResult(z, r, cov, nfev, accepted)
