/*
 * omnihinf core: the nonlinear H-infinity controller, the H-infinity Kalman filter and
 * the RK4 plant of a four-wheel omnidirectional robot, in C99.
 *
 * Fixed sizes (6 states [x, xdot, y, ydot, theta, thetadot], 4 motor torques, 3
 * measurements [x, y, theta]); no heap allocation, no mutable globals, no dependency
 * beyond libm. Every iteration is capped, so one call has a bounded worst case.
 *
 * Real type: double, or float when OMNIHINF_FLOAT32 is defined.
 *
 * Status codes (return values; negative = error):
 *   OH_OK              0  success
 *   OH_ERR_NONFINITE  -1  an input was NaN or infinite: nothing was updated, the
 *                         controller's u is the last good torque
 *   OH_ERR_MAXITER    -2  the Riccati iteration hit its cap and the cold solve failed:
 *                         the last good P is reused for the gain
 *   OH_ERR_NOT_POSDEF -3  the Riccati solution was not positive definite (last good P
 *                         reused)
 *   OH_ERR_RESIDUAL   -4  the Riccati residual check failed (last good P reused)
 *   OH_ERR_UNSTABLE   -5  A - S P was not certified Hurwitz (last good P reused)
 *   OH_ERR_SINGULAR   -6  a linear system was singular (last good P reused; for the
 *                         filter: no update)
 *   OH_ERR_NO_GAIN    -7  no Riccati solution has ever been found: u = 0 (the last
 *                         good torque of a fresh controller)
 *   OH_ERR_INFEASIBLE -8  filter: inv(P-) - theta W + C'R^-1C could not be made
 *                         positive definite (no update)
 *   OH_ERR_CONCAVE   -10  discrete design: rho^2 dt I - Gamma'P Gamma was not positive
 *                         definite (rho below the sampled game's rho_min; last good P
 *                         and gain reused)
 *   OH_WARN_THETA      1  filter: theta was reduced for this update (the update ran)
 */
#ifndef OMNIHINF_OH_CORE_H
#define OMNIHINF_OH_CORE_H

#include "oh_config.h"
#include "oh_fields.h"

#include <stddef.h>

#ifdef OMNIHINF_FLOAT32
typedef float oh_real;
#define OH_R(x) x##f
#define OH_SIN sinf
#define OH_COS cosf
#define OH_TANH tanhf
#define OH_SQRT sqrtf
#define OH_FABS fabsf
#define OH_FMOD fmodf
#define OH_LOG logf
#define OH_EXP expf
#define OH_TINY 1e-30f
#define OH_EPSILON 1.1920929e-07f
#else
typedef double oh_real;
#define OH_R(x) x
#define OH_SIN sin
#define OH_COS cos
#define OH_TANH tanh
#define OH_SQRT sqrt
#define OH_FABS fabs
#define OH_FMOD fmod
#define OH_LOG log
#define OH_EXP exp
#define OH_TINY 1e-300
#define OH_EPSILON 2.220446049250313e-16
#endif

#define OH_NX 6
#define OH_NU 4
#define OH_NY 3
#define OH_NSYM 21 /* symmetric unknowns of a 6x6 Lyapunov equation */
#define OH_NH 12   /* Hamiltonian size */

enum {
    OH_OK = 0,
    OH_ERR_NONFINITE = -1,
    OH_ERR_MAXITER = -2,
    OH_ERR_NOT_POSDEF = -3,
    OH_ERR_RESIDUAL = -4,
    OH_ERR_UNSTABLE = -5,
    OH_ERR_SINGULAR = -6,
    OH_ERR_NO_GAIN = -7,
    OH_ERR_INFEASIBLE = -8,
    OH_ERR_CONCAVE = -10, /* -9 is the exported API's OMNIHINF_ERR_ARG */
    OH_WARN_THETA = 1
};

/* ------------------------------------------------------------------ model */
/* The robot's parameters and model form (fields: oh_fields.h). */
typedef struct {
    OH_DECLARE(OH_MODEL_FIELDS)
} oh_model;

/* Fill the derived entries of m from its physical ones. */
void oh_model_derive(oh_model *m);
/* xdot = f(x) + g(x) u + ext (ext may be NULL). */
void oh_dynamics(const oh_model *m, const oh_real x[OH_NX], const oh_real u[OH_NU],
                 const oh_real *ext, oh_real out[OH_NX]);
/* A = df/dx + sum_i dg_i/dx u_i (row-major 6x6), B = g(x) (row-major 6x4). */
void oh_linearise(const oh_model *m, const oh_real x[OH_NX], const oh_real u[OH_NU],
                  oh_real A[OH_NX * OH_NX], oh_real B[OH_NX * OH_NU]);
/* substeps classical RK4 steps of h = dt/substeps with u held; out may alias x;
 * ws: 30 reals of scratch. */
void oh_rk4(const oh_model *m, const oh_real x[OH_NX], const oh_real u[OH_NU], const oh_real *ext,
            oh_real dt, int substeps, oh_real out[OH_NX], oh_real ws[30]);
/* Angle wrapped to (-pi, pi]. */
oh_real oh_wrap(oh_real a);

/* ------------------------------------------------------------------ controller */
typedef struct {
    OH_DECLARE(OH_CTRL_CFG_FIELDS)
} oh_ctrl_cfg;

typedef struct {
    OH_DECLARE(OH_CTRL_STATE_FIELDS)
} oh_ctrl_state;

