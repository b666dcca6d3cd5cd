r"""The H-infinity algebraic Riccati equation of the paper (eqs. (45), (52)).

.. math::
    A^T P + P A + Q - P \left(\tfrac{2}{r} B B^T - \tfrac{1}{\rho^2} L L^T\right) P = 0

with ``L = I`` by default. Writing ``S = (2/r) B B' - (1/rho^2) L L'`` it is the
continuous-time ARE ``A'P + PA + Q - P S P = 0`` with an *indefinite* ``S``. The
wanted solution is symmetric positive definite and stabilising (``A - S P`` Hurwitz).

Backends (``method=``):

``"schur"``
    Ordered real Schur form of the Hamiltonian ``[[A, -S], [-Q, -A']]``; ``P = U21
    inv(U11)`` from its stable invariant subspace (Laub's method).
``"scipy"``
    :func:`scipy.linalg.solve_continuous_are` with the stacked input ``[B, L]`` and the
    indefinite weight ``diag(r/2 I, -rho^2 I)``.
``"newton"``
    Newton-Kleinman iteration warm-started from ``P0`` (the last step's solution):
    ``(A - S P_k)' P_{k+1} + P_{k+1} (A - S P_k) = -(Q + P_k S P_k)``; falls back to
    ``"schur"`` when it has no start or does not converge.
``"slycot"``
    SLICOT ``SB02MD`` through slycot (optional dependency).

Every backend's answer goes through :func:`check_solution`; failure raises
:class:`~omnihinf.errors.RiccatiError`.

The sampled game's discrete-time equation (:mod:`omnihinf.control.sampled`)

.. math::
    P = Q_d + F^T P (I + S_d P)^{-1} F

is solved by :func:`solve_hinf_dare` (warm Newton-Hewer on the Stein equation
``D - F_c' D F_c = R(P)``, structure-preserving doubling as the cold solve, or
:func:`scipy.linalg.solve_discrete_are`) and checked by :func:`check_dare_solution`
(``P > 0``, the residual, ``F_c = (I + S_d P)^{-1} F`` Schur stable and
``rho^2 I - L_d' P L_d > 0``).
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

import numpy as np
import scipy.linalg as sla

from omnihinf.errors import ConfigError, RiccatiError

METHODS = ("schur", "scipy", "newton", "slycot")


def riccati_S(B: np.ndarray, r: float, rho: float, L: np.ndarray | None = None) -> np.ndarray:
    """Quadratic-term matrix ``S = (2/r) B B' - (1/rho^2) L L'``."""
    n = B.shape[0]
    LL = np.eye(n) if L is None else L @ L.T
    return (2.0 / r) * (B @ B.T) - LL / (rho * rho)


def residual(A: np.ndarray, S: np.ndarray, Q: np.ndarray, P: np.ndarray) -> np.ndarray:
    """``A'P + PA + Q - P S P``."""
    return A.T @ P + P @ A + Q - P @ S @ P


def _check_symmetric_pd(P: np.ndarray, what: str) -> tuple[np.ndarray, float]:
    """Check ``P`` is finite, symmetric and positive definite; return it symmetrised.

    Also returns ``scale = max |P_ij|`` (at least 1e-300); ``what`` names ``P`` in the
    :class:`RiccatiError` messages.
    """
    if not np.all(np.isfinite(P)):
        raise RiccatiError(f"{what} is not finite")
    asym = np.abs(P - P.T).max()
    scale = max(np.abs(P).max(), 1e-300)
    if asym > 1e-6 * scale:
        raise RiccatiError(f"{what} is not symmetric (asymmetry {asym:.2e})")
    P = 0.5 * (P + P.T)
    try:
        np.linalg.cholesky(P)
    except np.linalg.LinAlgError:
        lam = np.linalg.eigvalsh(P).min()
        raise RiccatiError(
            f"{what} is not positive definite (smallest eigenvalue {lam:.3g}); "
            "increase rho or the weights Q"
        ) from None
    return P, scale


