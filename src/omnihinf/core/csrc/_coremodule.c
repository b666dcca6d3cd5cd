/* omnihinf._core: the Python binding of the C core (buffer protocol, no NumPy headers).
 *
 * Every object (controller, filter, robot) lives in a caller-owned float64 array of
 * layout()["<kind>_size"] bytes; the functions take such arrays and float64 vectors. */
#define PY_SSIZE_T_CLEAN
#include <Python.h>
#include <stddef.h>
#include <string.h>

#include "oh_core.h"
#include "oh_loop.h"

typedef struct {
    Py_buffer view;
    int held;
} buf_t;

static void release(buf_t *b, int n)
{
    int i;
    for (i = 0; i < n; i++)
        if (b[i].held) {
            PyBuffer_Release(&b[i].view);
            b[i].held = 0;
        }
}

/* Take a C-contiguous float64 (or, for kind 'q', int64) buffer of at least need bytes. */
static void *take(PyObject *o, buf_t *b, Py_ssize_t need, int writable, char kind,
                  const char *name)
{
    int flags = PyBUF_C_CONTIGUOUS | PyBUF_FORMAT | (writable ? PyBUF_WRITABLE : 0);
    char f;
    if (PyObject_GetBuffer(o, &b->view, flags) < 0) {
        PyErr_Format(PyExc_TypeError, "%s: expected a C-contiguous%s float64 array", name,
                     writable ? " writable" : "");
        return NULL;
    }
    b->held = 1;
    f = b->view.format ? b->view.format[0] : 'B';
    if (f == '<' || f == '=' || f == '@')
        f = b->view.format[1];
    if (kind == 'd' && !(f == 'd' && b->view.itemsize == 8)) {
        PyErr_Format(PyExc_TypeError, "%s: expected float64 data", name);
        return NULL;
    }
    if (kind == 'q' && !((f == 'q' || f == 'l') && b->view.itemsize == 8)) {
        PyErr_Format(PyExc_TypeError, "%s: expected int64 data", name);
        return NULL;
    }
    if (b->view.len < need) {
        PyErr_Format(PyExc_ValueError, "%s: need %zd bytes, got %zd", name, need,
                     b->view.len);
        return NULL;
    }
    return b->view.buf;
}

#define NEED(n) ((Py_ssize_t)((n) * sizeof(oh_real)))
#define ARGC(n)                                                                         \
    if (nargs != (n)) {                                                                 \
        PyErr_Format(PyExc_TypeError, "expected %d arguments, got %zd", (n), nargs);   \
        return NULL;                                                                    \
    }

static PyObject *py_model_derive(PyObject *self, PyObject *const *args, Py_ssize_t nargs)
{
    buf_t b[1];
    memset(b, 0, sizeof b);
    oh_model *m;
    (void)self;
    ARGC(1);
    m = take(args[0], &b[0], sizeof(oh_model), 1, 'd', "model");
    if (!m)
        goto fail;
    oh_model_derive(m);
    release(b, 1);
    Py_RETURN_NONE;
fail:
    release(b, 1);
    return NULL;
}

static PyObject *py_dynamics(PyObject *self, PyObject *const *args, Py_ssize_t nargs)
{
    buf_t b[5];
    memset(b, 0, sizeof b);
    oh_model *m;
    oh_real *x, *u, *ext = NULL, *out;
    (void)self;
    ARGC(5);
    if (!(m = take(args[0], &b[0], sizeof(oh_model), 0, 'd', "model")) ||
        !(x = take(args[1], &b[1], NEED(OH_NX), 0, 'd', "x")) ||
        !(u = take(args[2], &b[2], NEED(OH_NU), 0, 'd', "u")))
        goto fail;
    if (args[3] != Py_None && !(ext = take(args[3], &b[3], NEED(OH_NX), 0, 'd', "ext")))
        goto fail;
    if (!(out = take(args[4], &b[4], NEED(OH_NX), 1, 'd', "out")))
        goto fail;
    oh_dynamics(m, x, u, ext, out);
    release(b, 5);
    Py_RETURN_NONE;
fail:
    release(b, 5);
    return NULL;
}

