/* The robot model (both forms, both friction laws), its linearisation and RK4.
 * The readable reference is omnihinf.model / omnihinf.linearisation (NumPy); the tests
 * check these functions equal to it. */
#include <math.h>

#include "oh_core.h"

#define OH_PI OH_R(3.14159265358979323846)

void oh_model_derive(oh_model *m)
{
    m->iM = OH_R(1.0) / m->M;
    m->iJ = OH_R(1.0) / m->J;
    m->k = m->I / (m->M * m->r);
    m->kw = m->d * m->I / (m->J * m->r);
}

static oh_real sigma(oh_real v, int smooth, oh_real eps)
{
    if (smooth)
        return OH_TANH(v / eps);
    return (oh_real)((v > 0) - (v < 0));
}

static oh_real dsigma(oh_real v, int smooth, oh_real eps)
{
    oh_real t;
    if (!smooth)
        return OH_R(0.0);
    t = OH_TANH(v / eps);
    return (OH_R(1.0) - t * t) / eps;
}

oh_real oh_wrap(oh_real a)
{
    /* a - 2 pi floor((a + pi) / (2 pi)), then (-pi, pi] */
    oh_real two_pi = OH_R(2.0) * OH_PI;
    oh_real w = OH_FMOD(a + OH_PI, two_pi);
    if (w < 0)
        w += two_pi;
    w -= OH_PI;
    if (w <= -OH_PI)
        w += two_pi;
    return w;
}

void oh_dynamics(const oh_model *m, const oh_real x[OH_NX], const oh_real u[OH_NU],
                 const oh_real *ext, oh_real out[OH_NX])
{
    int smooth = m->smooth != 0, i;
    oh_real c = OH_COS(x[4]), s = OH_SIN(x[4]);
    oh_real v = c * x[1] + s * x[3];
    oh_real vn = -s * x[1] + c * x[3];
    oh_real Fv = -m->Bv * v - m->Cv * sigma(v, smooth, m->eps);
    oh_real Fvn = -m->Bvn * vn - m->Cvn * sigma(vn, smooth, m->eps);
    oh_real Tw = -m->Bw * x[5] - m->Cw * sigma(x[5], smooth, m->eps);
    oh_real f1 = (c * Fv - s * Fvn) * m->iM;
    oh_real f3 = (s * Fv + c * Fvn) * m->iM;
    oh_real k = m->k, kw = m->kw;
    oh_real g1, g3, g5;
    if (m->paper != 0) {
        f1 -= x[3] * x[5];
        f3 += x[1] * x[5];
    }
    g1 = -k * s * u[0] - k * c * u[1] + k * s * u[2] + k * c * u[3];
    g3 = k * c * u[0] - k * s * u[1] - k * c * u[2] + k * s * u[3];
    g5 = kw * u[0] + kw * u[1] + kw * u[2] + kw * u[3];
    out[0] = x[1];
    out[1] = f1 + g1;
    out[2] = x[3];
    out[3] = f3 + g3;
    out[4] = x[5];
    out[5] = Tw * m->iJ + g5;
    if (ext)
        for (i = 0; i < OH_NX; i++)
            out[i] += ext[i];
}

