r"""Compiled (numba) kernels of the per-step controller and the RK4 plant.

This is the fast path; the numpy code in :mod:`omnihinf.model`,
:mod:`omnihinf.linearisation`, :mod:`omnihinf.riccati` and :mod:`omnihinf.plants` stays
the readable reference and the tests check both give the same numbers.

Every kernel is ``@njit(cache=True)`` so the compiled machine code is cached on disk
(``__pycache__``) and later processes load it instead of compiling again.
Without numba (the optional ``fast`` extra) :data:`HAVE_NUMBA` is ``False`` and the
callers use the numpy path.

Parameters travel as a flat vector (:func:`param_vector`)
``p = [M, J, r, d, I, Bv, Bvn, Bw, Cv, Cvn, Cw, 1/M, 1/J, I/(M r), d I/(J r)]`` plus two
flags, ``paper`` (model form) and ``smooth`` (``tanh`` friction of scale ``eps``).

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
    the estimated error of the returned iterate (from the observed contraction of
    consecutive steps, see :func:`newton_care`) is below ``tol |P|``, ``P`` positive
    definite (``L D L'``), the residual within the check of :func:`omnihinf.riccati.check_solution`
    and ``A - S P`` certified Hurwitz by Lyapunov's theorem: ``P > 0`` and
    ``W = Q + P S P > 0`` (then ``(A-SP)'P + P(A-SP) = -W``), else by a solve of
    ``(A-SP)'X + X(A-SP) = -I`` with ``X > 0``. Anything else returns a failure code
    and the caller cold-solves with the Schur backend.
:func:`hinf_step`
    The whole control step: linearise, solve, gain ``K = (1/r) B'P``,
    ``u = -K e`` with the heading error wrapped to (-pi, pi], optional clipping.
:func:`rk4`
    ``substeps`` classical RK4 steps with ``u`` held (zero-order hold).
:func:`hkf_update`, :func:`hkf_predict`
    The H-infinity KF's measurement and time update (eqs. (64)-(65), exact ZOH);
    :func:`hkf_api_update` / :func:`hkf_api_predict` / :func:`hkf_step_packed` are
    their single-filter entries on one packed array.
:func:`loop_serial`, :func:`loop_parallel`
    The whole closed loop (sensor, filter, controller, clip, RK4) of ``N`` robots.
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
    """``[M, J, r, d, I, Bv, Bvn, Bw, Cv, Cvn, Cw, 1/M, 1/J, I/(M r), d I/(J r)]`` of a
    :class:`RobotParams` (:data:`NP` entries; the last four are derived once here so
    that the kernels multiply instead of dividing)."""
    M, J, r, d, I_ = params.M, params.J, params.r, params.d, params.I
    return np.array([M, J, r, d, I_, params.Bv, params.Bvn, params.Bw, params.Cv,
                     params.Cvn, params.Cw, 1.0 / M, 1.0 / J, I_ / (M * r),
                     d * I_ / (J * r)], dtype=float)


#: Length of :func:`param_vector`.
NP = 15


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
    iM, iJ, k, kw = p[11], p[12], p[13], p[14]
    c, s = np.cos(x[4]), np.sin(x[4])
    v = c * x[1] + s * x[3]
    vn = -s * x[1] + c * x[3]
    Fv = -p[5] * v - p[8] * _sigma(v, smooth, eps)
    Fvn = -p[6] * vn - p[9] * _sigma(vn, smooth, eps)
    Tw = -p[7] * x[5] - p[10] * _sigma(x[5], smooth, eps)
    f1 = (c * Fv - s * Fvn) * iM
    f3 = (s * Fv + c * Fvn) * iM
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
    out[5] = Tw * iJ + g5 + ext[5]


@njit(cache=True)
def rk4(x, u, p, paper, smooth, eps, ext, dt, substeps, out):
    r"""Integrate ``substeps`` RK4 steps of length ``h = dt/substeps``; writes ``out``.

    .. math::
        x_{n+1} = x_n + \tfrac{h}{6}(k_1 + 2k_2 + 2k_3 + k_4)

    Allocates its stages; :func:`rk4_ws` is the same arithmetic on a caller's scratch.
    """
    rk4_ws(x, u, p, paper, smooth, eps, ext, dt, substeps, out, np.empty(30))


@njit(cache=True)
def rk4_ws(x, u, p, paper, smooth, eps, ext, dt, substeps, out, ws):
    """:func:`rk4` with the stages ``k1..k4, xt`` in ``ws`` (30 floats); no allocation."""
    h = dt / substeps
    k1 = ws[0:6]
    k2 = ws[6:12]
    k3 = ws[12:18]
    k4 = ws[18:24]
    xt = ws[24:30]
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
    iM, iJ, k, kw = p[11], p[12], p[13], p[14]
    c, s = np.cos(x[4]), np.sin(x[4])
    v = c * x[1] + s * x[3]
    vn = -s * x[1] + c * x[3]
    Fv = -p[5] * v - p[8] * _sigma(v, smooth, eps)
    Fvn = -p[6] * vn - p[9] * _sigma(vn, smooth, eps)
    kv = p[5] + p[8] * _dsigma(v, smooth, eps)
    kvn = p[6] + p[9] * _dsigma(vn, smooth, eps)
    dFv2, dFv4, dFv5 = -kv * c, -kv * s, -kv * vn
    dFn2, dFn4, dFn5 = kvn * s, -kvn * c, kvn * v
    for i in range(6):
        for j in range(6):
            A[i, j] = 0.0
    A[0, 1] = 1.0
    A[2, 3] = 1.0
    A[4, 5] = 1.0
    A[1, 1] = (c * dFv2 - s * dFn2) * iM
    A[1, 3] = (c * dFv4 - s * dFn4) * iM
    A[1, 4] = (-s * Fv - c * Fvn + c * dFv5 - s * dFn5) * iM
    A[3, 1] = (s * dFv2 + c * dFn2) * iM
    A[3, 3] = (s * dFv4 + c * dFn4) * iM
    A[3, 4] = (c * Fv - s * Fvn + s * dFv5 + c * dFn5) * iM
    A[5, 5] = -(p[7] + p[10] * _dsigma(x[5], smooth, eps)) * iJ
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
def _is_posdef(X, L) -> bool:
    r"""Whether a symmetric matrix is positive definite, by ``X = L D L'`` (all
    ``d_j > 0``): no square roots and one reciprocal per column (``L`` (n, n) is
    scratch: ``L`` below the diagonal, ``D`` on it, ``L D`` above)."""
    n = X.shape[0]
    for j in range(n):
        d = X[j, j]
        for k in range(j):
            d -= L[j, k] * L[k, j]
        if not d > 0.0:
            return False
        L[j, j] = d
        inv = 1.0 / d
        for i in range(j + 1, n):
            t = X[i, j]
            for k in range(j):
                t -= L[i, k] * L[k, j]
            L[j, i] = t
            L[i, j] = t * inv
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
def _care_residual(A, S, Q, P, R, SP, PSP, X) -> float:
    """``R = A'P + PA + Q - P S P`` (writes ``R``, ``SP = S P``, ``PSP = P S P`` and the
    scratch ``X = A'P``); returns ``max|R|``.

    ``S P`` and ``A'P`` skip the exact zeros of ``S`` and ``A`` (their pattern is the
    same every step, so the branches predict); each entry still sums over ``k`` in
    order. ``R`` and ``PSP`` are symmetric: the upper triangle, mirrored.
    """
    for i in range(6):
        for j in range(6):
            SP[i, j] = 0.0
            X[i, j] = 0.0
    for i in range(6):
        for k in range(6):
            s = S[i, k]
            if s != 0.0:
                for j in range(6):
                    SP[i, j] += s * P[k, j]
    for k in range(6):
        for i in range(6):
            a = A[k, i]
            if a != 0.0:
                for j in range(6):
                    X[i, j] += a * P[k, j]
    big = 0.0
    for i in range(6):
        for j in range(i, 6):
            acc = 0.0
            for k in range(6):
                acc += P[i, k] * SP[k, j]
            PSP[i, j] = acc
            PSP[j, i] = acc
            v = ((Q[i, j] + X[i, j]) + X[j, i]) - acc
            R[i, j] = v
            R[j, i] = v
            big = max(big, abs(v))
    return big


@njit(cache=True)
def _maxabs(X) -> float:
    """``max |X_ij|`` of a 6x6 matrix (two independent running maxima, no branches)."""
    m0 = 0.0
    m1 = 0.0
    for i in range(6):
        for j in range(0, 6, 2):
            m0 = max(m0, abs(X[i, j]))
            m1 = max(m1, abs(X[i, j + 1]))
    return max(m0, m1)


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


def accept_scratch() -> tuple:
    """Fresh scratch ``(W, b, X, Lc, LiT)`` of :func:`_accept` (tests, Python callers)."""
    return (np.empty((6, 6)), np.empty(_NU), np.empty((6, 6)), np.empty((6, 6)),
            np.empty((_NU, _NU)))


@njit(cache=True)
def _lu_inverse_t(L, piv, LiT) -> None:
    """``LiT[j] = inv(M) e_j`` (the transposed inverse) from :func:`_lu_factor`'s ``M``."""
    n = L.shape[0]
    for j in range(n):
        col = LiT[j]
        for i in range(n):
            col[i] = 0.0
        col[j] = 1.0
        _lu_solve(L, piv, col)