static PyObject *py_linearise(PyObject *self, PyObject *const *args, Py_ssize_t nargs)
{
    buf_t b[5];
    memset(b, 0, sizeof b);
    oh_model *m;
    oh_real *x, *u, *A, *B;
    (void)self;
    ARGC(5);
    if (!(m = take(args[0], &b[0], sizeof(oh_model), 0, 'd', "model")) ||
        !(x = take(args[1], &b[1], NEED(OH_NX), 0, 'd', "x")) ||
        !(u = take(args[2], &b[2], NEED(OH_NU), 0, 'd', "u")) ||
        !(A = take(args[3], &b[3], NEED(OH_NX * OH_NX), 1, 'd', "A")) ||
        !(B = take(args[4], &b[4], NEED(OH_NX * OH_NU), 1, 'd', "B")))
        goto fail;
    oh_linearise(m, x, u, A, B);
    release(b, 5);
    Py_RETURN_NONE;
fail:
    release(b, 5);
    return NULL;
}

static PyObject *py_rk4(PyObject *self, PyObject *const *args, Py_ssize_t nargs)
{
    buf_t b[5];
    memset(b, 0, sizeof b);
    oh_model *m;
    oh_real *x, *u, *ext = NULL, *out, ws[30];
    double dt;
    long sub;
    (void)self;
    ARGC(7);
    dt = PyFloat_AsDouble(args[4]);
    sub = PyLong_AsLong(args[5]);
    if (PyErr_Occurred())
        return NULL;
    if (sub < 1) {
        PyErr_SetString(PyExc_ValueError, "substeps: must be >= 1");
        return NULL;
    }
    if (!(m = take(args[0], &b[0], sizeof(oh_model), 0, 'd', "model")) ||
        !(x = take(args[1], &b[1], NEED(OH_NX), 0, 'd', "x")) ||
        !(u = take(args[2], &b[2], NEED(OH_NU), 0, 'd', "u")))
        goto fail;
    if (args[3] != Py_None && !(ext = take(args[3], &b[3], NEED(OH_NX), 0, 'd', "ext")))
        goto fail;
    if (!(out = take(args[6], &b[4], NEED(OH_NX), 1, 'd', "out")))
        goto fail;
    oh_rk4(m, x, u, ext, (oh_real)dt, (int)sub, out, ws);
    release(b, 5);
    Py_RETURN_NONE;
fail:
    release(b, 5);
    return NULL;
}

/* rk4_batch(models, X, U, dt, substeps, out): oh_rk4 for each row of X (n x 6) with the
 * torques of the same row of U (n x 4); models is one oh_model block or n of them. */
static PyObject *py_rk4_batch(PyObject *self, PyObject *const *args, Py_ssize_t nargs)
{
    buf_t b[4];
    oh_real *M, *X, *U, *out, ws[30];
    double dt;
    long sub;
    Py_ssize_t n, nm, i, msz = (Py_ssize_t)(sizeof(oh_model) / sizeof(oh_real));
    (void)self;
    memset(b, 0, sizeof b);
    ARGC(6);
    dt = PyFloat_AsDouble(args[3]);
    sub = PyLong_AsLong(args[4]);
    if (PyErr_Occurred())
        return NULL;
    if (sub < 1) {
        PyErr_SetString(PyExc_ValueError, "substeps: must be >= 1");
        return NULL;
    }
    if (!(X = take(args[1], &b[1], 0, 0, 'd', "X")))
        goto fail;
    n = b[1].view.len / (Py_ssize_t)(OH_NX * sizeof(oh_real));
    if (!(M = take(args[0], &b[0], sizeof(oh_model), 0, 'd', "models")) ||
        !(U = take(args[2], &b[2], NEED(OH_NU * n), 0, 'd', "U")) ||
        !(out = take(args[5], &b[3], NEED(OH_NX * n), 1, 'd', "out")))
        goto fail;
    nm = b[0].view.len / (Py_ssize_t)sizeof(oh_model);
    if (nm != 1 && nm < n) {
        PyErr_SetString(PyExc_ValueError, "models: give one model block or one per row");
        goto fail;
    }
    Py_BEGIN_ALLOW_THREADS
    for (i = 0; i < n; i++)
        oh_rk4((const oh_model *)(M + (nm == 1 ? 0 : i * msz)), X + OH_NX * i, U + OH_NU * i, 0,
               (oh_real)dt, (int)sub, out + OH_NX * i, ws);
    Py_END_ALLOW_THREADS
    release(b, 4);
    Py_RETURN_NONE;
fail:
    release(b, 4);
    return NULL;
}

