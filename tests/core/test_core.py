"""The compiled C core (omnihinf.core / omnihinf._core) against the NumPy reference path."""

import numpy as np
import pytest

from omnihinf import core as C
from omnihinf.control.hinf import HInfController, resolve_backend
from omnihinf.control.tuning import tune
from omnihinf.errors import ConfigError, RiccatiError
from omnihinf.model.equations import OmniModel
from omnihinf.model.linearisation import linearise
from omnihinf.model.params import RobotParams
from omnihinf.riccati import riccati_S, solve_hinf_care
from omnihinf.sim.plants import AnalyticPlant, integrate
from omnihinf.sim.references import get_reference
from omnihinf.sim.simulate import simulate

pytestmark = pytest.mark.core

MODELS = [(f, fr) for f in ("rigid", "paper") for fr in ("sign", "tanh")]


def _states(n, seed=0):
    rng = np.random.default_rng(seed)
    return rng.normal(size=(n, 6)) * [1, 0.5, 1, 0.5, 3, 2], rng.normal(size=(n, 4)) * 0.1


@pytest.mark.parametrize("form,friction", MODELS)
def test_dynamics_and_linearisation_equal_reference(form, friction):
    m = OmniModel(RobotParams(), form, friction)
    blk = C.model_block(m)
    X, U = _states(40)
    ext = np.array([0.0, 0.3, 0.0, -0.2, 0.0, 0.1])
    for x, u in zip(X, U):
        A, B, out = np.empty(36), np.empty(24), np.empty(6)
        C._core.linearise(blk, x, u, A, B)
        A0, B0 = linearise(m, x, u)
        np.testing.assert_allclose(A.reshape(6, 6), A0, rtol=1e-13, atol=1e-13)
        np.testing.assert_allclose(B.reshape(6, 4), B0, rtol=1e-15, atol=1e-16)
        C._core.dynamics(blk, x, u, ext, out)
        np.testing.assert_allclose(out, m.dynamics(x, u) + ext, rtol=1e-13, atol=1e-13)
        C._core.dynamics(blk, x, u, None, out)
        np.testing.assert_allclose(out, m.dynamics(x, u), rtol=1e-13, atol=1e-13)


@pytest.mark.parametrize("form,friction", MODELS)
def test_rk4_equals_reference(form, friction):
    m = OmniModel(RobotParams(), form, friction)
    X, U = _states(10, seed=1)
    ext = np.array([0.0, 0.1, 0.0, 0.2, 0.0, -0.3])
    for x, u in zip(X, U):
        fast = AnalyticPlant(m, substeps=3, backend="c")
        ref = AnalyticPlant(m, substeps=3, backend="numpy")
        assert fast.backend == "c" and ref.backend == "numpy"
        fast.reset(x), ref.reset(x)
        fast.disturbance = ref.disturbance = ext
        np.testing.assert_allclose(
            fast.advance(u, 2e-3), ref.advance(u, 2e-3), rtol=1e-13, atol=1e-14
        )
        np.testing.assert_allclose(
            fast.x, integrate(m, x, u, 2e-3, 3, external=ext), rtol=1e-13, atol=1e-14
        )


def _setup(form="rigid", friction="sign"):
    m = OmniModel(RobotParams(), form, friction)
    return m, tune(m.params, 1e-3, form)


def _ctrl(m, w, **cfg):
    cb = C.CtrlBuffer()
    cb.configure(m, w.Q, w.r, w.rho)
    for k, v in cfg.items():
        C.view(cb.buf, "ctrl." + k)[0] = v
    return cb


@pytest.mark.parametrize("form,friction", MODELS)
def test_cold_sign_solve_equals_schur(form, friction):
    """The LAPACK-free cold solve (sign function + Newton polish) equals the Schur
    solution at random operating points."""
    m, w = _setup(form, friction)
    X, U = _states(15, seed=2)
    for x, u in zip(X, U):
        A, B = linearise(m, x, u)
        cb = _ctrl(m, w)
        cb.A[:], cb.B[:] = A, B
        cb.S[:] = riccati_S(B, w.r, w.rho)
        assert C._core.care(cb.buf, 1) == C.OK
        P = solve_hinf_care(A, B, w.Q, w.r, w.rho, method="schur")
        assert np.abs(cb.P - P).max() <= 1e-9 * np.abs(P).max()


