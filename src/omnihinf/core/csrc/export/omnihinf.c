/* The public API of omnihinf.h on the core (oh_core.h) with the baked-in configuration. */
#include "omnihinf.h"

static const oh_real Q_CTRL[36] = OMNIHINF_Q;
static const oh_real Q_FILT[36] = OMNIHINF_FQ;
static const oh_real W_FILT[36] = OMNIHINF_FW;
static const oh_real CTRIC[36] = OMNIHINF_FCTRIC;
static const oh_real RINV[9] = OMNIHINF_FRINV;
static const oh_real P0[36] = OMNIHINF_FP0;
static const oh_real SCALE[6] = OMNIHINF_SCALE;

static void zero(void *p, size_t n)
{
    unsigned char *b = (unsigned char *)p;
    size_t i;
    for (i = 0; i < n; i++)
        b[i] = 0;
}

static void set_model(oh_model *m)
{
    m->M = OMNIHINF_M;
    m->J = OMNIHINF_J;
    m->r = OMNIHINF_R;
    m->d = OMNIHINF_D;
    m->I = OMNIHINF_I;
    m->Bv = OMNIHINF_BV;
    m->Bvn = OMNIHINF_BVN;
    m->Bw = OMNIHINF_BW;
    m->Cv = OMNIHINF_CV;
    m->Cvn = OMNIHINF_CVN;
    m->Cw = OMNIHINF_CW;
    m->eps = OMNIHINF_EPS;
    m->paper = OMNIHINF_PAPER;
    m->smooth = OMNIHINF_SMOOTH;
    oh_model_derive(m);
}

size_t omnihinf_ctrl_size(void)
{
    return sizeof(omnihinf_ctrl);
}

int omnihinf_ctrl_init(omnihinf_ctrl *c)
{
    int i;
    if (!c)
        return OMNIHINF_ERR_ARG;
    zero(c, sizeof *c);
    set_model(&c->core.cfg.model);
    for (i = 0; i < 36; i++)
        c->core.cfg.Q[i] = Q_CTRL[i];
    c->core.cfg.r = OMNIHINF_R_WEIGHT;
    c->core.cfg.rho = OMNIHINF_RHO;
    oh_ctrl_cfg_defaults(&c->core.cfg);
    for (i = 0; i < 6; i++)
        c->core.cfg.scale[i] = SCALE[i];
    c->core.cfg.ulim = OMNIHINF_U_MAX;
    c->core.cfg.dt = OMNIHINF_DT;
    c->core.cfg.design = OMNIHINF_DESIGN;
    oh_ctrl_reset(&c->core);
    return OMNIHINF_OK;
}

int omnihinf_ctrl_step(omnihinf_ctrl *c, const omnihinf_real x_hat[6],
                       const omnihinf_real x_ref[6], omnihinf_real u[4])
{
    if (!c || !x_hat || !x_ref || !u)
        return OMNIHINF_ERR_ARG;
    return oh_ctrl_step(&c->core, x_hat, x_ref, u);
}

void omnihinf_ctrl_applied(omnihinf_ctrl *c, const omnihinf_real u[4])
{
    if (c && u)
        oh_ctrl_applied(&c->core, u);
}

size_t omnihinf_filter_size(void)
{
    return sizeof(omnihinf_filter);
}

int omnihinf_filter_init(omnihinf_filter *f, const omnihinf_real x0[6])
{
    oh_filter_cfg *cfg;
    oh_filter_ws *w;
    int i;
    if (!f || !x0)
        return OMNIHINF_ERR_ARG;
    if (!oh_all_finite(x0, 6))
        return OMNIHINF_ERR_NONFINITE;
    zero(f, sizeof *f);
    cfg = &f->core.cfg;
    w = &f->core.ws;
    set_model(&cfg->model);
    for (i = 0; i < 36; i++) {
        cfg->Q[i] = Q_FILT[i];
        cfg->W[i] = W_FILT[i];
        cfg->CtRiC[i] = CTRIC[i];
        w->P[i] = w->P_prior[i] = w->P_post[i] = w->P_upd[i] = P0[i];
        w->F[i] = (i % 7 == 0) ? OH_R(1.0) : OH_R(0.0);
    }
    for (i = 0; i < 9; i++)
        cfg->Rinv[i] = RINV[i];
    cfg->theta = OMNIHINF_THETA;
    cfg->dt = OMNIHINF_DT;
    cfg->zoh = 1;
    cfg->extended = 0;
    cfg->substeps = 4;
    for (i = 0; i < 6; i++)
        w->x[i] = w->x_prior[i] = w->x_post[i] = x0[i];
    w->theta_used = OMNIHINF_THETA;
    return OMNIHINF_OK;
}

