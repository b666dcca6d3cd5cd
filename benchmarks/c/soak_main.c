/* One simulated hour (3.6e6 steps at 1 ms) of estimation-based control on the built-in
 * plant with 2 mm / 2 mrad sensor noise, a path that keeps turning. Every 1000 steps:
 * the controller's and the filter's P positive definite, torques and state finite.
 * Prints the counts and the resident set size after the first second and at the end. */
#define _POSIX_C_SOURCE 200809L
#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <sys/resource.h>

#include "omnihinf.h"

static unsigned long long s = 0x9E3779B97F4A7C15ULL;

static double rnd(void)
{
    s ^= s << 13;
    s ^= s >> 7;
    s ^= s << 17;
    return ((double)(s >> 11) + 0.5) / 9007199254740992.0;
}

static double gauss(void)
{
    return sqrt(-2.0 * log(rnd())) * cos(6.283185307179586 * rnd());
}

static long rss_kb(void)
{
    /* the present resident set (Linux /proc/self/statm; getrusage's ru_maxrss keeps
     * the parent's peak across exec) */
    long pages = -1, resident = -1;
    FILE *fp = fopen("/proc/self/statm", "r");
    if (fp) {
        if (fscanf(fp, "%ld %ld", &pages, &resident) != 2)
            resident = -1;
        fclose(fp);
    }
    if (resident < 0) {
        struct rusage ru;
        getrusage(RUSAGE_SELF, &ru);
        return ru.ru_maxrss;
    }
    return resident * 4;
}

int main(int argc, char **argv)
{
    static omnihinf_ctrl c;
    static omnihinf_filter f;
    static oh_real L[36];
    const double dt = (double)OMNIHINF_DT, w = 2 * 3.141592653589793 / 20.0;
    long steps = argc > 1 ? atol(argv[1]) : 3600000L, k, errs = 0, bad_p = 0, bad = 0;
    long rss0;
    double sq = 0, umax = 0;
    omnihinf_real x[6] = {0}, xh[6], xr[6], y[3], u[4];
    int i;
    omnihinf_ctrl_init(&c);
    omnihinf_filter_init(&f, x);
    rss0 = -1;
    for (k = 0; k < steps; k++) {
        double t = k * dt;
        if (k == 1000) /* after the first second: every page of the loop touched */
            rss0 = rss_kb();
        xr[0] = (omnihinf_real)(0.5 * (1 - cos(w * t)));
        xr[1] = (omnihinf_real)(0.5 * w * sin(w * t));
        xr[2] = (omnihinf_real)(0.25 * (1 - cos(2 * w * t)));
        xr[3] = (omnihinf_real)(0.5 * w * sin(2 * w * t));
        xr[4] = (omnihinf_real)(0.2 * w * t); /* keeps turning: 36 turns in an hour */
        xr[5] = (omnihinf_real)(0.2 * w);
        for (i = 0; i < 3; i++)
            y[i] = x[2 * i] + (omnihinf_real)(0.002 * gauss());
        y[2] = oh_wrap(y[2]);
        errs += omnihinf_filter_update(&f, y) != 0;
        omnihinf_filter_state(&f, xh);
        errs += omnihinf_ctrl_step(&c, xh, xr, u) != 0;
        errs += omnihinf_filter_predict(&f, u) != 0;
        omnihinf_plant_step(x, u, (omnihinf_real)dt);
        for (i = 0; i < 4; i++) {
            if (!isfinite(u[i]))
                bad++;
            if (fabs((double)u[i]) > umax)
                umax = fabs((double)u[i]);
        }
        sq += (double)((x[0] - xr[0]) * (x[0] - xr[0]) + (x[2] - xr[2]) * (x[2] - xr[2]));
        if (k % 1000 == 999) {
            bad_p += !oh_is_posdef(c.core.ws.P, 6, L);
            bad_p += !oh_is_posdef(f.core.ws.P, 6, L);
            bad += !oh_all_finite(x, 6);
        }
    }
    printf("steps %ld\nerrors %ld\nnot_posdef %ld\nnonfinite %ld\n", steps, errs, bad_p, bad);
    printf("position_rmse_m %.6e\npeak_torque_Nm %.6e\n", sqrt(sq / steps), umax);
    printf("rss_start_kb %ld\nrss_end_kb %ld\n", rss0, rss_kb());
    return errs || bad_p || bad ? 1 : 0;
}