def test_cold_solve_reports_infeasible_rho():
    """Below rho_min there is no stabilising solution: the cold solve returns an error
    code within its iteration cap (no hang, no exception)."""
    m, w = _setup()
    A, B = linearise(m, np.zeros(6), np.zeros(4))
    cb = _ctrl(m, w)
    C.view(cb.buf, "ctrl.rho")[0] = w.rho / 20
    cb.A[:], cb.B[:] = A, B
    cb.S[:] = riccati_S(B, w.r, w.rho / 20)
    assert C._core.care(cb.buf, 1) < 0
    c = HInfController(m, backend="c")
    c.weights = type(w)(w.Q, w.r, w.rho / 20)
    with pytest.raises(RiccatiError):
        c.step(0.0, np.zeros(6), np.zeros(6))


@pytest.mark.parametrize("form,friction", MODELS)
def test_warm_newton_matches_cold_schur(form, friction):
    """Along a perturbed state sequence the warm solve equals the cold one to 1e-9."""
    m, w = _setup(form, friction)
    c = HInfController(m, backend="c")
    X, U = _states(1, seed=3)
    x, u = X[0], U[0]
    rng = np.random.default_rng(4)
    for k in range(60):
        # large steps every 10th call exercise the refactorisation
        scale = 0.2 if k % 10 == 9 else 1e-3
        x = x + scale * rng.normal(size=6)
        u = u + scale * 0.1 * rng.normal(size=4)
        c.u_last = u
        Kg = c.gain(x)
        P_cold = solve_hinf_care(*linearise(m, x, u), w.Q, w.r, w.rho, method="schur")
        err = np.abs(c.P - P_cold).max() / np.abs(P_cold).max()
        assert err < 1e-9, (k, err)
        np.testing.assert_allclose(
            Kg, linearise(m, x, u)[1].T @ P_cold / w.r, rtol=1e-8, atol=1e-9 * np.abs(Kg).max()
        )
    assert c.stats.newton.fallbacks == 1 and c.stats.fallbacks == 0


def test_newton_cap_hit_reported_and_P_restored():
    """With a one-iteration cap from a poor start the warm solve fails; the cold solve
    (also capped) takes over; with both capped the last good P is reused and the step's
    status says so."""
    m, w = _setup()
    cb = _ctrl(m, w, maxiter=1.0, sign_maxiter=1.0)
    cb.P[:] = np.eye(6)
    cb.factored[()] = 0
    u = np.empty(4)
    st = C._core.ctrl_step(cb.buf, np.zeros(6), np.zeros(6), u)
    assert st < 0 and st != C.ERR_NO_GAIN
    np.testing.assert_array_equal(cb.P, np.eye(6))
    assert cb.counter("fallbacks") == 1 and cb.counter("cold_solves") == 1
    assert np.all(np.isfinite(u))


def test_nonfinite_input_keeps_last_good_torque():
    m, _ = _setup()
    c = HInfController(m, backend="c")
    x = np.array([0.01, 0.0, 0.0, 0.0, 0.1, 0.0])
    u0 = c.step(0.0, x, np.zeros(6))
    cb = c.core_buffer
    u = np.full(4, 7.0)
    for bad in (np.nan, np.inf, -np.inf):
        xb = x.copy()
        xb[2] = bad
        assert C._core.ctrl_step(cb.buf, xb, np.zeros(6), u) == C.ERR_NONFINITE
        np.testing.assert_array_equal(u, u0)
    with pytest.raises(ConfigError, match="x_hat"):
        c.step(0.0, np.full(6, np.nan), np.zeros(6))


def _run(ctrl_backend, plant_backend, form="rigid", friction="sign", **kw):
    m = OmniModel(RobotParams(), form, friction)
    ctrl = HInfController(m, dt=1e-3, backend=ctrl_backend, **kw)
    plant = AnalyticPlant(OmniModel(RobotParams(), form), backend=plant_backend)
    res = simulate(
        get_reference("path1"), ctrl, plant, dt=1e-3, duration=0.3, actuator_limit=m.params.u_max
    )
    return res, ctrl


