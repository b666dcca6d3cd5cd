/* The nonlinear H-infinity controller: linearise, solve
 *     A'P + PA + Q - P S P = 0,   S = (2/r) B B' - (1/rho^2) I,
 * apply u = -(1/r) B'P (x_hat - x_ref).
 *
 * Warm solve: Newton-Kleinman in correction form from the last step's P,
 *     (A - S P_k)' D_k + D_k (A - S P_k) = -R(P_k),  P_{k+1} = P_k + D_k,
 * R(P) = A'P + PA + Q - PSP, the Lyapunov equation solved on its 21 symmetric unknowns
 * by a dense LU (kept and reused while the iteration contracts: chord steps). Accepted
 * when the estimated error is below tol |P|, P > 0, the residual passes the check of
 * omnihinf.riccati.check_solution and A - S P is certified Hurwitz by Lyapunov's
 * theorem. At most cfg.maxiter iterations.
 *
 * Cold solve (first step, or when the warm solve fails): the matrix sign function of
 * the Hamiltonian (at most cfg.sign_maxiter iterations), then Newton polishing. When
 * both fail the last good P is reused and the step returns the failure's status. */
#include <math.h>

#include "oh_core.h"

static const int SYM[OH_NX * OH_NX] = {0, 1, 2,  3,  4,  5,  1, 6,  7,  8,  9,  10,
                            2, 7, 11, 12, 13, 14, 3, 8,  12, 15, 16, 17,
                            4, 9, 13, 16, 18, 19, 5, 10, 14, 17, 19, 20};

void oh_ctrl_cfg_defaults(oh_ctrl_cfg *cfg)
{
    int j;
#ifdef OMNIHINF_FLOAT32
    cfg->tol = OH_R(2e-5);
    cfg->tol_d = OH_R(2e-5);
    cfg->rtol_res = OH_R(1e-3);
    cfg->ulim = OH_R(1e30);
#else
    /* a bound on the estimate c/(1-c) |D_k| of oh_care_newton, which assumes linear
     * (chord) convergence; the iteration converges faster than that, and the error
     * left in the warm closed-loop steps is about 1e-11 |P| (docs/core.md) */
    cfg->tol = 3e-10;
    cfg->tol_d = 1e-11;
    cfg->rtol_res = 1e-8;
    cfg->ulim = 1e300;
#endif
    cfg->maxiter = 12;
    cfg->sign_maxiter = 60;
    cfg->dt = OH_R(1e-3);
    cfg->design = 0;
    for (j = 0; j < OH_NU; j++)
        cfg->mask[j] = 1;
    for (j = 0; j < OH_NX; j++)
        cfg->scale[j] = 1;
}

void oh_ctrl_reset(oh_ctrl *c)
{
    oh_ctrl_ws *w = &c->ws;
    int i;
    for (i = 0; i < OH_NX * OH_NX; i++)
        w->state.P[i] = 0;
    for (i = 0; i < OH_NX * OH_NU; i++)
        w->state.K[i] = 0;
    for (i = 0; i < OH_NU; i++) {
        w->state.u[i] = 0;
        w->state.u_last[i] = 0;
    }
    w->stats.steps = w->stats.calls = w->stats.iterations = w->stats.factorisations = 0;
    w->stats.cold_solves = w->stats.fallbacks = w->stats.last_iters = w->stats.last_status = 0;
    w->state.factored = -1;
    w->state.lu_c = 0;
}

/* S = (2/r) B B' - (1/rho^2) I, skipping the rows of B that are zero (the position
 * and heading rows, structurally) */
