/* The sampled-data design of the H-infinity controller (cfg.design = 1), the C twin of
 * omnihinf.control.sampled:
 *
 *   F = e^{A dt}, Gamma = int_0^dt e^{As} ds   (scaling and squaring of a Taylor series)
 *   S_d = Gamma S Gamma' / dt,  Q_d = Q dt,    S = (2/r) B B' - (1/rho^2) I
 *   P = Q_d + F'P (I + S_d P)^{-1} F           (the sampled game's Riccati equation)
 *   K = (2/(r dt)) (Gamma B)' P F_c,  F_c = (I + S_d P)^{-1} F.
 *
 * Warm solve: Newton-Hewer in correction form,
 *     D_k - F_c' D_k F_c = R(P_k),  P_{k+1} = P_k + D_k,
 * R(P) = Q_d + F'P F_c - P, the Stein equation solved on its 21 symmetric unknowns by a
 * dense LU whose inverse is kept while the iteration contracts (chord steps), at most
 * cfg.maxiter iterations. It starts from the last step's P extrapolated along the one
 * before (2 P_{t-1} - P_{t-2}: at the control rate the first correction is then of second
 * order in the step, usually below tol, and one iteration suffices), and retries from
 * P_{t-1} itself before the cold solve. R, F_c and the stability certificate are formed
 * in the deviations E = F - I, E_c = F_c - I, which are O(dt): R = Q_d + P E_c + E'P F_c,
 * (I + S_d P) E_c = E - S_d P, P - F_c'P F_c = -(P E_c + E_c'P F_c), so no O(|P|) terms
 * cancel at a short period (float32 at 1 kHz). Cold solve (first step, or when the warm
 * solve fails): structure-preserving doubling (at most cfg.sign_maxiter iterations), then
 * the Newton polish. Accepted when the step is below tol |P|, the residual passes, P > 0,
 * rho^2 dt I - Gamma'P Gamma > 0 (the disturbance block of the game is concave: certified
 * by a norm bound where it holds with a wide margin, else by its Cholesky factor) and
 * F_c is certified Schur stable (P - F_c'P F_c > 0, or the Stein equation with right side
 * I has a positive definite solution). No heap, fixed sizes, bounded loops. */
#include <math.h>

#include "oh_core.h"

#ifndef OMNIHINF_NO_DISCRETE /* an export generated with the continuous design omits it */

static const int SYMD[OH_NX * OH_NX] = {0, 1, 2,  3,  4,  5,  1, 6,  7,  8,  9,  10,
                             2, 7, 11, 12, 13, 14, 3, 8,  12, 15, 16, 17,
                             4, 9, 13, 16, 18, 19, 5, 10, 14, 17, 19, 20};

/* Z = X Y (6x6, row-major; Z must not alias X or Y). */
static void mul6(const oh_real *X, const oh_real *Y, oh_real *Z)
{
    int i, k;
    for (i = 0; i < OH_NX; i++) {
        oh_real z0 = 0, z1 = 0, z2 = 0, z3 = 0, z4 = 0, z5 = 0;
        for (k = 0; k < OH_NX; k++) {
            const oh_real x = X[i * OH_NX + k], *y = Y + k * OH_NX;
            z0 += x * y[0];
            z1 += x * y[1];
            z2 += x * y[2];
            z3 += x * y[3];
            z4 += x * y[4];
            z5 += x * y[5];
        }
        Z[i * OH_NX] = z0;
        Z[i * OH_NX + 1] = z1;
        Z[i * OH_NX + 2] = z2;
        Z[i * OH_NX + 3] = z3;
        Z[i * OH_NX + 4] = z4;
        Z[i * OH_NX + 5] = z5;
    }
}

/* Z = X' Y (6x6; Z must not alias X or Y), each row of Z carried in six scalars. */
static void tmul6(const oh_real *X, const oh_real *Y, oh_real *Z)
{
    int i, k;
    for (i = 0; i < OH_NX; i++) {
        oh_real z0 = 0, z1 = 0, z2 = 0, z3 = 0, z4 = 0, z5 = 0;
        for (k = 0; k < OH_NX; k++) {
            const oh_real x = X[k * OH_NX + i], *y = Y + k * OH_NX;
            z0 += x * y[0];
            z1 += x * y[1];
            z2 += x * y[2];
            z3 += x * y[3];
            z4 += x * y[4];
            z5 += x * y[5];
        }
        Z[i * OH_NX] = z0;
        Z[i * OH_NX + 1] = z1;
        Z[i * OH_NX + 2] = z2;
        Z[i * OH_NX + 3] = z3;
        Z[i * OH_NX + 4] = z4;
        Z[i * OH_NX + 5] = z5;
    }
}

/* The nonzeros of a 6x6 X by rows (values v, columns col, row starts at[7]): the
 * linearisation A has two zero columns and three kinematic rows, a dozen nonzeros of 36. */
static void sparse6(const oh_real *X, oh_real *v, int *col, int *at)
{
    int i, k, n = 0;
    for (i = 0; i < OH_NX; i++) {
        at[i] = n;
        for (k = 0; k < OH_NX; k++)
            if (X[i * OH_NX + k] != 0) {
                v[n] = X[i * OH_NX + k];
                col[n++] = k;
            }
    }
    at[6] = n;
}