@pytest.mark.parametrize("form,friction", MODELS)
def test_c_closed_loop_equals_reference(form, friction):
    fast, cf = _run("c", "c", form, friction)
    ref, cr = _run("numpy", "numpy", form, friction)
    assert cf.backend == "c" and cr.backend == "numpy"
    assert fast.info["loop"] == "compiled" and ref.info["loop"] == "python"
    np.testing.assert_allclose(fast.u, ref.u, rtol=1e-7, atol=1e-9)
    np.testing.assert_allclose(fast.x, ref.x, rtol=1e-9, atol=1e-11)
    np.testing.assert_allclose(cf.P, cr.P, rtol=1e-9, atol=1e-9 * np.abs(cr.P).max())
    assert cf.stats.steps == cr.stats.steps
    assert cf.stats.newton.calls == cr.stats.newton.calls
    assert cf.stats.newton.fallbacks == cr.stats.newton.fallbacks == 1  # the first step
    assert cf.stats.fallbacks == 0


@pytest.mark.parametrize(
    "opts", [dict(saturate=True), dict(saturate=True, feedforward=True), dict(feedforward=True)]
)
def test_c_options_equal_reference(opts):
    fast, _ = _run("c", "c", **opts)
    ref, _ = _run("numpy", "numpy", **opts)
    np.testing.assert_allclose(fast.u, ref.u, rtol=1e-7, atol=1e-9)
    if opts.get("saturate"):
        assert np.abs(fast.u_cmd).max() <= OmniModel().params.u_max * (1 + 1e-12)


def test_c_gain_equals_reference():
    x = np.array([0.1, 0.2, -0.1, 0.3, 0.5, 0.4])
    cf = HInfController(OmniModel(), backend="c")
    cr = HInfController(OmniModel(), backend="numpy")
    for _ in range(3):
        np.testing.assert_allclose(cf.gain(x), cr.gain(x), rtol=1e-9, atol=1e-12)


def test_backend_choice():
    assert resolve_backend("auto", "newton") == "c"
    assert resolve_backend("auto", "schur") == "numpy"
    assert HInfController(OmniModel(), method="schur").backend == "numpy"
    with pytest.raises(ConfigError):
        resolve_backend("c", "scipy")
    with pytest.raises(ConfigError):
        resolve_backend("gpu")
    with pytest.raises(ConfigError):
        AnalyticPlant(OmniModel(), backend="gpu")
    assert AnalyticPlant(OmniModel(), integrator="adaptive").backend == "numpy"


def test_weights_and_state_are_the_attributes():
    """Changing the weights, P or u_last after construction takes effect on the C
    backend exactly as on the NumPy path."""
    m, w = _setup()
    x = np.array([0.02, 0.1, -0.01, 0.0, 0.2, 0.1])
    cs = [HInfController(m, backend=b) for b in ("c", "numpy")]
    for c in cs:
        c.step(0.0, x, np.zeros(6))
    w2 = type(w)(3.0 * w.Q, w.r, w.rho)
    for c in cs:
        c.weights = w2
    u = [c.step(0.001, x, np.zeros(6)) for c in cs]
    np.testing.assert_allclose(u[0], u[1], rtol=1e-7, atol=1e-10)
    u_before = HInfController(m, backend="c")
    u_before.step(0.0, x, np.zeros(6))
    assert not np.allclose(u[0], u_before.step(0.001, x, np.zeros(6)))  # weights took effect
    for c in cs:
        c.u_last = np.array([0.001, -0.002, 0.0, 0.003])
        c.P = cs[1].P
    u = [c.step(0.002, x, np.zeros(6)) for c in cs]
    np.testing.assert_allclose(u[0], u[1], rtol=1e-7, atol=1e-10)


def test_warm_newton_on_noisy_estimates_matches_cold_schur():
    """On the jittery estimate sequence of estimation-based control every step stays
    within 1e-9 of the cold Schur solve, in about two chord iterations."""
    from omnihinf.estimation.filters import make_estimator
    from omnihinf.sim.sensors import Sensor

    m = OmniModel()
    r = simulate(
        get_reference("path1"),
        HInfController(m),
        AnalyticPlant(m),
        duration=0.6,
        sensor=Sensor(1e-3, 2e-3, seed=0),
        estimator=make_estimator("hinf", m, 1e-3),
    )
    c = HInfController(m, backend="c")
    c.step(0.0, r.x_hat[0], r.x_ref[0])
    it0 = c.stats.newton.iterations
    for k in range(1, r.t.size):
        c.u_last = r.u[k - 1].copy()
        c.step(k * 1e-3, r.x_hat[k], r.x_ref[k])
        if k % 50 == 0:
            A, B = linearise(m, r.x_hat[k], r.u[k - 1])
            P_cold = solve_hinf_care(A, B, c.weights.Q, c.weights.r, c.weights.rho, method="schur")
            assert np.abs(c.P - P_cold).max() <= 1e-9 * np.abs(P_cold).max(), k
    assert (c.stats.newton.iterations - it0) / (r.t.size - 1) < 2.5
    assert c.stats.newton.fallbacks == 1