static void riccati_S(const oh_real B[OH_NX * OH_NU], oh_real r, oh_real rho,
                      oh_real S[OH_NX * OH_NX])
{
    int i, j, k, nz[OH_NX];
    oh_real c = OH_R(2.0) / r;
    for (i = 0; i < OH_NX; i++)
        nz[i] = B[i * OH_NU] != 0 || B[i * OH_NU + 1] != 0 || B[i * OH_NU + 2] != 0 ||
                B[i * OH_NU + 3] != 0;
    for (i = 0; i < OH_NX; i++) {
        for (j = 0; j < OH_NX; j++) {
            oh_real acc = 0;
            if (nz[i] && nz[j])
                for (k = 0; k < OH_NU; k++)
                    acc += B[i * OH_NU + k] * B[j * OH_NU + k];
            S[i * OH_NX + j] = c * acc;
        }
        S[i * OH_NX + i] -= OH_R(1.0) / (rho * rho);
    }
}

/* R = A'P + PA + Q - PSP (also SP = S P, PSP = P S P, X = A'P); returns max|R|. The
 * products skip the exact zeros of S and A. */
static oh_real care_residual(const oh_real *A, const oh_real *S, const oh_real *Q,
                             const oh_real *P, oh_real *R, oh_real *SP, oh_real *PSP,
                             oh_real *X)
{
    int i, j, k;
    oh_real big = 0;
    for (i = 0; i < OH_NX * OH_NX; i++) {
        SP[i] = 0;
        X[i] = 0;
    }
    for (i = 0; i < OH_NX; i++)
        for (k = 0; k < OH_NX; k++) {
            oh_real s = S[i * OH_NX + k];
            if (s != 0)
                for (j = 0; j < OH_NX; j++)
                    SP[i * OH_NX + j] += s * P[k * OH_NX + j];
        }
    for (k = 0; k < OH_NX; k++)
        for (i = 0; i < OH_NX; i++) {
            oh_real a = A[k * OH_NX + i];
            if (a != 0)
                for (j = 0; j < OH_NX; j++)
                    X[i * OH_NX + j] += a * P[k * OH_NX + j];
        }
    for (i = 0; i < OH_NX; i++)
        for (j = i; j < OH_NX; j++) {
            oh_real acc = 0, v;
            for (k = 0; k < OH_NX; k++)
                acc += P[i * OH_NX + k] * SP[k * OH_NX + j];
            PSP[i * OH_NX + j] = acc;
            PSP[j * OH_NX + i] = acc;
            v = ((Q[i * OH_NX + j] + X[i * OH_NX + j]) + X[j * OH_NX + i]) - acc;
            R[i * OH_NX + j] = v;
            R[j * OH_NX + i] = v;
            if (OH_FABS(v) > big)
                big = OH_FABS(v);
        }
    return big;
}

/* Matrix of X -> Ac' X + X Ac on the 21 symmetric unknowns. */
static void lyap_operator(const oh_real *Ac, oh_real *L)
{
    int i, j, k;
    for (i = 0; i < OH_NSYM * OH_NSYM; i++)
        L[i] = 0;
    for (i = 0; i < OH_NX; i++)
        for (j = i; j < OH_NX; j++) {
            int row = SYM[i * OH_NX + j];
            for (k = 0; k < OH_NX; k++) {
                L[row * OH_NSYM + SYM[k * OH_NX + j]] += Ac[k * OH_NX + i];
                L[row * OH_NSYM + SYM[i * OH_NX + k]] += Ac[k * OH_NX + j];
            }
        }
}

/* Li = inv(M) (row-major) from the LU factors; col: scratch of 21. */
static void lu_inverse(const oh_real *L, const int *piv, oh_real *Li, oh_real *col)
{
    int i, j;
    for (j = 0; j < OH_NSYM; j++) {
        for (i = 0; i < OH_NSYM; i++)
            col[i] = 0;
        col[j] = 1;
        oh_lu_solve(L, OH_NSYM, piv, col);
        for (i = 0; i < OH_NSYM; i++)
            Li[i * OH_NSYM + j] = col[i];
    }
}

