"""Batch simulation equals running the robots one by one."""

import dataclasses

import numpy as np
import pytest

from omnihinf.control.hinf import HInfController
from omnihinf.errors import ConfigError
from omnihinf.model.equations import OmniModel
from omnihinf.model.params import RobotParams
from omnihinf.sim.batch import simulate_batch
from omnihinf.sim.metrics import rmse
from omnihinf.sim.plants import AnalyticPlant
from omnihinf.sim.references import get_reference
from omnihinf.sim.simulate import simulate

pytestmark = pytest.mark.core


def _robots(n, seed=0):
    rng = np.random.default_rng(seed)
    base = RobotParams()
    plants, x0 = [], []
    ref = get_reference("path2")
    for i in range(n):
        p = dataclasses.replace(
            base,
            M=base.M * (1 + 0.2 * rng.uniform(-1, 1)),
            J=base.J * (1 + 0.2 * rng.uniform(-1, 1)),
            Bv=base.Bv * (1 + 0.3 * rng.uniform(-1, 1)),
        )
        plants.append(OmniModel(p, "paper" if i % 3 == 2 else "rigid"))
        x0.append(ref.initial_state() + rng.normal(size=6) * [0.02, 0, 0.02, 0, 0.05, 0])
    return ref, plants, np.array(x0)


def test_batch_equals_one_by_one():
    ref, plants, x0 = _robots(5)
    ctrls = [OmniModel(RobotParams(), p.form) for p in plants]
    dist = np.array([0.5, 0.5, 0.02])
    seeds = [11, 12, 13, 14, 15]
    lim = RobotParams().u_max
    b = simulate_batch(
        ref,
        plants,
        ctrls,
        dt=1e-3,
        duration=0.25,
        x0=x0,
        actuator_limit=lim,
        disturbance_std=dist,
        seeds=seeds,
        threads=2,
    )
    for i in range(5):
        c = HInfController(ctrls[i], dt=1e-3, backend="c")
        pl = AnalyticPlant(plants[i], backend="c")
        r = simulate(
            ref,
            c,
            pl,
            dt=1e-3,
            duration=0.25,
            x0=x0[i],
            actuator_limit=lim,
            disturbance_std=dist,
            seed=seeds[i],
        )
        np.testing.assert_array_equal(b.x[i], r.x)
        np.testing.assert_array_equal(b.u[i], r.u)
        np.testing.assert_array_equal(b.x_final[i], r.x_final)
        np.testing.assert_allclose(b.rmse[i], rmse(r.x, r.x_ref), rtol=1e-12)
        assert b.newton_fallbacks[i] == c.stats.newton.fallbacks
        assert b.newton_iterations[i] == c.stats.newton.iterations
        assert b.fallbacks[i] == c.stats.fallbacks
    assert b.robot_steps_per_s > 0
    assert b.info["n"] == 5 and b.info["steps"] == 250


def test_batch_single_model_and_no_store():
    ref = get_reference("path1")
    a = simulate_batch(ref, OmniModel(), n=3, duration=0.05, store=False)
    assert a.x is None and a.x_final.shape == (3, 6)
    np.testing.assert_array_equal(a.x_final[0], a.x_final[2])  # same robot, no noise
    b = simulate_batch(ref, OmniModel(), n=1, duration=0.05)
    np.testing.assert_array_equal(a.x_final[0], b.x_final[0])


def test_batch_errors():
    ref = get_reference("path1")
    with pytest.raises(ConfigError):
        simulate_batch(ref, OmniModel())
    with pytest.raises(ConfigError):
        simulate_batch(ref, [OmniModel()] * 2, [OmniModel()] * 3)
    with pytest.raises(ConfigError):
        simulate_batch(ref, OmniModel(), n=2, dt=1.0, duration=0.5)


