/* The fields of the core's structs, one list per struct (X-macros).
 *
 * Each list takes three macros: OHS(type, name) a scalar, OHA(type, name, count) an
 * array of count elements, OHN(type, name) a nested struct. oh_core.h, oh_latency.h and
 * oh_loop.h expand them into the struct declarations (OH_DECLARE), and the Python
 * binding (_coremodule.c) into the table of every field's offset, size and type that
 * omnihinf.core.LAYOUT is built from: the layout is written once, here.
 *
 * Sizes: OH_NX states, OH_NU inputs, OH_NY measurements (oh_core.h). */
#ifndef OMNIHINF_OH_FIELDS_H
#define OMNIHINF_OH_FIELDS_H

/* Expansion into member declarations. */
#define OH_DECL_S(type, name) type name;
#define OH_DECL_A(type, name, count) type name[count];
#define OH_DECL_N(type, name) type name;
#define OH_DECLARE(LIST) LIST(OH_DECL_S, OH_DECL_A, OH_DECL_N)

/* The robot's parameters (SI units) and model form; set with oh_model_init. The flags
 * are reals so that every configuration block is one array of oh_real. The order of
 * the physical entries is that of omnihinf.model.params.RobotParams. */
#define OH_MODEL_FIELDS(OHS, OHA, OHN)                                                           \
    OHS(oh_real, M)      /* mass, kg */                                                    \
    OHS(oh_real, J)      /* yaw inertia, kg m^2 */                                         \
    OHS(oh_real, r)      /* wheel radius, m */                                             \
    OHS(oh_real, d)      /* wheel distance from the centre, m */                           \
    OHS(oh_real, I)      /* gear ratio */                                                  \
    OHS(oh_real, Bv)     /* viscous friction, along-track, N s/m */                        \
    OHS(oh_real, Bvn)    /* viscous friction, normal, N s/m */                             \
    OHS(oh_real, Bw)     /* viscous friction, yaw, N m s */                                \
    OHS(oh_real, Cv)     /* Coulomb friction, along-track, N */                            \
    OHS(oh_real, Cvn)    /* Coulomb friction, normal, N */                                 \
    OHS(oh_real, Cw)     /* Coulomb friction, yaw, N m */                                  \
    OHS(oh_real, iM)     /* derived: 1/M */                                                \
    OHS(oh_real, iJ)     /* derived: 1/J */                                                \
    OHS(oh_real, k)      /* derived: I/(M r) */                                            \
    OHS(oh_real, kw)     /* derived: d I/(J r) */                                          \
    OHS(oh_real, eps)    /* velocity scale of the tanh friction law */                     \
    OHS(oh_real, paper)  /* 1: the paper's form, 0: rigid body */                          \
    OHS(oh_real, smooth) /* 1: tanh(v/eps) Coulomb law, 0: sign(v) */

/* Controller configuration. */
#define OH_CTRL_CFG_FIELDS(OHS, OHA, OHN)                                                        \
    OHN(oh_model, model)         /* internal (linearisation) model */                      \
    OHA(oh_real, Q, OH_NX *OH_NX) /* state weight */                                       \
    OHS(oh_real, r)              /* input weight */                                        \
    OHS(oh_real, rho)            /* attenuation level */                                   \
    OHS(oh_real, ulim)           /* |u_i| clip of the returned torque (huge: none) */      \
    OHA(oh_real, mask, OH_NU)    /* wheel weights on the columns of B (1 works, 0 not) */  \
    OHS(oh_real, tol)            /* Newton acceptance: estimated relative error of P */    \
    OHS(oh_real, tol_d)          /* the same for the discrete design's Newton-Hewer */     \
    OHS(oh_real, rtol_res)       /* residual check tolerance */                            \
    OHS(oh_real, maxiter)        /* Newton iteration cap per solve */                      \
    OHS(oh_real, sign_maxiter)   /* cold solve: sign-function (discrete: doubling) cap */  \
    OHS(oh_real, dt)             /* control period, s (the discrete design's hold) */      \
    OHS(oh_real, design)         /* 0: the paper's continuous law, 1: sampled-data */      \
    OHA(oh_real, scale, OH_NX)   /* state scaling D of the continuous solve (x = D z; all  \
                                * 1: none), see oh_ctrl_solve */

/* Controller state: what persists between steps (the solution, the warm start and its
 * kept LU, the last torque). */