def check_solution(
    A: np.ndarray, S: np.ndarray, Q: np.ndarray, P: np.ndarray, rtol: float = 1e-8
) -> np.ndarray:
    """Verify that ``P`` is a symmetric, positive definite, stabilising solution.

    Returns the symmetrised ``P``; raises :class:`RiccatiError` with the reason.
    """
    P, scale = _check_symmetric_pd(P, "Riccati solution")
    res = np.abs(residual(A, S, Q, P)).max()
    ref = np.abs(Q).max() + 2 * np.abs(A).max() * scale + np.abs(S).max() * scale * scale
    if res > rtol * max(ref, 1e-300) * P.shape[0]:
        raise RiccatiError(f"Riccati residual too large ({res:.2e}, scale {ref:.2e})")
    return P


def _schur(A, S, Q):
    n = A.shape[0]
    H = np.block([[A, -S], [-Q, -A.T]])
    T, Z, sdim = sla.schur(H, output="real", sort="lhp")
    eig = np.linalg.eigvals(H)
    hscale = max(np.abs(H).max(), 1.0)
    if np.min(np.abs(eig.real)) < 1e3 * np.finfo(float).eps * hscale:
        raise RiccatiError(
            "Hamiltonian has eigenvalues on the imaginary axis: no stabilising solution "
            "(rho is below its feasible minimum, or (A, B) is not stabilisable)"
        )
    if sdim != n:
        raise RiccatiError(f"Hamiltonian stable subspace has dimension {sdim}, need {n}")
    U11, U21 = Z[:n, :n], Z[n:, :n]
    if np.linalg.cond(U11) > 1e12:
        raise RiccatiError("no finite stabilising solution (U11 is singular)")
    return np.linalg.solve(U11.T, U21.T).T


def _scipy(A, B, Q, r, rho, L):
    n, m = B.shape
    L = np.eye(n) if L is None else L
    Bx = np.hstack([B, L])
    R = sla.block_diag((r / 2.0) * np.eye(m), -(rho**2) * np.eye(L.shape[1]))
    try:
        return sla.solve_continuous_are(A, Bx, Q, R)
    except (np.linalg.LinAlgError, ValueError) as exc:
        raise RiccatiError(f"scipy solve_continuous_are failed: {exc}") from None


def _slycot(A, S, Q):
    from omnihinf.errors import require

    sb02md = require("slycot", "control", "method='slycot'").sb02md
    n = A.shape[0]
    try:
        X, *_ = sb02md(n, A.copy(), S.copy(), Q.copy(), "C")
    except Exception as exc:  # slycot raises its own error classes
        raise RiccatiError(f"slycot sb02md failed: {exc}") from None
    return X


def lyap_kron(Ac: np.ndarray, C: np.ndarray) -> np.ndarray:
    """Solve ``Ac' X + X Ac = C`` for small ``n`` by the Kronecker form (n^2 system)."""
    n = Ac.shape[0]
    eye = np.eye(n)
    K = np.kron(Ac.T, eye) + np.kron(eye, Ac.T)
    return np.linalg.solve(K, C.reshape(-1)).reshape(n, n)


@dataclass
class NewtonStats:
    """Counters of the warm-started Newton backend."""

    calls: int = 0
    iterations: int = 0
    fallbacks: int = 0


def _newton(A, S, Q, P0, tol=1e-13, maxiter=8, stats: NewtonStats | None = None):
    P = P0
    for k in range(1, maxiter + 1):
        Ac = A - S @ P
        Pn = lyap_kron(Ac, -(Q + P @ S @ P))
        Pn = 0.5 * (Pn + Pn.T)
        step = np.abs(Pn - P).max()
        P = Pn
        if step <= tol * np.abs(P).max():
            if stats is not None:
                stats.iterations += k
            return P
    raise RiccatiError("Newton-Kleinman did not converge")