def _sim(loop, estimator="none", duration=0.4, dist=None, **kw):
    from omnihinf.sim.experiment import RunConfig, build, build_estimator

    cfg = RunConfig(path="path1", duration=duration, estimator=estimator, **kw)
    ref, c, p = build(cfg)
    s, e = build_estimator(cfg)
    r = simulate(
        ref,
        c,
        p,
        duration=duration,
        sensor=s,
        estimator=e,
        loop=loop,
        actuator_limit=cfg.params.u_max,
        disturbance_std=dist,
        seed=4,
    )
    return r, c, p, e


def test_compiled_loop_equals_python_loop_bit_for_bit():
    """State feedback: the compiled loop runs the same kernels as the Python loop."""
    dist = [0.5, 0.5, 0.02]
    a, ca, pa, _ = _sim("python", dist=dist)
    b, cb, pb, _ = _sim("auto", dist=dist)
    assert a.info["loop"] == "python" and b.info["loop"] == "compiled"
    for f in ("x", "u", "u_cmd", "x_hat", "x_final"):
        np.testing.assert_array_equal(getattr(a, f), getattr(b, f), err_msg=f)
    assert ca.stats.newton == cb.stats.newton and ca.stats.steps == cb.stats.steps
    np.testing.assert_array_equal(ca.P, cb.P)
    np.testing.assert_array_equal(ca.u_last, cb.u_last)
    np.testing.assert_array_equal(pa.x, pb.x)
    np.testing.assert_array_equal(pa.disturbance, pb.disturbance)
    assert b.step_time.shape == a.step_time.shape and np.all(b.step_time > 0)


def test_compiled_loop_with_filter_equals_python_loop():
    """H-infinity KF: the lean filter kernel differs from the estimator's by rounding."""
    a, ca, _, ea = _sim("python", "hinf")
    b, cb, _, eb = _sim("compiled", "hinf")
    np.testing.assert_allclose(a.y, b.y, rtol=0, atol=1e-12)  # same sensor stream
    for f in ("x", "x_hat", "u"):
        np.testing.assert_allclose(getattr(a, f), getattr(b, f), rtol=1e-9, atol=1e-11, err_msg=f)
    assert ea.stats == eb.stats
    np.testing.assert_allclose(ea.P, eb.P, rtol=1e-8, atol=1e-16)
    np.testing.assert_allclose(ea.K, eb.K, rtol=1e-8, atol=1e-12)
    np.testing.assert_allclose(ea.theta_max, eb.theta_max, rtol=1e-9)
    assert ca.stats.newton.calls == cb.stats.newton.calls


def test_compiled_loop_falls_back_and_can_be_required():
    from omnihinf.sim.experiment import RunConfig, build

    cfg = RunConfig(path="path1", duration=0.05, feedforward=True)
    ref, c, p = build(cfg)
    assert simulate(ref, c, p, duration=0.05).info["loop"] == "python"
    with pytest.raises(ConfigError, match="compiled"):
        simulate(ref, c, p, duration=0.05, loop="compiled")


def test_batch_with_filter_equals_one_by_one():
    from omnihinf.estimation.filters import make_estimator
    from omnihinf.sim.sensors import Sensor

    ref, plants, x0 = _robots(4, seed=2)
    ctrls = [OmniModel(RobotParams(), p.form) for p in plants]
    noise = (2e-3, 3e-3)
    b = simulate_batch(
        ref,
        plants,
        ctrls,
        duration=0.2,
        x0=x0,
        estimator="hinf",
        noise=noise,
        sensor_seeds=[5, 6, 7, 8],
        threads=2,
    )
    for i in range(4):
        c = HInfController(ctrls[i], dt=1e-3, backend="c")
        e = make_estimator("hinf", ctrls[i], 1e-3, noise)
        r = simulate(
            ref,
            c,
            AnalyticPlant(plants[i]),
            duration=0.2,
            x0=x0[i],
            sensor=Sensor(*noise, seed=5 + i),
            estimator=e,
            actuator_limit=False,  # the batch applies no limit unless given one
        )
        assert r.info["loop"] == "compiled"
        np.testing.assert_array_equal(b.x[i], r.x)
        np.testing.assert_array_equal(b.x_hat[i], r.x_hat)
        assert b.newton_iterations[i] == c.stats.newton.iterations