static PyObject *py_ctrl_reset(PyObject *self, PyObject *const *args, Py_ssize_t nargs)
{
    buf_t b[1];
    memset(b, 0, sizeof b);
    oh_ctrl *c;
    (void)self;
    ARGC(1);
    if (!(c = take(args[0], &b[0], sizeof(oh_ctrl), 1, 'd', "ctrl")))
        goto fail;
    oh_ctrl_reset(c);
    release(b, 1);
    Py_RETURN_NONE;
fail:
    release(b, 1);
    return NULL;
}

static PyObject *py_ctrl_defaults(PyObject *self, PyObject *const *args, Py_ssize_t nargs)
{
    buf_t b[1];
    memset(b, 0, sizeof b);
    oh_ctrl *c;
    (void)self;
    ARGC(1);
    if (!(c = take(args[0], &b[0], sizeof(oh_ctrl), 1, 'd', "ctrl")))
        goto fail;
    oh_ctrl_cfg_defaults(&c->cfg);
    release(b, 1);
    Py_RETURN_NONE;
fail:
    release(b, 1);
    return NULL;
}

static PyObject *py_ctrl_step(PyObject *self, PyObject *const *args, Py_ssize_t nargs)
{
    buf_t b[4];
    memset(b, 0, sizeof b);
    oh_ctrl *c;
    oh_real *x, *xr, *u;
    int st;
    (void)self;
    ARGC(4);
    if (!(c = take(args[0], &b[0], sizeof(oh_ctrl), 1, 'd', "ctrl")) ||
        !(x = take(args[1], &b[1], NEED(OH_NX), 0, 'd', "x_hat")) ||
        !(xr = take(args[2], &b[2], NEED(OH_NX), 0, 'd', "x_ref")) ||
        !(u = take(args[3], &b[3], NEED(OH_NU), 1, 'd', "u")))
        goto fail;
    st = oh_ctrl_step(c, x, xr, u);
    release(b, 4);
    return PyLong_FromLong(st);
fail:
    release(b, 4);
    return NULL;
}

static PyObject *py_ctrl_gain(PyObject *self, PyObject *const *args, Py_ssize_t nargs)
{
    buf_t b[2];
    memset(b, 0, sizeof b);
    oh_ctrl *c;
    oh_real *x;
    int st;
    (void)self;
    ARGC(2);
    if (!(c = take(args[0], &b[0], sizeof(oh_ctrl), 1, 'd', "ctrl")) ||
        !(x = take(args[1], &b[1], NEED(OH_NX), 0, 'd', "x_hat")))
        goto fail;
    st = oh_ctrl_gain(c, x);
    release(b, 2);
    return PyLong_FromLong(st);
fail:
    release(b, 2);
    return NULL;
}

static PyObject *py_ctrl_applied(PyObject *self, PyObject *const *args, Py_ssize_t nargs)
{
    buf_t b[2];
    memset(b, 0, sizeof b);
    oh_ctrl *c;
    oh_real *u;
    (void)self;
    ARGC(2);
    if (!(c = take(args[0], &b[0], sizeof(oh_ctrl), 1, 'd', "ctrl")) ||
        !(u = take(args[1], &b[1], NEED(OH_NU), 0, 'd', "u")))
        goto fail;
    oh_ctrl_applied(c, u);
    release(b, 2);
    Py_RETURN_NONE;
fail:
    release(b, 2);
    return NULL;
}