int omnihinf_filter_update(omnihinf_filter *f, const omnihinf_real y[3])
{
    int st;
    if (!f || !y)
        return OMNIHINF_ERR_ARG;
    st = oh_filter_update(&f->core, y);
    return st == OH_WARN_THETA ? OMNIHINF_OK : st;
}

int omnihinf_filter_predict(omnihinf_filter *f, const omnihinf_real u[4])
{
    if (!f || !u)
        return OMNIHINF_ERR_ARG;
    return oh_filter_predict(&f->core, u);
}

void omnihinf_filter_state(const omnihinf_filter *f, omnihinf_real x[6])
{
    int i;
    if (!f || !x)
        return;
    for (i = 0; i < 6; i++)
        x[i] = f->core.ws.x[i];
}

void omnihinf_plant_step(omnihinf_real x[6], const omnihinf_real u[4], omnihinf_real dt)
{
    oh_model m;
    oh_real ws[30];
    set_model(&m);
    oh_rk4(&m, x, u, 0, dt, 4, x, ws);
}

/* ------------------------------------------------------------------ latency */
size_t omnihinf_late_size(void)
{
    return sizeof(omnihinf_late);
}

int omnihinf_late_init(omnihinf_late *h, const omnihinf_filter *f)
{
    if (!h || !f)
        return OMNIHINF_ERR_ARG;
    oh_late_reset(&h->core, &f->core);
    return OMNIHINF_OK;
}

int omnihinf_late_predict(omnihinf_late *h, omnihinf_filter *f, const omnihinf_real u[4])
{
    if (!h || !f || !u)
        return OMNIHINF_ERR_ARG;
    return oh_late_predict(&h->core, &f->core, u);
}

int omnihinf_late_update(omnihinf_late *h, omnihinf_filter *f, const omnihinf_real y[3],
                         omnihinf_real age)
{
    int st;
    if (!h || !f || !y)
        return OMNIHINF_ERR_ARG;
    if (!(age >= 0) || !oh_all_finite(&age, 1))
        return OMNIHINF_ERR_NONFINITE;
    st = oh_late_update(&h->core, &f->core, y, age);
    return st == OH_WARN_THETA ? OMNIHINF_OK : st;
}

int omnihinf_actuator_init(omnihinf_actuator *a, omnihinf_real delay, omnihinf_real lag)
{
    if (!a)
        return OMNIHINF_ERR_ARG;
    if (!(delay >= 0) || !(lag >= 0) || !oh_all_finite(&delay, 1) || !oh_all_finite(&lag, 1))
        return OMNIHINF_ERR_NONFINITE;
    oh_act_reset(&a->core, delay, lag);
    return OMNIHINF_OK;
}

int omnihinf_actuator_command(omnihinf_actuator *a, omnihinf_real t, const omnihinf_real u[4],
                              omnihinf_real mean[4])
{
    oh_real rk[30];
    int st;
    if (!a || !u || !mean)
        return OMNIHINF_ERR_ARG;
    if (!oh_all_finite(u, 4))
        return OMNIHINF_ERR_NONFINITE;
    st = oh_act_command(&a->core, t, u);
    oh_act_advance(&a->core, t, OMNIHINF_DT, 0, 0, 0, 1, rk, mean);
    return st;
}

int omnihinf_predict_ahead(const omnihinf_ctrl *c, const omnihinf_actuator *a,
                           omnihinf_actuator *work, const omnihinf_real x[6], omnihinf_real t,
                           omnihinf_real horizon, omnihinf_real out[6])
{
    oh_real rk[30], mean[4];
    int i;
    if (!c || !a || !work || !x || !out)
        return OMNIHINF_ERR_ARG;
    for (i = 0; i < 6; i++)
        out[i] = x[i];
    if (!(horizon > 0))
        return OMNIHINF_OK;
    work->core = a->core;
    oh_act_advance(&work->core, t, horizon, &c->core.cfg.model, out, 0, 2, rk, mean);
    return oh_all_finite(out, 6) ? OMNIHINF_OK : OMNIHINF_ERR_NONFINITE;
}
