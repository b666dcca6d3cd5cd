r"""Compiled (numba) kernels of the per-step controller and the RK4 plant.

This is the fast path; the numpy code in :mod:`omnihinf.model`,
:mod:`omnihinf.linearisation`, :mod:`omnihinf.riccati` and :mod:`omnihinf.plants` stays
the readable reference and the tests check both give the same numbers.

Every kernel is ``@njit(cache=True)`` so the compiled machine code is cached on disk
(``__pycache__``) and later processes load it instead of compiling again.
Without numba (the optional ``fast`` extra) :data:`HAVE_NUMBA` is ``False`` and the
callers use the numpy path.

Parameters travel as a flat vector (:func:`param_vector`)
``p = [M, J, r, d, I, Bv, Bvn, Bw, Cv, Cvn, Cw]`` plus two flags, ``paper`` (model
form) and ``smooth`` (``tanh`` friction of scale ``eps``).

Kernels
-------
:func:`dynamics`
    ``xdot = f(x) + g(x) u + a_ext`` (see :mod:`omnihinf.model`).
:func:`linearise`
    ``A = df/dx + sum_i dg_i/dx u_i``, ``B = g(x)`` (eqs. (32)-(33)).
:func:`newton_care`
    Warm-started Newton-Kleinman for ``A'P + PA + Q - P S P = 0`` with
    ``S = (2/r) B B' - (1/rho^2) I``, in correction form

    .. math::
        (A - S P_k)^T D_k + D_k (A - S P_k) = -\mathcal{R}(P_k), \qquad
        P_{k+1} = P_k + D_k,

    ``R(P) = A'P + PA + Q - PSP``. The Lyapunov equation is solved on its 21
    symmetric unknowns by a dense LU factorisation (partial pivoting). Once the step is
    small the factorisation of the previous iterate is reused (chord steps: linear
    convergence at a rate ``~ |D|``, no refactorisation). Accepted when
    ``|D| <= tol |P|`` with a contraction ratio below 1/2, ``P`` positive definite
    (Cholesky), the residual within the check of :func:`omnihinf.riccati.check_solution`
    and ``A - S P`` certified Hurwitz by Lyapunov's theorem: ``P > 0`` and
    ``W = Q + P S P > 0`` (then ``(A-SP)'P + P(A-SP) = -W``), else by a solve of
    ``(A-SP)'X + X(A-SP) = -I`` with ``X > 0``. Anything else returns a failure code
    and the caller cold-solves with the Schur backend.
:func:`hinf_step`
    The whole control step: linearise, solve, gain ``K = (1/r) B'P``,
    ``u = -K e`` with the heading error wrapped to (-pi, pi], optional clipping.
:func:`rk4`
    ``substeps`` classical RK4 steps with ``u`` held (zero-order hold).
:func:`batch_control`, :func:`batch_plant`
    The same kernels over ``N`` independent robots (``prange``; bit-identical to
    the one-robot kernels, see :mod:`omnihinf.batch`).

No kernel calls BLAS/LAPACK, so latency does not depend on a BLAS thread pool.
"""

from __future__ import annotations

import numpy as np

try:  # numba is the optional 'fast' extra
    from numba import njit, prange

    HAVE_NUMBA = True
except ImportError:  # pragma: no cover - depends on the environment
    HAVE_NUMBA = False
    prange = range

    def njit(*args, **kwargs):  # type: ignore[no-redef]
        """Stand-in decorator: the functions stay plain (slow) Python."""
        if args and callable(args[0]):
            return args[0]
        return lambda fn: fn


#: Status codes of :func:`newton_care` / :func:`hinf_step`.
OK, NO_START, NOT_CONVERGED, NOT_POSDEF, RESIDUAL, NOT_STABILISING, SINGULAR = range(7)
STATUS = ("ok", "no warm start", "Newton did not converge", "P not positive definite",
          "residual too large", "A - S P not Hurwitz", "singular Lyapunov operator")

_NU = 21  # symmetric unknowns of a 6x6 Lyapunov equation
PI = np.pi
TWO_PI = 2.0 * np.pi