/* Z = e I + c X Y (6x6) for X given by its nonzeros (sparse6; Z must not alias Y). */
static void spmul6(const oh_real *v, const int *col, const int *at, const oh_real *Y,
                   oh_real c, oh_real e, oh_real *Z)
{
    int i, p;
    for (i = 0; i < OH_NX; i++) {
        oh_real z0 = 0, z1 = 0, z2 = 0, z3 = 0, z4 = 0, z5 = 0;
        for (p = at[i]; p < at[i + 1]; p++) {
            const oh_real x = v[p], *y = Y + col[p] * OH_NX;
            z0 += x * y[0];
            z1 += x * y[1];
            z2 += x * y[2];
            z3 += x * y[3];
            z4 += x * y[4];
            z5 += x * y[5];
        }
        Z[i * OH_NX] = c * z0;
        Z[i * OH_NX + 1] = c * z1;
        Z[i * OH_NX + 2] = c * z2;
        Z[i * OH_NX + 3] = c * z3;
        Z[i * OH_NX + 4] = c * z4;
        Z[i * OH_NX + 5] = c * z5;
        Z[i * 7] += e;
    }
}

/* The upper triangle of a matrix that is symmetric in exact arithmetic, mirrored. */
static void symm6(oh_real *Z)
{
    int i, j;
    for (i = 0; i < OH_NX; i++)
        for (j = i + 1; j < OH_NX; j++)
            Z[j * OH_NX + i] = Z[i * OH_NX + j];
}

/* F = e^{A dt}, G = int_0^dt e^{As} ds: at h = dt / 2^s with |A h|_1 <= 0.5, the Taylor
 * series G(h) = h sum_{k=0}^{m} (A h)^k / (k + 1)! in Horner form, m the first order
 * whose term bound |A h|_1^m / (m + 1)! is below 1e-17 (at most 16), E(h) = A G(h),
 * then s doublings in E = F - I: G(2h) = 2 G + G E, E(2h) = 2 E + E E (E kept in ws->E
 * for the residual). U: 36 reals of scratch. */
static void zoh6(oh_ctrl_ws *w, oh_real dt, oh_real *U)
{
    const oh_real *A = w->cache.A;
    oh_real *F = w->cache.F, *E = w->cache.E, *G = w->cache.Gam, *cur = G, *nxt = U, *tmp;
    oh_real norm = 0, h, bound, c;
    int i, j, k, m, s = 0;
    for (j = 0; j < OH_NX; j++) {
        oh_real col = 0;
        for (i = 0; i < OH_NX; i++)
            col += OH_FABS(A[i * OH_NX + j]);
        if (col > norm)
            norm = col;
    }
    norm *= dt;
    while (norm > OH_R(0.5) && s < 60) {
        norm *= OH_R(0.5);
        s++;
    }
    h = dt;
    for (i = 0; i < s; i++)
        h *= OH_R(0.5);
    sparse6(A, w->cache.Anz, w->cache.Acol, w->cache.Aat);
    bound = OH_R(1.0);
    for (m = 1; m < 16; m++) {
        bound *= norm / (oh_real)(m + 1);
        if (bound < OH_R(1e-17))
            break;
    }
    /* G/h = I + (A h / 2)(I + (A h / 3)(... (I + A h / (m + 1)))) */
    c = h / (oh_real)(m + 1);
    for (i = 0; i < OH_NX * OH_NX; i++)
        G[i] = c * A[i];
    for (i = 0; i < OH_NX; i++)
        G[i * 7] += OH_R(1.0);
    for (k = m - 1; k >= 1; k--) { /* alternating between G and U */
        spmul6(w->cache.Anz, w->cache.Acol, w->cache.Aat, cur, h / (oh_real)(k + 1), OH_R(1.0),
               nxt);
        tmp = cur;
        cur = nxt;
        nxt = tmp;
    }
    spmul6(w->cache.Anz, w->cache.Acol, w->cache.Aat, cur, h, OH_R(0.0), E);
    for (i = 0; i < OH_NX * OH_NX; i++)
        G[i] = h * cur[i];
    /* doublings in E = F - I: G(2h) = 2 G + G E, E(2h) = 2 E + E E */
    for (k = 0; k < s; k++) {
        mul6(G, E, U);
        for (i = 0; i < OH_NX * OH_NX; i++)
            G[i] = OH_R(2.0) * G[i] + U[i];
        mul6(E, E, U);
        for (i = 0; i < OH_NX * OH_NX; i++)
            E[i] = OH_R(2.0) * E[i] + U[i];
    }
    for (i = 0; i < OH_NX * OH_NX; i++)
        F[i] = E[i];
    for (i = 0; i < OH_NX; i++)
        F[i * 7] += OH_R(1.0);
}

/* In-place LU with partial pivoting of a 6x6 M, the rule and singularity threshold of
 * oh_lu_factor (a pivot below 1e-14 max|M|, float: 1e-6), rows carried in scalars. */
