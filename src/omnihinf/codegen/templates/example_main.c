/* @STAMP@ */
/* A closed loop on the built-in RK4 plant: the H-infinity KF estimates the state from
 * x, y, theta and the controller tracks a smooth 20 s path that starts at rest.
 * Prints the tracking RMSE and the mean time of one controller + filter step. */
#include <math.h>
#include <stdio.h>
#include <time.h>

#include "omnihinf.h"

static @prefix@_ctrl ctrl;
static @prefix@_filter filt;

static void reference(double t, @prefix@_real r[6])
{
    const double w = 2.0 * 3.14159265358979323846 / 20.0;
    r[0] = (@prefix@_real)(0.5 * (1.0 - cos(w * t)));
    r[1] = (@prefix@_real)(0.5 * w * sin(w * t));
    r[2] = (@prefix@_real)(0.25 * (1.0 - cos(2.0 * w * t)));
    r[3] = (@prefix@_real)(0.5 * w * sin(2.0 * w * t));
    r[4] = (@prefix@_real)(0.5 * (1.0 - cos(w * t)));
    r[5] = (@prefix@_real)(0.5 * w * sin(w * t));
}

int main(void)
{
    const double dt = (double)@PREFIX@_DT;
    const long steps = (long)(20.0 / dt + 0.5);
    @prefix@_real x[6] = {0, 0, 0, 0, 0, 0}, xh[6], xr[6], y[3], u[4];
    double sq[3] = {0, 0, 0}, umax = 0;
    long k, errors = 0;
    clock_t busy = 0;
    int i;
    if (@prefix@_ctrl_init(&ctrl) != 0 || @prefix@_filter_init(&filt, x) != 0)
        return 1;
    for (k = 0; k < steps; k++) {
        clock_t c0;
        reference(k * dt, xr);
        for (i = 0; i < 3; i++) {
            double e = (double)(x[2 * i] - xr[2 * i]);
            sq[i] += e * e;
            y[i] = x[2 * i];
        }
        c0 = clock();
        errors += @prefix@_filter_update(&filt, y) != 0;
        @prefix@_filter_state(&filt, xh);
        errors += @prefix@_ctrl_step(&ctrl, xh, xr, u) != 0;
        errors += @prefix@_filter_predict(&filt, u) != 0;
        busy += clock() - c0;
        for (i = 0; i < 4; i++)
            if (fabs((double)u[i]) > umax)
                umax = fabs((double)u[i]);
        @prefix@_plant_step(x, u, (@prefix@_real)dt);
    }
    printf("omnihinf example: %ld steps of %g s (%s)\n", steps, dt,
           sizeof(@prefix@_real) == 4 ? "float32" : "float64");
    printf("rmse_x_m %.6e\nrmse_y_m %.6e\nrmse_theta_rad %.6e\n", sqrt(sq[0] / steps),
           sqrt(sq[1] / steps), sqrt(sq[2] / steps));
    printf("peak_torque_Nm %.6e\nstep_us_mean %.3f\nerrors %ld\n", umax,
           1e6 * (double)busy / CLOCKS_PER_SEC / (double)steps, errors);
    return errors == 0 && sq[0] == sq[0] ? 0 : 2;
}