#define OH_CTRL_STATE_FIELDS(OHS, OHA, OHN)                                                 \
    OHA(oh_real, P, OH_NX *OH_NX)      /* last good Riccati solution */                      \
    OHA(oh_real, K, OH_NU *OH_NX)      /* gain (1/r) B'P, row-major 4x6 */                   \
    OHA(oh_real, u, OH_NU)             /* last returned torque */                            \
    OHA(oh_real, u_last, OH_NU)        /* linearisation input (the last applied torque) */   \
    OHA(oh_real, Pp, OH_NX *OH_NX)  /* the solution accepted before P (extrapolation) */     \
    OHA(oh_real, Pk, OH_NX *OH_NX)  /* the last Newton iterate before its correction */      \
    OHA(oh_real, L, OH_NSYM *OH_NSYM)   /* LU factors */                                     \
    OHA(oh_real, LiT, OH_NSYM *OH_NSYM) /* inverse */                                        \
    OHS(oh_real, lu_c) /* largest contraction of a chord step seen with the kept LU */       \
    OHA(int, piv, OH_NSYM)                                                                   \
    OHS(int, pp_ok) /* Pp holds the previous warm solution */                                \
    OHS(int, factored) /* -1: no P yet, 0: P valid (no LU), 1: P and LU valid */             \
    OHS(int, pad2)

/* Controller cache: what a step derives once from the linearisation (A, B, S; the
 * discrete design's sampled matrices). */
#define OH_CTRL_CACHE_FIELDS(OHS, OHA, OHN)                                                 \
    OHA(oh_real, A, OH_NX *OH_NX)      /* linearisation */                                   \
    OHA(oh_real, B, OH_NX *OH_NU)                                                            \
    OHA(oh_real, S, OH_NX *OH_NX)      /* (2/r) B B' - (1/rho^2) I */                        \
    OHA(oh_real, F, OH_NX *OH_NX)                                                            \
    OHA(oh_real, Gam, OH_NX *OH_NX)                                                          \
    OHA(oh_real, Sd, OH_NX *OH_NX)                                                           \
    OHA(oh_real, GB, OH_NX *OH_NU)  /* Gamma B */                                            \
    OHA(oh_real, E, OH_NX *OH_NX)   /* F - I */                                              \
    OHA(oh_real, Fc, OH_NX *OH_NX)                                                           \
    OHA(oh_real, Ec, OH_NX *OH_NX)  /* Fc - I */                                             \
    OHA(oh_real, PF, OH_NX *OH_NX)                                                           \
    OHA(oh_real, PE, OH_NX *OH_NX)  /* P Ec (the O(dt) parts) */                             \
    OHA(oh_real, Md, OH_NX *OH_NX)                                                           \
    OHA(oh_real, Anz, OH_NX *OH_NX) /* the nonzeros of A by rows (Acol, Aat) */              \
    OHA(int, Acol, OH_NX *OH_NX)                                                             \
    OHA(int, Aat, OH_NX + 2)

/* Controller scratch: temporaries of one solve. */
#define OH_CTRL_SCRATCH_FIELDS(OHS, OHA, OHN)                                               \
    OHA(oh_real, P0, OH_NX *OH_NX)     /* scratch */                                         \
    OHA(oh_real, R, OH_NX *OH_NX)                                                            \
    OHA(oh_real, SP, OH_NX *OH_NX)                                                           \
    OHA(oh_real, AC, OH_NX *OH_NX)                                                           \
    OHA(oh_real, W, OH_NX *OH_NX)                                                            \
    OHA(oh_real, X, OH_NX *OH_NX)                                                            \
    OHA(oh_real, LC, OH_NX *OH_NX)                                                           \
    OHA(oh_real, PSP, OH_NX *OH_NX)                                                          \
    OHA(oh_real, XT, OH_NX *OH_NX)                                                           \
    OHA(oh_real, b, OH_NSYM)                                                                 \
    OHA(oh_real, b2, OH_NSYM)                                                                \
    OHA(oh_real, y, OH_NSYM)                                                                 \
    OHA(oh_real, e, OH_NX)                                                                   \
    OHA(oh_real, H, OH_NH *OH_NH)                                                            \
    OHA(oh_real, Z, OH_NH *OH_NH)                                                            \
    OHA(oh_real, Zi, OH_NH *OH_NH)                                                           \
    OHA(oh_real, HT, OH_NH *OH_NH)                                                           \
    OHA(oh_real, q12, OH_NH * 12)                                                            \
    OHA(oh_real, Qphys, OH_NX *OH_NX) /* cfg.Q kept here while a scaled solve runs */        \
    OHA(int, piv12, OH_NH)                                                                   \
    OHS(int, pad)

/* Controller work area: state, cache, scratch and counters (TinyMPC's solution, cache and
 * workspace split). */
#define OH_CTRL_WS_FIELDS(OHS, OHA, OHN)                                                   \
    OHN(oh_ctrl_state, state) OHN(oh_ctrl_cache, cache) OHN(oh_ctrl_scratch, scratch)      \
        OHN(oh_ctrl_stats, stats)

