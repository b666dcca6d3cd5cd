/* Small dense linear algebra on row-major arrays: LU with partial pivoting, L D L'
 * definiteness test, Cholesky, cyclic Jacobi. No allocation, fixed loop bounds. */
#include <math.h>

#include "oh_core.h"

int oh_all_finite(const oh_real *v, int n)
{
    oh_real acc = 0;
    int i;
    for (i = 0; i < n; i++)
        acc += v[i] * OH_R(0.0);
    return acc == 0; /* NaN if any entry is NaN or infinite */
}

oh_real oh_maxabs(const oh_real *X, int n)
{
    oh_real m = 0;
    int i;
    for (i = 0; i < n; i++) {
        oh_real a = OH_FABS(X[i]);
        if (a > m)
            m = a;
    }
    return m;
}

/* In-place LU with partial pivoting of the n x n matrix M; 0 if (numerically)
 * singular: a pivot below 1e-14 max|M| (float: 1e-6). */
int oh_lu_factor(oh_real *M, int n, int *piv)
{
    oh_real big = oh_maxabs(M, n * n);
#ifdef OMNIHINF_FLOAT32
    oh_real small = OH_R(1e-6) * big;
#else
    oh_real small = 1e-14 * big;
#endif
    int i, j, k;
    for (k = 0; k < n; k++) {
        int p = k;
        oh_real a = OH_FABS(M[k * n + k]), inv;
        for (i = k + 1; i < n; i++) {
            oh_real b = OH_FABS(M[i * n + k]);
            if (b > a) {
                a = b;
                p = i;
            }
        }
        piv[k] = p;
        if (!(a > small))
            return 0;
        if (p != k)
            for (j = 0; j < n; j++) {
                oh_real t = M[k * n + j];
                M[k * n + j] = M[p * n + j];
                M[p * n + j] = t;
            }
        inv = OH_R(1.0) / M[k * n + k];
        for (i = k + 1; i < n; i++) {
            oh_real f = M[i * n + k] * inv;
            M[i * n + k] = f;
            if (f != 0)
                for (j = k + 1; j < n; j++)
                    M[i * n + j] -= f * M[k * n + j];
        }
    }
    return 1;
}

void oh_lu_solve(const oh_real *M, int n, const int *piv, oh_real *b)
{
    int i, j, k;
    for (k = 0; k < n; k++) {
        int p = piv[k];
        if (p != k) {
            oh_real t = b[k];
            b[k] = b[p];
            b[p] = t;
        }
    }
    for (i = 1; i < n; i++) {
        oh_real acc = b[i];
        for (j = 0; j < i; j++)
            acc -= M[i * n + j] * b[j];
        b[i] = acc;
    }
    for (i = n - 1; i >= 0; i--) {
        oh_real acc = b[i];
        for (j = i + 1; j < n; j++)
            acc -= M[i * n + j] * b[j];
        b[i] = acc / M[i * n + i];
    }
}

/* Whether the symmetric X is positive definite, by X = L D L' (all d_j > 0); L is an
 * n x n scratch (L below the diagonal, D on it, L D above). */
int oh_is_posdef(const oh_real *X, int n, oh_real *L)
{
    int i, j, k;
    for (j = 0; j < n; j++) {
        oh_real d = X[j * n + j], inv;
        for (k = 0; k < j; k++)
            d -= L[j * n + k] * L[k * n + j];
        if (!(d > 0))
            return 0;
        L[j * n + j] = d;
        inv = OH_R(1.0) / d;
        for (i = j + 1; i < n; i++) {
            oh_real t = X[i * n + j];
            for (k = 0; k < j; k++)
                t -= L[i * n + k] * L[k * n + j];
            L[j * n + i] = t;
            L[i * n + j] = t * inv;
        }
    }
    return 1;
}

void oh_matmul6(const oh_real X[OH_NX * OH_NX], const oh_real Y[OH_NX * OH_NX],
                oh_real Z[OH_NX * OH_NX])
{
    int i, j, k;
    for (i = 0; i < OH_NX; i++)
        for (j = 0; j < OH_NX; j++) {
            oh_real acc = 0;
            for (k = 0; k < OH_NX; k++)
                acc += X[i * OH_NX + k] * Y[k * OH_NX + j];
            Z[i * OH_NX + j] = acc;
        }
}