static int lu6(oh_real *M, int *piv)
{
    oh_real small = oh_maxabs(M, OH_NX * OH_NX);
    int i, k;
#ifdef OMNIHINF_FLOAT32
    small *= OH_R(1e-6);
#else
    small *= 1e-14;
#endif
    for (k = 0; k < OH_NX; k++) {
        int p = k;
        oh_real a = OH_FABS(M[k * 7]), inv;
        for (i = k + 1; i < OH_NX; i++)
            if (OH_FABS(M[i * OH_NX + k]) > a) {
                a = OH_FABS(M[i * OH_NX + k]);
                p = i;
            }
        piv[k] = p;
        if (!(a > small))
            return 0;
        if (p != k)
            for (i = 0; i < OH_NX; i++) {
                oh_real t = M[k * OH_NX + i];
                M[k * OH_NX + i] = M[p * OH_NX + i];
                M[p * OH_NX + i] = t;
            }
        inv = OH_R(1.0) / M[k * 7];
        for (i = k + 1; i < OH_NX; i++) {
            oh_real *mi = M + i * OH_NX;
            const oh_real *mk = M + k * OH_NX, f = mi[k] * inv;
            int j;
            mi[k] = f;
            for (j = k + 1; j < OH_NX; j++)
                mi[j] -= f * mk[j];
        }
    }
    return 1;
}

/* X = M^{-1} Y for the 6x6 LU factors in M (oh_lu_factor), all six columns at once
 * (X must not alias Y); each row of X is carried in six scalars. */
static void lu_solve6(const oh_real *M, const int *piv, const oh_real *Y, oh_real *X)
{
    int i, k;
    for (i = 0; i < OH_NX * OH_NX; i++)
        X[i] = Y[i];
    for (k = 0; k < OH_NX; k++) {
        int p = piv[k];
        if (p != k)
            for (i = 0; i < OH_NX; i++) {
                oh_real t = X[k * OH_NX + i];
                X[k * OH_NX + i] = X[p * OH_NX + i];
                X[p * OH_NX + i] = t;
            }
    }
    for (i = 1; i < OH_NX; i++) {
        oh_real *xi = X + i * OH_NX;
        oh_real r0 = xi[0], r1 = xi[1], r2 = xi[2], r3 = xi[3], r4 = xi[4], r5 = xi[5];
        for (k = 0; k < i; k++) {
            const oh_real m = M[i * OH_NX + k], *xk = X + k * OH_NX;
            r0 -= m * xk[0];
            r1 -= m * xk[1];
            r2 -= m * xk[2];
            r3 -= m * xk[3];
            r4 -= m * xk[4];
            r5 -= m * xk[5];
        }
        xi[0] = r0, xi[1] = r1, xi[2] = r2, xi[3] = r3, xi[4] = r4, xi[5] = r5;
    }
    for (i = 5; i >= 0; i--) {
        oh_real *xi = X + i * OH_NX, inv = OH_R(1.0) / M[i * OH_NX + i];
        oh_real r0 = xi[0], r1 = xi[1], r2 = xi[2], r3 = xi[3], r4 = xi[4], r5 = xi[5];
        for (k = i + 1; k < OH_NX; k++) {
            const oh_real m = M[i * OH_NX + k], *xk = X + k * OH_NX;
            r0 -= m * xk[0];
            r1 -= m * xk[1];
            r2 -= m * xk[2];
            r3 -= m * xk[3];
            r4 -= m * xk[4];
            r5 -= m * xk[5];
        }
        xi[0] = r0 * inv, xi[1] = r1 * inv, xi[2] = r2 * inv;
        xi[3] = r3 * inv, xi[4] = r4 * inv, xi[5] = r5 * inv;
    }
}

/* X = M^{-1} Y for the 6x6 LU factors in M (lu6) and a 6x4 Y (row-major; X must not
 * alias Y), each row of X carried in four scalars. */
static void lu_solve64(const oh_real *M, const int *piv, const oh_real *Y, oh_real *X)
{
    int i, k;
    for (i = 0; i < OH_NX * OH_NU; i++)
        X[i] = Y[i];
    for (k = 0; k < OH_NX; k++) {
        int p = piv[k];
        if (p != k)
            for (i = 0; i < OH_NU; i++) {
                oh_real t = X[k * OH_NU + i];
                X[k * OH_NU + i] = X[p * OH_NU + i];
                X[p * OH_NU + i] = t;
            }
    }
    for (i = 1; i < OH_NX; i++) {
        oh_real *xi = X + i * OH_NU;
        oh_real r0 = xi[0], r1 = xi[1], r2 = xi[2], r3 = xi[3];
        for (k = 0; k < i; k++) {
            const oh_real m = M[i * OH_NX + k], *xk = X + k * OH_NU;
            r0 -= m * xk[0];
            r1 -= m * xk[1];
            r2 -= m * xk[2];
            r3 -= m * xk[3];
        }
        xi[0] = r0, xi[1] = r1, xi[2] = r2, xi[3] = r3;
    }
    for (i = 5; i >= 0; i--) {
        oh_real *xi = X + i * OH_NU, inv = OH_R(1.0) / M[i * OH_NX + i];
        oh_real r0 = xi[0], r1 = xi[1], r2 = xi[2], r3 = xi[3];
        for (k = i + 1; k < OH_NX; k++) {
            const oh_real m = M[i * OH_NX + k], *xk = X + k * OH_NU;
            r0 -= m * xk[0];
            r1 -= m * xk[1];
            r2 -= m * xk[2];
            r3 -= m * xk[3];
        }
        xi[0] = r0 * inv, xi[1] = r1 * inv, xi[2] = r2 * inv, xi[3] = r3 * inv;
    }
}