@njit(cache=True)
def _apply_inv_t(LiT, b, y) -> None:
    """``b <- inv(M) b`` with the transposed inverse ``LiT`` (``y``: scratch); the inner
    loop runs over independent entries, so it pipelines and vectorises."""
    for i in range(_NU):  # the fixed size (21) lets the compiler unroll the loops
        y[i] = 0.0
    for j in range(_NU):
        bj = b[j]
        row = LiT[j]
        for i in range(_NU):
            y[i] += row[i] * bj
    for i in range(_NU):
        b[i] = y[i]


@njit(cache=True)
def newton_care(A, S, Q, P, L, piv, state, tol, maxiter, rtol_res, blk, l2, vec) -> int:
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
        Accept ``P_k + D_k`` when its estimated error is below ``tol max|P|``: at the
        first iteration when ``max|D_1| <= tol max|P|``; later, with the observed
        contraction ``c = |D_k| / |D_{k-1}| < 1/2``, when ``c/(1-c) |D_k| <= tol |P|``
        (the error bound of a linearly convergent iteration) and ``|D_k| <= 10^3 tol
        |P|``.
    maxiter : int
        Iterations (each a residual plus a 21x21 triangular solve) before giving up.
    rtol_res : float
        Residual tolerance of :func:`omnihinf.riccati.check_solution`.
    blk, l2, vec : arrays
        The controller's block regions (see ``W_*``): the residual, ``SP``, ``A - SP``
        and certificate buffers, the transposed inverse ``l2[1]`` and the vectors
        (right-hand side, residual, ``SP``, ``A - SP``, certificate buffers); nothing
        is allocated.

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
    R, SP, Ac, Lc, PSP, XT = (blk[B_R], blk[B_SP], blk[B_AC], blk[B_LC], blk[B_PSP],
                              blk[B_XT])
    b, y = vec[V_B], vec[V_Y]
    LiT = l2[1]
    prev = np.inf
    refactor = state[0] == 0
    state[1] = 0
    state[2] = 0
    for it in range(1, maxiter + 1):
        res = _care_residual(A, S, Q, P, R, SP, PSP, XT)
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
            _lu_inverse_t(L, piv, LiT)
            state[0] = 1
        for i in range(6):
            for j in range(i, 6):
                b[idx[i, j]] = -R[i, j]
        _apply_inv_t(LiT, b, y)
        step = 0.0
        tot = 0.0
        for a in range(_NU):
            step = max(step, abs(b[a]))
            tot += b[a]  # not finite if any entry is not
        if not np.isfinite(tot):
            state[0] = 0
            state[1] = it
            return NOT_CONVERGED
        pmax = max(_maxabs(P), 1e-300)
        step /= pmax
        if prev < np.inf:
            # linear (chord) convergence at the observed ratio: the error left after
            # P_k + D_k is about ratio / (1 - ratio) |D_k|
            ratio = step / prev
            done = ratio < 0.5 and step <= 1e3 * tol and ratio * step <= (1.0 - ratio) * tol
        else:
            ratio = 0.0
            done = step <= tol
        if done:
            # certificate at P_k, where R and SP were computed (before the update)
            status = _accept(A, S, Q, P, R, SP, PSP, Ac, L, piv, rtol_res, idx, state,
                             blk[B_W], vec[V_B2], blk[B_X], Lc, LiT, res, pmax)
        for i in range(6):
            for j in range(i, 6):
                P[i, j] += b[idx[i, j]]
                P[j, i] = P[i, j]
        if done:
            state[1] = it
            if status == OK and not _is_posdef(P, Lc):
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
def _accept(A, S, Q, P, R, SP, PSP, Ac, L, piv, rtol_res, idx, state, W, b, X, Lc,
            LiT, res, scale) -> int:
    r"""Residual, definiteness and stabilisation checks at the last iterate ``P_k``.

    Called with ``R = R(P_k)``, ``SP = S P_k`` and ``PSP = P_k S P_k`` when the Newton
    step ``D_k`` is below ``tol |P|``; the caller returns ``P_k + D_k`` (whose residual
    is smaller still).

    - residual: ``max|R| <= rtol_res * 6 * (max|Q| + 2 max|A| max|P| + max|S| max|P|^2)``
      (the test of :func:`omnihinf.riccati.check_solution`);
    - ``P_k > 0`` by Cholesky;
    - ``A - S P_k`` Hurwitz, by Lyapunov's theorem on the exact identity
      ``(A - SP)'P + P(A - SP) = -(Q + PSP - R)``: if ``W = Q + PSP - R > 0`` it
      holds; otherwise ``(A - SP)'X + X(A - SP) = -I`` is solved (this renews ``L``)
      and ``X > 0`` is required.

    ``W, b, X, Lc, LiT``: scratch ((6, 6), (21,), (6, 6), (6, 6), (21, 21); no
    allocation); a renewed factorisation also renews ``LiT`` (:func:`_lu_inverse_t`).
    ``res = max|R|`` and ``scale = max(max|P_k|, 1e-300)`` as the caller computed them.
    """
    ref = _maxabs(Q) + 2.0 * _maxabs(A) * scale + _maxabs(S) * scale * scale
    if not res <= rtol_res * max(ref, 1e-300) * 6.0:
        return RESIDUAL
    if not _is_posdef(P, Lc):
        return NOT_POSDEF
    for i in range(6):
        for j in range(6):
            W[i, j] = (Q[i, j] - R[i, j]) + PSP[i, j]
    if _is_posdef(W, Lc):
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
    _lu_inverse_t(L, piv, LiT)
    for a in range(_NU):
        b[a] = 0.0
    for i in range(6):
        b[idx[i, i]] = -1.0
    _lu_solve(L, piv, b)
    for i in range(6):
        for j in range(i, 6):
            X[i, j] = X[j, i] = b[idx[i, j]]
    if _is_posdef(X, Lc):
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
def gain_and_input(B, P, r, x, xref, ulim, K, u, e) -> None:
    r"""``K = (1/r) B'P``, ``u = clip(-K e, -ulim, ulim)``, ``e = x - x_ref`` (e5 wrapped).

    ``e`` is a (6,) scratch that receives the error.
    """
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


