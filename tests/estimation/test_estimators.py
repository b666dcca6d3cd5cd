"""H-infinity Kalman filter and EKF (omnihinf.estimation.filters)."""

import numpy as np
import pytest
from scipy.linalg import expm, solve_discrete_are

from omnihinf import ConfigError, FilterError, RunConfig, run
from omnihinf.estimation.discretise import LinearModel, expm_small
from omnihinf.estimation.filters import (
    ExtendedKalmanFilter,
    HInfKalmanFilter,
    default_filter_tuning,
    discretise,
    make_estimator,
    steady_state_prior,
)
from omnihinf.model.equations import OmniModel
from omnihinf.model.linearisation import linearise
from omnihinf.sim.plants import integrate
from omnihinf.sim.sensors import C as C_MEAS

DT = 1e-3


def _spd(n, rng, scale=1.0):
    A = rng.standard_normal((n, n))
    return scale * (A @ A.T + n * np.eye(n))


def _filters(theta=0.0, **kw):
    Q, R = default_filter_tuning(OmniModel().params, DT)
    return (
        HInfKalmanFilter(OmniModel(), DT, Q, R, theta=theta, backend="numpy", **kw),
        ExtendedKalmanFilter(OmniModel(), DT, Q, R, backend="numpy"),
    )


def test_theta_zero_gives_the_kalman_gain():
    rng = np.random.default_rng(1)
    hf, ekf = _filters(theta=0.0)
    x0 = np.array([0.1, 0.2, -0.3, 0.1, 0.4, -0.2])
    for f in (hf, ekf):
        f.reset(x0)
    P = _spd(6, rng, 1e-4)
    hf.P = P.copy()
    ekf.P = P.copy()
    y = x0[[0, 2, 4]] + 1e-3
    hf.update(y)
    ekf.update(y)
    C, R = C_MEAS, hf.R
    K = P @ C.T @ np.linalg.inv(C @ P @ C.T + R)
    np.testing.assert_allclose(hf.K, K, rtol=1e-9, atol=1e-14)
    np.testing.assert_allclose(ekf.K, K, rtol=1e-9, atol=1e-14)
    np.testing.assert_allclose(hf.x_post, ekf.x_post, rtol=0, atol=1e-13)
    np.testing.assert_allclose(hf.P_post, (np.eye(6) - K @ C) @ P, rtol=1e-8, atol=1e-16)


def test_converges_to_the_dare_covariance_on_a_linear_system():
    # two double integrators with viscous damping, position measured
    A = np.zeros((4, 4))
    A[0, 1] = A[2, 3] = 1.0
    A[1, 1] = A[3, 3] = -0.5
    B = np.zeros((4, 1))
    B[1, 0] = 1.0
    C = np.array([[1.0, 0, 0, 0], [0, 0, 1.0, 0]])
    Q = np.diag([1e-8, 1e-5, 1e-8, 2e-5])
    R = np.diag([1e-4, 4e-4])
    for cls in (HInfKalmanFilter, ExtendedKalmanFilter):
        kw = {"theta": 0.0} if cls is HInfKalmanFilter else {}
        f = cls(LinearModel(A, B), DT, Q, R, P0=np.eye(4), C=C, wrap_index=None, **kw)
        f.reset(np.zeros(4))
        rng = np.random.default_rng(0)
        for _ in range(4000):
            f.update(rng.standard_normal(2) * 1e-2)
            f.predict(np.zeros(1))
        F = expm(A * DT)
        np.testing.assert_allclose(f.F, F, rtol=1e-12, atol=1e-15)
        P_ss = solve_discrete_are(F.T, C.T, Q, R)
        np.testing.assert_allclose(f.P_prior, P_ss, rtol=1e-6, atol=1e-15)
        np.testing.assert_allclose(steady_state_prior(f), P_ss, rtol=1e-8, atol=1e-15)


def test_linear_model_prediction_is_the_paper_form():
    # on a linear model the deviation form equals x^- = Ad x + Bd u (eq. (65))
    rng = np.random.default_rng(3)
    A = rng.standard_normal((3, 3))
    B = rng.standard_normal((3, 2))
    f = ExtendedKalmanFilter(
        LinearModel(A, B),
        0.01,
        np.eye(3) * 1e-6,
        np.eye(1),
        C=np.array([[1.0, 0, 0]]),
        wrap_index=None,
    )
    x, u = rng.standard_normal(3), rng.standard_normal(2)
    f.reset(x)
    xp = f.predict(u)
    Maug = np.zeros((5, 5))
    Maug[:3, :3], Maug[:3, 3:] = A * 0.01, B * 0.01
    E = expm(Maug)
    np.testing.assert_allclose(xp, E[:3, :3] @ x + E[:3, 3:] @ u, rtol=1e-12, atol=1e-14)


