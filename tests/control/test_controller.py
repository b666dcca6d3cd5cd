import numpy as np
import pytest

from omnihinf import ConfigError, HInfController, OmniModel, RiccatiError, check_controller
from omnihinf.control.hinf import feedforward_torque
from omnihinf.model.linearisation import linearise
from omnihinf.riccati import solve_hinf_care


def test_law_is_minus_inv_r_BtP_e():
    c = HInfController(OmniModel(), method="schur")
    x = np.array([0.01, 0.1, -0.02, 0.0, 0.3, 0.05])
    xr = np.array([0.0, 0.1, 0.0, 0.0, 0.31, 0.0])
    u = c.step(0.0, x, xr)
    A, B = linearise(OmniModel(), x, np.zeros(4))
    w = c.weights
    P = solve_hinf_care(A, B, w.Q, w.r, w.rho)
    e = x - xr
    np.testing.assert_allclose(u, -(B.T @ P @ e) / w.r, rtol=1e-9)


def test_linearises_at_last_applied_input():
    c = HInfController(OmniModel(), method="schur")
    x = np.array([0.0, 0.2, 0.0, 0.1, 0.4, 0.3])
    c.applied(np.array([0.05, -0.02, 0.01, 0.03]))
    c.step(0.0, x, x)
    A, B = linearise(OmniModel(), x, np.array([0.05, -0.02, 0.01, 0.03]))
    w = c.weights
    P = solve_hinf_care(A, B, w.Q, w.r, w.rho)
    np.testing.assert_allclose(c.P, P, rtol=1e-9)


def test_heading_error_wrapped():
    """theta = pi - 0.01 against a reference -pi + 0.01 is an error of -0.02 rad, not 2 pi."""
    c = HInfController(OmniModel(), method="schur")
    x = np.zeros(6)
    x[4] = np.pi - 0.01
    xr = np.zeros(6)
    xr[4] = -np.pi + 0.01
    u_wrap = c.step(0, x, xr)
    c.reset()
    xr2 = np.zeros(6)
    xr2[4] = np.pi + 0.01  # the same error without wrapping
    u_direct = c.step(0, x, xr2)
    np.testing.assert_allclose(u_wrap, u_direct, rtol=1e-9, atol=1e-15)
    assert np.all(u_wrap > 0)  # 0.02 rad behind the reference: turn counter-clockwise


def test_saturation_option():
    c = HInfController(OmniModel(), saturate=True)
    u = c.step(0, np.array([1.0, 0, 1.0, 0, 1.0, 0]), np.zeros(6))
    assert np.abs(u).max() == pytest.approx(c.model.params.u_max)


def test_fallback_to_last_good_gain_counted(monkeypatch):
    import omnihinf.control.hinf as hmod

    c = HInfController(OmniModel(), backend="numpy")
    x = np.array([0.0, 0.1, 0.0, 0.0, 0.1, 0.0])
    c.step(0, x, np.zeros(6))
    P_good = c.P.copy()

    def boom(*a, **k):
        raise RiccatiError("forced")

    monkeypatch.setattr(hmod, "solve_hinf_care", boom)
    u = c.step(0.001, x, np.zeros(6))
    assert c.stats.fallbacks == 1
    np.testing.assert_array_equal(c.P, P_good)
    assert np.all(np.isfinite(u))
    c.reset()
    with pytest.raises(RiccatiError, match="first Riccati solve failed"):
        c.step(0, x, np.zeros(6))


def test_feedforward_inverts_model_rows():
    m = OmniModel()
    xr = np.array([0.0, 0.3, 0.0, -0.2, 0.8, 0.4])
    dxr = np.array([0.3, 0.1, -0.2, 0.05, 0.4, -0.2])
    u = feedforward_torque(m, xr, dxr)
    np.testing.assert_allclose(m.dynamics(xr, u)[[1, 3, 5]], dxr[[1, 3, 5]], atol=1e-12)


def test_checker_accepts_ours_and_rejects_bad():
    check_controller(HInfController(OmniModel()))

    class Bad:
        name = "bad"

        def reset(self):
            pass

        def step(self, t, x, xr, dxr=None):
            return np.zeros(3)

        def applied(self, u):
            pass

    with pytest.raises(ConfigError, match=r"shape \(4,\)"):
        check_controller(Bad())