def param_vector(params) -> np.ndarray:
    """``[M, J, r, d, I, Bv, Bvn, Bw, Cv, Cvn, Cw]`` of a :class:`RobotParams`."""
    return np.array([params.M, params.J, params.r, params.d, params.I, params.Bv,
                     params.Bvn, params.Bw, params.Cv, params.Cvn, params.Cw], dtype=float)


def model_flags(model) -> tuple[bool, bool, float]:
    """``(paper, smooth, eps)`` of an :class:`~omnihinf.model.OmniModel`."""
    return model.form == "paper", model.friction == "tanh", float(model.eps)


def _sym_index() -> np.ndarray:
    idx = np.empty((6, 6), dtype=np.int64)
    n = 0
    for i in range(6):
        for j in range(i, 6):
            idx[i, j] = idx[j, i] = n
            n += 1
    return idx


SYM_IDX = _sym_index()


# ---------------------------------------------------------------------------- model
@njit(cache=True)
def _sigma(v: float, smooth: bool, eps: float) -> float:
    if smooth:
        return np.tanh(v / eps)
    return np.sign(v)


@njit(cache=True)
def _dsigma(v: float, smooth: bool, eps: float) -> float:
    if smooth:
        t = np.tanh(v / eps)
        return (1.0 - t * t) / eps
    return 0.0


@njit(cache=True)
def dynamics(x, u, p, paper, smooth, eps, ext, out):
    r"""``out = f(x) + g(x) u + ext`` (writes ``out``, shape (6,)).

    .. math::
        \ddot x = (c F_v - s F_{vn})/M + \ldots,\quad
        F_v = \tfrac{I}{r}(u_4 - u_2) - B_v v - C_v \sigma(v)

    written as drift plus the input matrix of :meth:`OmniModel.g`.
    """
    M, J, r, d, I_ = p[0], p[1], p[2], p[3], p[4]
    c, s = np.cos(x[4]), np.sin(x[4])
    v = c * x[1] + s * x[3]
    vn = -s * x[1] + c * x[3]
    Fv = -p[5] * v - p[8] * _sigma(v, smooth, eps)
    Fvn = -p[6] * vn - p[9] * _sigma(vn, smooth, eps)
    Tw = -p[7] * x[5] - p[10] * _sigma(x[5], smooth, eps)
    k = I_ / (M * r)
    kw = d * I_ / (J * r)
    f1 = (c * Fv - s * Fvn) / M
    f3 = (s * Fv + c * Fvn) / M
    if paper:
        f1 -= x[3] * x[5]
        f3 += x[1] * x[5]
    g1 = -k * s * u[0] - k * c * u[1] + k * s * u[2] + k * c * u[3]
    g3 = k * c * u[0] - k * s * u[1] - k * c * u[2] + k * s * u[3]
    g5 = kw * u[0] + kw * u[1] + kw * u[2] + kw * u[3]
    out[0] = x[1] + ext[0]
    out[1] = f1 + g1 + ext[1]
    out[2] = x[3] + ext[2]
    out[3] = f3 + g3 + ext[3]
    out[4] = x[5] + ext[4]
    out[5] = Tw / J + g5 + ext[5]


@njit(cache=True)
def rk4(x, u, p, paper, smooth, eps, ext, dt, substeps, out):
    r"""Integrate ``substeps`` RK4 steps of length ``h = dt/substeps``; writes ``out``.

    .. math::
        x_{n+1} = x_n + \tfrac{h}{6}(k_1 + 2k_2 + 2k_3 + k_4)
    """
    h = dt / substeps
    k1 = np.empty(6)
    k2 = np.empty(6)
    k3 = np.empty(6)
    k4 = np.empty(6)
    xt = np.empty(6)
    for i in range(6):
        out[i] = x[i]
    for _ in range(substeps):
        dynamics(out, u, p, paper, smooth, eps, ext, k1)
        for i in range(6):
            xt[i] = out[i] + 0.5 * h * k1[i]
        dynamics(xt, u, p, paper, smooth, eps, ext, k2)
        for i in range(6):
            xt[i] = out[i] + 0.5 * h * k2[i]
        dynamics(xt, u, p, paper, smooth, eps, ext, k3)
        for i in range(6):
            xt[i] = out[i] + h * k3[i]
        dynamics(xt, u, p, paper, smooth, eps, ext, k4)
        for i in range(6):
            out[i] = out[i] + (h / 6.0) * (k1[i] + 2.0 * k2[i] + 2.0 * k3[i] + k4[i])


