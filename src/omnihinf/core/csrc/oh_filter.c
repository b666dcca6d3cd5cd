/* The paper's H-infinity Kalman filter (eqs. (64)-(65)) measuring x, y, theta.
 *
 * Update, with M = I - theta W P^- + C'R^-1C P^-:
 *     P = P^- inv(M) (symmetrised),  K = P C' R^-1,  x = x^- + K wrap(y - C x^-).
 * theta is reduced to 0.1 theta_max for an update where inv(P^-) + C'R^-1C - 10 theta W
 * is not positive definite (theta_max = 1 / lambda_max(W, inv(P^-) + C'R^-1C)).
 * Prediction: F = e^{A dt} and the ZOH increment Gamma c from the 7x7 exponential of
 * [[A, c], [0, 0]] dt (scaling and squaring of the degree-12 Taylor series), or Euler;
 * x <- x + Gamma c (or RK4 of the model), P <- F P F' + Q.
 * The readable reference is omnihinf.estimators.HInfKalmanFilter (NumPy). */
#include <math.h>

#include "oh_core.h"

#define REDUCE OH_R(0.1)
#define TAYLOR 12
#ifdef OMNIHINF_FLOAT32
#define OH_HUGE OH_R(1e30)
#else
#define OH_HUGE 1e300
#endif

static int chol6(const oh_real X[36], oh_real L[36])
{
    int i, j, k;
    for (j = 0; j < 6; j++) {
        oh_real acc = X[j * 6 + j];
        for (i = 0; i < j; i++)
            L[i * 6 + j] = 0;
        for (k = 0; k < j; k++)
            acc -= L[j * 6 + k] * L[j * 6 + k];
        if (!(acc > 0))
            return 0;
        L[j * 6 + j] = OH_SQRT(acc);
        for (i = j + 1; i < 6; i++) {
            oh_real t = X[i * 6 + j];
            for (k = 0; k < j; k++)
                t -= L[i * 6 + k] * L[j * 6 + k];
            L[i * 6 + j] = t / L[j * 6 + j];
        }
    }
    return 1;
}

/* Y = inv(X) B (6x6) by LU with partial pivoting; T: scratch. */
static int solve_cols6(const oh_real X[36], const oh_real B[36], oh_real Y[36],
                       oh_real T[36], int piv[6])
{
    int i, j, k, m;
    for (i = 0; i < 36; i++)
        T[i] = X[i];
    if (!oh_lu_factor(T, 6, piv))
        return 0;
    for (i = 0; i < 36; i++)
        Y[i] = B[i];
    for (k = 0; k < 6; k++) {
        int p = piv[k];
        if (p != k)
            for (j = 0; j < 6; j++) {
                oh_real t = Y[k * 6 + j];
                Y[k * 6 + j] = Y[p * 6 + j];
                Y[p * 6 + j] = t;
            }
    }
    for (i = 1; i < 6; i++)
        for (j = 0; j < 6; j++) {
            oh_real acc = Y[i * 6 + j];
            for (m = 0; m < i; m++)
                acc -= T[i * 6 + m] * Y[m * 6 + j];
            Y[i * 6 + j] = acc;
        }
    for (i = 5; i >= 0; i--) {
        oh_real inv = OH_R(1.0) / T[i * 6 + i];
        for (j = 0; j < 6; j++) {
            oh_real acc = Y[i * 6 + j];
            for (m = i + 1; m < 6; m++)
                acc -= T[i * 6 + m] * Y[m * 6 + j];
            Y[i * 6 + j] = acc * inv;
        }
    }
    return 1;
}