/* Fc = (I + Sd P)^{-1} F, PF = P Fc, R = Qd + F' P Fc - P (symmetric: its upper triangle,
 * in the 21 unknowns' order, into b); returns max|R| (and max|P| in pmax), or -1 when
 * I + Sd P is singular. */
static oh_real dare_residual(oh_ctrl *c, oh_real *pmax)
{
    oh_ctrl_ws *w = &c->ws;
    const oh_real dt = c->cfg.dt;
    oh_real big = 0, pbig = 0;
    int i, j;
    /* in the deviations from I (F = I + E, Fc = I + Ec), which are O(dt): M Ec = E - Sd P,
     * R = Qd + P Ec + E' P Fc, no O(|P|) terms cancelling at a short period */
    mul6(w->cache.Sd, w->state.P, w->cache.Md);
    for (i = 0; i < OH_NX * OH_NX; i++)
        w->scratch.X[i] = w->cache.E[i] - w->cache.Md[i];
    for (i = 0; i < OH_NX; i++)
        w->cache.Md[i * 7] += OH_R(1.0);
    if (!lu6(w->cache.Md, w->scratch.piv12))
        return -1;
    lu_solve6(w->cache.Md, w->scratch.piv12, w->scratch.X, w->cache.Ec);
    mul6(w->state.P, w->cache.Ec, w->cache.PE);
    for (i = 0; i < OH_NX * OH_NX; i++) {
        w->cache.Fc[i] = w->cache.Ec[i];
        w->cache.PF[i] = w->state.P[i] + w->cache.PE[i];
    }
    for (i = 0; i < OH_NX; i++)
        w->cache.Fc[i * 7] += OH_R(1.0);
    tmul6(w->cache.E, w->cache.PF, w->scratch.X);
    for (i = 0; i < OH_NX; i++)
        for (j = i; j < OH_NX; j++) {
            const oh_real p = w->state.P[i * OH_NX + j];
            const oh_real v =
                (c->cfg.Q[i * OH_NX + j] * dt + w->cache.PE[i * OH_NX + j]) +
                w->scratch.X[i * OH_NX + j];
            w->scratch.b[SYMD[i * OH_NX + j]] = v;
            if (OH_FABS(v) > big)
                big = OH_FABS(v);
            if (OH_FABS(p) > pbig)
                pbig = OH_FABS(p);
        }
    *pmax = pbig;
    return big;
}

/* Matrix of X -> X - Fc' X Fc on the 21 symmetric unknowns. */
static void stein_operator(const oh_real *Fc, oh_real *L)
{
    int i, j, k, l;
    for (i = 0; i < OH_NSYM * OH_NSYM; i++)
        L[i] = 0;
    for (i = 0; i < OH_NX; i++)
        for (j = i; j < OH_NX; j++) {
            int row = SYMD[i * OH_NX + j];
            L[row * OH_NSYM + row] += OH_R(1.0);
            for (k = 0; k < OH_NX; k++)
                for (l = 0; l < OH_NX; l++)
                    L[row * OH_NSYM + SYMD[k * OH_NX + l]] -= Fc[k * OH_NX + i] * Fc[l * OH_NX + j];
        }
}

/* LU factors and inverse of the Stein operator at the present Fc (factored = 1 or 0). */
static int stein_refactor(oh_ctrl_ws *w)
{
    int i, j;
    stein_operator(w->cache.Fc, w->state.L);
    w->stats.factorisations += 1;
    w->state.factored = oh_lu_factor(w->state.L, OH_NSYM, w->state.piv) ? 1 : 0;
    if (!w->state.factored)
        return 0;
    for (j = 0; j < OH_NSYM; j++) {
        for (i = 0; i < OH_NSYM; i++)
            w->scratch.b2[i] = 0;
        w->scratch.b2[j] = 1;
        oh_lu_solve(w->state.L, OH_NSYM, w->state.piv, w->scratch.b2);
        for (i = 0; i < OH_NSYM; i++)
            w->state.LiT[i * OH_NSYM + j] = w->scratch.b2[i];
    }
    return 1;
}

/* X > 0 for a symmetric 6x6 X (its lower triangle read): the Cholesky factor X = L L'
 * exists with positive pivots (unrolled; l_ij the entries of L, q_j = 1 / l_jj). */