#: Layout of the float workspace ``work`` of :func:`hinf_step`. Three regions, each
#: reshaped once per call (a reshape costs a C call in numba, an integer index does
#: not): ``NB`` 6x6 blocks (``B_*``), the Lyapunov operator's LU factors and their
#: transposed inverse (2, 21, 21), and ``NV`` vectors of 21 (``V_*``). ``B`` (6x4) and
#: ``K`` (4x6) sit in 6x6 blocks (the extra columns / rows stay zero), ``u`` and the
#: error ``e`` in the first entries of a vector. No step allocates.
(B_P, B_A, B_B, B_K, B_S, B_P0, B_R, B_SP, B_AC, B_W, B_X, B_LC, B_Q, B_PSP, B_XT,
 NB) = range(16)
V_B, V_B2, V_Y, V_U, V_E, NV = range(6)
W_L2 = 36 * NB
W_V = W_L2 + 2 * _NU * _NU
W_END = W_V + NV * _NU
#: Flat offsets of the outputs (see :func:`views`).
W_P, W_A, W_B, W_K, W_Q = 36 * B_P, 36 * B_A, 36 * B_B, 36 * B_K, 36 * B_Q
W_U = W_V + V_U * _NU
#: Layout of the int workspace: pivots, then status, iterations, factored,
#: factorisations, and the 3-entry Newton state (scratch).
I_PIV, I_STATUS, I_ITERS, I_FACTORED, I_NFACT, I_STATE, I_END = 0, 21, 22, 23, 24, 25, 28
#: Layout of the configuration vector ``cfg``.
#: ``C_MASK``: four wheel weights (1 works, 0 failed) applied to the columns of ``B``.
C_PAPER, C_SMOOTH, C_EPS, C_R, C_RHO, C_ULIM, C_TOL, C_MAXITER, C_RTOL, C_MASK = range(10)
C_END = C_MASK + 4


def make_config(paper: bool, smooth: bool, eps: float, r: float, rho: float,
                ulim: float = np.inf, tol: float = 1e-11, maxiter: int = 12,
                rtol_res: float = 1e-8, mask=None) -> np.ndarray:
    """The ``cfg`` vector of :func:`hinf_step` (see ``C_*`` for the layout); ``mask``:
    the wheels' 0/1 weights (default all working)."""
    m = np.ones(4) if mask is None else np.asarray(mask, dtype=float)
    return np.array([float(paper), float(smooth), eps, r, rho, ulim, tol, float(maxiter),
                     rtol_res, *m])


def make_workspace(n: int | None = None) -> tuple[np.ndarray, np.ndarray]:
    """Zeroed ``(work, iwork)`` for one robot (``n=None``) or ``n`` stacked robots."""
    shape = () if n is None else (n,)
    return np.zeros(shape + (W_END,)), np.zeros(shape + (I_END,), dtype=np.int64)


def views(work: np.ndarray) -> dict[str, np.ndarray]:
    """Named views ``P, A, B, K, u`` into one robot's ``work`` vector."""
    blk = work[:W_L2].reshape(NB, 6, 6)
    return {"P": blk[B_P], "A": blk[B_A], "B": blk[B_B][:, :4], "K": blk[B_K][:4],
            "u": work[W_U:W_U + 4]}


@njit(cache=True)
def ctrl_regions(work):
    """``(blk, l2, vec)``: the 6x6 blocks, the two 21x21 matrices and the vectors of one
    controller's ``work`` (three reshapes; the kernels index them, so no tuple of views
    is built per step)."""
    return (work[:W_L2].reshape(NB, 6, 6), work[W_L2:W_V].reshape(2, _NU, _NU),
            work[W_V:W_END].reshape(NV, _NU))


