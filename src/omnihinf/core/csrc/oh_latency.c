/* Latency: late measurements in the H-infinity KF, the drive's dead time and lag, Hermite
 * interpolation of the state history (see oh_latency.h). The readable reference is
 * omnihinf.sim.latency and the late update of omnihinf.estimation.filters. */
#include <math.h>

#include "oh_latency.h"

#define TOL OH_R(1e-9)

int oh_filter_predict_h(oh_filter *f, const oh_real u[OH_NU], oh_real h)
{
    oh_real dt = f->cfg.dt, Q[OH_NX * OH_NX], ratio = h / f->cfg.dt;
    int i, st, n = f->ws.predicts;
    if (OH_FABS(h - dt) <= TOL * dt) {
        st = oh_filter_predict(f, u);
        f->ws.predicts = n;
        return st;
    }
    for (i = 0; i < OH_NX * OH_NX; i++) {
        Q[i] = f->cfg.Q[i];
        f->cfg.Q[i] = Q[i] * ratio;
    }
    f->cfg.dt = h;
    st = oh_filter_predict(f, u);
    f->cfg.dt = dt;
    for (i = 0; i < OH_NX * OH_NX; i++)
        f->cfg.Q[i] = Q[i];
    f->ws.predicts = n;
    return st;
}

static void copy(oh_real *dst, const oh_real *src, int n)
{
    int i;
    for (i = 0; i < n; i++)
        dst[i] = src[i];
}

void oh_late_reset(oh_late *L, const oh_filter *f)
{
    int i;
    for (i = 0; i < OH_LAT_N * OH_NU; i++)
        L->u[i] = 0;
    copy(L->xa, f->ws.x, 6);
    copy(L->Pa, f->ws.P, 36);
    L->ta = L->k = L->k0 = 0;
    L->late = L->dropped_old = L->dropped_order = L->missing = L->repredicts = 0;
}

/* Predict the filter's present x, P from t0 to t1 with the stored inputs (t0 >= k0 dt). */
static int propagate(oh_late *L, oh_filter *f, oh_real t0, oh_real t1)
{
    oh_real dt = f->cfg.dt, tol = TOL * dt, t = t0;
    int pieces = 0, st = OH_OK;
    while (t < t1 - tol && pieces <= OH_LAT_N + 1) {
        long j = (long)(t / dt + OH_R(1e-9)); /* t >= 0: truncation is floor */
        oh_real end = (oh_real)(j + 1) * dt;
        if (end > t1)
            end = t1;
        st = oh_filter_predict_h(f, L->u + 4 * (j % OH_LAT_N), end - t);
        L->repredicts += 1;
        t = end;
        pieces++;
    }
    return st;
}

int oh_late_predict(oh_late *L, oh_filter *f, const oh_real u[OH_NU])
{
    oh_real dt = f->cfg.dt;
    long k = (long)L->k, k0 = (long)L->k0;
    int st = oh_filter_predict(f, u), a;
    if (k - k0 == OH_LAT_N) {
        oh_real end = (oh_real)(k0 + 1) * dt;
        if (L->ta < end - TOL * dt) { /* no measurement for the whole history */
            oh_filter_ws *w = &f->ws;
            oh_real sx[OH_NX], sP[OH_NX * OH_NX], sxp[OH_NX], sPp[OH_NX * OH_NX], sF[OH_NX * OH_NX];
            copy(sx, w->x, 6);
            copy(sP, w->P, 36);
            copy(sxp, w->x_prior, 6);
            copy(sPp, w->P_prior, 36);
            copy(sF, w->F, 36);
            copy(w->x, L->xa, 6);
            copy(w->P, L->Pa, 36);
            oh_filter_predict_h(f, L->u + 4 * (k0 % OH_LAT_N), end - L->ta);
            L->repredicts += 1;
            copy(L->xa, w->x, 6);
            copy(L->Pa, w->P, 36);
            L->ta = end;
            copy(w->x, sx, 6);
            copy(w->P, sP, 36);
            copy(w->x_prior, sxp, 6);
            copy(w->P_prior, sPp, 36);
            copy(w->F, sF, 36);
        }
        L->k0 = (oh_real)(k0 + 1);
    }
    for (a = 0; a < OH_NU; a++)
        L->u[4 * (k % OH_LAT_N) + a] = u[a];
    L->k = (oh_real)(k + 1);
    return st;
}

int oh_late_update(oh_late *L, oh_filter *f, const oh_real y[OH_NY], oh_real age)
{
    oh_real dt = f->cfg.dt, tol = TOL * dt, tnow = L->k * dt, tm;
    int st;
    if (age == 0) {
        st = oh_filter_update(f, y);
        if (st >= 0) {
            copy(L->xa, f->ws.x, 6);
            copy(L->Pa, f->ws.P, 36);
            L->ta = tnow;
        }
        return st;
    }
    if (!oh_all_finite(y, OH_NY)) {
        L->missing += 1;
        return OH_LATE_MISSING;
    }
    tm = tnow - age;
    if (!(age <= (oh_real)OH_LAT_N * dt) || tm < L->k0 * dt - tol) {
        L->dropped_old += 1;
        return OH_LATE_DROPPED_OLD;
    }
    if (tm < L->ta - tol) {
        L->dropped_order += 1;
        return OH_LATE_DROPPED_ORDER;
    }
    copy(f->ws.x, L->xa, 6);
    copy(f->ws.P, L->Pa, 36);
    propagate(L, f, L->ta, tm);
    st = oh_filter_update(f, y);
    if (st >= 0) {
        copy(L->xa, f->ws.x, 6);
        copy(L->Pa, f->ws.P, 36);
        L->late += 1;
    }
    if (tm > L->ta)
        L->ta = tm;
    propagate(L, f, L->ta, tnow);
    return st;
}