static int posdef6(const oh_real *X)
{
    oh_real d, q0, q1, q2, q3, q4;
    oh_real l10, l20, l30, l40, l50, l21, l31, l41;
    oh_real l51, l32, l42, l52, l43, l53, l54;
    d = X[0];
    if (!(d > 0))
        return 0;
    q0 = OH_R(1.0) / OH_SQRT(d);
    l10 = X[6] * q0;
    l20 = X[12] * q0;
    l30 = X[18] * q0;
    l40 = X[24] * q0;
    l50 = X[30] * q0;
    d = X[7] - l10 * l10;
    if (!(d > 0))
        return 0;
    q1 = OH_R(1.0) / OH_SQRT(d);
    l21 = (X[13] - l20 * l10) * q1;
    l31 = (X[19] - l30 * l10) * q1;
    l41 = (X[25] - l40 * l10) * q1;
    l51 = (X[31] - l50 * l10) * q1;
    d = X[14] - l20 * l20 - l21 * l21;
    if (!(d > 0))
        return 0;
    q2 = OH_R(1.0) / OH_SQRT(d);
    l32 = (X[20] - l30 * l20 - l31 * l21) * q2;
    l42 = (X[26] - l40 * l20 - l41 * l21) * q2;
    l52 = (X[32] - l50 * l20 - l51 * l21) * q2;
    d = X[21] - l30 * l30 - l31 * l31 - l32 * l32;
    if (!(d > 0))
        return 0;
    q3 = OH_R(1.0) / OH_SQRT(d);
    l43 = (X[27] - l40 * l30 - l41 * l31 - l42 * l32) * q3;
    l53 = (X[33] - l50 * l30 - l51 * l31 - l52 * l32) * q3;
    d = X[28] - l40 * l40 - l41 * l41 - l42 * l42 - l43 * l43;
    if (!(d > 0))
        return 0;
    q4 = OH_R(1.0) / OH_SQRT(d);
    l54 = (X[34] - l50 * l40 - l51 * l41 - l52 * l42 - l53 * l43) * q4;
    d = X[35] - l50 * l50 - l51 * l51 - l52 * l52 - l53 * l53 - l54 * l54;
    if (!(d > 0))
        return 0;
    return 1;
}

/* max_i sum_j |X_ij| and max_j sum_i |X_ij| of a 6x6 X. */
static oh_real norm_inf6(const oh_real *X)
{
    oh_real big = 0;
    int i, j;
    for (i = 0; i < OH_NX; i++) {
        oh_real row = 0;
        for (j = 0; j < OH_NX; j++)
            row += OH_FABS(X[i * OH_NX + j]);
        if (row > big)
            big = row;
    }
    return big;
}

static oh_real norm1_6(const oh_real *X)
{
    oh_real big = 0;
    int i, j;
    for (j = 0; j < OH_NX; j++) {
        oh_real col = 0;
        for (i = 0; i < OH_NX; i++)
            col += OH_FABS(X[i * OH_NX + j]);
        if (col > big)
            big = col;
    }
    return big;
}

/* The acceptance checks at P_k (R, Fc, PF of P_k); see the file comment. */
static int dare_accept(oh_ctrl *c, oh_real res, oh_real pmax)
{
    oh_ctrl_ws *w = &c->ws;
    const oh_real dt = c->cfg.dt, rho2dt = c->cfg.rho * c->cfg.rho * c->cfg.dt;
    oh_real ref = oh_maxabs(c->cfg.Q, OH_NX * OH_NX) * dt + pmax;
    int i, j;
    if (!(res <= c->cfg.rtol_res * ref * OH_R(6.0)))
        return OH_ERR_RESIDUAL;
    if (!posdef6(w->state.P))
        return OH_ERR_NOT_POSDEF;
    /* rho^2 dt I - Gamma' P Gamma > 0 */
    /* rho^2 dt I - Gamma' P Gamma > 0, certified without a factorisation where
     * lambda_max(Gamma' P Gamma) <= |P|_2 |Gamma|_2^2 <= |P|_inf |Gamma|_1 |Gamma|_inf
     * (P symmetric: |P|_2 <= |P|_inf; |X|_2^2 <= |X|_1 |X|_inf) lies below it with a margin
     * far above rounding; otherwise by its Cholesky factorisation */
    if (!(norm_inf6(w->state.P) * norm1_6(w->cache.Gam) * norm_inf6(w->cache.Gam) <
          OH_R(0.5) * rho2dt)) {
        mul6(w->state.P, w->cache.Gam, w->scratch.X);
        tmul6(w->cache.Gam, w->scratch.X, w->scratch.W);
        for (i = 0; i < OH_NX * OH_NX; i++)
            w->scratch.W[i] = -w->scratch.W[i];
        for (i = 0; i < OH_NX; i++)
            w->scratch.W[i * 7] += rho2dt;
        symm6(w->scratch.W);
        if (!posdef6(w->scratch.W))
            return OH_ERR_CONCAVE;
    }
    /* P - Fc' P Fc = -(P Ec + Ec' P Fc) > 0 certifies Fc Schur stable */
    tmul6(w->cache.Ec, w->cache.PF, w->scratch.W);
    for (i = 0; i < OH_NX * OH_NX; i++)
        w->scratch.W[i] = -(w->cache.PE[i] + w->scratch.W[i]);
    symm6(w->scratch.W);
    if (posdef6(w->scratch.W))
        return OH_OK;
    if (!stein_refactor(w))
        return OH_ERR_UNSTABLE;
    for (i = 0; i < OH_NSYM; i++)
        w->scratch.b2[i] = 0;
    for (i = 0; i < OH_NX; i++)
        w->scratch.b2[SYMD[i * OH_NX + i]] = 1;
    oh_lu_solve(w->state.L, OH_NSYM, w->state.piv, w->scratch.b2);
    for (i = 0; i < OH_NX; i++)
        for (j = 0; j < OH_NX; j++)
            w->scratch.X[i * OH_NX + j] = w->scratch.b2[SYMD[i * OH_NX + j]];
    return posdef6(w->scratch.X) ? OH_OK : OH_ERR_UNSTABLE;
}