@njit(cache=True)
def hinf_step(x, xref, ulast, p, cfg, Q, work, iwork) -> int:
    r"""One control step of the H-infinity controller (outputs written into ``work``).

    1. ``A, B`` of eqs. (32)-(33) at ``(x, u_last)``, ``B``'s columns weighted by the
       wheel mask ``cfg[C_MASK:]``;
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
    blk, l2, vec = ctrl_regions(work)
    return hinf_core(x, xref, ulast, p, cfg, Q, blk, l2, vec, iwork)


#: Layout of the packed controller array of :func:`hinf_step_packed`: ``cfg``, the
#: model's :func:`param_vector`, then the ``work`` vector (``Q`` in its block ``B_Q``).
PK_CFG, PK_P = 0, C_END
PK_W = C_END + NP
PK_END = PK_W + W_END


def make_packed(p, cfg, Q) -> np.ndarray:
    """The packed array of :func:`hinf_step_packed` from ``p``, ``cfg`` and ``Q``
    (``pk[PK_W:]`` is the ``work`` of :func:`hinf_step`, zeroed but for ``Q``)."""
    pk = np.zeros(PK_END)
    pk[PK_CFG:PK_P] = cfg
    pk[PK_P:PK_W] = p
    pk[PK_W + W_Q:PK_W + W_Q + 36] = np.asarray(Q, dtype=np.float64).reshape(36)
    return pk


@njit(cache=True)
def hinf_step_packed(x, xref, ulast, pk, iwork) -> int:
    """:func:`hinf_step` with ``cfg``, ``p``, ``Q`` and ``work`` in one packed array
    (:func:`make_packed`): five arguments for numba to dispatch instead of eight; the
    same arithmetic. Returns the Newton iterations (``>= 0``) on ``OK``, otherwise
    minus the status (so the caller reads no ``iwork`` entry on the common path)."""
    blk, l2, vec = ctrl_regions(pk[PK_W:PK_END])
    st = hinf_core(x, xref, ulast, pk[PK_P:PK_W], pk[PK_CFG:PK_P], blk[B_Q], blk, l2, vec,
                   iwork)
    if st != OK:
        return -st
    return iwork[I_ITERS]


@njit(cache=True)
def hinf_core(x, xref, ulast, p, cfg, Q, blk, l2, vec, iwork) -> int:
    """:func:`hinf_step` on the regions of :func:`ctrl_regions` (same arithmetic)."""
    P, A, B, K, S, P0 = blk[B_P], blk[B_A], blk[B_B], blk[B_K], blk[B_S], blk[B_P0]
    paper = cfg[C_PAPER] != 0.0
    smooth = cfg[C_SMOOTH] != 0.0
    if not paper and not smooth:  # literal flags: a specialised copy (see _robot_steps)
        linearise(x, ulast, p, False, False, cfg[C_EPS], A, B)
    else:
        linearise(x, ulast, p, paper, smooth, cfg[C_EPS], A, B)
    for j in range(4):  # a failed wheel's column of B (fault-aware control)
        mj = cfg[C_MASK + j]
        if mj != 1.0:
            for i in range(6):
                B[i, j] *= mj
    if iwork[I_FACTORED] < 0:
        iwork[I_STATUS] = NO_START
        iwork[I_ITERS] = 0
        return NO_START
    riccati_S(B, cfg[C_R], cfg[C_RHO], S)
    for i in range(6):
        for j in range(6):
            P0[i, j] = P[i, j]
    state = iwork[I_STATE:I_END]
    state[0] = iwork[I_FACTORED]
    status = newton_care(A, S, Q, P, l2[0], iwork[I_PIV:I_STATUS], state, cfg[C_TOL],
                         int(cfg[C_MAXITER]), cfg[C_RTOL], blk, l2, vec)
    iwork[I_ITERS] = state[1]
    iwork[I_NFACT] += state[2]
    iwork[I_STATUS] = status
    if status != OK:
        for i in range(6):
            for j in range(6):
                P[i, j] = P0[i, j]
        iwork[I_FACTORED] = 0
        return status
    iwork[I_FACTORED] = state[0]
    gain_and_input(B, P, cfg[C_R], x, xref, cfg[C_ULIM], K, vec[V_U], vec[V_E])
    return OK


# ---------------------------------------------------------------------------- H-inf KF
#: Float state ``fw`` of one H-infinity Kalman filter (:func:`hkf_update`,
#: :func:`hkf_predict`), in regions that are reshaped once per call: ``NBF`` 6x6 blocks
#: (``FB_*``: the present ``P``, the last update's ``P_post`` and the prior ``P`` it
#: started from, the last prediction's ``F``, then scratch; ``B`` (6x4) sits in a 6x6
#: block), four 6x7 blocks of the augmented exponential, the gain ``K`` (6x3), then
#: flat vectors: ``x``, ``x_post``, the innovation ``nu``, ``theta_used``, scratch.
(FB_P, FB_PPOST, FB_PUPD, FB_F, FB_A, FB_B, FB_WP, FB_CP, FB_T, FB_MI, FB_L, FB_MM, FB_Z,
 FB_FP, NBF) = range(15)
F_P, F_PPOST, F_PUPD, F_F = 36 * FB_P, 36 * FB_PPOST, 36 * FB_PUPD, 36 * FB_F
F_X7 = 36 * NBF
F_K = F_X7 + 4 * 42
F_X = F_K + 18
F_XPOST, F_NU, F_THU, F_XD, F_ZERO, F_XN, F_RK, F_TB = (F_X + 6, F_X + 12, F_X + 15,
                                                         F_X + 16, F_X + 22, F_X + 28,
                                                         F_X + 34, F_X + 64)
F_XPRI = F_TB + 258
F_END = F_XPRI + 6
#: Configuration ``fc`` of one filter: ``Q, W, C' R^-1 C`` (three 6x6 blocks), ``R^-1``
#: (3x3), the model's :func:`param_vector` and flags, ``theta``, ``dt``, ZOH /
#: extended-prediction flags and the extended prediction's RK4 substeps.
G_Q, G_W, G_CRC, G_RINV, G_PV = 0, 36, 72, 108, 117
(G_PAPER, G_SMOOTH, G_EPS, G_THETA, G_DT, G_ZOH, G_EXT, G_SUB,
 G_END) = range(G_PV + NP, G_PV + NP + 9)
#: The packed filter array of the single-filter entries (:func:`hkf_step_packed`,
#: :func:`hkf_api_update`, :func:`hkf_api_predict`): ``fw`` then ``fc``.
FP_C = F_END
FP_END = F_END + G_END
#: Int state of one filter: updates, predicts, theta reductions, then pivots (scratch).
FI_UPD, FI_PRED, FI_RED, FI_PIV, FI_END = 0, 1, 2, 3, 9
#: ``on_infeasible="reduce"`` margin (:data:`omnihinf.estimators.REDUCE_MARGIN`).
REDUCE = 0.1
#: Scaling-and-squaring Taylor order (:data:`omnihinf.estimators._TAYLOR_ORDER`).
TAYLOR = 12


def filter_views_py(fw: np.ndarray) -> dict[str, np.ndarray]:
    """Named views of one filter's ``fw`` for Python callers: ``x, P`` (present),
    ``x_post, P_post, K, nu`` and the prior ``x_prior, P_prior`` it started from (last
    update; ``x_prior`` is written by :func:`hkf_api_update` only), ``F`` (last
    prediction)."""
    fb = fw[:F_X7].reshape(NBF, 6, 6)
    return {"x": fw[F_X:F_XPOST], "P": fb[FB_P], "x_post": fw[F_XPOST:F_NU],
            "P_post": fb[FB_PPOST], "K": fw[F_K:F_X].reshape(6, 3), "nu": fw[F_NU:F_THU],
            "x_prior": fw[F_XPRI:F_END], "P_prior": fb[FB_PUPD], "F": fb[FB_F]}


def filter_config(Q, W, CtRiC, R_inv, model, theta: float, dt: float, zoh: bool = True,
                  extended: bool = False, substeps: int = 4) -> np.ndarray:
    """The ``fc`` vector of :func:`hkf_update` / :func:`hkf_predict` (``G_*`` layout)."""
    fc = np.zeros(G_END)
    fc[G_Q:G_W] = np.asarray(Q, float).ravel()
    fc[G_W:G_CRC] = np.asarray(W, float).ravel()
    fc[G_CRC:G_RINV] = np.asarray(CtRiC, float).ravel()
    fc[G_RINV:G_PV] = np.asarray(R_inv, float).ravel()
    fc[G_PV:G_PAPER] = param_vector(model.params)
    paper, smooth, eps = model_flags(model)
    fc[G_PAPER], fc[G_SMOOTH], fc[G_EPS] = float(paper), float(smooth), eps
    fc[G_THETA], fc[G_DT] = theta, dt
    fc[G_ZOH], fc[G_EXT], fc[G_SUB] = float(zoh), float(extended), float(substeps)
    return fc


@njit(cache=True)
def _chol(X, L) -> bool:
    """Lower Cholesky factor of a symmetric matrix into ``L``; False if not > 0."""
    n = X.shape[0]
    for j in range(n):
        for i in range(j):
            L[i, j] = 0.0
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
def _solve_cols(X, B, Y, T, piv, col) -> bool:
    """``Y = inv(X) B`` (6x6) by LU with partial pivoting (``T``: scratch; ``col`` unused).

    The algorithm of :func:`_lu_factor` and one :func:`_lu_solve` per column, written
    for the fixed size 6 with the six right-hand sides swept together so that the
    compiler unrolls it, and the back substitution multiplying by one reciprocal of
    each pivot (6 divisions instead of 36).
    """
    for i in range(6):
        for j in range(6):
            T[i, j] = X[i, j]
    big = 0.0
    for i in range(6):
        for j in range(6):
            a = abs(T[i, j])
            if a > big:
                big = a
    small = 1e-14 * big
    for k in range(6):
        p = k
        a = abs(T[k, k])
        for i in range(k + 1, 6):
            b = abs(T[i, k])
            if b > a:
                a, p = b, i
        piv[k] = p
        if not a > small:
            return False
        if p != k:
            for j in range(6):
                t = T[k, j]
                T[k, j] = T[p, j]
                T[p, j] = t
        inv = 1.0 / T[k, k]
        for i in range(k + 1, 6):
            f = T[i, k] * inv
            T[i, k] = f
            if f != 0.0:
                for j in range(k + 1, 6):
                    T[i, j] -= f * T[k, j]
    for i in range(6):
        for j in range(6):
            Y[i, j] = B[i, j]
    for k in range(6):
        p = piv[k]
        if p != k:
            for j in range(6):
                t = Y[k, j]
                Y[k, j] = Y[p, j]
                Y[p, j] = t
    for i in range(1, 6):
        for j in range(6):
            acc = Y[i, j]
            for m in range(i):
                acc -= T[i, m] * Y[m, j]
            Y[i, j] = acc
    for i in range(5, -1, -1):
        inv = 1.0 / T[i, i]
        for j in range(6):
            acc = Y[i, j]
            for m in range(i + 1, 6):
                acc -= T[i, m] * Y[m, j]
            Y[i, j] = acc * inv
    return True


@njit(cache=True)
def jacobi_max_eig(G, V) -> float:
    """Largest eigenvalue of a symmetric matrix by cyclic Jacobi rotations.

    ``V`` (same shape) is scratch. Converges quadratically; used only on the rare
    steps where the filter's theta reduction bites.
    """
    n = G.shape[0]
    for i in range(n):
        for j in range(n):
            V[i, j] = G[i, j]
    for _sweep in range(50):
        off = 0.0
        diag = 0.0
        for i in range(n):
            diag += V[i, i] * V[i, i]
            for j in range(i + 1, n):
                off += V[i, j] * V[i, j]
        if off <= 1e-34 * diag:
            break
        for p in range(n - 1):
            for q in range(p + 1, n):
                apq = V[p, q]
                if apq == 0.0:
                    continue
                tau = (V[q, q] - V[p, p]) / (2.0 * apq)
                t = (1.0 if tau >= 0.0 else -1.0) / (abs(tau) + np.sqrt(1.0 + tau * tau))
                c = 1.0 / np.sqrt(1.0 + t * t)
                s = t * c
                for k in range(n):
                    akp = V[k, p]
                    akq = V[k, q]
                    V[k, p] = c * akp - s * akq
                    V[k, q] = s * akp + c * akq
                for k in range(n):
                    apk = V[p, k]
                    aqk = V[q, k]
                    V[p, k] = c * apk - s * aqk
                    V[q, k] = s * apk + c * aqk
    lam = V[0, 0]
    for i in range(1, n):
        if V[i, i] > lam:
            lam = V[i, i]
    return lam


@njit(cache=True)
def hkf_theta_bound(P, W, CtRiC, ws, piv) -> float:
    r"""``theta_max = 1 / lambda_max(W, M)``, ``M = inv(P) + C' R^{-1} C`` (``inf`` if
    ``lambda_max <= 0``), by Cholesky of ``M`` and Jacobi on ``L^{-1} W L^{-T}``.

    ``ws``: 250 floats of scratch, ``piv``: 6 ints. Returns ``nan`` if ``P`` is
    singular or ``M`` not positive definite.
    """
    Pinv = ws[0:36].reshape(6, 6)
    Mi = ws[36:72].reshape(6, 6)
    T = ws[72:108].reshape(6, 6)
    L = ws[108:144].reshape(6, 6)
    G = ws[144:180].reshape(6, 6)
    V = ws[180:216].reshape(6, 6)
    col = ws[216:222]
    Ieye = ws[222:258].reshape(6, 6)
    for i in range(6):
        for j in range(6):
            Ieye[i, j] = 1.0 if i == j else 0.0
    if not _solve_cols(P, Ieye, Pinv, T, piv, col):
        return np.nan
    for i in range(6):
        for j in range(6):
            Mi[i, j] = Pinv[i, j] + CtRiC[i, j]
    for i in range(6):
        for j in range(i + 1, 6):
            a = 0.5 * (Mi[i, j] + Mi[j, i])
            Mi[i, j] = a
            Mi[j, i] = a
    if not _chol(Mi, L):
        return np.nan
    # T = L^{-1} W (forward substitution), then G = L^{-1} T' = L^{-1} W L^{-T}
    for j in range(6):
        for i in range(6):
            acc = W[i, j]
            for k in range(i):
                acc -= L[i, k] * T[k, j]
            T[i, j] = acc / L[i, i]
    for j in range(6):
        for i in range(6):
            acc = T[j, i]
            for k in range(i):
                acc -= L[i, k] * G[k, j]
            G[i, j] = acc / L[i, i]
    for i in range(6):
        for j in range(i + 1, 6):
            a = 0.5 * (G[i, j] + G[j, i])
            G[i, j] = a
            G[j, i] = a
    lam = jacobi_max_eig(G, V)
    if lam <= 0.0:
        return np.inf
    return 1.0 / lam


@njit(cache=True)
def filter_regions(fw, fc):
    """``(fb, f7, fK, fcb)``: the 6x6 blocks, the 6x7 blocks and ``K`` of one filter's
    ``fw``, and the ``Q, W, C'R^-1C`` blocks of its ``fc`` (four reshapes; the cores
    index them, so no tuple of views is built per call)."""
    return (fw[:F_X7].reshape(NBF, 6, 6), fw[F_X7:F_K].reshape(4, 6, 7),
            fw[F_K:F_X].reshape(6, 3), fc[G_Q:G_RINV].reshape(3, 6, 6))


@njit(cache=True)
def hkf_update(fw, fc, y, fi) -> None:
    """Measurement update of the H-infinity KF (see :func:`hkf_update_core`)."""
    fb, _f7, fK, fcb = filter_regions(fw, fc)
    hkf_update_core(fb, fK, fw, fcb, fc, y, fi)


@njit(cache=True)
def hkf_predict(fw, fc, u, fi) -> None:
    """Time update of the filter (see :func:`hkf_predict_core`)."""
    fb, f7, _fK, fcb = filter_regions(fw, fc)
    hkf_predict_core(fb, f7, fw, fcb, fc, u, fi)


@njit(cache=True)
def hkf_update_core(fb, K, fw, fcb, fc, y, fi) -> None:
    r"""Measurement update of the H-infinity KF (eqs. (64)-(65)) in place on ``fw``.

    With ``M = inv(P^-) + C'R^{-1}C``, ``theta`` is reduced to ``0.1 / lambda_max(W, M)``
    when ``M - 10 theta W`` is not positive definite (exactly the condition
    ``theta > 0.1 theta_max`` of ``on_infeasible="reduce"``), tested by Cholesky on the
    congruent ``P^- + P^- (C'R^{-1}C - 10 theta W) P^-`` unless the sufficient
    ``10 theta |W P^-|_inf < 1`` already holds; the eigenvalue is only computed when
    the reduction bites. Then ``D = [I - theta W P^- + C'R^{-1}C P^-]^{-1}``,
    ``P = P^- D`` (symmetrised), ``K = P^- D C' R^{-1}``,
    ``x = x^- + K wrap(y - C x^-)``. ``C`` selects ``x1, x3, x5`` (the lean paths check
    it), so ``C'R^{-1}C P`` has only rows 0, 2, 4: ``R^{-1}`` times rows 0, 2, 4 of
    ``P``. No allocation.
    """
    P, Ppost, Pu, WP, CP, T, Mi, L, Mm, Z = (fb[FB_P], fb[FB_PPOST], fb[FB_PUPD], fb[FB_WP],
                                             fb[FB_CP], fb[FB_T], fb[FB_MI], fb[FB_L],
                                             fb[FB_MM], fb[FB_Z])
    W = fcb[1]
    x = fw[F_X:F_XPOST]
    xpost = fw[F_XPOST:F_NU]
    nu = fw[F_NU:F_THU]
    piv = fi[FI_PIV:FI_END]
    for i in range(6):
        for j in range(6):
            Pu[i, j] = P[i, j]
            CP[i, j] = 0.0
    for a in range(3):  # CP = C'R^-1C P
        for b in range(3):
            r = fc[G_RINV + 3 * a + b]
            for j in range(6):
                CP[2 * a, j] += r * P[2 * b, j]
    theta = fc[G_THETA]
    if theta > 0.0:
        _matmul6(W, P, WP)
        c = theta / REDUCE
        # sufficient: c |W P|_inf < 1 bounds the eigenvalues of P^1/2 W P^1/2 (similar
        # to W P) below 1/c, so inv(P) - c W > 0 and, with C'R^-1C >= 0, M - c W > 0
        nrm = 0.0
        for i in range(6):
            acc = 0.0
            for j in range(6):
                acc += abs(WP[i, j])
            if acc > nrm:
                nrm = acc
        if not c * nrm < 1.0:
            # the exact test: inv(P) + C'R^-1C - c W > 0  <=>  (congruence with P > 0)
            # P + P (C'R^-1C - c W) P > 0, by Cholesky (no inverse)
            for i in range(6):
                for j in range(6):
                    T[i, j] = CP[i, j] - c * WP[i, j]
            for i in range(6):
                for j in range(6):
                    Mi[i, j] = P[i, j]
                for k in range(6):
                    pik = P[i, k]
                    for j in range(6):
                        Mi[i, j] += pik * T[k, j]
            for i in range(6):
                for j in range(i + 1, 6):
                    Mi[j, i] = Mi[i, j]
            if not _is_posdef(Mi, L):
                theta = REDUCE * hkf_theta_bound(P, W, fcb[2], fw[F_TB:F_END], piv)
                fi[FI_RED] += 1
        # M = I - theta W P + C'R^-1C P, then P D = P inv(M): solve M' Z = P (P symmetric)
        for i in range(6):
            for j in range(6):
                Mm[j, i] = ((1.0 if i == j else 0.0) - theta * WP[i, j]) + CP[i, j]
    else:
        for i in range(6):
            for j in range(6):
                Mm[j, i] = (1.0 if i == j else 0.0) + CP[i, j]
    fw[F_THU] = theta
    _solve_cols(Mm, P, Z, T, piv, nu)
    # Z = inv(M') P = (P inv(M))' = (P D)'
    for a in range(3):
        nu[a] = y[a] - x[2 * a]
    nu[2] = wrap(nu[2])
    for i in range(6):
        xi = x[i]
        for a in range(3):
            acc = 0.0
            for b in range(3):
                acc += Z[2 * b, i] * fc[G_RINV + 3 * b + a]
            K[i, a] = acc
            xi += acc * nu[a]
        xpost[i] = xi
    for i in range(6):
        for j in range(6):
            Ppost[i, j] = 0.5 * (Z[j, i] + Z[i, j])
    for i in range(6):
        x[i] = xpost[i]
        for j in range(6):
            P[i, j] = Ppost[i, j]
    fi[FI_UPD] += 1


@njit(cache=True)
def _matmul6(X, Y, Z) -> None:
    """``Z = X Y`` (6x6), row by row: each entry sums over ``k`` in order, six entries
    advance together (independent additions, no serial dependency chain)."""
    for i in range(6):
        for j in range(6):
            Z[i, j] = 0.0
        for k in range(6):
            xik = X[i, k]
            for j in range(6):
                Z[i, j] += xik * Y[k, j]


@njit(cache=True)
def hkf_predict_core(fb, f7, fw, fcb, fc, u, fi) -> None:
    r"""Time update of the filters in place on ``fw``: ``F = e^{A dt}`` and the ZOH
    increment from the 7x7 exponential of ``[[A, c], [0, 0]] dt`` (scaling and
    squaring of the order-12 Taylor series, the algorithm of
    :func:`omnihinf.estimators.expm_small`; the zero last row is never multiplied and
    the Taylor products skip the exponent's zero entries), or Euler;
    ``x <- x + Gamma c`` (or RK4 of the model when extended);
    ``P <- F P F' + Q`` (symmetric: the upper triangle, mirrored). No allocation.
    """
    P, F, A, Bm, FP = fb[FB_P], fb[FB_F], fb[FB_A], fb[FB_B], fb[FB_FP]
    X, term, tmp, E = f7[0], f7[1], f7[2], f7[3]
    Q = fcb[0]
    x = fw[F_X:F_XPOST]
    xd = fw[F_XD:F_ZERO]
    zero = fw[F_ZERO:F_XN]
    xn = fw[F_XN:F_RK]
    pv = fc[G_PV:G_PAPER]
    paper = fc[G_PAPER] != 0.0
    smooth = fc[G_SMOOTH] != 0.0
    eps = fc[G_EPS]
    dt = fc[G_DT]
    for i in range(6):
        zero[i] = 0.0
    if not paper and not smooth:  # literal flags: a specialised copy (see _robot_steps)
        linearise(x, u, pv, False, False, eps, A, Bm)
        dynamics(x, u, pv, False, False, eps, zero, xd)
    else:
        linearise(x, u, pv, paper, smooth, eps, A, Bm)
        dynamics(x, u, pv, paper, smooth, eps, zero, xd)
    if fc[G_ZOH] != 0.0:
        norm = 0.0
        for j in range(7):
            acc = 0.0
            for i in range(6):
                X[i, j] = (A[i, j] if j < 6 else xd[i]) * dt
                acc += abs(X[i, j])
            if acc > norm:
                norm = acc
        s = 0
        while norm > 0.5:
            norm *= 0.5
            s += 1
        if s > 0:
            scale = 2.0 ** s
            for i in range(6):
                for j in range(7):
                    X[i, j] = X[i, j] / scale
        for i in range(6):
            for j in range(7):
                term[i, j] = X[i, j]
                E[i, j] = (1.0 if i == j else 0.0) + X[i, j]
        big = 0.0
        for i in range(6):
            for j in range(7):
                if abs(term[i, j]) > big:
                    big = abs(term[i, j])
        kk = 2
        while big >= 1e-18 and kk <= TAYLOR:
            # tmp = term X over the nonzero X[l, j] (a pattern fixed by the model, so
            # the branches predict; each entry still sums over l in order), then 1/kk
            for i in range(6):
                for j in range(7):
                    tmp[i, j] = 0.0
            for l in range(6):
                for j in range(7):
                    xlj = X[l, j]
                    if xlj != 0.0:
                        for i in range(6):
                            tmp[i, j] += term[i, l] * xlj
            big = 0.0
            inv_k = 1.0 / kk
            for i in range(6):
                for j in range(7):
                    v = tmp[i, j] * inv_k
                    term[i, j] = v
                    E[i, j] += v
                    if abs(v) > big:
                        big = abs(v)
            kk += 1
        for _ in range(s):
            for i in range(6):
                for j in range(7):
                    acc = 0.0
                    for l in range(6):
                        acc += E[i, l] * E[l, j]
                    if j == 6:
                        acc += E[i, 6]
                    tmp[i, j] = acc
            for i in range(6):
                for j in range(7):
                    E[i, j] = tmp[i, j]
        for i in range(6):
            for j in range(6):
                F[i, j] = E[i, j]
            xn[i] = x[i] + E[i, 6]
    else:
        for i in range(6):
            for j in range(6):
                F[i, j] = (1.0 if i == j else 0.0) + A[i, j] * dt
            xn[i] = x[i] + xd[i] * dt
    if fc[G_EXT] != 0.0:
        rk4_ws(x, u, pv, paper, smooth, eps, zero, dt, int(fc[G_SUB]), xn, fw[F_RK:F_TB])
    _matmul6(F, P, FP)
    for i in range(6):
        for j in range(i, 6):
            acc = 0.0
            for k in range(6):
                acc += FP[i, k] * F[j, k]
            v = acc + Q[i, j]
            P[i, j] = v
            P[j, i] = v
    for i in range(6):
        x[i] = xn[i]
    fi[FI_PRED] += 1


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


# ---------------------------------------------------------------------------- whole loop
#: Robot status in :func:`loop_serial` / :func:`loop_parallel`: running, stopped for a
#: cold Riccati solve (in Python), diverged, resuming after the cold solve with the
#: input already written in ``Work[n, W_U:W_U + 4]``.
RUN, COLD, DIVERGED, RESUME = 0, 1, 2, 3
#: Options vector of the loop kernels.
O_DIST, O_SENSOR, O_FILTER, O_STORE_X, O_STORE_ALL, O_TIMING, O_SUBSTEPS, O_END = range(8)
#: Per-robot scratch of the loop kernels: RK4 stages (30), the new state (6), the
#: measurement (3) and the disturbance acceleration (6).
SC_RK, SC_XN, SC_Y, SC_EXT, SC_END = 0, 30, 36, 39, 45

if HAVE_NUMBA:
    from llvmlite import ir as _ir
    from numba.core import cgutils as _cgutils
    from numba.core import types as _types
    from numba.extending import intrinsic as _intrinsic

    @_intrinsic
    def _readcyclecounter(typingctx):
        """LLVM's ``readcyclecounter`` (the TSC on x86-64; 0 where there is none)."""
        def codegen(context, builder, signature, args):
            fnty = _ir.FunctionType(_ir.IntType(64), [])
            fn = _cgutils.get_or_insert_function(builder.module, fnty,
                                                 "llvm.readcyclecounter")
            return builder.call(fn, [])
        return _types.int64(), codegen
else:  # pragma: no cover
    def _readcyclecounter():
        return 0


@njit(cache=True)
def cycles() -> int:
    """The CPU cycle counter (see :func:`_readcyclecounter`); calibrate against a clock."""
    return _readcyclecounter()


@njit(cache=True)
def _robot_steps(n, k_end, k_noise, opts, dt, X, XH, Ulast, Xref, Pc, Cfg, Qs, Work, IWork,
                 Pp, Flags, Lim, Ext0, Dist, DNoise, SStd, SNoise, FW, FC, FI, Scr, Kpos,
                 Flag, Iters, Sq, Xs, Us, Xhs, Ucs, Ys, Cyc) -> None:
    r"""Advance robot ``n`` from step ``Kpos[n]`` to ``k_end`` (see :func:`loop_serial`).

    Per step ``k`` (the order of :func:`omnihinf.simulation.simulate`): log ``x_k``;
    measure ``y = [x1, x3, x5] + std * noise`` (heading wrapped); filter update;
    accumulate the squared tracking error; :func:`hinf_step` on the estimate (on a
    non-``OK`` status stop with ``Flag[n] = COLD``: the caller cold-solves, writes the
    input and sets ``RESUME``); clip to ``Lim[n]``; filter prediction; disturbance
    acceleration ``[0, Fx/M, 0, Fy/M, 0, Tz/J]`` with ``F = Dist * noise``; RK4.
    """
    k = Kpos[n]
    x = X[n]
    xh = XH[n]
    ul = Ulast[n]
    work = Work[n]
    iwork = IWork[n]
    u = work[W_U:W_U + 4]
    scr = Scr[n]
    rkw = scr[SC_RK:SC_XN]
    xn = scr[SC_XN:SC_Y]
    y = scr[SC_Y:SC_EXT]
    ext = scr[SC_EXT:SC_END]
    fw = FW[n]
    fc = FC[n]
    fi = FI[n]
    lim = Lim[n]
    pp = Pp[n]
    mass = pp[0]
    inertia = pp[1]
    paper = Flags[n, 0] != 0.0
    smooth = Flags[n, 1] != 0.0
    eps = Flags[n, 2]
    has_dist = opts[O_DIST] != 0
    has_sensor = opts[O_SENSOR] != 0
    has_filter = opts[O_FILTER] != 0
    store_x = opts[O_STORE_X] != 0
    store_all = opts[O_STORE_ALL] != 0
    timing = opts[O_TIMING] != 0
    substeps = opts[O_SUBSTEPS]
    default_plant = (not paper) and (not smooth) and substeps == 4
    if not has_dist:
        for i in range(6):
            ext[i] = Ext0[n, i]
    blk, l2, vec = ctrl_regions(work)
    fb, f7, fK, fcb = filter_regions(fw, fc)
    while k < k_end:
        if Flag[n] != RESUME:
            if store_x:
                for i in range(6):
                    Xs[n, k, i] = x[i]
            if has_sensor:
                j = k - k_noise
                for a in range(3):
                    y[a] = x[2 * a] + SStd[n, a] * SNoise[n, j, a]
                y[2] = wrap(y[2])
                if store_all:
                    for a in range(3):
                        Ys[n, k, a] = y[a]
            if has_filter:
                hkf_update_core(fb, fK, fw, fcb, fc, y, fi)
                for i in range(6):
                    xh[i] = fw[F_XPOST + i]
            else:
                for i in range(6):
                    xh[i] = x[i]
            for i in range(6):
                e = x[i] - Xref[k, i]
                if i == 4:
                    e = wrap(e)
                Sq[n, i] += e * e
            if timing:
                c0 = cycles()
                st = hinf_core(xh, Xref[k], ul, Pc[n], Cfg[n], Qs[n], blk, l2, vec, iwork)
                Cyc[n, k] = cycles() - c0
            else:
                st = hinf_core(xh, Xref[k], ul, Pc[n], Cfg[n], Qs[n], blk, l2, vec, iwork)
            if st != OK:
                Flag[n] = COLD
                Kpos[n] = k
                return
            Iters[n] += iwork[I_ITERS]
        Flag[n] = RUN
        for a in range(4):
            ua = u[a]
            if store_all:
                Ucs[n, k, a] = ua
            if ua > lim:
                ua = lim
            elif ua < -lim:
                ua = -lim
            ul[a] = ua
            if store_x:
                Us[n, k, a] = ua
        if store_all:
            for i in range(6):
                Xhs[n, k, i] = xh[i]
        if has_filter:
            hkf_predict_core(fb, f7, fw, fcb, fc, ul, fi)
        if has_dist:
            j = k - k_noise
            ext[0] = 0.0
            ext[1] = (Dist[n, 0] * DNoise[n, j, 0]) / mass
            ext[2] = 0.0
            ext[3] = (Dist[n, 1] * DNoise[n, j, 1]) / mass
            ext[4] = 0.0
            ext[5] = (Dist[n, 2] * DNoise[n, j, 2]) / inertia
        if default_plant:
            # the default plant (rigid form, sign friction, 4 substeps) with literal
            # flags: the compiler specialises the inlined RK4 and dynamics (measured
            # ~20 % of the whole step); the same arithmetic, bit for bit
            rk4_ws(x, ul, pp, False, False, eps, ext, dt, 4, xn, rkw)
        else:
            rk4_ws(x, ul, pp, paper, smooth, eps, ext, dt, substeps, xn, rkw)
        finite = True
        for i in range(6):
            x[i] = xn[i]
            if not np.isfinite(xn[i]):
                finite = False
        if not finite:
            Flag[n] = DIVERGED
            Kpos[n] = k
            return
        k += 1
    Kpos[n] = k


@njit(cache=True)
def loop_serial(k_end, k_noise, opts, dt, X, XH, Ulast, Xref, Pc, Cfg, Qs, Work, IWork, Pp,
                Flags, Lim, Ext0, Dist, DNoise, SStd, SNoise, FW, FC, FI, Scr, Kpos, Flag,
                Iters, Sq, Xs, Us, Xhs, Ucs, Ys, Cyc) -> None:
    r"""The whole closed-loop time loop of ``N`` robots, one after the other.

    Every robot ``n`` runs from its step ``Kpos[n]`` until ``k_end`` or until it needs
    a cold Riccati solve (``Flag[n] = COLD``) or diverges (``DIVERGED``); see
    :func:`_robot_steps` for one step and :mod:`omnihinf.batch` for the driver.

    Shapes (``N`` robots, ``K`` steps, ``m`` steps of noise from step ``k_noise``):
    ``X, XH`` (N, 6) state and estimate (in/out), ``Ulast`` (N, 4), ``Xref`` (K, 6),
    controller ``Pc`` (N, NP), ``Cfg`` (N, C_END), ``Qs`` (N, 6, 6), ``Work`` (N, W_END),
    ``IWork`` (N, I_END); plant ``Pp`` (N, NP), ``Flags`` (N, 3) ``[paper, smooth,
    eps]``, ``Lim`` (N,), ``Ext0`` (N, 6) constant disturbance, ``Dist`` (N, 3) force
    stds, ``DNoise`` (N, m, 3); sensor ``SStd`` (N, 3), ``SNoise`` (N, m, 3); filter
    ``FW`` (N, F_END), ``FC`` (N, G_END), ``FI`` (N, FI_END); ``Scr`` (N, SC_END);
    ``Kpos, Flag, Iters`` (N,) int; ``Sq`` (N, 6) squared errors; logs ``Xs`` (N, K, 6),
    ``Us`` (N, K, 4) (``opts[O_STORE_X]``), ``Xhs``, ``Ucs``, ``Ys``, ``Cyc`` (controller
    cycles) (``opts[O_STORE_ALL]``); unused arrays may be empty. No allocation.
    """
    for n in range(X.shape[0]):
        _robot_steps(n, k_end, k_noise, opts, dt, X, XH, Ulast, Xref, Pc, Cfg, Qs, Work,
                     IWork, Pp, Flags, Lim, Ext0, Dist, DNoise, SStd, SNoise, FW, FC, FI,
                     Scr, Kpos, Flag, Iters, Sq, Xs, Us, Xhs, Ucs, Ys, Cyc)


@njit(cache=True, parallel=True)
def loop_parallel(k_end, k_noise, opts, dt, X, XH, Ulast, Xref, Pc, Cfg, Qs, Work, IWork,
                  Pp, Flags, Lim, Ext0, Dist, DNoise, SStd, SNoise, FW, FC, FI, Scr, Kpos,
                  Flag, Iters, Sq, Xs, Us, Xhs, Ucs, Ys, Cyc) -> None:
    """:func:`loop_serial` with the robots spread over numba's threads (``prange``)."""
    for n in prange(X.shape[0]):
        _robot_steps(n, k_end, k_noise, opts, dt, X, XH, Ulast, Xref, Pc, Cfg, Qs, Work,
                     IWork, Pp, Flags, Lim, Ext0, Dist, DNoise, SStd, SNoise, FW, FC, FI,
                     Scr, Kpos, Flag, Iters, Sq, Xs, Us, Xhs, Ucs, Ys, Cyc)


def make_filter_packed(fc) -> np.ndarray:
    """A zeroed packed filter array (``FP_*`` layout) with configuration ``fc``."""
    fp = np.zeros(FP_END)
    fp[FP_C:FP_END] = fc
    return fp


@njit(cache=True)
def hkf_step(fw, fc, y, u, fi) -> None:
    """One filter period as the compiled loop runs it: :func:`hkf_update` with ``y``, then
    :func:`hkf_predict` with ``u``."""
    fb, f7, fK, fcb = filter_regions(fw, fc)
    hkf_update_core(fb, fK, fw, fcb, fc, y, fi)
    hkf_predict_core(fb, f7, fw, fcb, fc, u, fi)


@njit(cache=True)
def hkf_step_packed(fp, y, u, fi) -> None:
    """:func:`hkf_step` on a packed filter array (:func:`make_filter_packed`): four
    arguments to dispatch instead of five (benchmarks, single-filter callers)."""
    hkf_step(fp[:FP_C], fp[FP_C:FP_END], y, u, fi)


@njit(cache=True)
def hkf_api_update(fp, y, fi) -> int:
    """:func:`hkf_update` on a packed filter array for
    :meth:`omnihinf.estimators.HInfKalmanFilter.update`, after checking ``y``: returns
    0 (updated), 3 (updated, theta reduced), 1 (a NaN: no update) or 2 (an infinity:
    no update). Keeps the prior estimate in ``fw[F_XPRI:]``."""
    nan = False
    inf = False
    for a in range(3):
        if np.isnan(y[a]):
            nan = True
        elif not np.isfinite(y[a]):
            inf = True
    if nan:
        return 1
    if inf:
        return 2
    for i in range(6):
        fp[F_XPRI + i] = fp[F_X + i]
    red = fi[FI_RED]
    hkf_update(fp[:FP_C], fp[FP_C:FP_END], y, fi)
    return 3 if fi[FI_RED] != red else 0


@njit(cache=True)
def hkf_api_predict(fp, u, fi) -> None:
    """:func:`hkf_predict` on a packed filter array for
    :meth:`omnihinf.estimators.HInfKalmanFilter.predict`."""
    hkf_predict(fp[:FP_C], fp[FP_C:FP_END], u, fi)
