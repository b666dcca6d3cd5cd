/* The paper's H-infinity Kalman filter (eqs. (64)-(65)) measuring x, y, theta.
 *
 * Update, with M = I - theta W P^- + C'R^-1C P^-:
 *     P = P^- inv(M) (symmetrised),  K = P C' R^-1,  x = x^- + K wrap(y - C x^-).
 * theta is reduced to 0.1 theta_max for an update where inv(P^-) + C'R^-1C - 10 theta W
 * is not positive definite (theta_max = 1 / lambda_max(W, inv(P^-) + C'R^-1C)).
 * Prediction: F = e^{A dt} and the ZOH increment Gamma c from the 7x7 exponential of
 * [[A, c], [0, 0]] dt (scaling and squaring of the degree-12 Taylor series), or Euler;
 * x <- x + Gamma c (or RK4 of the model), P <- F P F' + Q.
 * The readable reference is omnihinf.estimation.hinf_kf.NumpyHInfKalmanFilter. */
#include <math.h>

#include "oh_core.h"

#define REDUCE OH_R(0.1)
#define TAYLOR 12
#ifdef OMNIHINF_FLOAT32
#define OH_HUGE OH_R(1e30)
#else
#define OH_HUGE 1e300
#endif

static int chol6(const oh_real X[OH_NX * OH_NX], oh_real L[OH_NX * OH_NX])
{
    int i, j, k;
    for (j = 0; j < OH_NX; j++) {
        oh_real acc = X[j * OH_NX + j];
        for (i = 0; i < j; i++)
            L[i * OH_NX + j] = 0;
        for (k = 0; k < j; k++)
            acc -= L[j * OH_NX + k] * L[j * OH_NX + k];
        if (!(acc > 0))
            return 0;
        L[j * OH_NX + j] = OH_SQRT(acc);
        for (i = j + 1; i < OH_NX; i++) {
            oh_real t = X[i * OH_NX + j];
            for (k = 0; k < j; k++)
                t -= L[i * OH_NX + k] * L[j * OH_NX + k];
            L[i * OH_NX + j] = t / L[j * OH_NX + j];
        }
    }
    return 1;
}

/* Y = inv(X) B (6x6) by LU with partial pivoting; T: scratch. */
static int solve_cols6(const oh_real X[OH_NX * OH_NX], const oh_real B[OH_NX * OH_NX],
                       oh_real Y[OH_NX * OH_NX], oh_real T[OH_NX * OH_NX], int piv[OH_NX])
{
    int i, j, k, m;
    for (i = 0; i < OH_NX * OH_NX; i++)
        T[i] = X[i];
    if (!oh_lu_factor(T, OH_NX, piv))
        return 0;
    for (i = 0; i < OH_NX * OH_NX; i++)
        Y[i] = B[i];
    for (k = 0; k < OH_NX; k++) {
        int p = piv[k];
        if (p != k)
            for (j = 0; j < OH_NX; j++) {
                oh_real t = Y[k * OH_NX + j];
                Y[k * OH_NX + j] = Y[p * OH_NX + j];
                Y[p * OH_NX + j] = t;
            }
    }
    for (i = 1; i < OH_NX; i++)
        for (j = 0; j < OH_NX; j++) {
            oh_real acc = Y[i * OH_NX + j];
            for (m = 0; m < i; m++)
                acc -= T[i * OH_NX + m] * Y[m * OH_NX + j];
            Y[i * OH_NX + j] = acc;
        }
    for (i = 5; i >= 0; i--) {
        oh_real inv = OH_R(1.0) / T[i * OH_NX + i];
        for (j = 0; j < OH_NX; j++) {
            oh_real acc = Y[i * OH_NX + j];
            for (m = i + 1; m < OH_NX; m++)
                acc -= T[i * OH_NX + m] * Y[m * OH_NX + j];
            Y[i * OH_NX + j] = acc * inv;
        }
    }
    return 1;
}

