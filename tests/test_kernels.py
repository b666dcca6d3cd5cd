"""The compiled kernels (omnihinf._kernels) against the numpy reference path."""

import numpy as np
import pytest

from omnihinf import _kernels as K
from omnihinf.controllers.hinf import HInfController, resolve_backend
from omnihinf.errors import ConfigError, RiccatiError
from omnihinf.linearisation import linearise
from omnihinf.model import OmniModel
from omnihinf.params import RobotParams
from omnihinf.plants import AnalyticPlant, integrate
from omnihinf.riccati import riccati_S, solve_hinf_care
from omnihinf.simulation import simulate
from omnihinf.trajectories import get_reference
from omnihinf.tuning import tune

pytestmark = pytest.mark.numba

MODELS = [(f, fr) for f in ("rigid", "paper") for fr in ("sign", "tanh")]


def _states(n, seed=0):
    rng = np.random.default_rng(seed)
    return rng.normal(size=(n, 6)) * [1, 0.5, 1, 0.5, 3, 2], rng.normal(size=(n, 4)) * 0.1


@pytest.mark.parametrize("form,friction", MODELS)
def test_dynamics_and_linearisation_equal_reference(form, friction):
    m = OmniModel(RobotParams(), form, friction)
    p = K.param_vector(m.params)
    paper, smooth, eps = K.model_flags(m)
    X, U = _states(40)
    ext = np.array([0.0, 0.3, 0.0, -0.2, 0.0, 0.1])
    for x, u in zip(X, U):
        A, B, out = np.empty((6, 6)), np.empty((6, 4)), np.empty(6)
        K.linearise(x, u, p, paper, smooth, eps, A, B)
        A0, B0 = linearise(m, x, u)
        np.testing.assert_allclose(A, A0, rtol=1e-13, atol=1e-13)
        np.testing.assert_array_equal(B, B0)
        K.dynamics(x, u, p, paper, smooth, eps, ext, out)
        np.testing.assert_allclose(out, m.dynamics(x, u) + ext, rtol=1e-13, atol=1e-13)


@pytest.mark.parametrize("form,friction", MODELS)
def test_rk4_equals_reference(form, friction):
    m = OmniModel(RobotParams(), form, friction)
    X, U = _states(10, seed=1)
    ext = np.array([0.0, 0.1, 0.0, 0.2, 0.0, -0.3])
    for x, u in zip(X, U):
        fast = AnalyticPlant(m, substeps=3, backend="numba")
        ref = AnalyticPlant(m, substeps=3, backend="numpy")
        assert fast.backend == "numba" and ref.backend == "numpy"
        fast.reset(x), ref.reset(x)
        fast.disturbance = ref.disturbance = ext
        np.testing.assert_allclose(fast.advance(u, 2e-3), ref.advance(u, 2e-3),
                                   rtol=1e-13, atol=1e-14)
        np.testing.assert_allclose(fast.x, integrate(m, x, u, 2e-3, 3, external=ext),
                                   rtol=1e-13, atol=1e-14)


def _setup(form="rigid", friction="sign"):
    m = OmniModel(RobotParams(), form, friction)
    w = tune(m.params, 1e-3, form)
    return m, w