@njit(cache=True)
def linearise(x, u, p, paper, smooth, eps, A, B):
    r"""Analytic ``A = df/dx + sum_i (dg_i/dx) u_i`` and ``B = g(x)`` (writes A, B).

    With ``k_v = B_v + C_v \sigma'(v)``, ``k_{vn} = B_{vn} + C_{vn} \sigma'(v_n)``:

    .. math::
        \partial F_v/\partial(x_2, x_4, x_5) = -k_v (c, s, v_n), \quad
        \partial F_{vn}/\partial(x_2, x_4, x_5) = k_{vn} (s, -c, v)

    and only ``x5`` enters ``g`` (see :mod:`omnihinf.linearisation`).
    """
    M, J, r, d, I_ = p[0], p[1], p[2], p[3], p[4]
    c, s = np.cos(x[4]), np.sin(x[4])
    v = c * x[1] + s * x[3]
    vn = -s * x[1] + c * x[3]
    Fv = -p[5] * v - p[8] * _sigma(v, smooth, eps)
    Fvn = -p[6] * vn - p[9] * _sigma(vn, smooth, eps)
    kv = p[5] + p[8] * _dsigma(v, smooth, eps)
    kvn = p[6] + p[9] * _dsigma(vn, smooth, eps)
    dFv2, dFv4, dFv5 = -kv * c, -kv * s, -kv * vn
    dFn2, dFn4, dFn5 = kvn * s, -kvn * c, kvn * v
    k = I_ / (M * r)
    kw = d * I_ / (J * r)
    for i in range(6):
        for j in range(6):
            A[i, j] = 0.0
    A[0, 1] = 1.0
    A[2, 3] = 1.0
    A[4, 5] = 1.0
    A[1, 1] = (c * dFv2 - s * dFn2) / M
    A[1, 3] = (c * dFv4 - s * dFn4) / M
    A[1, 4] = (-s * Fv - c * Fvn + c * dFv5 - s * dFn5) / M
    A[3, 1] = (s * dFv2 + c * dFn2) / M
    A[3, 3] = (s * dFv4 + c * dFn4) / M
    A[3, 4] = (c * Fv - s * Fvn + s * dFv5 + c * dFn5) / M
    A[5, 5] = -(p[7] + p[10] * _dsigma(x[5], smooth, eps)) / J
    if paper:
        A[1, 3] -= x[5]
        A[1, 5] -= x[3]
        A[3, 1] += x[5]
        A[3, 5] += x[1]
    A[1, 4] += -k * c * u[0] + k * s * u[1] + k * c * u[2] - k * s * u[3]
    A[3, 4] += -k * s * u[0] - k * c * u[1] + k * s * u[2] + k * c * u[3]
    for i in range(6):
        for j in range(4):
            B[i, j] = 0.0
    B[1, 0], B[1, 1], B[1, 2], B[1, 3] = -k * s, -k * c, k * s, k * c
    B[3, 0], B[3, 1], B[3, 2], B[3, 3] = k * c, -k * s, -k * c, k * s
    for j in range(4):
        B[5, j] = kw


# ---------------------------------------------------------------------------- linear algebra
@njit(cache=True)
def _lu_factor(M, piv) -> bool:
    """In-place LU with partial pivoting of a small dense matrix; False if singular."""
    n = M.shape[0]
    big = 0.0
    for i in range(n):
        for j in range(n):
            a = abs(M[i, j])
            if a > big:
                big = a
    small = 1e-14 * big
    for k in range(n):
        p = k
        a = abs(M[k, k])
        for i in range(k + 1, n):
            b = abs(M[i, k])
            if b > a:
                a, p = b, i
        piv[k] = p
        if not a > small:
            return False
        if p != k:
            for j in range(n):
                t = M[k, j]
                M[k, j] = M[p, j]
                M[p, j] = t
        inv = 1.0 / M[k, k]
        for i in range(k + 1, n):
            f = M[i, k] * inv
            M[i, k] = f
            if f != 0.0:
                for j in range(k + 1, n):
                    M[i, j] -= f * M[k, j]
    return True