/* sum_j x_j y_j over 21 entries in three interleaved partial sums (fully unrolled). */
static oh_real dot21(const oh_real *x, const oh_real *y)
{
    oh_real a0 = x[0] * y[0], a1 = x[1] * y[1], a2 = x[2] * y[2];
    a0 += x[3] * y[3];
    a1 += x[4] * y[4];
    a2 += x[5] * y[5];
    a0 += x[6] * y[6];
    a1 += x[7] * y[7];
    a2 += x[8] * y[8];
    a0 += x[9] * y[9];
    a1 += x[10] * y[10];
    a2 += x[11] * y[11];
    a0 += x[12] * y[12];
    a1 += x[13] * y[13];
    a2 += x[14] * y[14];
    a0 += x[15] * y[15];
    a1 += x[16] * y[16];
    a2 += x[17] * y[17];
    a0 += x[18] * y[18];
    a1 += x[19] * y[19];
    a2 += x[20] * y[20];
    return (a0 + a1) + a2;
}

int oh_dare_newton(oh_ctrl *c)
{
    oh_ctrl_ws *w = &c->ws;
    const oh_real tol = c->cfg.tol_d;
    int maxiter = (int)c->cfg.maxiter, it, i, j, first = 1;
    int refactor = w->state.factored != 1;
    oh_real prev = 0, ratio = 0;
    w->stats.last_iters = 0;
    for (it = 1; it <= maxiter; it++) {
        oh_real pmax = 0, res = dare_residual(c, &pmax), step = 0, sum = 0;
        int done, status = OH_OK;
        if (res < 0 || (refactor && !stein_refactor(w))) {
            w->state.factored = 0;
            w->stats.last_iters = it;
            return OH_ERR_SINGULAR;
        }
        for (i = 0; i < OH_NSYM; i++) /* y = L^{-1} b, the 21 products of a row unrolled */
            w->scratch.y[i] = dot21(w->state.LiT + i * OH_NSYM, w->scratch.b);
        for (i = 0; i < OH_NSYM; i++) {
            sum += w->scratch.y[i];
            if (OH_FABS(w->scratch.y[i]) > step)
                step = OH_FABS(w->scratch.y[i]);
        }
        if (!(sum - sum == 0)) { /* a NaN or an infinity in y */
            w->state.factored = 0;
            w->stats.last_iters = it;
            return OH_ERR_MAXITER;
        }
        if (pmax < OH_TINY)
            pmax = OH_TINY;
        step /= pmax;
        if (!first) {
            ratio = step / prev;
            done = ratio < OH_R(0.5) && step <= OH_R(1e3) * tol &&
                   ratio * step <= (OH_R(1.0) - ratio) * tol;
        } else {
            ratio = 0;
            done = step <= tol;
        }
        if (done) {
            status = dare_accept(c, res, pmax);
            for (i = 0; i < OH_NX * OH_NX; i++)
                w->state.Pk[i] = w->state.P[i];
        }
        for (i = 0; i < OH_NX; i++)
            for (j = i; j < OH_NX; j++) {
                w->state.P[i * OH_NX + j] += w->scratch.y[SYMD[i * OH_NX + j]];
                w->state.P[j * OH_NX + i] = w->state.P[i * OH_NX + j];
            }
        if (done) {
            w->stats.last_iters = it;
            if (status == OH_OK && !posdef6(w->state.P))
                status = OH_ERR_NOT_POSDEF;
            return status;
        }
        if (!first && step > OH_R(1e3)) {
            w->stats.last_iters = it;
            return OH_ERR_MAXITER;
        }
        refactor = (first && step > OH_R(1e-3)) || (!first && ratio > OH_R(0.2));
        prev = step;
        first = 0;
    }
    w->stats.last_iters = maxiter;
    return OH_ERR_MAXITER;
}

/* Structure-preserving doubling from (F, Sd, Qd): A <- A M^{-1}... with M = I + G H;
 * H -> P. Uses Fc, PF, X, XT, W, R, Md as scratch. */