/* The controller's counters (omnihinf.core.CTRL_COUNTERS): its stats. */
#define OH_CTRL_COUNTERS(OHS, OHA, OHN)                                                          \
    OHS(int, steps)                                                                        \
    OHS(int, calls)                                                                        \
    OHS(int, iterations)                                                                   \
    OHS(int, factorisations)                                                               \
    OHS(int, cold_solves)                                                                  \
    OHS(int, fallbacks)                                                                    \
    OHS(int, last_iters)                                                                   \
    OHS(int, last_status)

#define OH_CTRL_STATS_FIELDS(OHS, OHA, OHN) OH_CTRL_COUNTERS(OHS, OHA, OHN)

#define OH_CTRL_FIELDS(OHS, OHA, OHN) OHN(oh_ctrl_cfg, cfg) OHN(oh_ctrl_ws, ws)

/* Filter configuration. */
#define OH_FILTER_CFG_FIELDS(OHS, OHA, OHN)                                                      \
    OHN(oh_model, model)              /* the filter's model */                             \
    OHA(oh_real, Q, OH_NX *OH_NX)     /* process noise per period */                       \
    OHA(oh_real, W, OH_NX *OH_NX)     /* H-infinity weight */                              \
    OHA(oh_real, CtRiC, OH_NX *OH_NX) /* C' R^-1 C */                                      \
    OHA(oh_real, Rinv, OH_NY *OH_NY)  /* R^-1 */                                           \
    OHS(oh_real, theta)               /* attenuation parameter (>= 0) */                   \
    OHS(oh_real, dt)                  /* period, s */                                      \
    OHS(oh_real, zoh)                 /* 1: exact ZOH discretisation, 0: Euler */          \
    OHS(oh_real, extended)            /* 1: RK4 state prediction */                        \
    OHS(oh_real, substeps)            /* RK4 substeps of the extended prediction */

/* Filter work area: the estimate and the last update's and prediction's outputs, then
 * scratch and counters. */
#define OH_FILTER_WS_FIELDS(OHS, OHA, OHN)                                                       \
    OHA(oh_real, x, OH_NX)              /* present estimate */                             \
    OHA(oh_real, P, OH_NX *OH_NX)       /* and covariance */                               \
    OHA(oh_real, x_prior, OH_NX)        /* the latest prior (after an update: its prior) */\
    OHA(oh_real, P_prior, OH_NX *OH_NX)                                                    \
    OHA(oh_real, P_upd, OH_NX *OH_NX)   /* the last update's prior covariance */           \
    OHA(oh_real, x_post, OH_NX)         /* the last update's posterior */                  \
    OHA(oh_real, P_post, OH_NX *OH_NX)                                                     \
    OHA(oh_real, F, OH_NX *OH_NX)       /* the last prediction's transition matrix */      \
    OHA(oh_real, K, OH_NX *OH_NY)       /* the last gain, row-major 6x3 */                 \
    OHA(oh_real, nu, OH_NY)             /* the last innovation (heading wrapped) */        \
    OHS(oh_real, theta_used)                                                               \
    OHA(oh_real, A, OH_NX *OH_NX)       /* scratch */                                      \
    OHA(oh_real, B, OH_NX *OH_NU)                                                          \
    OHA(oh_real, WP, OH_NX *OH_NX)                                                         \
    OHA(oh_real, CP, OH_NX *OH_NX)                                                         \
    OHA(oh_real, T, OH_NX *OH_NX)                                                          \
    OHA(oh_real, Mi, OH_NX *OH_NX)                                                         \
    OHA(oh_real, L, OH_NX *OH_NX)                                                          \
    OHA(oh_real, Mm, OH_NX *OH_NX)                                                         \
    OHA(oh_real, Z, OH_NX *OH_NX)                                                          \
    OHA(oh_real, FP, OH_NX *OH_NX)                                                         \
    OHA(oh_real, X7, OH_NX *(OH_NX + 1))                                                   \
    OHA(oh_real, term, OH_NX *(OH_NX + 1))                                                 \
    OHA(oh_real, tmp, OH_NX *(OH_NX + 1))                                                  \
    OHA(oh_real, E, OH_NX *(OH_NX + 1))                                                    \
    OHA(oh_real, xd, OH_NX)                                                                \
    OHA(oh_real, xn, OH_NX)                                                                \
    OHA(oh_real, rk, 5 * OH_NX)                                                            \
    OHA(oh_real, tb, 258)                                                                  \
    OH_FILTER_COUNTERS(OHS, OHA, OHN)                                                          \
    OHA(int, piv, OH_NX)                                                                   \
    OHA(int, pad, 2)

/* The filter's counters (omnihinf.core.FILTER_COUNTERS). */
#define OH_FILTER_COUNTERS(OHS, OHA, OHN)                                                  \
    OHS(int, updates) OHS(int, predicts) OHS(int, reductions)