void oh_linearise(const oh_model *m, const oh_real x[OH_NX], const oh_real u[OH_NU],
                  oh_real A[OH_NX * OH_NX], oh_real B[OH_NX * OH_NU])
{
    int smooth = m->smooth != 0, i;
    oh_real c = OH_COS(x[4]), s = OH_SIN(x[4]);
    oh_real v = c * x[1] + s * x[3];
    oh_real vn = -s * x[1] + c * x[3];
    oh_real Fv = -m->Bv * v - m->Cv * sigma(v, smooth, m->eps);
    oh_real Fvn = -m->Bvn * vn - m->Cvn * sigma(vn, smooth, m->eps);
    oh_real kv = m->Bv + m->Cv * dsigma(v, smooth, m->eps);
    oh_real kvn = m->Bvn + m->Cvn * dsigma(vn, smooth, m->eps);
    oh_real dFv2 = -kv * c, dFv4 = -kv * s, dFv5 = -kv * vn;
    oh_real dFn2 = kvn * s, dFn4 = -kvn * c, dFn5 = kvn * v;
    oh_real iM = m->iM, k = m->k, kw = m->kw;
    for (i = 0; i < OH_NX * OH_NX; i++)
        A[i] = 0;
    A[0 * OH_NX + 1] = 1;
    A[2 * OH_NX + 3] = 1;
    A[4 * OH_NX + 5] = 1;
    A[1 * OH_NX + 1] = (c * dFv2 - s * dFn2) * iM;
    A[1 * OH_NX + 3] = (c * dFv4 - s * dFn4) * iM;
    A[1 * OH_NX + 4] = (-s * Fv - c * Fvn + c * dFv5 - s * dFn5) * iM;
    A[3 * OH_NX + 1] = (s * dFv2 + c * dFn2) * iM;
    A[3 * OH_NX + 3] = (s * dFv4 + c * dFn4) * iM;
    A[3 * OH_NX + 4] = (c * Fv - s * Fvn + s * dFv5 + c * dFn5) * iM;
    A[5 * OH_NX + 5] = -(m->Bw + m->Cw * dsigma(x[5], smooth, m->eps)) * m->iJ;
    if (m->paper != 0) {
        A[1 * OH_NX + 3] -= x[5];
        A[1 * OH_NX + 5] -= x[3];
        A[3 * OH_NX + 1] += x[5];
        A[3 * OH_NX + 5] += x[1];
    }
    A[1 * OH_NX + 4] += -k * c * u[0] + k * s * u[1] + k * c * u[2] - k * s * u[3];
    A[3 * OH_NX + 4] += -k * s * u[0] - k * c * u[1] + k * s * u[2] + k * c * u[3];
    for (i = 0; i < OH_NX * OH_NU; i++)
        B[i] = 0;
    B[1 * OH_NU + 0] = -k * s;
    B[1 * OH_NU + 1] = -k * c;
    B[1 * OH_NU + 2] = k * s;
    B[1 * OH_NU + 3] = k * c;
    B[3 * OH_NU + 0] = k * c;
    B[3 * OH_NU + 1] = -k * s;
    B[3 * OH_NU + 2] = -k * c;
    B[3 * OH_NU + 3] = k * s;
    for (i = 0; i < OH_NU; i++)
        B[5 * OH_NU + i] = kw;
}

void oh_rk4(const oh_model *m, const oh_real x[OH_NX], const oh_real u[OH_NU], const oh_real *ext,
            oh_real dt, int substeps, oh_real out[OH_NX], oh_real ws[30])
{
    oh_real *k1 = ws, *k2 = ws + 6, *k3 = ws + 12, *k4 = ws + 18, *xt = ws + 24;
    oh_real h = dt / (oh_real)substeps;
    int i, n;
    for (i = 0; i < OH_NX; i++)
        out[i] = x[i];
    for (n = 0; n < substeps; n++) {
        oh_dynamics(m, out, u, ext, k1);
        for (i = 0; i < OH_NX; i++)
            xt[i] = out[i] + OH_R(0.5) * h * k1[i];
        oh_dynamics(m, xt, u, ext, k2);
        for (i = 0; i < OH_NX; i++)
            xt[i] = out[i] + OH_R(0.5) * h * k2[i];
        oh_dynamics(m, xt, u, ext, k3);
        for (i = 0; i < OH_NX; i++)
            xt[i] = out[i] + h * k3[i];
        oh_dynamics(m, xt, u, ext, k4);
        for (i = 0; i < OH_NX; i++)
            out[i] = out[i] + (h / OH_R(6.0)) * (k1[i] + OH_R(2.0) * k2[i] +
                                                 OH_R(2.0) * k3[i] + k4[i]);
    }
}