@njit(cache=True)
def _lu_solve(M, piv, b) -> None:
    """Solve ``M x = b`` in place from :func:`_lu_factor`'s output."""
    n = M.shape[0]
    for k in range(n):
        p = piv[k]
        if p != k:
            t = b[k]
            b[k] = b[p]
            b[p] = t
    for i in range(1, n):
        acc = b[i]
        for j in range(i):
            acc -= M[i, j] * b[j]
        b[i] = acc
    for i in range(n - 1, -1, -1):
        acc = b[i]
        for j in range(i + 1, n):
            acc -= M[i, j] * b[j]
        b[i] = acc / M[i, i]


@njit(cache=True)
def _is_posdef(X) -> bool:
    """Cholesky test of a symmetric 6x6 matrix (no allocation of the factor's copy)."""
    n = X.shape[0]
    L = np.zeros((n, n))
    for j in range(n):
        acc = X[j, j]
        for k in range(j):
            acc -= L[j, k] * L[j, k]
        if not acc > 0.0:
            return False
        L[j, j] = np.sqrt(acc)
        for i in range(j + 1, n):
            t = X[i, j]
            for k in range(j):
                t -= L[i, k] * L[j, k]
            L[i, j] = t / L[j, j]
    return True


@njit(cache=True)
def _lyap_operator(Ac, idx, L) -> None:
    r"""Matrix of ``X -> Ac' X + X Ac`` on the 21 symmetric unknowns ``X_ij, i <= j``.

    Row ``(i, j)``: ``sum_k Ac_ki X_kj + sum_k X_ik Ac_kj``.
    """
    for a in range(_NU):
        for b in range(_NU):
            L[a, b] = 0.0
    for i in range(6):
        for j in range(i, 6):
            row = idx[i, j]
            for k in range(6):
                L[row, idx[k, j]] += Ac[k, i]
                L[row, idx[i, k]] += Ac[k, j]


@njit(cache=True)
def _care_residual(A, S, Q, P, R, SP) -> float:
    """``R = A'P + PA + Q - P S P`` (writes R and ``SP = S P``); returns ``max|R|``."""
    for i in range(6):
        for j in range(6):
            acc = 0.0
            for k in range(6):
                acc += S[i, k] * P[k, j]
            SP[i, j] = acc
    big = 0.0
    for i in range(6):
        for j in range(i, 6):
            acc = Q[i, j]
            for k in range(6):
                acc += A[k, i] * P[k, j] + P[i, k] * A[k, j] - P[i, k] * SP[k, j]
            R[i, j] = acc
            R[j, i] = acc
            if abs(acc) > big:
                big = abs(acc)
    return big


@njit(cache=True)
def _maxabs(X) -> float:
    m = 0.0
    for i in range(X.shape[0]):
        for j in range(X.shape[1]):
            a = abs(X[i, j])
            if a > m:
                m = a
    return m


@njit(cache=True)
def riccati_S(B, r, rho, S) -> None:
    """``S = (2/r) B B' - (1/rho^2) I`` (writes S)."""
    for i in range(6):
        for j in range(6):
            acc = 0.0
            for k in range(B.shape[1]):
                acc += B[i, k] * B[j, k]
            S[i, j] = (2.0 / r) * acc
        S[i, i] -= 1.0 / (rho * rho)