/* Largest eigenvalue of a symmetric 6x6 matrix by cyclic Jacobi (at most 50 sweeps). */
static oh_real jacobi_max_eig(const oh_real G[36], oh_real V[36])
{
    int i, j, k, p, q, sweep;
    oh_real lam;
    for (i = 0; i < 36; i++)
        V[i] = G[i];
    for (sweep = 0; sweep < 50; sweep++) {
        oh_real off = 0, diag = 0;
        for (i = 0; i < 6; i++) {
            diag += V[i * 6 + i] * V[i * 6 + i];
            for (j = i + 1; j < 6; j++)
                off += V[i * 6 + j] * V[i * 6 + j];
        }
        if (off <= OH_EPSILON * OH_EPSILON * diag)
            break;
        for (p = 0; p < 5; p++)
            for (q = p + 1; q < 6; q++) {
                oh_real apq = V[p * 6 + q], tau, t, c, s;
                if (apq == 0)
                    continue;
                tau = (V[q * 6 + q] - V[p * 6 + p]) / (OH_R(2.0) * apq);
                t = (tau >= 0 ? OH_R(1.0) : OH_R(-1.0)) /
                    (OH_FABS(tau) + OH_SQRT(OH_R(1.0) + tau * tau));
                c = OH_R(1.0) / OH_SQRT(OH_R(1.0) + t * t);
                s = t * c;
                for (k = 0; k < 6; k++) {
                    oh_real akp = V[k * 6 + p], akq = V[k * 6 + q];
                    V[k * 6 + p] = c * akp - s * akq;
                    V[k * 6 + q] = s * akp + c * akq;
                }
                for (k = 0; k < 6; k++) {
                    oh_real apk = V[p * 6 + k], aqk = V[q * 6 + k];
                    V[p * 6 + k] = c * apk - s * aqk;
                    V[q * 6 + k] = s * apk + c * aqk;
                }
            }
    }
    lam = V[0];
    for (i = 1; i < 6; i++)
        if (V[i * 6 + i] > lam)
            lam = V[i * 6 + i];
    return lam;
}

oh_real oh_filter_theta_bound(oh_filter *f, const oh_real P[36])
{
    oh_real *ws = f->ws.tb;
    oh_real *Pinv = ws, *Mi = ws + 36, *T = ws + 72, *L = ws + 108, *G = ws + 144,
            *V = ws + 180, *Ieye = ws + 222;
    const oh_real *W = f->cfg.W;
    oh_real lam;
    int i, j, k;
    for (i = 0; i < 36; i++)
        Ieye[i] = (i % 7 == 0) ? OH_R(1.0) : OH_R(0.0);
    if (!solve_cols6(P, Ieye, Pinv, T, f->ws.piv))
        return -1;
    for (i = 0; i < 36; i++)
        Mi[i] = Pinv[i] + f->cfg.CtRiC[i];
    for (i = 0; i < 6; i++)
        for (j = i + 1; j < 6; j++) {
            oh_real a = OH_R(0.5) * (Mi[i * 6 + j] + Mi[j * 6 + i]);
            Mi[i * 6 + j] = a;
            Mi[j * 6 + i] = a;
        }
    if (!chol6(Mi, L))
        return -1;
    /* T = L^-1 W, then G = L^-1 T' = L^-1 W L^-T */
    for (j = 0; j < 6; j++)
        for (i = 0; i < 6; i++) {
            oh_real acc = W[i * 6 + j];
            for (k = 0; k < i; k++)
                acc -= L[i * 6 + k] * T[k * 6 + j];
            T[i * 6 + j] = acc / L[i * 6 + i];
        }
    for (j = 0; j < 6; j++)
        for (i = 0; i < 6; i++) {
            oh_real acc = T[j * 6 + i];
            for (k = 0; k < i; k++)
                acc -= L[i * 6 + k] * G[k * 6 + j];
            G[i * 6 + j] = acc / L[i * 6 + i];
        }
    for (i = 0; i < 6; i++)
        for (j = i + 1; j < 6; j++) {
            oh_real a = OH_R(0.5) * (G[i * 6 + j] + G[j * 6 + i]);
            G[i * 6 + j] = a;
            G[j * 6 + i] = a;
        }
    lam = jacobi_max_eig(G, V);
    if (lam <= 0)
        return OH_HUGE;
    return OH_R(1.0) / lam;
}