/* b <- inv(M) b, one dot product per row (y: scratch). */
static void apply_inv(const oh_real *Li, oh_real *b, oh_real *y)
{
    int i, j;
    for (i = 0; i < OH_NSYM; i++) {
        const oh_real *row = Li + i * OH_NSYM;
        oh_real acc = 0;
        for (j = 0; j < OH_NSYM; j++)
            acc += row[j] * b[j];
        y[i] = acc;
    }
    for (i = 0; i < OH_NSYM; i++)
        b[i] = y[i];
}

/* LU factors and inverse of the Lyapunov operator of Ac = A - S P at the present SP;
 * sets factored (1, or 0 when the operator is singular) and returns it. */
static int refactor_at(oh_ctrl_ws *w)
{
    int i;
    for (i = 0; i < OH_NX * OH_NX; i++)
        w->scratch.AC[i] = w->cache.A[i] - w->scratch.SP[i];
    lyap_operator(w->scratch.AC, w->state.L);
    w->stats.factorisations += 1;
    w->state.lu_c = 0;
    w->state.factored = oh_lu_factor(w->state.L, OH_NSYM, w->state.piv) ? 1 : 0;
    if (w->state.factored)
        lu_inverse(w->state.L, w->state.piv, w->state.LiT, w->scratch.y);
    return w->state.factored;
}

/* Residual, definiteness and stabilisation checks at P_k (R, SP, PSP of P_k). */
static int accept(oh_ctrl *c, oh_real res, oh_real scale)
{
    oh_ctrl_ws *w = &c->ws;
    const oh_real *Q = c->cfg.Q;
    oh_real ref = oh_maxabs(Q, OH_NX * OH_NX) +
                  OH_R(2.0) * oh_maxabs(w->cache.A, OH_NX * OH_NX) * scale +
                  oh_maxabs(w->cache.S, OH_NX * OH_NX) * scale * scale;
    int i, j;
    if (ref < OH_TINY)
        ref = OH_TINY;
    if (!(res <= c->cfg.rtol_res * ref * OH_R(6.0)))
        return OH_ERR_RESIDUAL;
    if (!oh_is_posdef(w->state.P, OH_NX, w->scratch.LC))
        return OH_ERR_NOT_POSDEF;
    /* (A - SP)'P + P(A - SP) = -(Q + PSP - R): W > 0 certifies A - SP Hurwitz */
    for (i = 0; i < OH_NX * OH_NX; i++)
        w->scratch.W[i] = (Q[i] - w->scratch.R[i]) + w->scratch.PSP[i];
    if (oh_is_posdef(w->scratch.W, OH_NX, w->scratch.LC))
        return OH_OK;
    if (!refactor_at(w))
        return OH_ERR_UNSTABLE;
    for (i = 0; i < OH_NSYM; i++)
        w->scratch.b2[i] = 0;
    for (i = 0; i < OH_NX; i++)
        w->scratch.b2[SYM[i * OH_NX + i]] = -1;
    oh_lu_solve(w->state.L, OH_NSYM, w->state.piv, w->scratch.b2);
    for (i = 0; i < OH_NX; i++)
        for (j = 0; j < OH_NX; j++)
            w->scratch.X[i * OH_NX + j] = w->scratch.b2[SYM[i * OH_NX + j]];
    return oh_is_posdef(w->scratch.X, OH_NX, w->scratch.LC) ? OH_OK : OH_ERR_UNSTABLE;
}