/* Largest eigenvalue of a symmetric 6x6 matrix by cyclic Jacobi (at most 50 sweeps). */
static oh_real jacobi_max_eig(const oh_real G[OH_NX * OH_NX], oh_real V[OH_NX * OH_NX])
{
    int i, j, k, p, q, sweep;
    oh_real lam;
    for (i = 0; i < OH_NX * OH_NX; i++)
        V[i] = G[i];
    for (sweep = 0; sweep < 50; sweep++) {
        oh_real off = 0, diag = 0;
        for (i = 0; i < OH_NX; i++) {
            diag += V[i * OH_NX + i] * V[i * OH_NX + i];
            for (j = i + 1; j < OH_NX; j++)
                off += V[i * OH_NX + j] * V[i * OH_NX + j];
        }
        if (off <= OH_EPSILON * OH_EPSILON * diag)
            break;
        for (p = 0; p < 5; p++)
            for (q = p + 1; q < OH_NX; q++) {
                oh_real apq = V[p * OH_NX + q], tau, t, c, s;
                if (apq == 0)
                    continue;
                tau = (V[q * OH_NX + q] - V[p * OH_NX + p]) / (OH_R(2.0) * apq);
                t = (tau >= 0 ? OH_R(1.0) : OH_R(-1.0)) /
                    (OH_FABS(tau) + OH_SQRT(OH_R(1.0) + tau * tau));
                c = OH_R(1.0) / OH_SQRT(OH_R(1.0) + t * t);
                s = t * c;
                for (k = 0; k < OH_NX; k++) {
                    oh_real akp = V[k * OH_NX + p], akq = V[k * OH_NX + q];
                    V[k * OH_NX + p] = c * akp - s * akq;
                    V[k * OH_NX + q] = s * akp + c * akq;
                }
                for (k = 0; k < OH_NX; k++) {
                    oh_real apk = V[p * OH_NX + k], aqk = V[q * OH_NX + k];
                    V[p * OH_NX + k] = c * apk - s * aqk;
                    V[q * OH_NX + k] = s * apk + c * aqk;
                }
            }
    }
    lam = V[0];
    for (i = 1; i < OH_NX; i++)
        if (V[i * OH_NX + i] > lam)
            lam = V[i * OH_NX + i];
    return lam;
}

oh_real oh_filter_theta_bound(oh_filter *f, const oh_real P[OH_NX * OH_NX])
{
    oh_real *ws = f->ws.tb;
    oh_real *Pinv = ws, *Mi = ws + 36, *T = ws + 72, *L = ws + 108, *G = ws + 144,
            *V = ws + 180, *Ieye = ws + 222;
    const oh_real *W = f->cfg.W;
    oh_real lam;
    int i, j, k;
    for (i = 0; i < OH_NX * OH_NX; i++)
        Ieye[i] = (i % 7 == 0) ? OH_R(1.0) : OH_R(0.0);
    if (!solve_cols6(P, Ieye, Pinv, T, f->ws.piv))
        return -1;
    for (i = 0; i < OH_NX * OH_NX; i++)
        Mi[i] = Pinv[i] + f->cfg.CtRiC[i];
    for (i = 0; i < OH_NX; i++)
        for (j = i + 1; j < OH_NX; j++) {
            oh_real a = OH_R(0.5) * (Mi[i * OH_NX + j] + Mi[j * OH_NX + i]);
            Mi[i * OH_NX + j] = a;
            Mi[j * OH_NX + i] = a;
        }
    if (!chol6(Mi, L))
        return -1;
    /* T = L^-1 W, then G = L^-1 T' = L^-1 W L^-T */
    for (j = 0; j < OH_NX; j++)
        for (i = 0; i < OH_NX; i++) {
            oh_real acc = W[i * OH_NX + j];
            for (k = 0; k < i; k++)
                acc -= L[i * OH_NX + k] * T[k * OH_NX + j];
            T[i * OH_NX + j] = acc / L[i * OH_NX + i];
        }
    for (j = 0; j < OH_NX; j++)
        for (i = 0; i < OH_NX; i++) {
            oh_real acc = T[j * OH_NX + i];
            for (k = 0; k < i; k++)
                acc -= L[i * OH_NX + k] * G[k * OH_NX + j];
            G[i * OH_NX + j] = acc / L[i * OH_NX + i];
        }
    for (i = 0; i < OH_NX; i++)
        for (j = i + 1; j < OH_NX; j++) {
            oh_real a = OH_R(0.5) * (G[i * OH_NX + j] + G[j * OH_NX + i]);
            G[i * OH_NX + j] = a;
            G[j * OH_NX + i] = a;
        }
    lam = jacobi_max_eig(G, V);
    if (lam <= 0)
        return OH_HUGE;
    return OH_R(1.0) / lam;
}