@njit(cache=True)
def newton_care(A, S, Q, P, L, piv, state, tol, maxiter, rtol_res) -> int:
    r"""Warm-started Newton-Kleinman (with chord steps) for ``A'P + PA + Q - PSP = 0``.

    Parameters
    ----------
    A, S, Q : (6, 6) arrays
        System matrix, ``S = (2/r)BB' - (1/rho^2)I`` and the state weight.
    P : (6, 6) array
        In: the warm start (last step's solution). Out: the solution when the status
        is ``OK`` (unspecified otherwise).
    L : (21, 21) array, piv : (21,) int64 array
        LU factors of the Lyapunov operator ``X -> Ac'X + X Ac`` of an earlier
        iterate (possibly of the previous control step), reused while it contracts.
    state : (3,) int64 array
        ``[factored, iterations, factorisations]``: ``factored`` says whether ``L``
        holds valid factors (in/out); the other two are written.
    tol : float
        Accept when ``max|D| <= tol max|P|`` (and the contraction ratio < 1/2, so
        the remaining error is below the last step).
    maxiter : int
        Iterations (each a residual plus a 21x21 triangular solve) before giving up.
    rtol_res : float
        Residual tolerance of :func:`omnihinf.riccati.check_solution`.

    Returns
    -------
    int
        A status code (``OK`` = 0, see :data:`STATUS`).

    Notes
    -----
    A full Newton-Kleinman step refactorises at the present iterate, which gives
    quadratic convergence; a chord step reuses the factors and contracts at a rate
    proportional to ``|S (P - P_factored)|``. The factors are renewed whenever a
    step contracts by less than 1/5 or the first step is large.
    """
    idx = SYM_IDX
    b = np.empty(_NU)
    R = np.empty((6, 6))
    SP = np.empty((6, 6))
    Ac = np.empty((6, 6))
    prev = np.inf
    refactor = state[0] == 0
    state[1] = 0
    state[2] = 0
    for it in range(1, maxiter + 1):
        _care_residual(A, S, Q, P, R, SP)
        if refactor:
            for i in range(6):
                for j in range(6):
                    Ac[i, j] = A[i, j] - SP[i, j]
            _lyap_operator(Ac, idx, L)
            state[2] += 1
            if not _lu_factor(L, piv):
                state[0] = 0
                state[1] = it
                return SINGULAR
            state[0] = 1
        for i in range(6):
            for j in range(i, 6):
                b[idx[i, j]] = -R[i, j]
        _lu_solve(L, piv, b)
        step = 0.0
        for a in range(_NU):
            if not np.isfinite(b[a]):
                state[0] = 0
                state[1] = it
                return NOT_CONVERGED
            if abs(b[a]) > step:
                step = abs(b[a])
        step /= max(_maxabs(P), 1e-300)
        ratio = step / prev if prev < np.inf else 0.0
        done = step <= tol and ratio < 0.5
        if done:
            # certificate at P_k, where R and SP were computed (before the update)
            status = _accept(A, S, Q, P, R, SP, Ac, L, piv, rtol_res, idx, state)
        for i in range(6):
            for j in range(i, 6):
                P[i, j] += b[idx[i, j]]
                P[j, i] = P[i, j]
        if done:
            state[1] = it
            if status == OK and not _is_posdef(P):
                status = NOT_POSDEF
            return status
        if it > 1 and step > 1e3:
            state[1] = it
            return NOT_CONVERGED
        # renew the factors when the chord contracts poorly (or starts far away)
        refactor = (it == 1 and step > 1e-3) or (it > 1 and ratio > 0.2)
        prev = step
    state[1] = maxiter
    return NOT_CONVERGED


