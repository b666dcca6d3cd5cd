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
    oh_real u[4];
    if (!has_dist)
        for (i = 0; i < 6; i++)
            rb->ext[i] = rb->ext0[i];
    for (; k < k_end; k++) {
        const oh_real *xr = xref + 6 * k;
        long j = k - k_noise;
        int st;
        if (store_x)
            for (i = 0; i < 6; i++)
                Xs[(n * K + k) * 6 + i] = rb->x[i];
        if (has_sensor) {
            const oh_real *sn = snoise + (n * m_noise + j) * 3;
            for (a = 0; a < 3; a++)
                rb->y[a] = rb->x[2 * a] + rb->sstd[a] * sn[a];
            rb->y[2] = oh_wrap(rb->y[2]);
            if (store_all)
                for (a = 0; a < 3; a++)
                    Ys[(n * K + k) * 3 + a] = rb->y[a];
        }
        if (has_filter) {
            oh_filter_update(&rb->filt, rb->y);
            for (i = 0; i < 6; i++)
                rb->xh[i] = rb->filt.ws.x_post[i];
        } else {
            for (i = 0; i < 6; i++)
                rb->xh[i] = rb->x[i];
        }
        for (i = 0; i < 6; i++) {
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
        rb->iters += rb->ctrl.ws.last_iters;
        for (a = 0; a < 4; a++) {
            oh_real ua = u[a];
            if (store_all)
                Ucs[(n * K + k) * 4 + a] = ua;
            if (ua > rb->lim)
                ua = rb->lim;
            else if (ua < -rb->lim)
                ua = -rb->lim;
            u[a] = ua;
            if (store_x)
                Us[(n * K + k) * 4 + a] = ua;
        }
        oh_ctrl_applied(&rb->ctrl, u);
        if (store_all)
            for (i = 0; i < 6; i++)
                Xhs[(n * K + k) * 6 + i] = rb->xh[i];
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
        for (i = 0; i < 6; i++)
            rb->x[i] = rb->xn[i];
        if (!oh_all_finite(rb->xn, 6)) {
            rb->status = OH_LOOP_DIVERGED;
            rb->kpos = (oh_real)k;
            return;
        }
    }
    rb->kpos = (oh_real)k;
}

void oh_loop(oh_robot *robots, long i0, long i1, long k_end, long k_noise, long m_noise,
             const long long *opts, oh_real dt, const oh_real *xref, long K,
             const oh_real *dnoise, const oh_real *snoise, oh_real *Xs, oh_real *Us,
             oh_real *Xhs, oh_real *Ucs, oh_real *Ys, oh_real *Ts)
{
    long n;
    for (n = i0; n < i1; n++) {
        oh_robot *rb = robots + n;
        if (rb->status != OH_LOOP_RUN)
            continue;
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