int oh_filter_update(oh_filter *f, const oh_real y[OH_NY])
{
    oh_filter_ws *w = &f->ws;
    const oh_filter_cfg *cfg = &f->cfg;
    const oh_real *Rinv = cfg->Rinv;
    oh_real *P = w->P, theta = cfg->theta;
    int i, j, k, a, b, warn = OH_OK;
    for (i = 0; i < OH_NX; i++)
        w->x_prior[i] = w->x[i];
    for (i = 0; i < OH_NX * OH_NX; i++)
        w->P_prior[i] = P[i];
    if (!oh_all_finite(y, OH_NY)) {
        for (i = 0; i < OH_NX; i++)
            w->x_post[i] = w->x[i];
        for (i = 0; i < OH_NX * OH_NX; i++)
            w->P_post[i] = P[i];
        return OH_ERR_NONFINITE;
    }
    for (i = 0; i < OH_NX * OH_NX; i++)
        w->CP[i] = 0;
    for (a = 0; a < OH_NY; a++) /* CP = C'R^-1C P: rows 0, 2, 4 */
        for (b = 0; b < OH_NY; b++) {
            oh_real r = Rinv[OH_NY * a + b];
            for (j = 0; j < OH_NX; j++)
                w->CP[(2 * a) * OH_NX + j] += r * P[(2 * b) * OH_NX + j];
        }
    if (theta > 0) {
        oh_real c = theta / REDUCE, nrm = 0;
        oh_matmul6(cfg->W, P, w->WP);
        /* sufficient: c |W P|_inf < 1 bounds the eigenvalues of P^1/2 W P^1/2 below
         * 1/c, so inv(P) - c W > 0 and M - c W > 0 */
        for (i = 0; i < OH_NX; i++) {
            oh_real acc = 0;
            for (j = 0; j < OH_NX; j++)
                acc += OH_FABS(w->WP[i * OH_NX + j]);
            if (acc > nrm)
                nrm = acc;
        }
        if (!(c * nrm < 1)) {
            /* exact: inv(P) + C'R^-1C - c W > 0 <=> P + P (C'R^-1C - c W) P > 0 */
            for (i = 0; i < OH_NX * OH_NX; i++)
                w->T[i] = w->CP[i] - c * w->WP[i];
            for (i = 0; i < OH_NX; i++) {
                for (j = 0; j < OH_NX; j++)
                    w->Mi[i * OH_NX + j] = P[i * OH_NX + j];
                for (k = 0; k < OH_NX; k++) {
                    oh_real pik = P[i * OH_NX + k];
                    for (j = 0; j < OH_NX; j++)
                        w->Mi[i * OH_NX + j] += pik * w->T[k * OH_NX + j];
                }
            }
            for (i = 0; i < OH_NX; i++)
                for (j = i + 1; j < OH_NX; j++)
                    w->Mi[j * OH_NX + i] = w->Mi[i * OH_NX + j];
            if (!oh_is_posdef(w->Mi, OH_NX, w->L)) {
                oh_real bound = oh_filter_theta_bound(f, P);
                if (!(bound > 0))
                    return OH_ERR_INFEASIBLE;
                if (bound < OH_HUGE) {
                    theta = REDUCE * bound;
                    w->reductions += 1;
                    warn = OH_WARN_THETA;
                }
            }
        }
        for (i = 0; i < OH_NX; i++)
            for (j = 0; j < OH_NX; j++)
                w->Mm[j * OH_NX + i] = ((i == j ? OH_R(1.0) : OH_R(0.0)) -
                                    theta * w->WP[i * OH_NX + j]) + w->CP[i * OH_NX + j];
    } else {
        for (i = 0; i < OH_NX; i++)
            for (j = 0; j < OH_NX; j++)
                w->Mm[j * OH_NX + i] = (i == j ? OH_R(1.0) : OH_R(0.0)) + w->CP[i * OH_NX + j];
    }
    /* Z = inv(M') P = (P inv(M))' */
    if (!solve_cols6(w->Mm, P, w->Z, w->T, w->piv))
        return OH_ERR_SINGULAR;
    w->theta_used = theta;
    for (i = 0; i < OH_NX * OH_NX; i++)
        w->P_upd[i] = w->P_prior[i];
    for (a = 0; a < OH_NY; a++)
        w->nu[a] = y[a] - w->x[2 * a];
    w->nu[2] = oh_wrap(w->nu[2]);
    for (i = 0; i < OH_NX; i++) {
        oh_real xi = w->x[i];
        for (a = 0; a < OH_NY; a++) {
            oh_real acc = 0;
            for (b = 0; b < OH_NY; b++)
                acc += w->Z[(2 * b) * OH_NX + i] * Rinv[OH_NY * b + a];
            w->K[i * 3 + a] = acc;
            xi += acc * w->nu[a];
        }
        w->x_post[i] = xi;
    }
    for (i = 0; i < OH_NX; i++)
        for (j = 0; j < OH_NX; j++)
            w->P_post[i * OH_NX + j] = OH_R(0.5) * (w->Z[j * OH_NX + i] + w->Z[i * OH_NX + j]);
    for (i = 0; i < OH_NX; i++)
        w->x[i] = w->x_post[i];
    for (i = 0; i < OH_NX * OH_NX; i++)
        P[i] = w->P_post[i];
    w->updates += 1;
    return warn;
}