@pytest.mark.parametrize("form,friction", MODELS)
def test_warm_newton_matches_cold_schur(form, friction):
    """Along a perturbed state sequence the warm solve equals the cold one to 1e-9."""
    m, w = _setup(form, friction)
    p = K.param_vector(m.params)
    paper, smooth, eps = K.model_flags(m)
    cfg = K.make_config(paper, smooth, eps, w.r, w.rho)
    work, iwork = K.make_workspace()
    v = K.views(work)
    X, U = _states(1, seed=3)
    x, u = X[0], U[0]
    A0, B0 = linearise(m, x, u)
    v["P"][:] = solve_hinf_care(A0, B0, w.Q, w.r, w.rho, method="schur")
    rng = np.random.default_rng(4)
    for k in range(60):
        # large steps every 10th call exercise the refactorisation
        scale = 0.2 if k % 10 == 9 else 1e-3
        x = x + scale * rng.normal(size=6)
        u = u + scale * 0.1 * rng.normal(size=4)
        st = K.hinf_step(x, np.zeros(6), u, p, cfg, w.Q, work, iwork)
        assert st == K.OK, K.STATUS[st]
        P_cold = solve_hinf_care(*linearise(m, x, u), w.Q, w.r, w.rho, method="schur")
        err = np.abs(v["P"] - P_cold).max() / np.abs(P_cold).max()
        assert err < 1e-9, (k, err)
        np.testing.assert_allclose(v["K"], v["B"].T @ P_cold / w.r, rtol=1e-8,
                                   atol=1e-9 * np.abs(v["K"]).max())
        assert iwork[K.I_ITERS] >= 1


def test_newton_failure_reported_and_P_restored():
    m, w = _setup()
    cfg = K.make_config(False, False, 0.01, w.r, w.rho, maxiter=1)
    work, iwork = K.make_workspace()
    v = K.views(work)
    v["P"][:] = np.eye(6)  # a poor start: one iteration cannot converge
    st = K.hinf_step(np.zeros(6), np.zeros(6), np.zeros(4), K.param_vector(m.params), cfg,
                     w.Q, work, iwork)
    assert st != K.OK
    np.testing.assert_array_equal(v["P"], np.eye(6))
    assert iwork[K.I_FACTORED] == 0


def _run(ctrl_backend, plant_backend, form="rigid", friction="sign", **kw):
    m = OmniModel(RobotParams(), form, friction)
    ctrl = HInfController(m, dt=1e-3, backend=ctrl_backend, **kw)
    plant = AnalyticPlant(OmniModel(RobotParams(), form), backend=plant_backend)
    ref = get_reference("path1")
    res = simulate(ref, ctrl, plant, dt=1e-3, duration=0.3, actuator_limit=m.params.u_max)
    return res, ctrl


@pytest.mark.parametrize("form,friction", [("rigid", "sign"), ("paper", "tanh")])
def test_fast_closed_loop_equals_reference(form, friction):
    fast, cf = _run("numba", "numba", form, friction)
    ref, cr = _run("numpy", "numpy", form, friction)
    assert cf.backend == "numba" and cr.backend == "numpy"
    np.testing.assert_allclose(fast.u, ref.u, rtol=1e-7, atol=1e-9)
    np.testing.assert_allclose(fast.x, ref.x, rtol=1e-9, atol=1e-11)
    np.testing.assert_allclose(cf.P, cr.P, rtol=1e-9, atol=1e-9 * np.abs(cr.P).max())
    assert cf.stats.steps == cr.stats.steps
    assert cf.stats.newton.calls == cr.stats.newton.calls
    assert cf.stats.newton.fallbacks == cr.stats.newton.fallbacks == 1  # the first step
    assert cf.stats.fallbacks == 0


def test_fast_options_equal_reference():
    fast, _ = _run("numba", "numba", saturate=True, feedforward=True)
    ref, _ = _run("numpy", "numpy", saturate=True, feedforward=True)
    np.testing.assert_allclose(fast.u, ref.u, rtol=1e-7, atol=1e-9)


def test_fast_gain_equals_reference():
    x = np.array([0.1, 0.2, -0.1, 0.3, 0.5, 0.4])
    cf = HInfController(OmniModel(), backend="numba")
    cr = HInfController(OmniModel(), backend="numpy")
    for _ in range(3):
        np.testing.assert_allclose(cf.gain(x), cr.gain(x), rtol=1e-9, atol=1e-12)


