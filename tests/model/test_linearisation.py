import numpy as np
import pytest

from omnihinf import OmniModel
from omnihinf.model.linearisation import df_dx, dg_dx, linearise

rng = np.random.default_rng(2)


def complex_step_jacobian(fun, x, h=1e-30):
    J = np.zeros((6, 6))
    for k in range(6):
        xc = x.astype(complex)
        xc[k] += 1j * h
        J[:, k] = fun(xc).imag / h
    return J


class ComplexModel(OmniModel):
    """Same equations evaluated in complex arithmetic (tanh friction only)."""

    def f(self, x):
        p = self.params
        c, s = np.cos(x[4]), np.sin(x[4])
        v, vn = c * x[1] + s * x[3], -s * x[1] + c * x[3]
        Fv = -p.Bv * v - p.Cv * np.tanh(v / self.eps)
        Fn = -p.Bvn * vn - p.Cvn * np.tanh(vn / self.eps)
        out = np.array(
            [
                x[1],
                (c * Fv - s * Fn) / p.M,
                x[3],
                (s * Fv + c * Fn) / p.M,
                x[5],
                (-p.Bw * x[5] - p.Cw * np.tanh(x[5] / self.eps)) / p.J,
            ]
        )
        if self.form == "paper":
            out[1] -= x[3] * x[5]
            out[3] += x[1] * x[5]
        return out

    def g(self, x):
        p = self.params
        c, s = np.cos(x[4]), np.sin(x[4])
        k, kw = p.I / (p.M * p.r), p.d * p.I / (p.J * p.r)
        z = 0 * c
        return np.array(
            [
                [z, z, z, z],
                [-k * s, -k * c, k * s, k * c],
                [z, z, z, z],
                [k * c, -k * s, -k * c, k * s],
                [z, z, z, z],
                [kw + z] * 4,
            ]
        )


@pytest.mark.parametrize("form", ["rigid", "paper"])
def test_A_matches_complex_step(form):
    m = OmniModel(form=form, friction="tanh", eps=0.05)
    cm = ComplexModel(form=form, friction="tanh", eps=0.05)
    for _ in range(100):
        x = rng.normal(size=6)
        u = rng.normal(scale=0.1, size=4)
        A, B = linearise(m, x, u)
        Jc = complex_step_jacobian(lambda xx: cm.f(xx) + cm.g(xx) @ u, x)
        np.testing.assert_allclose(A, Jc, rtol=1e-10, atol=1e-10)
        np.testing.assert_allclose(B, m.g(x), rtol=0, atol=0)


@pytest.mark.parametrize("form", ["rigid", "paper"])
def test_A_matches_central_differences_sign_friction(form):
    """With sign friction, away from zero velocity the Coulomb slope is zero."""
    m = OmniModel(form=form)
    for _ in range(100):
        x = rng.normal(size=6)
        u = rng.normal(scale=0.1, size=4)
        A, _ = linearise(m, x, u)
        h = 1e-6
        Jn = np.column_stack(
            [(m.dynamics(x + h * e, u) - m.dynamics(x - h * e, u)) / (2 * h) for e in np.eye(6)]
        )
        np.testing.assert_allclose(A, Jn, rtol=1e-6, atol=1e-6)


def test_A_is_df_plus_sum_dg_u():
    m = OmniModel(form="paper")
    x = rng.normal(size=6)
    u = rng.normal(size=4)
    A, _ = linearise(m, x, u)
    D = dg_dx(m, x)
    manual = df_dx(m, x) + sum(D[:, i, :] * u[i] for i in range(4))
    np.testing.assert_allclose(A, manual, atol=1e-14)


def test_batch_linearisation():
    m = OmniModel()
    X = rng.normal(size=(5, 6))
    U = rng.normal(size=(5, 4))
    A, B = linearise(m, X, U)
    for k in range(5):
        Ak, Bk = linearise(m, X[k], U[k])
        np.testing.assert_allclose(A[k], Ak)
        np.testing.assert_allclose(B[k], Bk)