int oh_dare_cold(oh_ctrl *c)
{
    oh_ctrl_ws *w = &c->ws;
    oh_real *Ak = w->scratch.XT, *Gk = w->scratch.W, *Hk = w->state.P, *MA = w->cache.Fc;
    oh_real *MG = w->cache.PF, *T = w->scratch.X;
    int it, i, maxit = (int)c->cfg.sign_maxiter;
#ifdef OMNIHINF_FLOAT32
    const oh_real sda_tol = OH_R(1e-6);
#else
    const oh_real sda_tol = 1e-14;
#endif
    for (i = 0; i < OH_NX * OH_NX; i++) {
        Ak[i] = w->cache.F[i];
        Gk[i] = w->cache.Sd[i];
        Hk[i] = c->cfg.Q[i] * c->cfg.dt;
    }
    for (it = 0; it < maxit; it++) {
        oh_real step = 0, hmax;
        mul6(Gk, Hk, w->cache.Md);
        for (i = 0; i < OH_NX; i++)
            w->cache.Md[i * 7] += OH_R(1.0);
        if (!lu6(w->cache.Md, w->scratch.piv12))
            return OH_ERR_SINGULAR;
        lu_solve6(w->cache.Md, w->scratch.piv12, Ak, MA);
        lu_solve6(w->cache.Md, w->scratch.piv12, Gk, MG);
        /* H += A' H MA */
        mul6(Hk, MA, T);
        tmul6(Ak, T, w->scratch.R);
        for (i = 0; i < OH_NX * OH_NX; i++)
            if (OH_FABS(w->scratch.R[i]) > step)
                step = OH_FABS(w->scratch.R[i]);
        /* G += A MG A' */
        mul6(Ak, MG, T);
        {
            int r, s, k;
            for (r = 0; r < OH_NX; r++)
                for (s = 0; s < OH_NX; s++) {
                    oh_real acc = 0;
                    for (k = 0; k < OH_NX; k++)
                        acc += T[r * OH_NX + k] * Ak[s * OH_NX + k];
                    w->scratch.LC[r * OH_NX + s] = acc;
                }
        }
        /* A <- A MA */
        mul6(Ak, MA, T);
        for (i = 0; i < OH_NX * OH_NX; i++) {
            int r = i / 6, s = i % 6;
            Ak[i] = T[i];
            Gk[i] += OH_R(0.5) * (w->scratch.LC[i] + w->scratch.LC[s * OH_NX + r]);
        }
        for (i = 0; i < OH_NX * OH_NX; i++) {
            int r = i / 6, s = i % 6;
            T[i] = OH_R(0.5) * (w->scratch.R[i] + w->scratch.R[s * OH_NX + r]);
        }
        for (i = 0; i < OH_NX * OH_NX; i++)
            Hk[i] += T[i];
        if (!oh_all_finite(Hk, OH_NX * OH_NX))
            return OH_ERR_MAXITER;
        hmax = oh_maxabs(Hk, OH_NX * OH_NX);
        if (step <= sda_tol * hmax) {
            w->state.factored = 0;
            return oh_dare_newton(c);
        }
    }
    return OH_ERR_MAXITER;
}

/* Z = X Y for X 4x6 and Y 6x6 (row-major; Z must not alias X or Y). */
static void mul46(const oh_real *X, const oh_real *Y, oh_real *Z)
{
    int i, k;
    for (i = 0; i < OH_NU; i++) {
        oh_real z0 = 0, z1 = 0, z2 = 0, z3 = 0, z4 = 0, z5 = 0;
        for (k = 0; k < OH_NX; k++) {
            const oh_real x = X[i * OH_NX + k], *y = Y + k * OH_NX;
            z0 += x * y[0];
            z1 += x * y[1];
            z2 += x * y[2];
            z3 += x * y[3];
            z4 += x * y[4];
            z5 += x * y[5];
        }
        Z[i * OH_NX] = z0;
        Z[i * OH_NX + 1] = z1;
        Z[i * OH_NX + 2] = z2;
        Z[i * OH_NX + 3] = z3;
        Z[i * OH_NX + 4] = z4;
        Z[i * OH_NX + 5] = z5;
    }
}

/* K = (2/(r dt)) B' Gamma' P Fc(P) at the accepted P = P_k + D, to first order in D:
 * P Fc(P) = P (I + Sd P)^{-1} F = P_k Fc(P_k) + M_k'^{-1} D Fc(P_k) + O(|D|^2) with
 * M_k = I + Sd P_k (its LU still in Md, P_k Fc(P_k) in PF), so with Y = M_k^{-1} Gamma B,
 * K = (2/(r dt)) ((Gamma B)' PF + (Y' D) Fc(P_k)), four rows throughout. */
static void dare_gain_rows(oh_ctrl *c)
{
    oh_ctrl_ws *w = &c->ws;
    const oh_real *GB = w->cache.GB;
    oh_real *GBt = w->scratch.R, *Y = w->scratch.XT, *T = w->scratch.W, *D = w->scratch.LC;
    const oh_real kscale = OH_R(2.0) / (c->cfg.r * c->cfg.dt);
    int a, i;
    lu_solve64(w->cache.Md, w->scratch.piv12, GB, Y);
    for (a = 0; a < OH_NU; a++)
        for (i = 0; i < OH_NX; i++) {
            GBt[a * OH_NX + i] = GB[i * OH_NU + a];
            T[a * OH_NX + i] = Y[i * OH_NU + a];
        }
    for (i = 0; i < OH_NX * OH_NX; i++)
        D[i] = w->state.P[i] - w->state.Pk[i];
    mul46(T, D, Y);
    mul46(Y, w->cache.Fc, T);
    mul46(GBt, w->cache.PF, Y);
    for (i = 0; i < OH_NX * OH_NU; i++)
        w->state.K[i] = kscale * (Y[i] + T[i]);
}