int oh_filter_predict(oh_filter *f, const oh_real u[OH_NU])
{
    oh_filter_ws *w = &f->ws;
    const oh_filter_cfg *cfg = &f->cfg;
    oh_real *X = w->X7, *term = w->term, *tmp = w->tmp, *E = w->E, *F = w->F;
    oh_real dt = cfg->dt;
    int i, j, l;
    if (!oh_all_finite(u, OH_NU))
        return OH_ERR_NONFINITE;
    oh_linearise(&cfg->model, w->x, u, w->A, w->B);
    oh_dynamics(&cfg->model, w->x, u, 0, w->xd);
    if (cfg->zoh != 0) {
        oh_real norm = 0, big = 0;
        int s = 0, kk;
        for (j = 0; j < 7; j++) {
            oh_real acc = 0;
            for (i = 0; i < OH_NX; i++) {
                X[i * 7 + j] = (j < 6 ? w->A[i * OH_NX + j] : w->xd[i]) * dt;
                acc += OH_FABS(X[i * 7 + j]);
            }
            if (acc > norm)
                norm = acc;
        }
        while (norm > OH_R(0.5) && s < 64) {
            norm *= OH_R(0.5);
            s++;
        }
        if (s > 0) {
            oh_real scale = 1;
            for (i = 0; i < s; i++)
                scale *= 2;
            for (i = 0; i < 42; i++)
                X[i] = X[i] / scale;
        }
        for (i = 0; i < OH_NX; i++)
            for (j = 0; j < 7; j++) {
                term[i * 7 + j] = X[i * 7 + j];
                E[i * 7 + j] = (i == j ? OH_R(1.0) : OH_R(0.0)) + X[i * 7 + j];
                if (OH_FABS(X[i * 7 + j]) > big)
                    big = OH_FABS(X[i * 7 + j]);
            }
        for (kk = 2; big >= OH_R(1e-18) && kk <= TAYLOR; kk++) {
            oh_real inv_k = OH_R(1.0) / (oh_real)kk;
            for (i = 0; i < 42; i++)
                tmp[i] = 0;
            for (l = 0; l < OH_NX; l++)
                for (j = 0; j < 7; j++) {
                    oh_real xlj = X[l * 7 + j];
                    if (xlj != 0)
                        for (i = 0; i < OH_NX; i++)
                            tmp[i * 7 + j] += term[i * 7 + l] * xlj;
                }
            big = 0;
            for (i = 0; i < 42; i++) {
                oh_real v = tmp[i] * inv_k;
                term[i] = v;
                E[i] += v;
                if (OH_FABS(v) > big)
                    big = OH_FABS(v);
            }
        }
        for (; s > 0; s--) {
            for (i = 0; i < OH_NX; i++)
                for (j = 0; j < 7; j++) {
                    oh_real acc = 0;
                    for (l = 0; l < OH_NX; l++)
                        acc += E[i * 7 + l] * E[l * 7 + j];
                    if (j == 6)
                        acc += E[i * 7 + 6];
                    tmp[i * 7 + j] = acc;
                }
            for (i = 0; i < 42; i++)
                E[i] = tmp[i];
        }
        for (i = 0; i < OH_NX; i++) {
            for (j = 0; j < OH_NX; j++)
                F[i * OH_NX + j] = E[i * 7 + j];
            w->xn[i] = w->x[i] + E[i * 7 + 6];
        }
    } else {
        for (i = 0; i < OH_NX; i++) {
            for (j = 0; j < OH_NX; j++)
                F[i * OH_NX + j] = (i == j ? OH_R(1.0) : OH_R(0.0)) + w->A[i * OH_NX + j] * dt;
            w->xn[i] = w->x[i] + w->xd[i] * dt;
        }
    }
    if (cfg->extended != 0)
        oh_rk4(&cfg->model, w->x, u, 0, dt, (int)cfg->substeps, w->xn, w->rk);
    oh_matmul6(F, w->P, w->FP);
    for (i = 0; i < OH_NX; i++)
        for (j = i; j < OH_NX; j++) {
            oh_real acc = 0, v;
            for (l = 0; l < OH_NX; l++)
                acc += w->FP[i * OH_NX + l] * F[j * OH_NX + l];
            v = acc + cfg->Q[i * OH_NX + j];
            w->P[i * OH_NX + j] = v;
            w->P[j * OH_NX + i] = v;
        }
    for (i = 0; i < OH_NX; i++) {
        w->x[i] = w->xn[i];
        w->x_prior[i] = w->xn[i];
    }
    for (i = 0; i < OH_NX * OH_NX; i++)
        w->P_prior[i] = w->P[i];
    w->predicts += 1;
    return OH_OK;
}
