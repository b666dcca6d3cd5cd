/* The closed loop of N robots (see oh_loop.h). */
#if !defined(_WIN32) && !defined(_POSIX_C_SOURCE)
#define _POSIX_C_SOURCE 199309L
#endif
#include <math.h>

#include "oh_loop.h"

#if defined(_WIN32)
#include <windows.h>
static double now_s(void)
{
    LARGE_INTEGER f, c;
    QueryPerformanceFrequency(&f);
    QueryPerformanceCounter(&c);
    return (double)c.QuadPart / (double)f.QuadPart;
}
#else
#include <time.h>
static double now_s(void)
{
    struct timespec ts;
    clock_gettime(CLOCK_MONOTONIC, &ts);
    return (double)ts.tv_sec + 1e-9 * (double)ts.tv_nsec;
}
#endif

/* After a controller step: count its iterations, clip u to the actuator limit (the
 * command before the clip and the clipped torque stored where asked), tell the controller
 * the torque applied, store the estimate it acted on. Shared by both loop steps. */
static void applied_step(oh_robot *rb, oh_real u[OH_NU], long n, long k, long K, int store_all,
                         int store_x, oh_real *Us, oh_real *Xhs, oh_real *Ucs)
{
    int a, i;
    rb->iters += rb->ctrl.ws.stats.last_iters;
    for (a = 0; a < OH_NU; a++) {
        oh_real ua = u[a];
        if (store_all)
            Ucs[(n * K + k) * OH_NU + a] = ua;
        if (ua > rb->lim)
            ua = rb->lim;
        else if (ua < -rb->lim)
            ua = -rb->lim;
        u[a] = ua;
        if (store_x)
            Us[(n * K + k) * OH_NU + a] = ua;
    }
    oh_ctrl_applied(&rb->ctrl, u);
    if (store_all)
        for (i = 0; i < OH_NX; i++)
            Xhs[(n * K + k) * OH_NX + i] = rb->xh[i];
}

static void robot_steps(oh_robot *rb, long n, long k_end, long k_noise, long m_noise,
                        const long long *opts, oh_real dt, const oh_real *xref, long K,
                        const oh_real *dnoise, const oh_real *snoise, oh_real *Xs,
                        oh_real *Us, oh_real *Xhs, oh_real *Ucs, oh_real *Ys, oh_real *Ts)
{
    long k = (long)rb->kpos;
    int has_dist = opts[OH_OPT_DIST] != 0, has_sensor = opts[OH_OPT_SENSOR] != 0;
    int has_filter = opts[OH_OPT_FILTER] != 0, store_x = opts[OH_OPT_STORE_X] != 0;
    int store_all = opts[OH_OPT_STORE_ALL] != 0, timing = opts[OH_OPT_TIMING] != 0;
    int substeps = (int)opts[OH_OPT_SUBSTEPS], i, a;
    oh_real u[OH_NU];
    if (!has_dist)
        for (i = 0; i < OH_NX; i++)
            rb->ext[i] = rb->ext0[i];
    for (; k < k_end; k++) {
        const oh_real *xr = xref + 6 * k;
        long j = k - k_noise;
        int st;
        if (store_x)
            for (i = 0; i < OH_NX; i++)
                Xs[(n * K + k) * OH_NX + i] = rb->x[i];
        if (has_sensor) {
            const oh_real *sn = snoise + (n * m_noise + j) * OH_NY;
            for (a = 0; a < OH_NY; a++)
                rb->y[a] = rb->x[2 * a] + rb->sstd[a] * sn[a];
            rb->y[2] = oh_wrap(rb->y[2]);
            if (store_all)
                for (a = 0; a < OH_NY; a++)
                    Ys[(n * K + k) * OH_NY + a] = rb->y[a];
        }
        if (has_filter) {
            oh_filter_update(&rb->filt, rb->y);
            for (i = 0; i < OH_NX; i++)
                rb->xh[i] = rb->filt.ws.x_post[i];
        } else {
            for (i = 0; i < OH_NX; i++)
                rb->xh[i] = rb->x[i];
        }
        for (i = 0; i < OH_NX; i++) {
            oh_real e = rb->x[i] - xr[i];
            if (i == 4)
                e = oh_wrap(e);
            rb->sq[i] += e * e;
        }
        if (timing) {
            double t0 = now_s();
            st = oh_ctrl_step(&rb->ctrl, rb->xh, xr, u);
            Ts[n * K + k] = (oh_real)(now_s() - t0);
        } else {
            st = oh_ctrl_step(&rb->ctrl, rb->xh, xr, u);
        }
        if (st == OH_ERR_NO_GAIN) {
            rb->status = OH_LOOP_NO_GAIN;
            rb->kpos = (oh_real)k;
            return;
        }
        applied_step(rb, u, n, k, K, store_all, store_x, Us, Xhs, Ucs);
        if (has_filter)
            oh_filter_predict(&rb->filt, u);
        if (has_dist) {
            const oh_real *dn = dnoise + (n * m_noise + j) * 3;
            rb->ext[0] = 0;
            rb->ext[1] = (rb->dist[0] * dn[0]) / rb->plant.M;
            rb->ext[2] = 0;
            rb->ext[3] = (rb->dist[1] * dn[1]) / rb->plant.M;
            rb->ext[4] = 0;
            rb->ext[5] = (rb->dist[2] * dn[2]) / rb->plant.J;
        }
        oh_rk4(&rb->plant, rb->x, u, rb->ext, dt, substeps, rb->xn, rb->rk);
        for (i = 0; i < OH_NX; i++)
            rb->x[i] = rb->xn[i];
        if (!oh_all_finite(rb->xn, OH_NX)) {
            rb->status = OH_LOOP_DIVERGED;
            rb->kpos = (oh_real)k;
            return;
        }
    }
    rb->kpos = (oh_real)k;
}

