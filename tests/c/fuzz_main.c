/* Closed loop and fuzz of the exported API, for a build under
 * -fsanitize=address,undefined (tests/test_sanitizers.py). Exit 0 when every promise
 * holds: every torque finite, every status a documented code; the sanitizers report
 * memory errors and undefined behaviour themselves. */
#include <float.h>
#include <math.h>
#include <stdio.h>
#include <stdlib.h>

#include "omnihinf.h"

static unsigned long long state = 88172645463325252ULL;

static double rnd(void) /* uniform (0, 1), xorshift64 */
{
    state ^= state << 13;
    state ^= state >> 7;
    state ^= state << 17;
    return ((double)(state >> 11) + 0.5) / 9007199254740992.0;
}

static double gauss(void)
{
    return sqrt(-2.0 * log(rnd())) * cos(6.283185307179586 * rnd());
}

static double special(void)
{
    static const double v[] = {0.0, -0.0, 1e300, -1e300, 1e-310, -1e-310, DBL_MAX, -DBL_MAX,
                               DBL_MIN, 1e20, -1e20, 3.0e8};
    double r = rnd();
    if (r < 0.1)
        return NAN;
    if (r < 0.2)
        return INFINITY;
    if (r < 0.3)
        return -INFINITY;
    return v[(int)(rnd() * (sizeof v / sizeof v[0])) % (int)(sizeof v / sizeof v[0])];
}

static double value(double scale, double p_special)
{
    return rnd() < p_special ? special() : scale * gauss();
}

static int finite_all(const omnihinf_real *v, int n)
{
    int i;
    for (i = 0; i < n; i++)
        if (!isfinite(v[i]))
            return 0;
    return 1;
}

static int known(int st)
{
    return st <= 0 && st >= OMNIHINF_ERR_ARG;
}

int main(int argc, char **argv)
{
    static omnihinf_ctrl c;
    static omnihinf_filter f;
    omnihinf_real x[6] = {0}, xh[6], xr[6], y[3], u[4];
    long k, iters = argc > 1 ? atol(argv[1]) : 20000, bad = 0, errs = 0;
    int i;
    /* a closed loop on the built-in plant */
    omnihinf_ctrl_init(&c);
    omnihinf_filter_init(&f, x);
    for (k = 0; k < 3000; k++) {
        double t = k * (double)OMNIHINF_DT;
        for (i = 0; i < 6; i++)
            xr[i] = 0;
        xr[0] = (omnihinf_real)(0.3 * (1 - cos(0.5 * t)));
        xr[1] = (omnihinf_real)(0.15 * sin(0.5 * t));
        for (i = 0; i < 3; i++)
            y[i] = x[2 * i] + (omnihinf_real)(0.002 * gauss());
        errs += omnihinf_filter_update(&f, y) != 0;
        omnihinf_filter_state(&f, xh);
        errs += omnihinf_ctrl_step(&c, xh, xr, u) != 0;
        errs += omnihinf_filter_predict(&f, u) != 0;
        omnihinf_plant_step(x, u, OMNIHINF_DT);
        bad += !finite_all(u, 4) || !finite_all(x, 6);
    }
    printf("closed loop: %ld errors, %ld non-finite\n", errs, bad);
    if (errs || bad)
        return 1;
    /* fuzz: random, NaN, infinite, huge and denormal inputs */
    for (k = 0; k < iters; k++) {
        int st;
        double p = rnd() < 0.5 ? 0.0 : 0.2, scale = rnd() < 0.5 ? 1.0 : 1e6 * rnd();
        if (k % 500 == 0) {
            omnihinf_ctrl_init(&c);
            for (i = 0; i < 6; i++)
                x[i] = 0;
            omnihinf_filter_init(&f, x);
        }
        for (i = 0; i < 6; i++) {
            xh[i] = (omnihinf_real)value(scale, p);
            xr[i] = (omnihinf_real)value(scale, p);
        }
        st = omnihinf_ctrl_step(&c, xh, xr, u);
        if (!known(st) || !finite_all(u, 4)) {
            printf("controller broke a promise at %ld: status %d\n", k, st);
            return 1;
        }
        for (i = 0; i < 4; i++)
            u[i] = (omnihinf_real)value(0.1, p);
        omnihinf_ctrl_applied(&c, u);
        for (i = 0; i < 3; i++)
            y[i] = (omnihinf_real)value(scale, p);
        st = omnihinf_filter_update(&f, y);
        if (!(known(st) || st == 1)) {
            printf("filter update returned %d at %ld\n", st, k);
            return 1;
        }
        st = omnihinf_filter_predict(&f, u);
        if (!known(st)) {
            printf("filter predict returned %d at %ld\n", st, k);
            return 1;
        }
        omnihinf_filter_state(&f, xh);
        if (!finite_all(xh, 6)) { /* huge measurements may overflow the estimate */
            for (i = 0; i < 6; i++)
                x[i] = 0;
            omnihinf_filter_init(&f, x);
        }
    }
    printf("fuzz: %ld iterations, every torque finite\n", iters);
    return 0;
}