def test_expm_small_matches_scipy_and_euler_is_first_order():
    rng = np.random.default_rng(2)
    for scale in (1e-3, 0.3, 3.0):
        M = rng.standard_normal((7, 7)) * scale
        np.testing.assert_allclose(expm_small(M), expm(M), rtol=1e-12, atol=1e-13)
    A = rng.standard_normal((6, 6))
    c = rng.standard_normal(6)
    Fz, dz = discretise(A, c, DT, "zoh")
    Fe, de = discretise(A, c, DT, "euler")
    assert np.abs(Fz - Fe).max() < 10 * np.abs(A @ A).max() * DT**2
    assert np.abs(dz - de).max() < 10 * np.abs(A @ c).max() * DT**2


def test_heading_innovation_is_wrapped():
    hf, ekf = _filters(theta=0.002)
    for f in (hf, ekf):
        x0 = np.zeros(6)
        x0[4] = np.pi - 0.01
        f.reset(x0)
        y = np.array([0.0, 0.0, -np.pi + 0.01])  # 0.02 rad further on, wrapped
        f.update(y)
        assert f.y[2] == pytest.approx(0.02, abs=1e-12)
        assert np.pi - 0.01 < f.x_post[4] < np.pi + 0.02


def test_feasibility_raise_and_reduce():
    Q, R = default_filter_tuning(OmniModel().params, DT)
    f = HInfKalmanFilter(OmniModel(), DT, Q, R, theta=5.0, on_infeasible="raise", backend="numpy")
    f.reset(np.zeros(6))
    assert not f.feasible(5.0)
    S = np.linalg.inv(f.P) - 5.0 * f.W + f.CtRiC
    assert np.linalg.eigvalsh(S).min() < 0
    with pytest.raises(FilterError, match="theta"):
        f.update(np.zeros(3))
    g = HInfKalmanFilter(OmniModel(), DT, Q, R, theta=5.0, backend="numpy")
    g.reset(np.zeros(6))
    rng = np.random.default_rng(0)
    for _ in range(50):
        g.update(rng.standard_normal(3) * 2e-3)
        assert g.theta_used <= 0.1 * g.theta_max + 1e-15
        g.predict(np.zeros(4))
    assert g.stats.theta_reductions == 50
    assert g.theta == 5.0
    assert np.all(np.isfinite(g.P)) and np.linalg.eigvalsh(g.P).min() > 0
    # the default theta needs no reduction from the default start
    h = HInfKalmanFilter(OmniModel(), DT, Q, R, backend="numpy")
    h.reset(np.zeros(6))
    for _ in range(50):
        h.update(rng.standard_normal(3) * 2e-3)
        h.predict(np.zeros(4))
    assert h.stats.theta_reductions == 0


def test_hinf_covariance_dominates_the_kalman_one():
    hf, _ = _filters(theta=0.002)
    kf, _ = _filters(theta=0.0)
    rng = np.random.default_rng(4)
    for f in (hf, kf):
        f.reset(np.zeros(6))
    for _ in range(300):
        y = rng.standard_normal(3) * 2e-3
        for f in (hf, kf):
            f.update(y)
            f.predict(np.full(4, 0.01))
    assert np.linalg.eigvalsh(hf.P_post - kf.P_post).min() > -1e-18


def test_extended_prediction_integrates_the_model():
    Q, R = default_filter_tuning(OmniModel().params, DT)
    f = ExtendedKalmanFilter(OmniModel(), DT, Q, R, prediction="extended", backend="numpy")
    x = np.array([0.1, 0.5, -0.2, 0.3, 2.0, 0.7])
    u = np.array([0.01, -0.02, 0.03, 0.0])
    f.reset(x)
    np.testing.assert_allclose(f.predict(u), integrate(OmniModel(), x, u, DT, 4), atol=1e-15)
    g = ExtendedKalmanFilter(OmniModel(), DT, Q, R, backend="numpy")
    g.reset(x)
    # the affine-linearised prediction agrees to second order in dt
    assert np.abs(g.predict(u) - f.x_prior).max() < 1e-6


@pytest.mark.core
@pytest.mark.parametrize("form", ["rigid", "paper"])
def test_core_filters_match_numpy(form):
    model = OmniModel(form=form)
    Q, R = default_filter_tuning(model.params, DT)
    rng = np.random.default_rng(5)
    x0 = np.array([0.0, 0.4, 0.0, -0.3, 1.0, 0.6])
    for cls, kw in ((HInfKalmanFilter, {"theta": 0.002}), (ExtendedKalmanFilter, {})):
        for pred in ("linear", "extended"):
            a = cls(model, DT, Q, R, backend="numpy", prediction=pred, **kw)
            b = cls(model, DT, Q, R, backend="c", prediction=pred, **kw)
            for f in (a, b):
                f.reset(x0)
            for _ in range(100):
                y = x0[[0, 2, 4]] + rng.standard_normal(3) * 2e-3
                u = rng.standard_normal(4) * 0.02
                a.update(y)
                b.update(y)
                a.predict(u)
                b.predict(u)
            np.testing.assert_allclose(a.x, b.x, rtol=1e-10, atol=1e-12)
            np.testing.assert_allclose(a.P, b.P, rtol=1e-8, atol=1e-16)
    # the kernel's Jacobian is the analytic one
    x = rng.standard_normal(6)
    u = rng.standard_normal(4) * 0.05
    b = ExtendedKalmanFilter(model, DT, Q, R, backend="c")
    b.reset(x)
    b.predict(u)
    A, _ = linearise(model, x, u)
    F, _ = discretise(A, model.dynamics(x, u), DT)
    np.testing.assert_allclose(b.F, F, rtol=1e-12, atol=1e-15)