void oh_robot_latency_reset(oh_robot *rb, oh_real act_delay, oh_real act_lag,
                            oh_real assumed_delay, oh_real assumed_lag)
{
    rb->hist_n = rb->hist_head = 0;
    rb->lat_delta = 0;
    oh_late_reset(&rb->late, &rb->filt);
    oh_act_reset(&rb->act, act_delay, act_lag);
    oh_act_reset(&rb->actm, assumed_delay, assumed_lag);
}

/* The state at the true instant T from the history (the oldest state before it). */
static void history_at(const oh_robot *rb, oh_real T, oh_real out[OH_NX])
{
    long n = (long)rb->hist_n, h0 = (long)rb->hist_head, j = n - 1, i;
    const oh_real *x0 = rb->hX + 6 * h0;
    if (T <= rb->hT[h0]) {
        for (i = 0; i < OH_NX; i++)
            out[i] = x0[i];
        return;
    }
    while (j > 0 && rb->hT[(h0 + j - 1) % OH_LAT_N] > T)
        j--;
    if (j == 0) {
        for (i = 0; i < OH_NX; i++)
            out[i] = x0[i];
        return;
    }
    {
        long a = (h0 + j - 1) % OH_LAT_N, b = (h0 + j) % OH_LAT_N;
        oh_real Tc = T < rb->hT[b] ? T : rb->hT[b];
        oh_hermite(rb->hT[a], rb->hX + 6 * a, rb->hT[b], rb->hX + 6 * b, Tc, out);
    }
}

static void history_push(oh_robot *rb, oh_real T, const oh_real x[OH_NX])
{
    long n = (long)rb->hist_n, slot;
    int i;
    if (n == OH_LAT_N) {
        slot = (long)rb->hist_head;
        rb->hist_head = (oh_real)((slot + 1) % OH_LAT_N);
    } else {
        slot = ((long)rb->hist_head + n) % OH_LAT_N;
        rb->hist_n = (oh_real)(n + 1);
    }
    rb->hT[slot] = T;
    for (i = 0; i < OH_NX; i++)
        rb->hX[6 * slot + i] = x[i];
}