@njit(cache=True)
def _accept(A, S, Q, P, R, SP, Ac, L, piv, rtol_res, idx, state) -> int:
    r"""Residual, definiteness and stabilisation checks at the last iterate ``P_k``.

    Called with ``R = R(P_k)`` and ``SP = S P_k`` when the Newton step ``D_k`` is below
    ``tol |P|``; the caller returns ``P_k + D_k`` (whose residual is smaller still).

    - residual: ``max|R| <= rtol_res * 6 * (max|Q| + 2 max|A| max|P| + max|S| max|P|^2)``
      (the test of :func:`omnihinf.riccati.check_solution`);
    - ``P_k > 0`` by Cholesky;
    - ``A - S P_k`` Hurwitz, by Lyapunov's theorem on the exact identity
      ``(A - SP)'P + P(A - SP) = -(Q + PSP - R)``: if ``W = Q + PSP - R > 0`` it
      holds; otherwise ``(A - SP)'X + X(A - SP) = -I`` is solved (this renews ``L``)
      and ``X > 0`` is required.
    """
    res = _maxabs(R)
    scale = max(_maxabs(P), 1e-300)
    ref = _maxabs(Q) + 2.0 * _maxabs(A) * scale + _maxabs(S) * scale * scale
    if not res <= rtol_res * max(ref, 1e-300) * 6.0:
        return RESIDUAL
    if not _is_posdef(P):
        return NOT_POSDEF
    W = np.empty((6, 6))
    for i in range(6):
        for j in range(i, 6):
            acc = Q[i, j] - R[i, j]
            for k in range(6):
                acc += P[i, k] * SP[k, j]
            W[i, j] = acc
            W[j, i] = acc
    if _is_posdef(W):
        return OK
    for i in range(6):
        for j in range(6):
            Ac[i, j] = A[i, j] - SP[i, j]
    _lyap_operator(Ac, idx, L)
    state[2] += 1
    ok = _lu_factor(L, piv)
    state[0] = 1 if ok else 0
    if not ok:
        return NOT_STABILISING
    b = np.zeros(_NU)
    for i in range(6):
        b[idx[i, i]] = -1.0
    _lu_solve(L, piv, b)
    X = np.empty((6, 6))
    for i in range(6):
        for j in range(i, 6):
            X[i, j] = X[j, i] = b[idx[i, j]]
    if _is_posdef(X):
        return OK
    return NOT_STABILISING


@njit(cache=True)
def wrap(a: float) -> float:
    """Angle wrapped to (-pi, pi] (same formula as :func:`omnihinf.angles.wrap`)."""
    w = np.mod(a + PI, TWO_PI) - PI
    if w <= -PI:
        w += TWO_PI
    return w


@njit(cache=True)
def gain_and_input(B, P, r, x, xref, ulim, K, u) -> None:
    r"""``K = (1/r) B'P``, ``u = clip(-K e, -ulim, ulim)``, ``e = x - x_ref`` (e5 wrapped)."""
    e = np.empty(6)
    for i in range(6):
        e[i] = x[i] - xref[i]
    e[4] = wrap(e[4])
    for a in range(4):
        acc_u = 0.0
        for j in range(6):
            acc = 0.0
            for k in range(6):
                acc += B[k, a] * P[k, j]
            K[a, j] = acc / r
            acc_u += K[a, j] * e[j]
        ua = -acc_u
        if ua > ulim:
            ua = ulim
        elif ua < -ulim:
            ua = -ulim
        u[a] = ua


#: Layout of the float workspace of :func:`hinf_step` (offsets into ``work``).
W_P, W_A, W_B, W_K, W_U, W_L, W_END = 0, 36, 72, 96, 120, 124, 124 + _NU * _NU
#: Layout of the int workspace: pivots, then status, iterations, factored, factorisations.
I_PIV, I_STATUS, I_ITERS, I_FACTORED, I_NFACT, I_END = 0, 21, 22, 23, 24, 25
#: Layout of the configuration vector ``cfg``.
C_PAPER, C_SMOOTH, C_EPS, C_R, C_RHO, C_ULIM, C_TOL, C_MAXITER, C_RTOL, C_END = range(10)


def make_config(paper: bool, smooth: bool, eps: float, r: float, rho: float,
                ulim: float = np.inf, tol: float = 1e-11, maxiter: int = 12,
                rtol_res: float = 1e-8) -> np.ndarray:
    """The ``cfg`` vector of :func:`hinf_step` (see ``C_*`` for the layout)."""
    return np.array([float(paper), float(smooth), eps, r, rho, ulim, tol, float(maxiter),
                     rtol_res])


def make_workspace(n: int | None = None) -> tuple[np.ndarray, np.ndarray]:
    """Zeroed ``(work, iwork)`` for one robot (``n=None``) or ``n`` stacked robots."""
    shape = () if n is None else (n,)
    return np.zeros(shape + (W_END,)), np.zeros(shape + (I_END,), dtype=np.int64)