/* care(ctrl, which): solve at the ctrl's A, S (which: 0 = warm/cold as a step does,
 * 1 = cold only, 2 = Newton only). */
static PyObject *py_care(PyObject *self, PyObject *const *args, Py_ssize_t nargs)
{
    buf_t b[1];
    memset(b, 0, sizeof b);
    oh_ctrl *c;
    long which;
    int st;
    (void)self;
    ARGC(2);
    which = PyLong_AsLong(args[1]);
    if (PyErr_Occurred())
        return NULL;
    if (!(c = take(args[0], &b[0], sizeof(oh_ctrl), 1, 'd', "ctrl")))
        goto fail;
    st = which == 1 ? oh_care_cold(c) : which == 2 ? oh_care_newton(c) : oh_ctrl_solve(c);
    release(b, 1);
    return PyLong_FromLong(st);
fail:
    release(b, 1);
    return NULL;
}

static PyObject *py_filter_update(PyObject *self, PyObject *const *args, Py_ssize_t nargs)
{
    buf_t b[2];
    memset(b, 0, sizeof b);
    oh_filter *f;
    oh_real *y;
    int st;
    (void)self;
    ARGC(2);
    if (!(f = take(args[0], &b[0], sizeof(oh_filter), 1, 'd', "filter")) ||
        !(y = take(args[1], &b[1], NEED(OH_NY), 0, 'd', "y")))
        goto fail;
    st = oh_filter_update(f, y);
    release(b, 2);
    return PyLong_FromLong(st);
fail:
    release(b, 2);
    return NULL;
}

static PyObject *py_filter_predict(PyObject *self, PyObject *const *args, Py_ssize_t nargs)
{
    buf_t b[2];
    memset(b, 0, sizeof b);
    oh_filter *f;
    oh_real *u;
    int st;
    (void)self;
    ARGC(2);
    if (!(f = take(args[0], &b[0], sizeof(oh_filter), 1, 'd', "filter")) ||
        !(u = take(args[1], &b[1], NEED(OH_NU), 0, 'd', "u")))
        goto fail;
    st = oh_filter_predict(f, u);
    release(b, 2);
    return PyLong_FromLong(st);
fail:
    release(b, 2);
    return NULL;
}

static PyObject *py_filter_theta_bound(PyObject *self, PyObject *const *args,
                                       Py_ssize_t nargs)
{
    buf_t b[2];
    memset(b, 0, sizeof b);
    oh_filter *f;
    oh_real *P, v;
    (void)self;
    ARGC(2);
    if (!(f = take(args[0], &b[0], sizeof(oh_filter), 1, 'd', "filter")) ||
        !(P = take(args[1], &b[1], NEED(OH_NX * OH_NX), 0, 'd', "P")))
        goto fail;
    v = oh_filter_theta_bound(f, P);
    release(b, 2);
    return PyFloat_FromDouble((double)v);
fail:
    release(b, 2);
    return NULL;
}

/* loop(robots, n_total, i0, i1, k_end, k_noise, m_noise, opts, dt, xref, K, dnoise,
 *      snoise, Xs, Us, Xhs, Ucs, Ys, Ts): oh_loop with the GIL released. */
