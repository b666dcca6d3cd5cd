/* The closed loop (sensor, filter, controller, actuator clip, RK4 plant) of N robots,
 * for the Python binding's simulate and simulate_batch. */
#ifndef OMNIHINF_OH_LOOP_H
#define OMNIHINF_OH_LOOP_H

#include "oh_core.h"
#include "oh_latency.h"

typedef struct {
    OH_DECLARE(OH_ROBOT_FIELDS)
} oh_robot;

enum { OH_LOOP_RUN = 0, OH_LOOP_DIVERGED = 1, OH_LOOP_NO_GAIN = 2 };
enum {
    OH_OPT_DIST, OH_OPT_SENSOR, OH_OPT_FILTER, OH_OPT_STORE_X, OH_OPT_STORE_ALL,
    OH_OPT_TIMING, OH_OPT_SUBSTEPS, OH_OPT_LATENCY, OH_OPT_END
};

/* Advance robots i0..i1-1 from their kpos to k_end. Per step k (the order of
 * omnihinf.sim.simulate.simulate): log x_k; y = [x1, x3, x5] + sstd * snoise (heading
 * wrapped); filter update; squared error; controller step on the estimate; clip to
 * lim (the clipped torque is the controller's next linearisation input); filter
 * prediction; disturbance acceleration [0, Fx/M, 0, Fy/M, 0, Tz/J] with
 * F = dist * dnoise; RK4. Noise arrays hold m_noise steps from step k_noise for every
 * robot (n_total x m_noise x 3); logs are n_total x K x (6|4|3|1). */
/* With OH_OPT_LATENCY (1; 2: with jitter draws in jnoise): the true instant T_k = k dt + delta_k (delta from jnoise,
 * uniform draws u: delta = jitter (2 u - 1)); the state history logs (T_k, x_k); the
 * sensor measures the Hermite-interpolated state at T_k - lat_md; the filter update
 * is oh_late_update with lat_age; the controller acts on the state predicted
 * lat_horizon ahead through its model with the assumed drive (actm), against
 * xref_ctrl (the reference at t + horizon); the command goes to both drives; the filter
 * predicts with the assumed drive's mean torque (lat_comp) or the command; the plant
 * advances through its drive (act) over the true interval. */
void oh_loop(oh_robot *robots, long i0, long i1, long k_end, long k_noise, long m_noise,
             const long long *opts, oh_real dt, const oh_real *xref, long K,
             const oh_real *dnoise, const oh_real *snoise, oh_real *Xs, oh_real *Us,
             oh_real *Xhs, oh_real *Ucs, oh_real *Ys, oh_real *Ts, const oh_real *jnoise,
             const oh_real *xref_ctrl);
/* Reset a robot's latency state (history, drives, filter history) for a run. */
void oh_robot_latency_reset(oh_robot *rb, oh_real act_delay, oh_real act_lag,
                            oh_real assumed_delay, oh_real assumed_lag);

/* Benchmark helper: n filter periods (update with Y[k], predict with U[k]), the wall
 * time of each in T[k] (monotonic clock read in C). */
void oh_time_filter(oh_filter *f, long n, const oh_real *Y, const oh_real *U, oh_real *T);

#endif