int oh_care_newton(oh_ctrl *c)
{
    oh_ctrl_ws *w = &c->ws;
    const oh_real tol = c->cfg.tol;
    int maxiter = (int)c->cfg.maxiter, it, i, j, first = 1;
    int refactor = w->state.factored != 1;
    oh_real prev = 0, ratio = 0, cmax = w->state.lu_c;
    w->stats.last_iters = 0;
    for (it = 1; it <= maxiter; it++) {
        oh_real res = care_residual(w->cache.A, w->cache.S, c->cfg.Q, w->state.P, w->scratch.R,
                                    w->scratch.SP, w->scratch.PSP, w->scratch.XT);
        oh_real step = 0, pmax;
        int done, status = OH_OK;
        if (refactor && !refactor_at(w)) {
            w->stats.last_iters = it;
            return OH_ERR_SINGULAR;
        }
        if (refactor)
            cmax = 0;
        for (i = 0; i < OH_NX; i++)
            for (j = i; j < OH_NX; j++)
                w->scratch.b[SYM[i * OH_NX + j]] = -w->scratch.R[i * OH_NX + j];
        apply_inv(w->state.LiT, w->scratch.b, w->scratch.y);
        for (i = 0; i < OH_NSYM; i++)
            if (OH_FABS(w->scratch.b[i]) > step)
                step = OH_FABS(w->scratch.b[i]);
        if (!oh_all_finite(w->scratch.b, OH_NSYM)) {
            w->state.factored = 0;
            w->stats.last_iters = it;
            return OH_ERR_MAXITER;
        }
        pmax = oh_maxabs(w->state.P, OH_NX * OH_NX);
        if (pmax < OH_TINY)
            pmax = OH_TINY;
        step /= pmax;
        if (!first) {
            /* chord (linear) convergence: the error left after P_k + D_k is about
             * c / (1 - c) |D_k| at the contraction c of the kept LU, estimated by the
             * largest ratio of successive steps seen with it, this solve's and the
             * earlier steps' (one ratio can be small by chance, in the direction of
             * that step, while the next step contracts less) */
            ratio = step / prev;
            if (ratio > cmax)
                cmax = ratio;
            w->state.lu_c = cmax;
            done = cmax < OH_R(0.5) && step <= OH_R(1e3) * tol &&
                   cmax * step <= (OH_R(1.0) - cmax) * tol;
        } else {
            ratio = 0;
            done = step <= tol;
        }
        if (done)
            status = accept(c, res, pmax);
        for (i = 0; i < OH_NX; i++)
            for (j = i; j < OH_NX; j++) {
                w->state.P[i * OH_NX + j] += w->scratch.b[SYM[i * OH_NX + j]];
                w->state.P[j * OH_NX + i] = w->state.P[i * OH_NX + j];
            }
        if (done) {
            w->stats.last_iters = it;
            if (status == OH_OK && !oh_is_posdef(w->state.P, OH_NX, w->scratch.LC))
                status = OH_ERR_NOT_POSDEF;
            return status;
        }
        if (!first && step > OH_R(1e3)) {
            w->stats.last_iters = it;
            return OH_ERR_MAXITER;
        }
        refactor = (first && step > OH_R(1e-3)) || (!first && cmax > OH_R(0.2));
        prev = step;
        first = 0;
    }
    w->stats.last_iters = maxiter;
    return OH_ERR_MAXITER;
}

/* One Householder least-squares solve: the 12 x 12 array G holds [M | Y] with M
 * (12 x 6) of full column rank; returns 0 if M is rank deficient; X (6x6) = argmin
 * |M X - Y|. */
static int householder_ls(oh_real *G, oh_real *X)
{
    int k, i, j;
    for (k = 0; k < OH_NX; k++) {
        oh_real nrm = 0, alpha, vtv = 0;
        for (i = k; i < 12; i++)
            nrm += G[i * 12 + k] * G[i * 12 + k];
        nrm = OH_SQRT(nrm);
        if (!(nrm > OH_TINY))
            return 0;
        alpha = G[k * 12 + k] > 0 ? -nrm : nrm;
        /* v = x - alpha e_k stored in column k (rows k..11) */
        G[k * 12 + k] -= alpha;
        for (i = k; i < 12; i++)
            vtv += G[i * 12 + k] * G[i * 12 + k];
        if (!(vtv > OH_TINY))
            return 0;
        for (j = k + 1; j < 12; j++) {
            oh_real dot = 0, f;
            for (i = k; i < 12; i++)
                dot += G[i * 12 + k] * G[i * 12 + j];
            f = OH_R(2.0) * dot / vtv;
            for (i = k; i < 12; i++)
                G[i * 12 + j] -= f * G[i * 12 + k];
        }
        G[k * 12 + k] = alpha; /* R's diagonal; the rest of column k is not needed */
    }
    for (j = 0; j < OH_NX; j++)
        for (i = 5; i >= 0; i--) {
            oh_real acc = G[i * 12 + 6 + j];
            int m;
            for (m = i + 1; m < OH_NX; m++)
                acc -= G[i * 12 + m] * X[m * OH_NX + j];
            X[i * OH_NX + j] = acc / G[i * 12 + i];
        }
    return 1;
}