static PyObject *py_loop(PyObject *self, PyObject *const *args, Py_ssize_t nargs)
{
    buf_t b[13];
    memset(b, 0, sizeof b);
    long nt, i0, i1, k_end, k_noise, m_noise, K;
    double dt;
    oh_robot *rb;
    long long *opts;
    oh_real *xref, *dn, *sn, *Xs, *Us, *Xhs, *Ucs, *Ys, *Ts, *jn, *xrc;
    (void)self;
    ARGC(21);
    nt = PyLong_AsLong(args[1]);
    i0 = PyLong_AsLong(args[2]);
    i1 = PyLong_AsLong(args[3]);
    k_end = PyLong_AsLong(args[4]);
    k_noise = PyLong_AsLong(args[5]);
    m_noise = PyLong_AsLong(args[6]);
    dt = PyFloat_AsDouble(args[8]);
    K = PyLong_AsLong(args[10]);
    if (PyErr_Occurred())
        return NULL;
    if (i0 < 0 || i1 > nt || i0 > i1 || k_end > K) {
        PyErr_SetString(PyExc_ValueError, "loop: robot or step range out of bounds");
        return NULL;
    }
    if (!(rb = take(args[0], &b[0], (Py_ssize_t)(nt * sizeof(oh_robot)), 1, 'd', "robots")) ||
        !(opts = take(args[7], &b[1], (Py_ssize_t)(OH_OPT_END * 8), 0, 'q', "opts")) ||
        !(xref = take(args[9], &b[2], NEED(K * OH_NX), 0, 'd', "xref")))
        goto fail;
    {
        int st_x = opts[OH_OPT_STORE_X] != 0, st_a = opts[OH_OPT_STORE_ALL] != 0;
        int tim = opts[OH_OPT_TIMING] != 0;
        /* the noise arrays hold triples: forces (Fx, Fy, Tz) and measurements */
        Py_ssize_t nk = (Py_ssize_t)nt * K, nm = (Py_ssize_t)nt * m_noise * 3;
        Py_ssize_t need_n = (k_end > 0 && i1 > i0) ? nm : 0;
        if (!(dn = take(args[11], &b[3], opts[OH_OPT_DIST] ? NEED(need_n) : 0, 0, 'd',
                        "dnoise")) ||
            !(sn = take(args[12], &b[4], opts[OH_OPT_SENSOR] ? NEED(need_n) : 0, 0, 'd',
                        "snoise")) ||
            !(Xs = take(args[13], &b[5], st_x ? NEED(nk * OH_NX) : 0, 1, 'd', "Xs")) ||
            !(Us = take(args[14], &b[6], st_x ? NEED(nk * OH_NU) : 0, 1, 'd', "Us")) ||
            !(Xhs = take(args[15], &b[7], st_a ? NEED(nk * OH_NX) : 0, 1, 'd', "Xhs")) ||
            !(Ucs = take(args[16], &b[8], st_a ? NEED(nk * OH_NU) : 0, 1, 'd', "Ucs")) ||
            !(Ys = take(args[17], &b[9], st_a ? NEED(nk * OH_NY) : 0, 1, 'd', "Ys")))
            goto fail;
        if (!(Ts = take(args[18], &b[10], tim ? NEED(nk) : 0, 1, 'd', "Ts")))
            goto fail;
        {
            int lat = opts[OH_OPT_LATENCY] == 2; /* 2: with jitter draws */
            Py_ssize_t need_j = (k_end > 0 && i1 > i0) ? (Py_ssize_t)nt * m_noise : 0;
            if (!(jn = take(args[19], &b[11], lat ? NEED(need_j) : 0, 0, 'd', "jnoise")) ||
                !(xrc = take(args[20], &b[12], NEED(K * OH_NX), 0, 'd', "xref_ctrl")))
                goto fail;
        }
        Py_BEGIN_ALLOW_THREADS
        oh_loop(rb, i0, i1, k_end, k_noise, m_noise, opts, (oh_real)dt, xref, K, dn, sn, Xs,
                Us, Xhs, Ucs, Ys, Ts, jn, xrc);
        Py_END_ALLOW_THREADS
    }
    release(b, 13);
    Py_RETURN_NONE;
fail:
    release(b, 13);
    return NULL;
}