def test_fast_fallbacks_counted(monkeypatch):
    import omnihinf.controllers.hinf as hmod

    c = HInfController(OmniModel(), backend="numba")
    x = np.array([0.0, 0.1, 0.0, 0.0, 0.1, 0.0])
    c.step(0, x, np.zeros(6))
    assert c.stats.newton.fallbacks == 1  # no warm start on the first step
    P_good = c.P.copy()
    monkeypatch.setattr(hmod._kernels, "hinf_step", lambda *a: K.NOT_CONVERGED)
    monkeypatch.setattr(hmod._kernels, "hinf_step_packed", lambda *a: -K.NOT_CONVERGED)
    monkeypatch.setattr(hmod, "solve_hinf_care",
                        lambda *a, **k: (_ for _ in ()).throw(RiccatiError("forced")))
    u = c.step(0.001, x, np.zeros(6))
    assert c.stats.newton.fallbacks == 2
    assert c.stats.fallbacks == 1
    np.testing.assert_array_equal(c.P, P_good)
    assert np.all(np.isfinite(u))


def test_backend_choice():
    assert resolve_backend("auto", "newton") == "numba"
    assert resolve_backend("auto", "schur") == "numpy"
    assert HInfController(OmniModel(), method="schur").backend == "numpy"
    with pytest.raises(ConfigError):
        resolve_backend("numba", "scipy")
    with pytest.raises(ConfigError):
        resolve_backend("gpu")
    with pytest.raises(ConfigError):
        AnalyticPlant(OmniModel(), backend="gpu")
    assert AnalyticPlant(OmniModel(), integrator="adaptive").backend == "numpy"


def test_stabilisation_certificate_by_lyapunov_solve():
    """_accept's Lyapunov branch (W not positive definite) accepts the stabilising P."""
    m, w = _setup()
    x = np.array([0.1, 0.2, -0.1, 0.3, 0.5, 0.4])
    A, B = linearise(m, x, np.zeros(4))
    P = solve_hinf_care(A, B, w.Q, w.r, w.rho, method="schur")
    S = riccati_S(B, w.r, w.rho)
    R, SP, PSP, X = (np.empty((6, 6)) for _ in range(4))
    K._care_residual(A, S, w.Q, P, R, SP, PSP, X)
    # a weight Q' = Q - 2 W0 with W0 = Q + PSP makes W = -(Q + PSP) < 0 while P solves
    # the equation with Q' and (A - SP) stays Hurwitz
    Q2 = w.Q - 2.0 * (w.Q + P @ S @ P)
    Q2 = 0.5 * (Q2 + Q2.T)
    A2 = A + np.linalg.solve(P, (w.Q + P @ S @ P))  # so that A2'P + PA2 + Q2 - PSP = 0
    K._care_residual(A2, S, Q2, P, R, SP, PSP, X)
    np.testing.assert_allclose(PSP, P @ S @ P, rtol=1e-12, atol=1e-12 * np.abs(PSP).max())
    state = np.zeros(3, dtype=np.int64)
    st = K._accept(A2, S, Q2, P, R, SP, PSP, np.empty((6, 6)), np.empty((21, 21)),
                   np.empty(21, dtype=np.int64), 1e-6, K.SYM_IDX, state, *K.accept_scratch(),
                   np.abs(R).max(), np.abs(P).max())
    eig = np.linalg.eigvals(A2 - S @ P).real.max()
    assert st == (K.OK if eig < 0 else K.NOT_STABILISING)
    assert state[2] == 1  # the Lyapunov solve ran


@pytest.mark.parametrize("form,pred,disc", [("rigid", "linear", "zoh"),
                                            ("paper", "extended", "zoh"),
                                            ("rigid", "linear", "euler")])
