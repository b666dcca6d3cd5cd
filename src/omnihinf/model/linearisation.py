r"""Analytic linearisation around the temporary operating point (paper Section 3.1).

.. math::
    A = \nabla_x f(x)\big|_{x^*} + \sum_{i=1}^{4} \nabla_x g_i(x)\big|_{x^*} u_i^*,
    \qquad B = g(x^*)

with ``x*`` the present state and ``u*`` the last applied input (eqs. (32)-(33)). The
Jacobians are written out by hand (no finite differences); the tests check them
against complex-step and central differences at many random states, both forms.
"""

from __future__ import annotations

import numpy as np

from omnihinf.model.equations import N_INPUTS, N_STATES, OmniModel


def df_dx(model: OmniModel, x) -> np.ndarray:
    """Jacobian of the drift, ``df/dx``, shape ``(..., 6, 6)``."""
    p = model.params
    x = np.asarray(x, dtype=float)
    c, s = np.cos(x[..., 4]), np.sin(x[..., 4])
    v, vn = model.body_velocities(x)
    Fv, Fvn, _ = model.friction_forces(x)
    kv = p.Bv + p.Cv * model.dsigma(v)
    kvn = p.Bvn + p.Cvn * model.dsigma(vn)
    # derivatives of the body-frame friction forces w.r.t. x2, x4, x5
    dFv2, dFv4, dFv5 = -kv * c, -kv * s, -kv * vn
    dFn2, dFn4, dFn5 = kvn * s, -kvn * c, kvn * v
    A = np.zeros(x.shape[:-1] + (N_STATES, N_STATES))
    A[..., 0, 1] = 1.0
    A[..., 2, 3] = 1.0
    A[..., 4, 5] = 1.0
    A[..., 1, 1] = (c * dFv2 - s * dFn2) / p.M
    A[..., 1, 3] = (c * dFv4 - s * dFn4) / p.M
    A[..., 1, 4] = (-s * Fv - c * Fvn + c * dFv5 - s * dFn5) / p.M
    A[..., 3, 1] = (s * dFv2 + c * dFn2) / p.M
    A[..., 3, 3] = (s * dFv4 + c * dFn4) / p.M
    A[..., 3, 4] = (c * Fv - s * Fvn + s * dFv5 + c * dFn5) / p.M
    A[..., 5, 5] = -(p.Bw + p.Cw * model.dsigma(x[..., 5])) / p.J
    if model.form == "paper":
        A[..., 1, 3] -= x[..., 5]
        A[..., 1, 5] -= x[..., 3]
        A[..., 3, 1] += x[..., 5]
        A[..., 3, 5] += x[..., 1]
    return A


def dg_dx(model: OmniModel, x) -> np.ndarray:
    """Derivative of the input matrix, ``D[..., i, j, k] = d g_ij / d x_k``.

    Only ``x5`` (heading) enters ``g``, so only ``k = 4`` is non-zero.
    """
    p = model.params
    x = np.asarray(x, dtype=float)
    c, s = np.cos(x[..., 4]), np.sin(x[..., 4])
    k = p.I / (p.M * p.r)
    D = np.zeros(x.shape[:-1] + (N_STATES, N_INPUTS, N_STATES))
    row2 = np.stack([-k * c, k * s, k * c, -k * s], axis=-1)  # d g_2j / d x5
    row4 = np.stack([-k * s, -k * c, k * s, k * c], axis=-1)  # d g_4j / d x5
    D[..., 1, :, 4] = row2
    D[..., 3, :, 4] = row4
    return D


def linearise(model: OmniModel, x, u) -> tuple[np.ndarray, np.ndarray]:
    """Return ``(A, B)`` of eqs. (32)-(33) at state ``x`` and last input ``u``.

    Parameters
    ----------
    model : OmniModel
        The controller's internal model (use ``model.smooth()`` to linearise the
        Coulomb terms through ``tanh``; with ``sign`` their derivative is zero).
    x : array_like, shape (..., 6)
        Operating-point state.
    u : array_like, shape (..., 4)
        Last applied motor torques, N m.

    Returns
    -------
    A : ndarray, shape (..., 6, 6)
    B : ndarray, shape (..., 6, 4)
    """
    x = np.asarray(x, dtype=float)
    u = np.asarray(u, dtype=float)
    A = df_dx(model, x) + np.einsum("...ijk,...j->...ik", dg_dx(model, x), u)
    return A, model.g(x)