def solve_hinf_care(
    A,
    B,
    Q,
    r: float,
    rho: float,
    L=None,
    method: str = "schur",
    P0=None,
    check: bool = True,
    stats: NewtonStats | None = None,
) -> np.ndarray:
    """Solve the paper's Riccati equation (52) for ``P``.

    Parameters
    ----------
    A : ndarray, shape (n, n)
        Linearised system matrix.
    B : ndarray, shape (n, m)
        Input matrix ``g(x*)``.
    Q : ndarray, shape (n, n)
        Symmetric positive semi-definite state weight.
    r : float
        Input weight (> 0); the control law is ``u = -(1/r) B' P e``.
    rho : float
        Attenuation level (> 0); ``rho -> inf`` gives the LQR equation with ``R = r/2``.
    L : ndarray, optional
        Disturbance input matrix, identity by default (paper eq. (46)).
    method : {"schur", "scipy", "newton", "slycot"}
        Backend, see the module docstring.
    P0 : ndarray, optional
        Warm start for ``"newton"``.
    check : bool
        Verify symmetry, positive definiteness and the residual.

    Returns
    -------
    P : ndarray, shape (n, n)

    Raises
    ------
    RiccatiError
        When no stabilising symmetric positive definite solution is found.
    """
    A = np.asarray(A, dtype=float)
    B = np.asarray(B, dtype=float)
    Q = np.asarray(Q, dtype=float)
    if r <= 0:
        raise ConfigError(f"r: the input weight must be > 0, got {r}")
    if rho <= 0:
        raise ConfigError(f"rho: the attenuation level must be > 0, got {rho}")
    S = riccati_S(B, r, rho, L)
    if method == "schur":
        P = _schur(A, S, Q)
    elif method == "scipy":
        P = _scipy(A, B, Q, r, rho, L)
    elif method == "slycot":
        P = _slycot(A, S, Q)
    elif method == "newton":
        if stats is not None:
            stats.calls += 1
        P = None
        if P0 is not None:
            try:
                P = _newton(A, S, Q, np.asarray(P0, dtype=float), stats=stats)
                if check:
                    return check_solution(A, S, Q, P)
                return P
            except (RiccatiError, np.linalg.LinAlgError):
                P = None
        if stats is not None:
            stats.fallbacks += 1
        P = _schur(A, S, Q)
    else:
        raise ConfigError(f"method: unknown Riccati backend {method!r}; use one of {METHODS}")
    if check:
        P = check_solution(A, S, Q, P)
    return 0.5 * (P + P.T)


def is_feasible(A, B, Q, r, rho, L=None) -> bool:
    """True when a stabilising positive definite solution exists at this ``rho``."""
    try:
        solve_hinf_care(A, B, Q, r, rho, L, method="schur")
        return True
    except (RiccatiError, np.linalg.LinAlgError):
        return False


def rho_min(A, B, Q, r: float, L=None, rtol: float = 1e-3) -> float:
    """Smallest ``rho`` for which the Riccati equation has a positive definite solution.

    The paper (Section 6) calls this the choice of maximum robustness. Found by
    bracketing then bisection in ``log(rho)``, to relative accuracy ``rtol``.

    Raises
    ------
    RiccatiError
        When no ``rho`` up to 1e8 is feasible (the pair (A, B) is not stabilisable or
        Q leaves an unstable mode unobserved).
    """
    A = np.asarray(A, dtype=float)
    return bisect_rho_min(lambda rho: is_feasible(A, B, Q, r, rho, L), rtol)


def bisect_rho_min(feasible: Callable[[float], bool], rtol: float = 1e-3) -> float:
    """Smallest ``rho`` with ``feasible(rho)`` true, to relative accuracy ``rtol``.

    Brackets by factors of 4 from ``rho = 1`` (up to 1e8, down to 1e-12), then bisects
    in ``log(rho)``; ``feasible`` is assumed monotone in ``rho``.

    Raises
    ------
    RiccatiError
        When no ``rho`` up to 1e8 is feasible.
    """
    hi = 1.0
    while not feasible(hi):
        hi *= 4.0
        if hi > 1e8:
            raise RiccatiError("no feasible rho up to 1e8: check (A, B) and Q")
    lo = hi / 4.0
    while feasible(lo):
        hi = lo
        lo /= 4.0
        if lo < 1e-12:
            return hi
    while hi / lo > 1.0 + rtol:
        mid = np.sqrt(lo * hi)
        if feasible(mid):
            hi = mid
        else:
            lo = mid
    return hi


