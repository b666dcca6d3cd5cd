"""Baseline controllers of ``omnihinf compare``: protocol, allocation, tracking."""

import numpy as np
import pytest

from omnihinf import PATHS, OmniModel, check_controller, compute_metrics, simulate
from omnihinf.control import CONTROLLERS, allocate, inverse_dynamics, wrench_matrix
from omnihinf.control.baselines.pid import PIDController
from omnihinf.control.hinf import feedforward_torque
from omnihinf.sim.plants import AnalyticPlant

MODEL = OmniModel()
FAST = ["hinf", "hinf-ff", "lqr", "ctc", "smc", "pid"]


def _track(name, dt=2e-3, duration=3.0, **opts):
    ctrl = CONTROLLERS[name](MODEL, dt, **opts)
    check_controller(ctrl)
    ref = PATHS["path1"]
    res = simulate(
        ref,
        ctrl,
        AnalyticPlant(OmniModel()),
        dt=dt,
        duration=duration,
        actuator_limit=MODEL.params.u_max,
    )
    return compute_metrics(res), ctrl


def test_registry_names():
    for name in FAST + ["nmpc-ipopt", "nmpc-sqp"]:
        assert name in CONTROLLERS


@pytest.mark.parametrize("theta", [0.0, 0.7, -2.5, np.pi])
def test_allocation_is_the_pseudo_inverse(theta):
    W = wrench_matrix(MODEL.params, theta)
    Wp = np.stack([allocate(MODEL.params, theta, e) for e in np.eye(3)], axis=1)
    np.testing.assert_allclose(Wp, np.linalg.pinv(W), atol=1e-14)
    np.testing.assert_allclose(W @ Wp, np.eye(3), atol=1e-12)
    # no internal (wheels-fighting) component
    assert abs(Wp.T @ np.array([1.0, -1.0, 1.0, -1.0])).max() < 1e-14


def test_inverse_dynamics_matches_feedforward():
    rng = np.random.default_rng(3)
    for form in ("rigid", "paper"):
        m = OmniModel(form=form)
        for _ in range(5):
            x = rng.normal(size=6)
            dx = rng.normal(size=6)
            np.testing.assert_allclose(
                inverse_dynamics(m, x, dx[1::2]),
                feedforward_torque(m, x, dx),
                rtol=1e-10,
                atol=1e-14,
            )
            # the model then produces exactly the requested accelerations
            u = inverse_dynamics(m, x, dx[1::2])
            np.testing.assert_allclose(m.dynamics(x, u)[1::2], dx[1::2], atol=1e-12)


@pytest.mark.parametrize("name", FAST)
def test_baseline_tracks_path1(name):
    m, _ = _track(name)
    assert m["rmse_pos"] <= 1e-2
    assert m["rmse_heading"] <= 1e-2


def test_pid_freezes_integral_when_clipped():
    c = PIDController(MODEL, 2e-3)
    x = np.zeros(6)
    xr = np.zeros(6)
    xr[0] = 0.1
    u = c.step(0.0, x, xr)
    i1 = c.integral.copy()
    c.applied(0.5 * u)  # actuator clipped the command
    c.step(0.002, x, xr)
    np.testing.assert_array_equal(c.integral, i1)
    c.applied(c.u_cmd)
    c.step(0.004, x, xr)
    assert c.integral[0] > i1[0]


@pytest.mark.nmpc
def test_casadi_dynamics_match_model():
    from omnihinf.control.baselines.nmpc import casadi_dynamics

    rng = np.random.default_rng(1)
    for form in ("rigid", "paper"):
        m = OmniModel(form=form).smooth()
        f = casadi_dynamics(m)
        for _ in range(5):
            x, u = rng.normal(size=6), 0.05 * rng.normal(size=4)
            np.testing.assert_allclose(
                np.asarray(f(x, u)).ravel(), m.dynamics(x, u), rtol=1e-12, atol=1e-12
            )


@pytest.mark.nmpc
@pytest.mark.parametrize("name", ["nmpc-sqp", "nmpc-ipopt"])
def test_nmpc_tracks_path1(name):
    # 10 ms control period keeps the IPOPT test to a few seconds
    m, ctrl = _track(name, dt=1e-2, duration=3.0, reference=PATHS["path1"])
    assert m["rmse_pos"] <= 1e-2
    assert ctrl.stats.failures == 0


@pytest.mark.nmpc
def test_nmpc_respects_torque_bound():
    ctrl = CONTROLLERS["nmpc-sqp"](MODEL, 1e-2, u_bound=0.004)
    x = np.zeros(6)
    xr = np.zeros(6)
    xr[0] = 0.5  # far away: the unconstrained answer would be large
    u = ctrl.step(0.0, x, xr, np.zeros(6))
    assert np.abs(u).max() <= 0.004 * (1 + 1e-6)