/* ------------------------------------------------------------------ actuator */
void oh_act_reset(oh_actuator *a, oh_real delay, oh_real lag)
{
    int i;
    a->delay = delay;
    a->lag = lag;
    for (i = 0; i < OH_NU; i++)
        a->ua[i] = a->cur[i] = 0;
    a->head = a->count = 0;
}

int oh_act_command(oh_actuator *a, oh_real t, const oh_real u[OH_NU])
{
    long n = (long)a->count, idx;
    int i;
    if (n >= OH_LAT_N)
        return OH_ERR_NONFINITE;
    idx = ((long)a->head + n) % OH_LAT_N;
    a->tsw[idx] = t + a->delay;
    for (i = 0; i < OH_NU; i++)
        a->cmd[4 * idx + i] = u[i];
    a->count = (oh_real)(n + 1);
    return OH_OK;
}

static void pop_due(oh_actuator *a, oh_real t, oh_real tol)
{
    while (a->count > 0) {
        long h = (long)a->head;
        int i;
        if (!(a->tsw[h] <= t + tol))
            break;
        for (i = 0; i < OH_NU; i++)
            a->cur[i] = a->cmd[4 * h + i];
        a->head = (oh_real)((h + 1) % OH_LAT_N);
        a->count -= 1;
    }
}

static void piece(oh_actuator *a, oh_real length, const oh_model *m, oh_real x[OH_NX],
                  const oh_real *ext, int substeps, oh_real rk[30], oh_real acc[OH_NU])
{
    oh_real tau = a->lag, ls, mt[OH_NU];
    int n = 1, s, i;
    if (tau > 0) {
        oh_real q = OH_R(4.0) * length / tau - OH_R(1e-9);
        n = q > 0 ? (int)q : 0;
        if ((oh_real)n < q) /* ceil */
            n++;
        if (n < 1)
            n = 1;
        if (n > 8)
            n = 8;
    }
    ls = length / (oh_real)n;
    for (s = 0; s < n; s++) {
        if (tau > 0) {
            oh_real e = OH_EXP(-ls / tau), fm = tau * (OH_R(1.0) - e) / ls;
            for (i = 0; i < OH_NU; i++) {
                oh_real c = a->cur[i];
                mt[i] = c + (a->ua[i] - c) * fm;
                a->ua[i] = c + (a->ua[i] - c) * e;
            }
        } else {
            for (i = 0; i < OH_NU; i++)
                mt[i] = a->ua[i] = a->cur[i];
        }
        if (m != 0)
            oh_rk4(m, x, mt, ext, ls, substeps, x, rk);
        for (i = 0; i < OH_NU; i++)
            acc[i] += mt[i] * ls;
    }
}

void oh_act_advance(oh_actuator *a, oh_real t, oh_real h, const oh_model *m, oh_real x[OH_NX],
                    const oh_real *ext, int substeps, oh_real rk[30], oh_real mean[OH_NU])
{
    oh_real tol = TOL * (h > OH_R(1e-12) ? h : OH_R(1e-12)), s = t, end = t + h;
    oh_real acc[OH_NU] = {0, 0, 0, 0};
    int i, guard = 0;
    pop_due(a, t, tol);
    while (s < end - tol && guard <= OH_LAT_N) {
        oh_real nxt = end;
        if (a->count > 0 && a->tsw[(long)a->head] < end - tol)
            nxt = a->tsw[(long)a->head];
        piece(a, nxt - s, m, x, ext, substeps, rk, acc);
        s = nxt;
        pop_due(a, s, tol);
        guard++;
    }
    for (i = 0; i < OH_NU; i++)
        mean[i] = acc[i] / h;
}

void oh_hermite(oh_real T0, const oh_real x0[OH_NX], oh_real T1, const oh_real x1[OH_NX], oh_real T,
                oh_real out[OH_NX])
{
    oh_real h = T1 - T0, s = (T - T0) / h, s2 = s * s, s3 = s * s * s;
    oh_real h00 = 2 * s3 - 3 * s2 + 1, h10 = s3 - 2 * s2 + s, h01 = -2 * s3 + 3 * s2;
    oh_real h11 = s3 - s2;
    int i;
    for (i = 0; i < OH_NX; i++)
        out[i] = x0[i] + s * (x1[i] - x0[i]);
    for (i = 0; i < OH_NX; i += 2)
        out[i] = h00 * x0[i] + h10 * h * x0[i + 1] + h01 * x1[i] + h11 * h * x1[i + 1];
}