def test_wheel_mask_c_equals_numpy():
    """A failed wheel (mask) on the C step gives the NumPy path's torques (that wheel's
    exactly zero), also when the mask is set mid-run and cleared again."""
    m = OmniModel()
    X, _ = _states(1, seed=5)
    xr = np.zeros(6)
    cs = [HInfController(m, backend=b) for b in ("c", "numpy")]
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
    assert cs[0].backend == "c"


@pytest.mark.parametrize(
    "form,pred,disc",
    [("rigid", "linear", "zoh"), ("paper", "extended", "zoh"), ("rigid", "linear", "euler")],
)
def test_filter_on_core_equals_numpy_filter(form, pred, disc):
    """HInfKalmanFilter.update()/predict() on the core keeps every public attribute
    equal to the NumPy path, with skipped updates and theta reductions."""
    from omnihinf.estimation.filters import HInfKalmanFilter, default_filter_tuning

    model = OmniModel(form=form)
    Q, R = default_filter_tuning(model.params, 1e-3)
    rng = np.random.default_rng(9)
    x0 = np.array([0.0, 0.4, 0.0, -0.3, 1.0, 0.6])
    for theta in (0.0, 0.002, 0.5):
        fs = [
            HInfKalmanFilter(
                model, 1e-3, Q, R, theta=theta, backend=b, prediction=pred, discretisation=disc
            )
            for b in ("c", "numpy")
        ]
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
                np.testing.assert_allclose(
                    getattr(a, name), getattr(b, name), rtol=1e-10, atol=1e-12
                )
            for name in ("P", "P_prior", "P_post"):
                np.testing.assert_allclose(
                    getattr(a, name), getattr(b, name), rtol=1e-8, atol=1e-16
                )
            np.testing.assert_allclose(a.K, b.K, rtol=1e-8, atol=1e-12)
            np.testing.assert_allclose(a.y, b.y, rtol=1e-10, atol=1e-15)
            assert a.theta_used == pytest.approx(b.theta_used, rel=1e-9)
            assert a.theta_max == pytest.approx(b.theta_max, rel=1e-9)
            out = [f.predict(u) for f in fs]
            np.testing.assert_allclose(out[0], out[1], rtol=1e-10, atol=1e-12)
            for name in ("x", "x_prior"):
                np.testing.assert_allclose(
                    getattr(a, name), getattr(b, name), rtol=1e-10, atol=1e-12
                )
            for name in ("P", "P_prior"):
                np.testing.assert_allclose(
                    getattr(a, name), getattr(b, name), rtol=1e-8, atol=1e-16
                )
            np.testing.assert_allclose(a.F, b.F, rtol=1e-12, atol=1e-15)
        assert fs[0].stats == fs[1].stats
        assert (theta == 0.5) == (fs[0].stats.theta_reductions > 0)
    raising = HInfKalmanFilter(model, 1e-3, Q, R, on_infeasible="raise", backend="c")
    assert not raising._lean()  # the core implements "reduce" only


def test_filter_settings_are_the_attributes():
    """Assigning Q, R, theta or dt after construction reaches the core; in-place edits
    of the (read-only) matrices are refused instead of being silently lost."""
    from omnihinf.estimation.filters import HInfKalmanFilter

    m = OmniModel()
    fs = [HInfKalmanFilter(m, 1e-3, backend=b) for b in ("c", "numpy")]
    x0 = np.array([0.0, 0.1, 0.0, 0.0, 0.2, 0.0])
    for f in fs:
        f.reset(x0)
        f.update(x0[[0, 2, 4]])
        f.predict(np.zeros(4))
        f.Q = 10.0 * f.Q
        f.R = 4.0 * f.R
        f.theta = 0.001
        f.dt = 2e-3
    for _ in range(5):
        for f in fs:
            f.update(x0[[0, 2, 4]] + 1e-3)
            f.predict(np.full(4, 0.01))
    np.testing.assert_allclose(fs[0].x, fs[1].x, rtol=1e-10, atol=1e-12)
    np.testing.assert_allclose(fs[0].P, fs[1].P, rtol=1e-8, atol=1e-16)
    with pytest.raises(ValueError):
        fs[0].Q[0, 0] = 1.0