/* filter_predict_h(filter, u, h): oh_filter_predict_h. */
static PyObject *py_filter_predict_h(PyObject *self, PyObject *const *args, Py_ssize_t nargs)
{
    buf_t b[2];
    memset(b, 0, sizeof b);
    oh_filter *f;
    oh_real *u;
    double h;
    int st;
    (void)self;
    ARGC(3);
    h = PyFloat_AsDouble(args[2]);
    if (PyErr_Occurred())
        return NULL;
    if (!(f = take(args[0], &b[0], sizeof(oh_filter), 1, 'd', "filter")) ||
        !(u = take(args[1], &b[1], NEED(OH_NU), 0, 'd', "u")))
        goto fail;
    st = oh_filter_predict_h(f, u, (oh_real)h);
    release(b, 2);
    return PyLong_FromLong(st);
fail:
    release(b, 2);
    return NULL;
}

/* robot_latency_reset(robot, act_delay, act_lag, assumed_delay, assumed_lag). */
static PyObject *py_robot_latency_reset(PyObject *self, PyObject *const *args,
                                        Py_ssize_t nargs)
{
    buf_t b[1];
    memset(b, 0, sizeof b);
    oh_robot *rb;
    double v[4];
    int i;
    (void)self;
    ARGC(5);
    for (i = 0; i < 4; i++)
        v[i] = PyFloat_AsDouble(args[1 + i]);
    if (PyErr_Occurred())
        return NULL;
    if (!(rb = take(args[0], &b[0], sizeof(oh_robot), 1, 'd', "robot")))
        goto fail;
    oh_robot_latency_reset(rb, (oh_real)v[0], (oh_real)v[1], (oh_real)v[2], (oh_real)v[3]);
    release(b, 1);
    Py_RETURN_NONE;
fail:
    release(b, 1);
    return NULL;
}

/* time_filter(filter, Y, U, T): oh_time_filter over len(T) periods. */
static PyObject *py_time_filter(PyObject *self, PyObject *const *args, Py_ssize_t nargs)
{
    buf_t b[4];
    oh_filter *f;
    oh_real *Y, *U, *T;
    Py_ssize_t n;
    (void)self;
    memset(b, 0, sizeof b);
    ARGC(4);
    if (!(T = take(args[3], &b[3], 0, 1, 'd', "T")))
        goto fail;
    n = b[3].view.len / (Py_ssize_t)sizeof(oh_real);
    if (!(f = take(args[0], &b[0], sizeof(oh_filter), 1, 'd', "filter")) ||
        !(Y = take(args[1], &b[1], NEED(OH_NY * n), 0, 'd', "Y")) ||
        !(U = take(args[2], &b[2], NEED(OH_NU * n), 0, 'd', "U")))
        goto fail;
    Py_BEGIN_ALLOW_THREADS
    oh_time_filter(f, (long)n, Y, U, T);
    Py_END_ALLOW_THREADS
    release(b, 4);
    Py_RETURN_NONE;
fail:
    release(b, 4);
    return NULL;
}

/* Append (name, offset, size, type, count) to the list lst; -1 on failure. */
static int field(PyObject *lst, const char *name, size_t off, size_t size, const char *type,
                 long count)
{
    PyObject *t = Py_BuildValue("(snnsl)", name, (Py_ssize_t)off, (Py_ssize_t)size, type, count);
    int r;
    if (!t)
        return -1;
    r = PyList_Append(lst, t);
    Py_DECREF(t);
    return r;
}

/* The fields of struct OH_T, expanded from its list in oh_fields.h. */
#define F_ADD(name, count, type)                                                            \
    if (field(lst, #name, offsetof(OH_T, name), sizeof(((OH_T *)0)->name), #type,           \
              (long)(count)) < 0)                                                           \
        goto fail;