#define OH_FILTER_FIELDS(OHS, OHA, OHN) OHN(oh_filter_cfg, cfg) OHN(oh_filter_ws, ws)

/* Latency: the filter's input history and anchor (oh_latency.h). */
#define OH_LATE_COUNTERS(OHS, OHA, OHN)                                                          \
    OHS(int, late) OHS(int, dropped_old) OHS(int, dropped_order) OHS(int, missing)             \
        OHS(int, repredicts)
#define OH_LATE_FIELDS(OHS, OHA, OHN)                                                            \
    OHA(oh_real, u, OH_LAT_N *OH_NU) /* input of period j at slot j % OH_LAT_N */          \
    OHA(oh_real, xa, OH_NX)          /* anchor estimate */                                 \
    OHA(oh_real, Pa, OH_NX *OH_NX)   /* and covariance */                                  \
    OHS(oh_real, ta)                 /* anchor time, s */                                  \
    OHS(oh_real, k)                  /* periods predicted (present time k dt) */           \
    OHS(oh_real, k0)                 /* oldest period in the history */                    \
    OH_LATE_COUNTERS(OHS, OHA, OHN)

/* Dead time and first-order lag between command and torque (oh_latency.h). */
#define OH_ACTUATOR_FIELDS(OHS, OHA, OHN)                                                        \
    OHS(oh_real, delay)                /* dead time, s */                                  \
    OHS(oh_real, lag)                  /* first-order lag, s */                            \
    OHA(oh_real, ua, OH_NU)            /* torque now (lag state) */                        \
    OHA(oh_real, cur, OH_NU)           /* delayed command now */                           \
    OHA(oh_real, tsw, OH_LAT_N)        /* switch times of the pending commands (ring) */   \
    OHA(oh_real, cmd, OH_LAT_N *OH_NU) /* pending commands */                              \
    OHS(oh_real, head)                 /* ring position */                                 \
    OHS(oh_real, count)                /* pending commands */

/* One robot of the compiled loop (oh_loop.h). */
#define OH_ROBOT_FIELDS(OHS, OHA, OHN)                                                           \
    OHN(oh_ctrl, ctrl)                                                                     \
    OHN(oh_filter, filt)                                                                   \
    OHN(oh_model, plant)                                                                   \
    OHA(oh_real, x, OH_NX)                                                                 \
    OHA(oh_real, xh, OH_NX)                                                                \
    OHS(oh_real, lim)             /* actuator clip, N m */                                 \
    OHA(oh_real, ext0, OH_NX)     /* constant disturbance acceleration */                  \
    OHA(oh_real, dist, 3)         /* random force stds (Fx, Fy, Tz), N, N, N m */          \
    OHA(oh_real, sstd, OH_NY)     /* sensor stds (m, m, rad) */                            \
    OHA(oh_real, sq, OH_NX)       /* sums of squared tracking errors (heading wrapped) */  \
    OHA(oh_real, y, OH_NY)                                                                 \
    OHA(oh_real, ext, OH_NX)                                                               \
    OHA(oh_real, xn, OH_NX)                                                                \
    OHA(oh_real, rk, 5 * OH_NX)                                                            \
    OHS(oh_real, kpos)            /* next step */                                          \
    OHS(oh_real, status)          /* OH_LOOP_* */                                          \
    OHS(oh_real, iters)           /* Newton iterations */                                  \
    OHS(oh_real, pad)                                                                      \
    OHS(oh_real, lat_md)          /* latency: measurement delay, s */                      \
    OHS(oh_real, lat_age)         /* age the filter is told, s (0: taken as current) */    \
    OHS(oh_real, lat_horizon)     /* controller prediction horizon, s (0: none) */         \
    OHS(oh_real, lat_jitter)      /* sampling jitter half-width, s */                      \
    OHS(oh_real, lat_comp)        /* 1: the filter predicts with the assumed drive */      \
    OHS(oh_real, lat_delta)       /* jitter offset of the present sampling instant, s */   \
    OHS(oh_real, hist_n)          /* state history: entries */                             \
    OHS(oh_real, hist_head)       /* oldest slot */                                        \
    OHA(oh_real, hT, OH_LAT_N)    /* true instants */                                      \
    OHA(oh_real, hX, OH_LAT_N *OH_NX) /* and states */                                     \
    OHA(oh_real, xs, OH_NX)                                                                \
    OHA(oh_real, xc, OH_NX)                                                                \
    OHA(oh_real, um, OH_NU)                                                                \
    OHA(oh_real, rk2, 5 * OH_NX)                                                           \
    OHN(oh_late, late)                                                                     \
    OHN(oh_actuator, act)  /* the plant's drive */                                         \
    OHN(oh_actuator, actm) /* the drive the compensation assumes */                        \
    OHN(oh_actuator, actp) /* scratch copy for the prediction */

#endif