int oh_care_cold(oh_ctrl *c)
{
    oh_ctrl_ws *w = &c->ws;
    const oh_real *A = w->cache.A, *S = w->cache.S, *Q = c->cfg.Q;
    oh_real *Z = w->scratch.Z, *Zi = w->scratch.Zi, *T = w->scratch.HT, *col = w->scratch.b;
    int n = OH_NH, i, j, it, maxit = (int)c->cfg.sign_maxiter, converged = 0;
    oh_real diff = 1;
#ifdef OMNIHINF_FLOAT32
    const oh_real sign_tol = OH_R(1e-5);
#else
    const oh_real sign_tol = 1e-12;
#endif
    for (i = 0; i < OH_NX; i++)
        for (j = 0; j < OH_NX; j++) {
            Z[i * n + j] = A[i * OH_NX + j];
            Z[i * n + 6 + j] = -S[i * OH_NX + j];
            Z[(6 + i) * n + j] = -Q[i * OH_NX + j];
            Z[(6 + i) * n + 6 + j] = -A[j * OH_NX + i];
        }
    for (i = 0; i < n * n; i++)
        w->scratch.H[i] = Z[i];
    for (it = 0; it < maxit; it++) {
        oh_real logdet = 0, mu, nrm = 0;
        for (i = 0; i < n * n; i++)
            T[i] = Z[i];
        if (!oh_lu_factor(T, n, w->scratch.piv12))
            return OH_ERR_SINGULAR;
        for (i = 0; i < n; i++)
            logdet += OH_LOG(OH_FABS(T[i * n + i]));
        /* determinant scaling while far from convergence */
        mu = diff > OH_R(1e-3) ? OH_EXP(-logdet / (oh_real)n) : OH_R(1.0);
        for (j = 0; j < n; j++) {
            for (i = 0; i < n; i++)
                col[i] = i == j ? OH_R(1.0) : OH_R(0.0);
            oh_lu_solve(T, n, w->scratch.piv12, col);
            for (i = 0; i < n; i++)
                Zi[i * n + j] = col[i];
        }
        diff = 0;
        for (j = 0; j < n; j++) {
            oh_real dcol = 0, ncol = 0;
            for (i = 0; i < n; i++) {
                oh_real znew = OH_R(0.5) * (mu * Z[i * n + j] + Zi[i * n + j] / mu);
                dcol += OH_FABS(znew - Z[i * n + j]);
                ncol += OH_FABS(znew);
                Z[i * n + j] = znew;
            }
            if (dcol > diff)
                diff = dcol;
            if (ncol > nrm)
                nrm = ncol;
        }
        if (!(diff == diff) || !(nrm == nrm))
            return OH_ERR_MAXITER;
        diff /= nrm;
        if (diff <= sign_tol) {
            converged = 1;
            break;
        }
    }
    if (!converged)
        return OH_ERR_MAXITER;
    /* stable subspace [I; P]: [Z12; Z22 + I] P = -[Z11 + I; Z21] */
    for (i = 0; i < 12; i++)
        for (j = 0; j < OH_NX; j++) {
            w->scratch.q12[i * 12 + j] = Z[i * n + 6 + j] + (i == 6 + j ? OH_R(1.0) : OH_R(0.0));
            w->scratch.q12[i * 12 + 6 + j] = -(Z[i * n + j] + (i == j ? OH_R(1.0) : OH_R(0.0)));
        }
    if (!householder_ls(w->scratch.q12, w->scratch.X))
        return OH_ERR_SINGULAR;
    for (i = 0; i < OH_NX; i++)
        for (j = 0; j < OH_NX; j++)
            w->state.P[i * OH_NX + j] =
                OH_R(0.5) * (w->scratch.X[i * OH_NX + j] + w->scratch.X[j * OH_NX + i]);
    if (!oh_all_finite(w->state.P, OH_NX * OH_NX))
        return OH_ERR_MAXITER;
    w->state.factored = 0;
    return oh_care_newton(c);
}