# ------------------------------------------------------------------ discrete time
# The discrete-time (sampled-data) game Riccati equation
#     P = Q_d + F' P (I + S_d P)^{-1} F,
# F = e^{A dt}, S_d = E Rbar^{-1} E' for the stacked input E = [G, Gamma] of the torques
# and the disturbance and the indefinite weight Rbar = blkdiag(R_u, -rho^2 dt I);
# omnihinf.control.sampled builds F, S_d, Q_d of the paper's game held over one period.
# The wanted solution is symmetric positive definite, the game's closed loop
# F_c = (I + S_d P)^{-1} F is Schur stable and the disturbance block is concave,
# rho^2 I - L_d' P L_d > 0 with L_d = Gamma / sqrt(dt).

DARE_METHODS = ("newton", "sda", "scipy")


def dare_closed_loop(F: np.ndarray, Sd: np.ndarray, P: np.ndarray) -> np.ndarray:
    """The game's closed loop ``F_c = (I + S_d P)^{-1} F``."""
    return np.linalg.solve(np.eye(F.shape[0]) + Sd @ P, F)


def dare_residual(F: np.ndarray, Sd: np.ndarray, Qd: np.ndarray, P: np.ndarray) -> np.ndarray:
    """``Q_d + F' P (I + S_d P)^{-1} F - P``."""
    return Qd + F.T @ P @ dare_closed_loop(F, Sd, P) - P


def check_dare_solution(
    F: np.ndarray,
    Sd: np.ndarray,
    Qd: np.ndarray,
    P: np.ndarray,
    rho: float | None = None,
    Ld: np.ndarray | None = None,
    rtol: float = 1e-8,
) -> np.ndarray:
    """Verify a discrete game Riccati solution; return the symmetrised ``P``.

    Checks finiteness, symmetry, ``P > 0``, the residual (relative to ``|Q_d| + |P|``),
    the Schur stability of ``F_c`` (spectral radius < 1) and, with ``rho`` and ``Ld``,
    the disturbance concavity ``rho^2 I - Ld' P Ld > 0``. Raises :class:`RiccatiError`.
    """
    P, scale = _check_symmetric_pd(P, "discrete Riccati solution")
    res = np.abs(dare_residual(F, Sd, Qd, P)).max()
    ref = np.abs(Qd).max() + scale
    if not res <= rtol * ref * P.shape[0]:
        raise RiccatiError(f"discrete Riccati residual too large ({res:.2e}, scale {ref:.2e})")
    if rho is not None and Ld is not None:
        conc = rho * rho * np.eye(Ld.shape[1]) - Ld.T @ P @ Ld
        if np.linalg.eigvalsh(0.5 * (conc + conc.T)).min() <= 0.0:
            raise RiccatiError(
                "rho^2 I - Ld' P Ld is not positive definite: rho is below the "
                "discrete-time feasible minimum"
            )
    radius = np.abs(np.linalg.eigvals(dare_closed_loop(F, Sd, P))).max()
    if not radius < 1.0:
        raise RiccatiError(f"the game's closed loop is not Schur stable (radius {radius:.6f})")
    return P


def _sda(F, Sd, Qd, tol=1e-14, maxiter=60):
    """Structure-preserving doubling: ``H_k -> P`` quadratically when ``F_c`` is Schur."""
    n = F.shape[0]
    Ak, Gk, Hk = F.copy(), Sd.copy(), Qd.copy()
    eye = np.eye(n)
    for _ in range(maxiter):
        M = eye + Gk @ Hk
        MA = np.linalg.solve(M, Ak)
        MG = np.linalg.solve(M, Gk)
        Hn = Hk + Ak.T @ Hk @ MA
        Gk = Gk + Ak @ MG @ Ak.T
        Ak = Ak @ MA
        Hn = 0.5 * (Hn + Hn.T)
        Gk = 0.5 * (Gk + Gk.T)
        if not np.all(np.isfinite(Hn)):
            break
        step = np.abs(Hn - Hk).max()
        Hk = Hn
        if step <= tol * np.abs(Hk).max():
            return Hk
    raise RiccatiError("discrete Riccati doubling did not converge (rho below rho_min?)")