/* GB = Gamma B (6x4, ws->GB) skipping the zero rows of B, and
 * Sd = Gamma S Gamma' / dt = (2/(r dt)) GB GB' - (1/(rho^2 dt)) Gamma Gamma'
 * (S = (2/r) B B' - (1/rho^2) I), its upper triangle from row dot products, mirrored. */
static void sampled_inputs(oh_ctrl *c)
{
    oh_ctrl_ws *w = &c->ws;
    const oh_real dt = c->cfg.dt, cu = OH_R(2.0) / (c->cfg.r * dt);
    const oh_real cw = OH_R(1.0) / (c->cfg.rho * c->cfg.rho * dt);
    oh_real *GB = w->cache.GB;
    int i, j, k;
    for (i = 0; i < OH_NX * OH_NU; i++)
        GB[i] = 0;
    for (k = 0; k < OH_NX; k++) {
        const oh_real *bk = w->cache.B + k * OH_NU;
        if (bk[0] == 0 && bk[1] == 0 && bk[2] == 0 && bk[3] == 0)
            continue;
        for (i = 0; i < OH_NX; i++) {
            const oh_real g = w->cache.Gam[i * OH_NX + k];
            GB[i * OH_NU] += g * bk[0];
            GB[i * OH_NU + 1] += g * bk[1];
            GB[i * OH_NU + 2] += g * bk[2];
            GB[i * OH_NU + 3] += g * bk[3];
        }
    }
    for (i = 0; i < OH_NX; i++) {
        const oh_real *ui = GB + i * OH_NU, *gi = w->cache.Gam + i * OH_NX;
        for (j = i; j < OH_NX; j++) {
            const oh_real *uj = GB + j * OH_NU, *gj = w->cache.Gam + j * OH_NX;
            oh_real su = ui[0] * uj[0], sw = gi[0] * gj[0];
            su += ui[1] * uj[1];
            su += ui[2] * uj[2];
            su += ui[3] * uj[3];
            sw += gi[1] * gj[1];
            sw += gi[2] * gj[2];
            sw += gi[3] * gj[3];
            sw += gi[4] * gj[4];
            sw += gi[5] * gj[5];
            w->cache.Sd[i * OH_NX + j] = w->cache.Sd[j * OH_NX + i] = cu * su - cw * sw;
        }
    }
}

/* Discretise at ws->A, ws->B (set by oh_ctrl_gain; S_d is formed from Gamma B and Gamma,
 * the S of the continuous design is not read), solve (warm from the extrapolated P, then
 * from the last P, else cold, else keep the last P), K = (2/(r dt)) (Gamma B)' P Fc. The
 * counters as oh_ctrl_solve. */
int oh_dare_gain(oh_ctrl *c)
{
    oh_ctrl_ws *w = &c->ws;
    const oh_ctrl_cfg *cfg = &c->cfg;
    const oh_real dt = cfg->dt;
    int i, st, had = w->state.factored >= 0;
    zoh6(w, dt, w->scratch.XT);
    sampled_inputs(c);
    w->stats.calls += 1;
    st = OH_ERR_NO_GAIN;
    if (!had)
        w->state.pp_ok = 0;
    if (had) {
        /* warm start: the last solution, extrapolated linearly along the last two
         * accepted ones where both came from warm solves (the linearisation point moves
         * smoothly at the control rate, so the first Newton correction is then second
         * order in the step); the last good P is kept in P0 for the fallback */
        if (w->state.pp_ok)
            for (i = 0; i < OH_NX * OH_NX; i++) {
                const oh_real p = w->state.P[i];
                w->scratch.P0[i] = p;
                w->state.P[i] = OH_R(2.0) * p - w->state.Pp[i];
                w->state.Pp[i] = p;
            }
        else
            for (i = 0; i < OH_NX * OH_NX; i++)
                w->scratch.P0[i] = w->state.Pp[i] = w->state.P[i];
        st = oh_dare_newton(c);
        w->stats.last_status = st;
        if (st == OH_OK)
            w->stats.iterations += w->stats.last_iters;
        if (st != OH_OK && w->state.pp_ok) {
            /* retry from the last good P itself before the cold solve */
            for (i = 0; i < OH_NX * OH_NX; i++)
                w->state.P[i] = w->scratch.P0[i];
            st = oh_dare_newton(c);
            w->stats.last_status = st;
            if (st == OH_OK)
                w->stats.iterations += w->stats.last_iters;
        }
        w->state.pp_ok = st == OH_OK;
    }
    if (st != OH_OK) {
        w->stats.cold_solves += 1;
        st = oh_dare_cold(c);
        w->stats.last_status = st;
        w->stats.last_iters = 0;
        if (st != OH_OK) {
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
            return st; /* the last good K is kept */
        }
    }
    dare_gain_rows(c);
    return OH_OK;
}

#else
/* ISO C wants a declaration in every translation unit */
typedef int oh_dare_omitted;
#endif