static int solve_unscaled(oh_ctrl *c)
{
    oh_ctrl_ws *w = &c->ws;
    int st, i, had = w->state.factored >= 0;
    w->stats.calls += 1;
    if (had) {
        for (i = 0; i < OH_NX * OH_NX; i++)
            w->scratch.P0[i] = w->state.P[i];
        st = oh_care_newton(c);
        w->stats.last_status = st;
        if (st == OH_OK) {
            w->stats.iterations += w->stats.last_iters;
            return OH_OK;
        }
    }
    w->stats.cold_solves += 1;
    st = oh_care_cold(c);
    w->stats.last_status = st;
    w->stats.last_iters = 0;
    if (st == OH_OK) {
        w->state.factored = w->state.factored == 1 ? 1 : 0;
        return OH_OK;
    }
    if (!had) {
        for (i = 0; i < OH_NX * OH_NX; i++)
            w->state.P[i] = 0;
        w->state.factored = -1;
        return OH_ERR_NO_GAIN;
    }
    for (i = 0; i < OH_NX * OH_NX; i++)
        w->state.P[i] = w->scratch.P0[i];
    w->state.factored = 0;
    w->stats.fallbacks += 1;
    return st;
}

/* 1 when cfg.scale is not all ones (and every entry is positive). */
static int scaling_on(const oh_ctrl_cfg *cfg)
{
    int i, on = 0;
    for (i = 0; i < OH_NX; i++) {
        if (!(cfg->scale[i] > 0))
            return 0;
        on |= cfg->scale[i] != 1;
    }
    return on;
}

/* X <- diag(l) X diag(r) on a 6x6 array; l, r of 6 (or NULL: ones). */
static void scale_both(oh_real *X, const oh_real *l, const oh_real *r, int invl, int invr)
{
    int i, j;
    for (i = 0; i < OH_NX; i++)
        for (j = 0; j < OH_NX; j++) {
            oh_real v = X[i * OH_NX + j];
            if (l)
                v = invl ? v / l[i] : v * l[i];
            if (r)
                v = invr ? v / r[j] : v * r[j];
            X[i * OH_NX + j] = v;
        }
}

/* to = 1: A, S, P, cfg.Q to the scaled equation (cfg.Q saved in ws.Qphys);
 * to = 0: back (P of the solution, A, S and cfg.Q restored). */
static void scale_problem(oh_ctrl *c, int to)
{
    oh_ctrl_ws *w = &c->ws;
    const oh_real *D = c->cfg.scale;
    int i;
    if (to) {
        for (i = 0; i < OH_NX * OH_NX; i++)
            w->scratch.Qphys[i] = c->cfg.Q[i];
        scale_both(c->cfg.Q, D, D, 0, 0);
    } else {
        for (i = 0; i < OH_NX * OH_NX; i++)
            c->cfg.Q[i] = w->scratch.Qphys[i];
    }
    scale_both(w->cache.A, D, D, to, !to);
    scale_both(w->cache.S, D, D, to, to);
    scale_both(w->state.P, D, D, !to, !to);
}

int oh_ctrl_solve(oh_ctrl *c)
{
    int st;
    if (!scaling_on(&c->cfg))
        return solve_unscaled(c);
    scale_problem(c, 1);
    st = solve_unscaled(c);
    scale_problem(c, 0);
    return st;
}

