/* Latency: late (time-stamped) measurements in the H-infinity KF, the drive's dead time
 * and first-order lag, and the state predicted one actuation delay ahead.
 *
 * Fixed sizes: OH_LAT_N periods of history, no heap, bounded work (a late update
 * predicts at most OH_LAT_N + 1 pieces; an actuator advance handles at most OH_LAT_N
 * command switches, each in at most 8 sub-pieces). The readable reference is
 * omnihinf.sim.latency and the late update of omnihinf.estimation.filters (NumPy).
 *
 * Extra status codes (besides oh_core.h):
 *   OH_LATE_DROPPED_OLD    2  the measurement is older than the history: not applied
 *   OH_LATE_DROPPED_ORDER  3  older than the last applied measurement: not applied
 *   OH_LATE_MISSING        4  y not finite (missing): not applied
 */
#ifndef OMNIHINF_OH_LATENCY_H
#define OMNIHINF_OH_LATENCY_H

#include "oh_core.h"

#define OH_LAT_N 64

enum { OH_LATE_DROPPED_OLD = 2, OH_LATE_DROPPED_ORDER = 3, OH_LATE_MISSING = 4 };

/* The filter's input history and anchor (the estimate at the time of the last applied
 * measurement). Times are in s from the filter's reset; the present time is k dt. */
typedef struct {
    OH_DECLARE(OH_LATE_FIELDS)
} oh_late;

/* Dead time and first-order lag between command and torque (see oh_act_advance). */
typedef struct {
    OH_DECLARE(OH_ACTUATOR_FIELDS)
} oh_actuator;

/* Time update over h s (part of a period or more) with u held: cfg->dt = h and Q h / dt
 * for this call (restored), not counted in the filter's predicts. */
int oh_filter_predict_h(oh_filter *f, const oh_real u[OH_NU], oh_real h);

/* Start the history at the filter's present x, P (time 0). */
void oh_late_reset(oh_late *L, const oh_filter *f);
/* Time update over one period with u (oh_filter_predict) and u stored; when the history
 * is full and no measurement came for all of it, the anchor moves forward one period. */
int oh_late_predict(oh_late *L, oh_filter *f, const oh_real u[OH_NU]);
/* Measurement update with y taken age s ago (age 0: oh_filter_update at the present
 * time): from the anchor predict to t - age, update, predict to the present. Returns
 * the update's status, or OH_LATE_* when the measurement was not applied. */
int oh_late_update(oh_late *L, oh_filter *f, const oh_real y[OH_NY], oh_real age);

/* Zero torque, no pending commands. */
void oh_act_reset(oh_actuator *a, oh_real delay, oh_real lag);
/* Issue u at time t (it reaches the lag at t + delay). Returns OH_ERR_NONFINITE when the
 * queue is full (the command is dropped). */
int oh_act_command(oh_actuator *a, oh_real t, const oh_real u[OH_NU]);
/* Advance from t to t + h: every piece of constant delayed command in sub-pieces of
 * length l (1 without lag, else ceil(4 l / lag) <= 8), each with its exact mean torque;
 * when m is given x is integrated through each sub-piece (oh_rk4, substeps steps, with
 * ext). mean: the mean torque over [t, t + h). */
void oh_act_advance(oh_actuator *a, oh_real t, oh_real h, const oh_model *m, oh_real x[OH_NX],
                    const oh_real *ext, int substeps, oh_real rk[30], oh_real mean[OH_NU]);

/* x at T in [T0, T1]: cubic Hermite positions (x1, x3, x5, their velocities as the
 * derivatives), linear velocities. */
void oh_hermite(oh_real T0, const oh_real x0[OH_NX], oh_real T1, const oh_real x1[OH_NX], oh_real T,
                oh_real out[OH_NX]);

#endif