int oh_filter_update(oh_filter *f, const oh_real y[3])
{
    oh_filter_ws *w = &f->ws;
    const oh_filter_cfg *cfg = &f->cfg;
    const oh_real *Rinv = cfg->Rinv;
    oh_real *P = w->P, theta = cfg->theta;
    int i, j, k, a, b, warn = OH_OK;
    for (i = 0; i < 6; i++)
        w->x_prior[i] = w->x[i];
    for (i = 0; i < 36; i++)
        w->P_prior[i] = P[i];
    if (!oh_all_finite(y, 3)) {
        for (i = 0; i < 6; i++)
            w->x_post[i] = w->x[i];
        for (i = 0; i < 36; i++)
            w->P_post[i] = P[i];
        return OH_ERR_NONFINITE;
    }
    for (i = 0; i < 36; i++)
        w->CP[i] = 0;
    for (a = 0; a < 3; a++) /* CP = C'R^-1C P: rows 0, 2, 4 */
        for (b = 0; b < 3; b++) {
            oh_real r = Rinv[3 * a + b];
            for (j = 0; j < 6; j++)
                w->CP[(2 * a) * 6 + j] += r * P[(2 * b) * 6 + j];
        }
    if (theta > 0) {
        oh_real c = theta / REDUCE, nrm = 0;
        oh_matmul6(cfg->W, P, w->WP);
        /* sufficient: c |W P|_inf < 1 bounds the eigenvalues of P^1/2 W P^1/2 below
         * 1/c, so inv(P) - c W > 0 and M - c W > 0 */
        for (i = 0; i < 6; i++) {
            oh_real acc = 0;
            for (j = 0; j < 6; j++)
                acc += OH_FABS(w->WP[i * 6 + j]);
            if (acc > nrm)
                nrm = acc;
        }
        if (!(c * nrm < 1)) {
            /* exact: inv(P) + C'R^-1C - c W > 0 <=> P + P (C'R^-1C - c W) P > 0 */
            for (i = 0; i < 36; i++)
                w->T[i] = w->CP[i] - c * w->WP[i];
            for (i = 0; i < 6; i++) {
                for (j = 0; j < 6; j++)
                    w->Mi[i * 6 + j] = P[i * 6 + j];
                for (k = 0; k < 6; k++) {
                    oh_real pik = P[i * 6 + k];
                    for (j = 0; j < 6; j++)
                        w->Mi[i * 6 + j] += pik * w->T[k * 6 + j];
                }
            }
            for (i = 0; i < 6; i++)
                for (j = i + 1; j < 6; j++)
                    w->Mi[j * 6 + i] = w->Mi[i * 6 + j];
            if (!oh_is_posdef(w->Mi, 6, w->L)) {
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
        for (i = 0; i < 6; i++)
            for (j = 0; j < 6; j++)
                w->Mm[j * 6 + i] = ((i == j ? OH_R(1.0) : OH_R(0.0)) -
                                    theta * w->WP[i * 6 + j]) + w->CP[i * 6 + j];
    } else {
        for (i = 0; i < 6; i++)
            for (j = 0; j < 6; j++)
                w->Mm[j * 6 + i] = (i == j ? OH_R(1.0) : OH_R(0.0)) + w->CP[i * 6 + j];
    }
    /* Z = inv(M') P = (P inv(M))' */
    if (!solve_cols6(w->Mm, P, w->Z, w->T, w->piv))
        return OH_ERR_SINGULAR;
    w->theta_used = theta;
    for (i = 0; i < 36; i++)
        w->P_upd[i] = w->P_prior[i];
    for (a = 0; a < 3; a++)
        w->nu[a] = y[a] - w->x[2 * a];
    w->nu[2] = oh_wrap(w->nu[2]);
    for (i = 0; i < 6; i++) {
        oh_real xi = w->x[i];
        for (a = 0; a < 3; a++) {
            oh_real acc = 0;
            for (b = 0; b < 3; b++)
                acc += w->Z[(2 * b) * 6 + i] * Rinv[3 * b + a];
            w->K[i * 3 + a] = acc;
            xi += acc * w->nu[a];
        }
        w->x_post[i] = xi;
    }
    for (i = 0; i < 6; i++)
        for (j = 0; j < 6; j++)
            w->P_post[i * 6 + j] = OH_R(0.5) * (w->Z[j * 6 + i] + w->Z[i * 6 + j]);
    for (i = 0; i < 6; i++)
        w->x[i] = w->x_post[i];
    for (i = 0; i < 36; i++)
        P[i] = w->P_post[i];
    w->updates += 1;
    return warn;
}

int oh_filter_predict(oh_filter *f, const oh_real u[4])
{
    oh_filter_ws *w = &f->ws;
    const oh_filter_cfg *cfg = &f->cfg;
    oh_real *X = w->X7, *term = w->term, *tmp = w->tmp, *E = w->E, *F = w->F;
    oh_real dt = cfg->dt;
    int i, j, l;
    if (!oh_all_finite(u, 4))
        return OH_ERR_NONFINITE;
    oh_linearise(&cfg->model, w->x, u, w->A, w->B);
    oh_dynamics(&cfg->model, w->x, u, 0, w->xd);
    if (cfg->zoh != 0) {
        oh_real norm = 0, big = 0;
        int s = 0, kk;
        for (j = 0; j < 7; j++) {
            oh_real acc = 0;
            for (i = 0; i < 6; i++) {
                X[i * 7 + j] = (j < 6 ? w->A[i * 6 + j] : w->xd[i]) * dt;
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
        for (i = 0; i < 6; i++)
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
            for (l = 0; l < 6; l++)
                for (j = 0; j < 7; j++) {
                    oh_real xlj = X[l * 7 + j];
                    if (xlj != 0)
                        for (i = 0; i < 6; i++)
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
            for (i = 0; i < 6; i++)
                for (j = 0; j < 7; j++) {
                    oh_real acc = 0;
                    for (l = 0; l < 6; l++)
                        acc += E[i * 7 + l] * E[l * 7 + j];
                    if (j == 6)
                        acc += E[i * 7 + 6];
                    tmp[i * 7 + j] = acc;
                }
            for (i = 0; i < 42; i++)
                E[i] = tmp[i];
        }
        for (i = 0; i < 6; i++) {
            for (j = 0; j < 6; j++)
                F[i * 6 + j] = E[i * 7 + j];
            w->xn[i] = w->x[i] + E[i * 7 + 6];
        }
    } else {
        for (i = 0; i < 6; i++) {
            for (j = 0; j < 6; j++)
                F[i * 6 + j] = (i == j ? OH_R(1.0) : OH_R(0.0)) + w->A[i * 6 + j] * dt;
            w->xn[i] = w->x[i] + w->xd[i] * dt;
        }
    }
    if (cfg->extended != 0)
        oh_rk4(&cfg->model, w->x, u, 0, dt, (int)cfg->substeps, w->xn, w->rk);
    oh_matmul6(F, w->P, w->FP);
    for (i = 0; i < 6; i++)
        for (j = i; j < 6; j++) {
            oh_real acc = 0, v;
            for (l = 0; l < 6; l++)
                acc += w->FP[i * 6 + l] * F[j * 6 + l];
            v = acc + cfg->Q[i * 6 + j];
            w->P[i * 6 + j] = v;
            w->P[j * 6 + i] = v;
        }
    for (i = 0; i < 6; i++) {
        w->x[i] = w->xn[i];
        w->x_prior[i] = w->xn[i];
    }
    for (i = 0; i < 36; i++)
        w->P_prior[i] = w->P[i];
    w->predicts += 1;
    return OH_OK;
}