int oh_ctrl_gain(oh_ctrl *c, const oh_real x_hat[OH_NX])
{
    oh_ctrl_ws *w = &c->ws;
    const oh_ctrl_cfg *cfg = &c->cfg;
    int i, j, a, k, st;
    if (!oh_all_finite(x_hat, OH_NX))
        return OH_ERR_NONFINITE;
    oh_linearise(&cfg->model, x_hat, w->state.u_last, w->cache.A, w->cache.B);
    for (j = 0; j < OH_NU; j++)
        if (cfg->mask[j] != 1)
            for (i = 0; i < OH_NX; i++)
                w->cache.B[i * OH_NU + j] *= cfg->mask[j];
    riccati_S(w->cache.B, cfg->r, cfg->rho, w->cache.S);
#ifndef OMNIHINF_NO_DISCRETE
    if (cfg->design == 1)
        return oh_dare_gain(c);
#endif
    st = oh_ctrl_solve(c);
    if (st == OH_ERR_NO_GAIN)
        return st;
    /* K = (1/r) B'P over the non-zero entries of B (rows 2, 4, 6) */
    for (a = 0; a < OH_NU; a++) {
        oh_real acc[OH_NX] = {0, 0, 0, 0, 0, 0};
        for (k = 0; k < OH_NX; k++) {
            oh_real bka = w->cache.B[k * OH_NU + a];
            if (bka != 0)
                for (j = 0; j < OH_NX; j++)
                    acc[j] += bka * w->state.P[k * OH_NX + j];
        }
        for (j = 0; j < OH_NX; j++)
            w->state.K[a * OH_NX + j] = acc[j] / cfg->r;
    }
    return st;
}

int oh_ctrl_step(oh_ctrl *c, const oh_real x_hat[OH_NX], const oh_real x_ref[OH_NX],
                 oh_real u[OH_NU])
{
    oh_ctrl_ws *w = &c->ws;
    const oh_ctrl_cfg *cfg = &c->cfg;
    oh_real un[OH_NU];
    int i, j, a, st;
    if (!oh_all_finite(x_hat, OH_NX) || !oh_all_finite(x_ref, OH_NX)) {
        for (a = 0; a < OH_NU; a++)
            u[a] = w->state.u[a];
        return OH_ERR_NONFINITE;
    }
    st = oh_ctrl_gain(c, x_hat);
    if (st == OH_ERR_NO_GAIN) {
        for (a = 0; a < OH_NU; a++)
            u[a] = w->state.u[a];
        return st;
    }
    for (i = 0; i < OH_NX; i++)
        w->scratch.e[i] = x_hat[i] - x_ref[i];
    w->scratch.e[4] = oh_wrap(w->scratch.e[4]);
    for (a = 0; a < OH_NU; a++) {
        oh_real acc_u = 0, ua;
        for (j = 0; j < OH_NX; j++)
            acc_u += w->state.K[a * OH_NX + j] * w->scratch.e[j];
        ua = -acc_u;
        if (ua > cfg->ulim)
            ua = cfg->ulim;
        else if (ua < -cfg->ulim)
            ua = -cfg->ulim;
        un[a] = ua;
    }
    if (!oh_all_finite(un, OH_NU)) {
        for (a = 0; a < OH_NU; a++)
            u[a] = w->state.u[a];
        return OH_ERR_NONFINITE;
    }
    for (a = 0; a < OH_NU; a++) {
        w->state.u[a] = un[a];
        w->state.u_last[a] = un[a];
        u[a] = un[a];
    }
    w->stats.steps += 1;
    return st;
}

void oh_ctrl_applied(oh_ctrl *c, const oh_real u[OH_NU])
{
    int a;
    if (!oh_all_finite(u, OH_NU))
        return;
    for (a = 0; a < OH_NU; a++)
        c->ws.state.u_last[a] = u[a];
}
