import numpy as np
import pytest

from omnihinf import OmniModel, RobotParams
from omnihinf.sim.plants import integrate

rng = np.random.default_rng(1)


def test_forms_differ_exactly_by_rotating_frame_terms():
    rig, pap = OmniModel(form="rigid"), OmniModel(form="paper")
    for _ in range(50):
        x = rng.normal(size=6)
        u = rng.normal(scale=0.1, size=4)
        d = pap.dynamics(x, u) - rig.dynamics(x, u)
        expect = np.array([0, -x[3] * x[5], 0, x[1] * x[5], 0, 0])
        np.testing.assert_allclose(d, expect, atol=1e-12)
        np.testing.assert_array_equal(pap.g(x), rig.g(x))


def test_errata_corrected_coefficients():
    """The corrected eq. (23)/(25)/(27) coefficients of docs/errata.md, term by term."""
    p = RobotParams(Cv=0, Cvn=0, Cw=0)
    m = OmniModel(p)
    th = 0.7
    c, s = np.cos(th), np.sin(th)
    x = np.array([0, 0.3, 0, -0.2, th, 0.0])
    xd = m.f(x)
    a2 = -(p.Bv * c**2 + p.Bvn * s**2) / p.M * 0.3 + (p.Bvn - p.Bv) * s * c / p.M * -0.2
    a4 = (p.Bvn - p.Bv) * s * c / p.M * 0.3 - (p.Bv * s**2 + p.Bvn * c**2) / p.M * -0.2
    assert xd[1] == pytest.approx(a2) and xd[3] == pytest.approx(a4)
    k = p.I / (p.M * p.r)
    G = m.g(x)
    np.testing.assert_allclose(G[1], k * np.array([-s, -c, s, c]))
    np.testing.assert_allclose(G[3], k * np.array([c, -s, -c, s]))
    np.testing.assert_allclose(G[5], np.full(4, p.d * p.I / (p.J * p.r)))
    xw = np.array([0, 0, 0, 0, 0, 0.5])
    assert m.f(xw)[5] == pytest.approx(-p.Bw / p.J * 0.5)


def test_wheel_signs_at_zero_heading():
    """Wheel 4 pushes +x, wheel 2 -x, wheel 1 +y, wheel 3 -y; all four turn it CCW."""
    m = OmniModel()
    x = np.zeros(6)
    for i, (ax, sign) in enumerate([(3, 1), (1, -1), (3, -1), (1, 1)]):
        u = np.zeros(4)
        u[i] = 0.1
        acc = m.dynamics(x, u)
        assert np.sign(acc[ax]) == sign
        other = 1 if ax == 3 else 3
        assert acc[other] == pytest.approx(0.0, abs=1e-15)
        assert acc[5] > 0


def test_constant_force_from_rest_matches_analytic():
    """Viscous only: v(t) = F/B (1 - exp(-B t / M)), x(t) its integral."""
    p = RobotParams(Cv=0, Cvn=0, Cw=0, Bv=2.0)
    m = OmniModel(p)
    u = np.array([0, -0.05, 0, 0.05])  # pure longitudinal force, no torque
    F = p.I / p.r * 0.1
    x = np.zeros(6)
    T, n = 2.0, 200
    for _ in range(n):
        x = integrate(m, x, u, T / n, substeps=4)
    tau = p.M / p.Bv
    v = F / p.Bv * (1 - np.exp(-T / tau))
    pos = F / p.Bv * (T - tau * (1 - np.exp(-T / tau)))
    assert x[1] == pytest.approx(v, rel=1e-9)
    assert x[0] == pytest.approx(pos, rel=1e-9)
    assert abs(x[2]) < 1e-14 and abs(x[4]) < 1e-14


def test_constant_force_frictionless_is_uniform_acceleration():
    p = RobotParams(Bv=0, Bvn=0, Bw=0, Cv=0, Cvn=0, Cw=0)
    m = OmniModel(p)
    u = np.array([0.02, 0, -0.02, 0])  # +y force
    a = p.I / (p.M * p.r) * 0.04
    x = integrate(m, np.zeros(6), u, 1.5, substeps=50)
    assert x[2] == pytest.approx(0.5 * a * 1.5**2, rel=1e-12)
    assert x[3] == pytest.approx(a * 1.5, rel=1e-12)


def test_pure_spin_with_coulomb_friction():
    """Equal torques: no translation; J w' = 4 d I/r u - Bw w - Cw, analytic."""
    p = RobotParams()
    m = OmniModel(p)
    u = np.full(4, 0.01)
    T = 4 * p.d * p.I / p.r * 0.01 - p.Cw
    x = np.zeros(6)
    x[5] = 1e-9  # moving, so sign() = +1 throughout
    for _ in range(100):
        x = integrate(m, x, u, 0.01)
    w_inf = T / p.Bw
    w = w_inf + (1e-9 - w_inf) * np.exp(-p.Bw / p.J * 1.0)
    assert x[5] == pytest.approx(w, rel=1e-8)
    assert np.abs(x[[0, 1, 2, 3]]).max() < 1e-12


def test_broadcast_over_batch():
    m = OmniModel()
    X = rng.normal(size=(7, 6))
    U = rng.normal(size=(7, 4))
    batch = m.dynamics(X, U)
    for k in range(7):
        np.testing.assert_allclose(batch[k], m.dynamics(X[k], U[k]))
