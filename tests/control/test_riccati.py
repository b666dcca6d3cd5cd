import numpy as np
import pytest
import scipy.linalg as sla

from omnihinf import OmniModel, RiccatiError
from omnihinf.control.tuning import tune
from omnihinf.model.linearisation import linearise
from omnihinf.riccati import NewtonStats, residual, rho_min, riccati_S, solve_hinf_care

rng = np.random.default_rng(3)
W = tune(OmniModel().params, 1e-3)


def problem(seed=0):
    r = np.random.default_rng(seed)
    x = r.normal(scale=0.5, size=6)
    u = r.normal(scale=0.01, size=4)
    return linearise(OmniModel(), x, u)


@pytest.mark.parametrize("method", ["schur", "scipy", "newton"])
def test_backends_agree_and_verify(method):
    for seed in range(5):
        A, B = problem(seed)
        Pref = solve_hinf_care(A, B, W.Q, W.r, W.rho, method="schur")
        P = solve_hinf_care(
            A, B, W.Q, W.r, W.rho, method=method, P0=Pref * 1.01 if method == "newton" else None
        )
        np.testing.assert_allclose(P, Pref, rtol=1e-8, atol=1e-10 * np.abs(Pref).max())
        assert np.allclose(P, P.T)
        assert np.linalg.eigvalsh(P).min() > 0
        S = riccati_S(B, W.r, W.rho)
        assert np.abs(residual(A, S, W.Q, P)).max() < 1e-8 * np.abs(W.Q).max() * 100
        assert np.all(np.linalg.eigvals(A - S @ P).real < 0)


def test_newton_warm_start_matches_cold_to_1e9():
    A, B = problem(1)
    P0 = solve_hinf_care(A, B, W.Q, W.r, W.rho)
    A2, B2 = linearise(OmniModel(), np.array([0.01, 0.3, 0, 0.1, 0.52, 0.2]), np.zeros(4))
    st = NewtonStats()
    P = solve_hinf_care(A2, B2, W.Q, W.r, W.rho, method="newton", P0=P0, stats=st)
    Pc = solve_hinf_care(A2, B2, W.Q, W.r, W.rho, method="schur")
    assert np.abs(P - Pc).max() / np.abs(Pc).max() < 1e-9
    assert st.fallbacks == 0 and st.iterations >= 1


def test_lqr_limit_rho_to_infinity():
    """rho -> inf: the ordinary LQR ARE with R = r/2 (scipy, independent oracle)."""
    A, B = problem(2)
    P = solve_hinf_care(A, B, W.Q, W.r, 1e9)
    Plqr = sla.solve_continuous_are(A, B, W.Q, (W.r / 2) * np.eye(4))
    assert np.abs(P - Plqr).max() < 1e-8 * np.abs(Plqr).max()


def test_below_rho_min_raises_typed_error():
    A, B = problem(3)
    rmin = rho_min(A, B, W.Q, W.r)
    assert solve_hinf_care(A, B, W.Q, W.r, rmin * 1.01) is not None
    for method in ("schur", "scipy", "newton"):
        with pytest.raises(RiccatiError):
            solve_hinf_care(A, B, W.Q, W.r, rmin * 0.9, method=method)


def test_rho_min_is_the_feasibility_boundary():
    A, B = problem(4)
    rmin = rho_min(A, B, W.Q, W.r, rtol=1e-4)
    P_hi = solve_hinf_care(A, B, W.Q, W.r, rmin * 1.001)
    P_far = solve_hinf_care(A, B, W.Q, W.r, rmin * 10)
    # P grows without bound as rho approaches rho_min
    assert np.abs(P_hi).max() > 5 * np.abs(P_far).max()


def test_unstabilisable_pair_raises():
    A = np.diag([1.0, 2.0])
    B = np.array([[1.0], [0.0]])
    with pytest.raises(RiccatiError):
        solve_hinf_care(A, B, np.eye(2), 1.0, 10.0)


@pytest.mark.control
def test_against_slycot_sb02md():
    A, B = problem(5)
    P = solve_hinf_care(A, B, W.Q, W.r, W.rho, method="schur")
    Ps = solve_hinf_care(A, B, W.Q, W.r, W.rho, method="slycot")
    np.testing.assert_allclose(P, Ps, rtol=1e-8, atol=1e-10 * np.abs(P).max())


@pytest.mark.control
def test_lqr_limit_against_python_control():
    import control

    A, B = problem(6)
    K, Pc, _ = control.lqr(A, B, W.Q, (W.r / 2) * np.eye(4))
    P = solve_hinf_care(A, B, W.Q, W.r, 1e9)
    assert np.abs(P - Pc).max() < 1e-8 * np.abs(Pc).max()