def test_validation_messages():
    with pytest.raises(ConfigError, match="Q"):
        HInfKalmanFilter(OmniModel(), DT, Q=np.eye(5), R=np.eye(3))
    with pytest.raises(ConfigError, match="R"):
        ExtendedKalmanFilter(OmniModel(), DT, Q=np.eye(6), R=np.zeros((3, 3)))
    with pytest.raises(ConfigError, match="prediction"):
        ExtendedKalmanFilter(OmniModel(), DT, prediction="magic")
    with pytest.raises(ConfigError, match="theta"):
        HInfKalmanFilter(OmniModel(), DT, theta=-1.0)
    with pytest.raises(ConfigError, match="on_infeasible"):
        HInfKalmanFilter(OmniModel(), DT, on_infeasible="ignore")
    with pytest.raises(ConfigError, match="^estimator: "):
        make_estimator("ukf", OmniModel(), DT)
    with pytest.raises(ConfigError, match="^estimator: "):
        RunConfig(estimator="ukf")
    with pytest.raises(ConfigError, match="^noise: "):
        RunConfig(noise=(0.01, 0.01))
    with pytest.raises(ConfigError, match="^noise "):
        RunConfig(estimator="hinf", noise=(-0.01, 0.01))
    f = ExtendedKalmanFilter(OmniModel(), DT)
    f.reset(np.zeros(6))
    with pytest.raises(ConfigError, match="y"):
        f.update(np.zeros(2))
    # a NaN measurement skips the update
    xp = f.x.copy()
    assert np.array_equal(f.update(np.array([np.nan, 0, 0])), xp)
    assert f.stats.skipped_updates == 1


def test_estimation_based_control_is_deterministic_and_filters_noise():
    cfg = RunConfig(path="path2", duration=0.4, estimator="hinf", noise=(5e-3, 5e-3), seed=7)
    a, b = run(cfg), run(cfg)
    assert np.array_equal(a.x_hat, b.x_hat) and np.array_equal(a.u, b.u)
    assert not np.array_equal(a.x_hat, a.x)
    c = run(RunConfig(path="path2", duration=0.4, estimator="hinf", noise=(5e-3, 5e-3), seed=8))
    assert not np.array_equal(a.x_hat, c.x_hat)
    err = a.x_hat[100:] - a.x[100:]
    assert np.sqrt(np.mean(err[:, [0, 2]] ** 2)) < 5e-3
    assert a.info["estimator"] == "hinf" and a.info["noise_pos_std"] == 5e-3


def test_cli_simulate_with_estimator(tmp_path):
    from click.testing import CliRunner

    from omnihinf.cli import main

    r = CliRunner().invoke(
        main,
        [
            "simulate",
            "--path",
            "setpoint1",
            "--duration",
            "0.1",
            "--estimator",
            "ekf",
            "--noise",
            "0.003,0.002",
            "--out",
            str(tmp_path),
        ],
    )
    assert r.exit_code == 0, r.output
    data = np.genfromtxt(tmp_path / "trajectory.csv", delimiter=",", names=True)
    assert not np.array_equal(data["xhat1"], data["x1"])
    bad = CliRunner().invoke(main, ["simulate", "--path", "path1", "--noise", "abc"])
    assert bad.exit_code == 2 and "--noise" in bad.output


@pytest.mark.core
def test_ekf_on_the_core_is_the_joseph_form_to_rounding():
    """The EKF's core update (the H-inf update at theta = 0) and the NumPy Joseph form
    give the same posteriors over a closed-loop run's data, NaN samples skipped alike;
    a closed loop with the EKF runs in the compiled loop."""
    from omnihinf.experiments.reproduce import replay_ekf

    cfg = RunConfig(path="path5", duration=1.0, estimator="ekf", seed=4)
    res = run(cfg)
    assert res.info["loop"] == "compiled" and res.info["filter_backend"] == "c"
    res.y[100:105] = np.nan  # dropped samples: no update
    Q, R = default_filter_tuning(cfg.params, cfg.dt, cfg.noise_levels)
    ref = ExtendedKalmanFilter(OmniModel(), cfg.dt, Q, R, backend="numpy")
    assert ref.core_filter() is None
    assert ExtendedKalmanFilter(OmniModel(), cfg.dt, Q, R).core_filter() is not None
    ref.reset(res.x[0].copy())
    want = np.empty_like(res.x)
    for k in range(res.t.size):
        want[k] = ref.update(res.y[k])
        ref.predict(res.u[k])
    assert ref.stats.skipped_updates == 5
    got = replay_ekf(res, cfg)  # on the core
    np.testing.assert_allclose(got, want, rtol=1e-10, atol=1e-12)
    assert np.array_equal(got[102], got[101]) is False  # the prediction still moves it