def test_lean_filter_kernels_equal_numpy_filter(form, pred, disc):
    """hkf_update / hkf_predict against the NumPy H-infinity KF, with theta reductions."""
    from omnihinf.batch import _filter_config, _filter_load, _Loop
    from omnihinf.estimators import HInfKalmanFilter, default_filter_tuning

    model = OmniModel(form=form)
    Q, R = default_filter_tuning(model.params, 1e-3)
    rng = np.random.default_rng(8)
    x0 = np.array([0.0, 0.4, 0.0, -0.3, 1.0, 0.6])
    for theta in (0.002, 0.5):  # 0.5 makes the reduction bite
        f = HInfKalmanFilter(model, 1e-3, Q, R, theta=theta, backend="numpy", prediction=pred,
                             discretisation=disc)
        f.reset(x0)
        lp = _Loop(1, 1, np.zeros((1, 6)), False, False, False, 4, 1e-3)
        fc = _filter_config(f)
        _filter_load(lp, 0, f)
        fw, fi = lp.FW[0], lp.FI[0]
        for _ in range(60):
            y = x0[[0, 2, 4]] + rng.standard_normal(3) * 2e-3
            u = rng.standard_normal(4) * 0.02
            f.update(y)
            K.hkf_update(fw, fc, y, fi)
            v = K.filter_views_py(fw)
            np.testing.assert_allclose(v["x_post"], f.x_post, rtol=1e-10, atol=1e-12)
            np.testing.assert_allclose(v["K"], f.K, rtol=1e-8,
                                       atol=1e-12)
            assert fw[K.F_THU] == pytest.approx(f.theta_used, rel=1e-9)
            f.predict(u)
            K.hkf_predict(fw, fc, u, fi)
            np.testing.assert_allclose(v["x"], f.x, rtol=1e-10, atol=1e-12)
            np.testing.assert_allclose(v["P"], f.P, rtol=1e-8, atol=1e-16)
            np.testing.assert_allclose(v["F"], f.F, rtol=1e-12,
                                       atol=1e-15)
        assert fi[K.FI_RED] == f.stats.theta_reductions
        assert (theta == 0.5) == (f.stats.theta_reductions > 0)
        ws = np.empty(260)
        bound = K.hkf_theta_bound(f.P, f.W, f.CtRiC, ws, np.empty(6, dtype=np.int64))
        assert bound == pytest.approx(f.theta_bound(), rel=1e-9)


@pytest.mark.parametrize("form,pred,disc", [("rigid", "linear", "zoh"),
                                            ("paper", "extended", "zoh"),
                                            ("rigid", "linear", "euler")])
def test_filter_api_lean_path_equals_numpy_filter(form, pred, disc):
    """HInfKalmanFilter.update()/predict() on the lean kernels (numba backend) keeps
    every public attribute equal to the NumPy path, with skipped updates and theta
    reductions."""
    from omnihinf.estimators import HInfKalmanFilter, default_filter_tuning

    model = OmniModel(form=form)
    Q, R = default_filter_tuning(model.params, 1e-3)
    rng = np.random.default_rng(9)
    x0 = np.array([0.0, 0.4, 0.0, -0.3, 1.0, 0.6])
    for theta in (0.0, 0.002, 0.5):
        fs = [HInfKalmanFilter(model, 1e-3, Q, R, theta=theta, backend=b, prediction=pred,
                               discretisation=disc) for b in ("numba", "numpy")]
        assert fs[0]._lean() and not fs[1]._lean()
        for f in fs:
            f.reset(x0)
        for k in range(60):
            y = x0[[0, 2, 4]] + rng.standard_normal(3) * 2e-3
            if k == 7:
                y[1] = np.nan  # skipped update
            u = rng.standard_normal(4) * 0.02
            out = [f.update(y) for f in fs]
            np.testing.assert_allclose(out[0], out[1], rtol=1e-10, atol=1e-12)
            a, b = fs
            for name in ("x", "x_prior", "x_post"):
                np.testing.assert_allclose(getattr(a, name), getattr(b, name), rtol=1e-10,
                                           atol=1e-12)
            for name in ("P", "P_prior", "P_post"):
                np.testing.assert_allclose(getattr(a, name), getattr(b, name), rtol=1e-8,
                                           atol=1e-16)
            np.testing.assert_allclose(a.K, b.K, rtol=1e-8, atol=1e-12)
            np.testing.assert_allclose(a.y, b.y, rtol=1e-10, atol=1e-15)
            assert a.theta_used == pytest.approx(b.theta_used, rel=1e-9)
            assert a.theta_max == pytest.approx(b.theta_max, rel=1e-9)
            out = [f.predict(u) for f in fs]
            np.testing.assert_allclose(out[0], out[1], rtol=1e-10, atol=1e-12)
            for name in ("x", "x_prior"):
                np.testing.assert_allclose(getattr(a, name), getattr(b, name), rtol=1e-10,
                                           atol=1e-12)
            for name in ("P", "P_prior"):
                np.testing.assert_allclose(getattr(a, name), getattr(b, name), rtol=1e-8,
                                           atol=1e-16)
            np.testing.assert_allclose(a.F, b.F, rtol=1e-12, atol=1e-15)
            assert a.x_prior is not a.x_post and a.P_prior is not a.P_post
        assert fs[0].stats == fs[1].stats
        assert (theta == 0.5) == (fs[0].stats.theta_reductions > 0)
    raising = HInfKalmanFilter(model, 1e-3, Q, R, on_infeasible="raise", backend="numba")
    assert not raising._lean()  # the kernel implements "reduce" only


