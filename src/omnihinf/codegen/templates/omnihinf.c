/* @STAMP@ */
/* The public API of omnihinf.h on the core (oh_core.h) with the baked-in configuration. */
#include "omnihinf.h"

static const oh_real Q_CTRL[36] = @PREFIX@_Q;
static const oh_real Q_FILT[36] = @PREFIX@_FQ;
static const oh_real W_FILT[36] = @PREFIX@_FW;
static const oh_real CTRIC[36] = @PREFIX@_FCTRIC;
static const oh_real RINV[9] = @PREFIX@_FRINV;
static const oh_real P0[36] = @PREFIX@_FP0;
static const oh_real SCALE[6] = @PREFIX@_SCALE;

static void zero(void *p, size_t n)
{
    unsigned char *b = (unsigned char *)p;
    size_t i;
    for (i = 0; i < n; i++)
        b[i] = 0;
}

static void set_model(oh_model *m)
{
    m->M = @PREFIX@_M;
    m->J = @PREFIX@_J;
    m->r = @PREFIX@_R;
    m->d = @PREFIX@_D;
    m->I = @PREFIX@_I;
    m->Bv = @PREFIX@_BV;
    m->Bvn = @PREFIX@_BVN;
    m->Bw = @PREFIX@_BW;
    m->Cv = @PREFIX@_CV;
    m->Cvn = @PREFIX@_CVN;
    m->Cw = @PREFIX@_CW;
    m->eps = @PREFIX@_EPS;
    m->paper = @PREFIX@_PAPER;
    m->smooth = @PREFIX@_SMOOTH;
    oh_model_derive(m);
}

size_t @prefix@_ctrl_size(void)
{
    return sizeof(@prefix@_ctrl);
}

int @prefix@_ctrl_init(@prefix@_ctrl *c)
{
    int i;
    if (!c)
        return @PREFIX@_ERR_ARG;
    zero(c, sizeof *c);
    set_model(&c->core.cfg.model);
    for (i = 0; i < 36; i++)
        c->core.cfg.Q[i] = Q_CTRL[i];
    c->core.cfg.r = @PREFIX@_R_WEIGHT;
    c->core.cfg.rho = @PREFIX@_RHO;
    oh_ctrl_cfg_defaults(&c->core.cfg);
    for (i = 0; i < 6; i++)
        c->core.cfg.scale[i] = SCALE[i];
    c->core.cfg.ulim = @PREFIX@_U_MAX;
    c->core.cfg.dt = @PREFIX@_DT;
    c->core.cfg.design = @PREFIX@_DESIGN;
    oh_ctrl_reset(&c->core);
    return @PREFIX@_OK;
}

int @prefix@_ctrl_step(@prefix@_ctrl *c, const @prefix@_real x_hat[6],
                       const @prefix@_real x_ref[6], @prefix@_real u[4])
{
    if (!c || !x_hat || !x_ref || !u)
        return @PREFIX@_ERR_ARG;
    return oh_ctrl_step(&c->core, x_hat, x_ref, u);
}

void @prefix@_ctrl_applied(@prefix@_ctrl *c, const @prefix@_real u[4])
{
    if (c && u)
        oh_ctrl_applied(&c->core, u);
}

size_t @prefix@_filter_size(void)
{
    return sizeof(@prefix@_filter);
}

int @prefix@_filter_init(@prefix@_filter *f, const @prefix@_real x0[6])
{
    oh_filter_cfg *cfg;
    oh_filter_ws *w;
    int i;
    if (!f || !x0)
        return @PREFIX@_ERR_ARG;
    if (!oh_all_finite(x0, 6))
        return @PREFIX@_ERR_NONFINITE;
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
    cfg->theta = @PREFIX@_THETA;
    cfg->dt = @PREFIX@_DT;
    cfg->zoh = @PREFIX@_FZOH;
    cfg->extended = @PREFIX@_FEXTENDED;
    cfg->substeps = @PREFIX@_FSUBSTEPS;
    for (i = 0; i < 6; i++)
        w->x[i] = w->x_prior[i] = w->x_post[i] = x0[i];
    w->theta_used = @PREFIX@_THETA;
    return @PREFIX@_OK;
}