/* One step of the loop with latency (see oh_loop.h); returns 0 or a loop status. */
static int latency_step(oh_robot *rb, long n, long k, long j, long m_noise,
                        const long long *opts, oh_real dt, const oh_real *xr,
                        const oh_real *xrc, long K, const oh_real *dnoise,
                        const oh_real *snoise, const oh_real *jnoise, oh_real *Xs,
                        oh_real *Us, oh_real *Xhs, oh_real *Ucs, oh_real *Ys, oh_real *Ts)
{
    int has_dist = opts[OH_OPT_DIST] != 0, has_sensor = opts[OH_OPT_SENSOR] != 0;
    int has_filter = opts[OH_OPT_FILTER] != 0, store_x = opts[OH_OPT_STORE_X] != 0;
    int store_all = opts[OH_OPT_STORE_ALL] != 0, timing = opts[OH_OPT_TIMING] != 0;
    int substeps = (int)opts[OH_OPT_SUBSTEPS], i, a, st;
    oh_real u[OH_NU], tk = (oh_real)k * dt, T = tk + rb->lat_delta, h = dt;
    if (store_x)
        for (i = 0; i < OH_NX; i++)
            Xs[(n * K + k) * OH_NX + i] = rb->x[i];
    history_push(rb, T, rb->x);
    if (has_sensor) {
        const oh_real *sn = snoise + (n * m_noise + j) * OH_NY;
        if (rb->lat_md > 0)
            history_at(rb, T - rb->lat_md, rb->xs);
        else
            for (i = 0; i < OH_NX; i++)
                rb->xs[i] = rb->x[i];
        for (a = 0; a < OH_NY; a++)
            rb->y[a] = rb->xs[2 * a] + rb->sstd[a] * sn[a];
        rb->y[2] = oh_wrap(rb->y[2]);
        if (store_all)
            for (a = 0; a < OH_NY; a++)
                Ys[(n * K + k) * OH_NY + a] = rb->y[a];
    }
    if (has_filter) {
        oh_late_update(&rb->late, &rb->filt, rb->y, rb->lat_age);
        for (i = 0; i < OH_NX; i++)
            rb->xh[i] = rb->lat_age > 0 ? rb->filt.ws.x[i] : rb->filt.ws.x_post[i];
    } else {
        for (i = 0; i < OH_NX; i++)
            rb->xh[i] = rb->x[i];
    }
    for (i = 0; i < OH_NX; i++) {
        oh_real e = rb->x[i] - xr[i];
        if (i == 4)
            e = oh_wrap(e);
        rb->sq[i] += e * e;
    }
    for (i = 0; i < OH_NX; i++)
        rb->xc[i] = rb->xh[i];
    if (rb->lat_horizon > 0) {
        rb->actp = rb->actm;
        oh_act_advance(&rb->actp, tk, rb->lat_horizon, &rb->ctrl.cfg.model, rb->xc, 0, 2,
                       rb->rk2, rb->um);
    } else {
        xrc = xr;
    }
    if (timing) {
        double t0 = now_s();
        st = oh_ctrl_step(&rb->ctrl, rb->xc, xrc, u);
        Ts[n * K + k] = (oh_real)(now_s() - t0);
    } else {
        st = oh_ctrl_step(&rb->ctrl, rb->xc, xrc, u);
    }
    if (st == OH_ERR_NO_GAIN)
        return OH_LOOP_NO_GAIN;
    applied_step(rb, u, n, k, K, store_all, store_x, Us, Xhs, Ucs);
    oh_act_command(&rb->act, T, u);
    oh_act_command(&rb->actm, tk, u);
    oh_act_advance(&rb->actm, tk, dt, 0, 0, 0, 1, rb->rk2, rb->um);
    if (has_filter)
        oh_late_predict(&rb->late, &rb->filt, rb->lat_comp != 0 ? rb->um : u);
    if (has_dist) {
        const oh_real *dn = dnoise + (n * m_noise + j) * 3;
        rb->ext[0] = 0;
        rb->ext[1] = (rb->dist[0] * dn[0]) / rb->plant.M;
        rb->ext[2] = 0;
        rb->ext[3] = (rb->dist[1] * dn[1]) / rb->plant.M;
        rb->ext[4] = 0;
        rb->ext[5] = (rb->dist[2] * dn[2]) / rb->plant.J;
    }
    if (rb->lat_jitter > 0 && opts[OH_OPT_LATENCY] == 2) {
        oh_real d_next = rb->lat_jitter * (2 * jnoise[n * m_noise + j] - 1);
        h = dt + d_next - rb->lat_delta;
        rb->lat_delta = d_next;
    }
    oh_act_advance(&rb->act, T, h, &rb->plant, rb->x, rb->ext, substeps, rb->rk, rb->um);
    if (!oh_all_finite(rb->x, OH_NX))
        return OH_LOOP_DIVERGED;
    return OH_LOOP_RUN;
}

void oh_loop(oh_robot *robots, long i0, long i1, long k_end, long k_noise, long m_noise,
             const long long *opts, oh_real dt, const oh_real *xref, long K,
             const oh_real *dnoise, const oh_real *snoise, oh_real *Xs, oh_real *Us,
             oh_real *Xhs, oh_real *Ucs, oh_real *Ys, oh_real *Ts, const oh_real *jnoise,
             const oh_real *xref_ctrl)
{
    long n;
    for (n = i0; n < i1; n++) {
        oh_robot *rb = robots + n;
        if (rb->status != OH_LOOP_RUN)
            continue;
        if (opts[OH_OPT_LATENCY] != 0) {
            long k = (long)rb->kpos;
            int i, st = OH_LOOP_RUN;
            if (opts[OH_OPT_DIST] == 0)
                for (i = 0; i < OH_NX; i++)
                    rb->ext[i] = rb->ext0[i];
            for (; k < k_end; k++) {
                st = latency_step(rb, n, k, k - k_noise, m_noise, opts, dt, xref + 6 * k,
                                  xref_ctrl + 6 * k, K, dnoise, snoise, jnoise, Xs, Us, Xhs,
                                  Ucs, Ys, Ts);
                if (st != OH_LOOP_RUN)
                    break;
            }
            rb->status = (oh_real)st;
            rb->kpos = (oh_real)k;
            continue;
        }
        robot_steps(rb, n, k_end, k_noise, m_noise, opts, dt, xref, K, dnoise, snoise, Xs,
                    Us, Xhs, Ucs, Ys, Ts);
    }
}

void oh_time_filter(oh_filter *f, long n, const oh_real *Y, const oh_real *U, oh_real *T)
{
    long k;
    for (k = 0; k < n; k++) {
        double t0 = now_s();
        oh_filter_update(f, Y + 3 * k);
        oh_filter_predict(f, U + 4 * k);
        T[k] = (oh_real)(now_s() - t0);
    }
}