def views(work: np.ndarray) -> dict[str, np.ndarray]:
    """Named views ``P, A, B, K, u`` into one robot's ``work`` vector."""
    return {"P": work[W_P:W_A].reshape(6, 6), "A": work[W_A:W_B].reshape(6, 6),
            "B": work[W_B:W_K].reshape(6, 4), "K": work[W_K:W_U].reshape(4, 6),
            "u": work[W_U:W_L]}


@njit(cache=True)
def hinf_step(x, xref, ulast, p, cfg, Q, work, iwork) -> int:
    r"""One control step of the H-infinity controller (outputs written into ``work``).

    1. ``A, B`` of eqs. (32)-(33) at ``(x, u_last)``;
    2. warm-started Newton-Kleinman (:func:`newton_care`) from the ``P`` held in
       ``work`` on

       .. math::
           A^T P + P A + Q - P\left(\tfrac{2}{r} B B^T - \tfrac{1}{\rho^2} I\right) P = 0;

    3. ``K = (1/r) B'P``, ``u = -K e`` clipped to ``cfg[C_ULIM]``.

    Returns the status (also in ``iwork[I_STATUS]``). On a non-``OK`` status ``P`` is
    restored to its entry value, ``K`` and ``u`` are not written (``A`` and ``B`` are),
    and the caller cold-solves. A status of ``NO_START`` means no warm start
    (``iwork[I_FACTORED] < 0`` marks an empty ``P``).
    """
    P = work[W_P:W_A].reshape(6, 6)
    A = work[W_A:W_B].reshape(6, 6)
    B = work[W_B:W_K].reshape(6, 4)
    K = work[W_K:W_U].reshape(4, 6)
    u = work[W_U:W_L]
    L = work[W_L:W_END].reshape(_NU, _NU)
    paper = cfg[C_PAPER] != 0.0
    smooth = cfg[C_SMOOTH] != 0.0
    linearise(x, ulast, p, paper, smooth, cfg[C_EPS], A, B)
    if iwork[I_FACTORED] < 0:
        iwork[I_STATUS] = NO_START
        iwork[I_ITERS] = 0
        return NO_START
    S = np.empty((6, 6))
    riccati_S(B, cfg[C_R], cfg[C_RHO], S)
    P0 = P.copy()
    state = np.empty(3, dtype=np.int64)
    state[0] = iwork[I_FACTORED]
    status = newton_care(A, S, Q, P, L, iwork[I_PIV:I_STATUS], state, cfg[C_TOL],
                         int(cfg[C_MAXITER]), cfg[C_RTOL])
    iwork[I_ITERS] = state[1]
    iwork[I_NFACT] += state[2]
    iwork[I_STATUS] = status
    if status != OK:
        P[:, :] = P0
        iwork[I_FACTORED] = 0
        return status
    iwork[I_FACTORED] = state[0]
    gain_and_input(B, P, cfg[C_R], x, xref, cfg[C_ULIM], K, u)
    return OK


# ---------------------------------------------------------------------------- batch
@njit(cache=True, parallel=True)
def batch_control(X, Xref, Ulast, Pv, Cfg, Qs, Work, IWork) -> None:
    """:func:`hinf_step` for robots ``n = 0..N-1`` in parallel (arrays stacked on axis 0)."""
    N = X.shape[0]
    for n in prange(N):
        hinf_step(X[n], Xref[n], Ulast[n], Pv[n], Cfg[n], Qs[n], Work[n], IWork[n])


@njit(cache=True, parallel=True)
def batch_plant(X, U, Pv, Flags, Ext, dt, substeps, Xout) -> None:
    """:func:`rk4` for robots ``n = 0..N-1`` in parallel.

    ``Flags[n] = [paper, smooth, eps]`` of robot ``n``'s plant model.
    """
    N = X.shape[0]
    for n in prange(N):
        rk4(X[n], U[n], Pv[n], Flags[n, 0] != 0.0, Flags[n, 1] != 0.0, Flags[n, 2], Ext[n],
            dt, substeps, Xout[n])