int @prefix@_filter_update(@prefix@_filter *f, const @prefix@_real y[3])
{
    int st;
    if (!f || !y)
        return @PREFIX@_ERR_ARG;
    st = oh_filter_update(&f->core, y);
    return st == OH_WARN_THETA ? @PREFIX@_OK : st;
}

int @prefix@_filter_predict(@prefix@_filter *f, const @prefix@_real u[4])
{
    if (!f || !u)
        return @PREFIX@_ERR_ARG;
    return oh_filter_predict(&f->core, u);
}

void @prefix@_filter_state(const @prefix@_filter *f, @prefix@_real x[6])
{
    int i;
    if (!f || !x)
        return;
    for (i = 0; i < 6; i++)
        x[i] = f->core.ws.x[i];
}

void @prefix@_plant_step(@prefix@_real x[6], const @prefix@_real u[4], @prefix@_real dt)
{
    oh_model m;
    oh_real ws[30];
    set_model(&m);
    oh_rk4(&m, x, u, 0, dt, 4, x, ws);
}

/* ------------------------------------------------------------------ latency */
size_t @prefix@_late_size(void)
{
    return sizeof(@prefix@_late);
}

int @prefix@_late_init(@prefix@_late *h, const @prefix@_filter *f)
{
    if (!h || !f)
        return @PREFIX@_ERR_ARG;
    oh_late_reset(&h->core, &f->core);
    return @PREFIX@_OK;
}

int @prefix@_late_predict(@prefix@_late *h, @prefix@_filter *f, const @prefix@_real u[4])
{
    if (!h || !f || !u)
        return @PREFIX@_ERR_ARG;
    return oh_late_predict(&h->core, &f->core, u);
}

int @prefix@_late_update(@prefix@_late *h, @prefix@_filter *f, const @prefix@_real y[3],
                         @prefix@_real age)
{
    int st;
    if (!h || !f || !y)
        return @PREFIX@_ERR_ARG;
    if (!(age >= 0) || !oh_all_finite(&age, 1))
        return @PREFIX@_ERR_NONFINITE;
    st = oh_late_update(&h->core, &f->core, y, age);
    return st == OH_WARN_THETA ? @PREFIX@_OK : st;
}

int @prefix@_actuator_init(@prefix@_actuator *a, @prefix@_real delay, @prefix@_real lag)
{
    if (!a)
        return @PREFIX@_ERR_ARG;
    if (!(delay >= 0) || !(lag >= 0) || !oh_all_finite(&delay, 1) || !oh_all_finite(&lag, 1))
        return @PREFIX@_ERR_NONFINITE;
    oh_act_reset(&a->core, delay, lag);
    return @PREFIX@_OK;
}

int @prefix@_actuator_command(@prefix@_actuator *a, @prefix@_real t, const @prefix@_real u[4],
                              @prefix@_real mean[4])
{
    oh_real rk[30];
    int st;
    if (!a || !u || !mean)
        return @PREFIX@_ERR_ARG;
    if (!oh_all_finite(u, 4))
        return @PREFIX@_ERR_NONFINITE;
    st = oh_act_command(&a->core, t, u);
    oh_act_advance(&a->core, t, @PREFIX@_DT, 0, 0, 0, 1, rk, mean);
    return st;
}

int @prefix@_predict_ahead(const @prefix@_ctrl *c, const @prefix@_actuator *a,
                           @prefix@_actuator *work, const @prefix@_real x[6], @prefix@_real t,
                           @prefix@_real horizon, @prefix@_real out[6])
{
    oh_real rk[30], mean[4];
    int i;
    if (!c || !a || !work || !x || !out)
        return @PREFIX@_ERR_ARG;
    for (i = 0; i < 6; i++)
        out[i] = x[i];
    if (!(horizon > 0))
        return @PREFIX@_OK;
    work->core = a->core;
    oh_act_advance(&work->core, t, horizon, &c->core.cfg.model, out, 0, 2, rk, mean);
    return oh_all_finite(out, 6) ? @PREFIX@_OK : @PREFIX@_ERR_NONFINITE;
}