typedef struct {
    OH_DECLARE(OH_CTRL_CACHE_FIELDS)
} oh_ctrl_cache;

typedef struct {
    OH_DECLARE(OH_CTRL_SCRATCH_FIELDS)
} oh_ctrl_scratch;

typedef struct {
    OH_DECLARE(OH_CTRL_STATS_FIELDS)
} oh_ctrl_stats;

typedef struct {
    OH_DECLARE(OH_CTRL_WS_FIELDS)
} oh_ctrl_ws;

typedef struct {
    OH_DECLARE(OH_CTRL_FIELDS)
} oh_ctrl;

/* Defaults for the solver settings of cfg (tol, rtol_res, caps, mask, ulim). */
void oh_ctrl_cfg_defaults(oh_ctrl_cfg *cfg);
/* Forget the warm start, the last input and the counters. */
void oh_ctrl_reset(oh_ctrl *c);
/* Riccati solve at the ws->A, ws->B, ws->S already set: warm Newton from ws->P when
 * there is one, else (or when it fails) the cold solve. Returns a status; on failure
 * ws->P keeps the last good solution. With cfg.scale = D (not all ones) the solve runs
 * on the equivalent equation of z = D^-1 x (A_s = D^-1 A D, S_s = D^-1 S D^-1,
 * Q_s = D Q D, P_s = D P D) and P is mapped back; powers of two make the mapping exact.
 * A solve in single precision needs it where P spans many decades. */
int oh_ctrl_solve(oh_ctrl *c);
/* One control step: linearise at (x_hat, u_last), solve, K = (1/r) B'P,
 * u = clip(-K e) with e = x_hat - x_ref (heading wrapped). Returns a status; u is
 * always finite (see the status table). */
/* Linearise at (x_hat, u_last), solve, K = (1/r) B'P; u and u_last untouched. */
int oh_ctrl_gain(oh_ctrl *c, const oh_real x_hat[OH_NX]);
int oh_ctrl_step(oh_ctrl *c, const oh_real x_hat[OH_NX], const oh_real x_ref[OH_NX],
                 oh_real u[OH_NU]);
/* The torque the actuators applied (the next linearisation input). */
void oh_ctrl_applied(oh_ctrl *c, const oh_real u[OH_NU]);

/* Cold solve of A'P + PA + Q - P S P = 0 without a warm start: matrix sign function
 * of the Hamiltonian [[A, -S], [-Q, -A']] (determinant-scaled Newton iteration, at most
 * cfg->sign_maxiter iterations), P from the stable invariant subspace by Householder
 * least squares, then Newton-Kleinman polishing and the acceptance checks. */
int oh_care_cold(oh_ctrl *c);
/* Warm-started Newton-Kleinman with chord steps from ws->P (see oh_ctrl.c). */
int oh_care_newton(oh_ctrl *c);

/* Discrete design (cfg.design = 1, oh_dare.c): discretise ws->A, ws->B, ws->S over
 * cfg.dt (exact zero-order hold), solve P = Q dt + F'P (I + Sd P)^{-1} F (warm
 * Newton-Hewer, else the cold doubling solve, else the last good P and K are kept) and
 * set K = (2/(r dt)) (Gam B)' P Fc. Returns a status; OH_ERR_NO_GAIN before any
 * solution. */
int oh_dare_gain(oh_ctrl *c);
/* Warm-started Newton-Hewer with chord steps from ws->P at the present F, Sd. */
int oh_dare_newton(oh_ctrl *c);
/* Cold solve: structure-preserving doubling (at most cfg.sign_maxiter iterations), then
 * the Newton polish and the acceptance checks. */
int oh_dare_cold(oh_ctrl *c);

/* ------------------------------------------------------------------ filter */
typedef struct {
    OH_DECLARE(OH_FILTER_CFG_FIELDS)
} oh_filter_cfg;

typedef struct {
    OH_DECLARE(OH_FILTER_WS_FIELDS)
} oh_filter_ws;

typedef struct {
    OH_DECLARE(OH_FILTER_FIELDS)
} oh_filter;

/* Measurement update with y = [x, y, theta] (eqs. (64)-(65)); theta reduced to
 * 0.1 theta_max where it would be infeasible. Returns OH_OK, OH_WARN_THETA or an
 * error (nothing updated on an error). */
int oh_filter_update(oh_filter *f, const oh_real y[OH_NY]);
/* Time update over one period with u held. Returns OH_OK or OH_ERR_NONFINITE. */
int oh_filter_predict(oh_filter *f, const oh_real u[OH_NU]);
/* theta_max = 1 / lambda_max(W, inv(P) + C'R^-1C) (huge when lambda_max <= 0,
 * negative when P is singular or the information matrix not positive definite). */
oh_real oh_filter_theta_bound(oh_filter *f, const oh_real P[OH_NX * OH_NX]);

/* ------------------------------------------------------------------ linear algebra */
int oh_lu_factor(oh_real *M, int n, int *piv);
void oh_lu_solve(const oh_real *M, int n, const int *piv, oh_real *b);
int oh_is_posdef(const oh_real *X, int n, oh_real *L);
oh_real oh_maxabs(const oh_real *X, int n);
void oh_matmul6(const oh_real X[OH_NX * OH_NX], const oh_real Y[OH_NX * OH_NX],
                oh_real Z[OH_NX * OH_NX]);
int oh_all_finite(const oh_real *v, int n);

#endif