def stein_kron(Fc: np.ndarray, C: np.ndarray) -> np.ndarray:
    """Solve ``X - Fc' X Fc = C`` for small ``n`` by the Kronecker form."""
    n = Fc.shape[0]
    K = np.eye(n * n) - np.kron(Fc.T, Fc.T)
    return np.linalg.solve(K, C.reshape(-1)).reshape(n, n)


def _dare_newton(F, Sd, Qd, P0, tol=1e-13, maxiter=8, stats: NewtonStats | None = None):
    """Newton-Hewer in correction form: ``D - F_c' D F_c = R(P_k)``, ``P_{k+1} = P_k + D``."""
    P = P0
    for k in range(1, maxiter + 1):
        Fc = dare_closed_loop(F, Sd, P)
        D = stein_kron(Fc, Qd + F.T @ P @ Fc - P)
        D = 0.5 * (D + D.T)
        P = P + D
        if np.abs(D).max() <= tol * np.abs(P).max():
            if stats is not None:
                stats.iterations += k
            return P
    raise RiccatiError("discrete Newton-Hewer did not converge")


def _dare_scipy(F, E, Qd, Rbar):
    try:
        return sla.solve_discrete_are(F, E, Qd, Rbar)
    except (np.linalg.LinAlgError, ValueError) as exc:
        raise RiccatiError(f"scipy solve_discrete_are failed: {exc}") from None


def solve_hinf_dare(
    F,
    Sd,
    Qd,
    rho: float | None = None,
    Ld=None,
    method: str = "newton",
    P0=None,
    check: bool = True,
    stats: NewtonStats | None = None,
    E=None,
    Rbar=None,
) -> np.ndarray:
    """Solve the discrete game Riccati equation ``P = Q_d + F'P(I + S_d P)^{-1} F``.

    Parameters
    ----------
    F : ndarray (n, n)
        Transition matrix over one period.
    Sd : ndarray (n, n)
        ``E Rbar^{-1} E'`` (indefinite).
    Qd : ndarray (n, n)
        State weight of one period (positive semi-definite).
    rho : float, optional
        Attenuation level, for the concavity check with ``Ld``.
    Ld : ndarray (n, q), optional
        Disturbance input normalised per unit of ``rho``, ``Gamma / sqrt(dt)``.
    method : {"newton", "sda", "scipy"}
        ``"newton"``: Newton-Hewer warm-started from ``P0``, falling back to ``"sda"``
        (structure-preserving doubling) without a start or when it fails; ``"scipy"``:
        :func:`scipy.linalg.solve_discrete_are` (needs ``E`` and ``Rbar``).
    P0 : ndarray, optional
        Warm start of ``"newton"``.
    check : bool
        Run :func:`check_dare_solution`.

    Returns
    -------
    P : ndarray (n, n)
    """
    F = np.asarray(F, dtype=float)
    Sd = np.asarray(Sd, dtype=float)
    Qd = np.asarray(Qd, dtype=float)
    if method == "newton":
        if stats is not None:
            stats.calls += 1
        if P0 is not None:
            try:
                P = _dare_newton(F, Sd, Qd, np.asarray(P0, dtype=float), stats=stats)
                return check_dare_solution(F, Sd, Qd, P, rho, Ld) if check else P
            except (RiccatiError, np.linalg.LinAlgError):
                pass
        if stats is not None:
            stats.fallbacks += 1
        method = "sda"
    if method == "sda":
        try:
            P = _sda(F, Sd, Qd)
        except np.linalg.LinAlgError:
            raise RiccatiError("discrete Riccati doubling hit a singular matrix") from None
    elif method == "scipy":
        if E is None or Rbar is None:
            raise ConfigError("method: 'scipy' needs E and Rbar of the discrete game")
        P = _dare_scipy(F, np.asarray(E, float), Qd, np.asarray(Rbar, float))
    else:
        raise ConfigError(
            f"method: unknown discrete Riccati backend {method!r}; use one of {DARE_METHODS}"
        )
    if check:
        P = check_dare_solution(F, Sd, Qd, P, rho, Ld)
    return 0.5 * (P + P.T)