def test_warm_newton_on_noisy_estimates_matches_cold_schur():
    """On the jittery estimate sequence of estimation-based control (where the stopping
    rule's contraction estimate matters most) every step stays within 1e-9 of the cold
    Schur solve, in about two chord iterations."""
    from omnihinf.estimators import make_estimator
    from omnihinf.plants import AnalyticPlant
    from omnihinf.sensors import Sensor
    from omnihinf.simulation import simulate
    from omnihinf.trajectories import get_reference

    m = OmniModel()
    r = simulate(get_reference("path1"), HInfController(m), AnalyticPlant(m), duration=0.6,
                 sensor=Sensor(1e-3, 2e-3, seed=0), estimator=make_estimator("hinf", m, 1e-3))
    c = HInfController(m, backend="numba")
    c.step(0.0, r.x_hat[0], r.x_ref[0])
    iters = 0
    for k in range(1, r.t.size):
        c.u_last = r.u[k - 1].copy()
        c.step(k * 1e-3, r.x_hat[k], r.x_ref[k])
        iters += int(c._iwork[K.I_ITERS])
        if k % 50 == 0:
            A, B = linearise(m, r.x_hat[k], r.u[k - 1])
            P_cold = solve_hinf_care(A, B, c.weights.Q, c.weights.r, c.weights.rho,
                                     method="schur")
            assert np.abs(c.P - P_cold).max() <= 1e-9 * np.abs(P_cold).max(), k
    assert iters / (r.t.size - 1) < 2.5


def test_wheel_mask_fast_equals_numpy():
    """A failed wheel (mask) on the compiled step gives the NumPy path's torques (that
    wheel's exactly zero) along a closed-loop sequence, also when the mask is set
    mid-run and when it is cleared again."""
    m = OmniModel()
    X, U = _states(1, seed=5)
    xr = np.zeros(6)
    cs = [HInfController(m, backend=b) for b in ("numba", "numpy")]
    for c in cs:
        c.reset()
    x = X[0]
    rng = np.random.default_rng(6)
    for k in range(40):
        if k == 10:
            for c in cs:
                c.set_wheel_mask([1, 1, 0, 1])
        if k == 30:
            for c in cs:
                c.set_wheel_mask(None)
        x = x + 1e-3 * rng.normal(size=6)
        u = [c.step(k * 1e-3, x, xr) for c in cs]
        np.testing.assert_allclose(u[0], u[1], rtol=1e-7, atol=1e-10)
        if 10 <= k < 30:
            assert u[0][2] == 0.0
    assert cs[0].backend == "numba"