#define F_S(type, name) F_ADD(name, 1, type)
#define F_A(type, name, count) F_ADD(name, count, type)
#define F_N(type, name) F_ADD(name, 1, type)
#define STRUCT(T, LIST)                                                                    \
    lst = PyList_New(0);                                                                    \
    if (!lst)                                                                               \
        goto fail;                                                                          \
    LIST(F_S, F_A, F_N)                                                                     \
    entry = Py_BuildValue("(nN)", (Py_ssize_t)sizeof(T), lst);                              \
    lst = NULL;                                                                             \
    if (!entry || PyDict_SetItemString(d, #T, entry) < 0)                                   \
        goto fail;                                                                          \
    Py_CLEAR(entry);

/* {"real_size": sizeof(oh_real), "oh_model": (size, [(name, offset, size, type,
 * count), ...]), ...} for every struct of oh_fields.h; the counters' names under
 * "counters". */
static PyObject *py_layout(PyObject *self, PyObject *const *args, Py_ssize_t nargs)
{
    PyObject *d = PyDict_New(), *lst = NULL, *entry = NULL, *cnt = NULL;
    (void)self;
    (void)args;
    ARGC(0);
    if (!d)
        return NULL;
    entry = PyLong_FromSize_t(sizeof(oh_real));
    if (!entry || PyDict_SetItemString(d, "real_size", entry) < 0)
        goto fail;
    Py_CLEAR(entry);
#define OH_T oh_model
    STRUCT(oh_model, OH_MODEL_FIELDS)
#undef OH_T
#define OH_T oh_ctrl_cfg
    STRUCT(oh_ctrl_cfg, OH_CTRL_CFG_FIELDS)
#undef OH_T
#define OH_T oh_ctrl_state
    STRUCT(oh_ctrl_state, OH_CTRL_STATE_FIELDS)
#undef OH_T
#define OH_T oh_ctrl_cache
    STRUCT(oh_ctrl_cache, OH_CTRL_CACHE_FIELDS)
#undef OH_T
#define OH_T oh_ctrl_scratch
    STRUCT(oh_ctrl_scratch, OH_CTRL_SCRATCH_FIELDS)
#undef OH_T
#define OH_T oh_ctrl_stats
    STRUCT(oh_ctrl_stats, OH_CTRL_STATS_FIELDS)
#undef OH_T
#define OH_T oh_ctrl_ws
    STRUCT(oh_ctrl_ws, OH_CTRL_WS_FIELDS)
#undef OH_T
#define OH_T oh_ctrl
    STRUCT(oh_ctrl, OH_CTRL_FIELDS)
#undef OH_T
#define OH_T oh_filter_cfg
    STRUCT(oh_filter_cfg, OH_FILTER_CFG_FIELDS)
#undef OH_T
#define OH_T oh_filter_ws
    STRUCT(oh_filter_ws, OH_FILTER_WS_FIELDS)
#undef OH_T
#define OH_T oh_filter
    STRUCT(oh_filter, OH_FILTER_FIELDS)
#undef OH_T
#define OH_T oh_late
    STRUCT(oh_late, OH_LATE_FIELDS)
#undef OH_T
#define OH_T oh_actuator
    STRUCT(oh_actuator, OH_ACTUATOR_FIELDS)
#undef OH_T
#define OH_T oh_robot
    STRUCT(oh_robot, OH_ROBOT_FIELDS)
#undef OH_T
    /* the counter groups: their names in order (each a run of fields of its struct) */
    cnt = PyDict_New();
    if (!cnt || PyDict_SetItemString(d, "counters", cnt) < 0)
        goto fail;
#define C_S(type, name) #name,
#define COUNTERS(key, LIST)                                                                \
    {                                                                                       \
        static const char *names[] = {LIST(C_S, C_S, C_S) NULL};                           \
        PyObject *t = PyTuple_New((Py_ssize_t)(sizeof names / sizeof names[0] - 1));        \
        Py_ssize_t i;                                                                       \
        if (!t)                                                                             \
            goto fail;                                                                      \
        for (i = 0; names[i]; i++)                                                          \
            PyTuple_SET_ITEM(t, i, PyUnicode_FromString(names[i]));                         \
        if (PyDict_SetItemString(cnt, key, t) < 0) {                                        \
            Py_DECREF(t);                                                                   \
            goto fail;                                                                      \
        }                                                                                   \
        Py_DECREF(t);                                                                       \
    }
    COUNTERS("ctrl", OH_CTRL_COUNTERS)
    COUNTERS("filter", OH_FILTER_COUNTERS)
    COUNTERS("late", OH_LATE_COUNTERS)
#undef COUNTERS
#undef C_S
    Py_DECREF(cnt);
    return d;
fail:
    Py_XDECREF(lst);
    Py_XDECREF(entry);
    Py_XDECREF(cnt);
    Py_DECREF(d);
    return NULL;
}
#undef STRUCT
#undef F_ADD
#undef F_S
#undef F_A
#undef F_N

static PyMethodDef methods[] = {
    {"layout", (PyCFunction)(void (*)(void))py_layout, METH_FASTCALL, "Sizes and byte offsets."},
    {"model_derive", (PyCFunction)(void (*)(void))py_model_derive, METH_FASTCALL, "oh_model_derive."},
    {"dynamics", (PyCFunction)(void (*)(void))py_dynamics, METH_FASTCALL, "oh_dynamics."},
    {"linearise", (PyCFunction)(void (*)(void))py_linearise, METH_FASTCALL, "oh_linearise."},
    {"rk4", (PyCFunction)(void (*)(void))py_rk4, METH_FASTCALL, "oh_rk4."},
    {"rk4_batch", (PyCFunction)(void (*)(void))py_rk4_batch, METH_FASTCALL, "oh_rk4 over rows."},
    {"ctrl_defaults", (PyCFunction)(void (*)(void))py_ctrl_defaults, METH_FASTCALL, "oh_ctrl_cfg_defaults."},
    {"ctrl_reset", (PyCFunction)(void (*)(void))py_ctrl_reset, METH_FASTCALL, "oh_ctrl_reset."},
    {"ctrl_step", (PyCFunction)(void (*)(void))py_ctrl_step, METH_FASTCALL, "oh_ctrl_step."},
    {"ctrl_gain", (PyCFunction)(void (*)(void))py_ctrl_gain, METH_FASTCALL, "oh_ctrl_gain."},
    {"ctrl_applied", (PyCFunction)(void (*)(void))py_ctrl_applied, METH_FASTCALL, "oh_ctrl_applied."},
    {"care", (PyCFunction)(void (*)(void))py_care, METH_FASTCALL, "Riccati solve at the ctrl's A, S."},
    {"filter_update", (PyCFunction)(void (*)(void))py_filter_update, METH_FASTCALL, "oh_filter_update."},
    {"filter_predict", (PyCFunction)(void (*)(void))py_filter_predict, METH_FASTCALL, "oh_filter_predict."},
    {"filter_theta_bound", (PyCFunction)(void (*)(void))py_filter_theta_bound, METH_FASTCALL, "oh_filter_theta_bound."},
    {"time_filter", (PyCFunction)(void (*)(void))py_time_filter, METH_FASTCALL, "oh_time_filter (benchmarks)."},
    {"loop", (PyCFunction)(void (*)(void))py_loop, METH_FASTCALL, "oh_loop (GIL released)."},
    {"filter_predict_h", (PyCFunction)(void (*)(void))py_filter_predict_h, METH_FASTCALL, "oh_filter_predict_h."},
    {"robot_latency_reset", (PyCFunction)(void (*)(void))py_robot_latency_reset, METH_FASTCALL, "oh_robot_latency_reset."},
    {NULL, NULL, 0, NULL}};

static struct PyModuleDef moddef = {PyModuleDef_HEAD_INIT, "_core",
                                    "The omnihinf C core (see csrc/oh_core.h).", -1, methods,
                                    NULL, NULL, NULL, NULL};

PyMODINIT_FUNC PyInit__core(void)
{
    return PyModule_Create(&moddef);
}
