"""Batch simulation equals running the robots one by one."""

import dataclasses

import numpy as np
import pytest

from omnihinf.batch import simulate_batch
from omnihinf.controllers.hinf import HInfController
from omnihinf.errors import ConfigError
from omnihinf.metrics import rmse
from omnihinf.model import OmniModel
from omnihinf.params import RobotParams
from omnihinf.plants import AnalyticPlant
from omnihinf.simulation import simulate
from omnihinf.trajectories import get_reference

pytestmark = pytest.mark.numba


def _robots(n, seed=0):
    rng = np.random.default_rng(seed)
    base = RobotParams()
    plants, x0 = [], []
    ref = get_reference("path2")
    for i in range(n):
        p = dataclasses.replace(base, M=base.M * (1 + 0.2 * rng.uniform(-1, 1)),
                                J=base.J * (1 + 0.2 * rng.uniform(-1, 1)),
                                Bv=base.Bv * (1 + 0.3 * rng.uniform(-1, 1)))
        plants.append(OmniModel(p, "paper" if i % 3 == 2 else "rigid"))
        x0.append(ref.initial_state() + rng.normal(size=6) * [0.02, 0, 0.02, 0, 0.05, 0])
    return ref, plants, np.array(x0)


def test_batch_equals_one_by_one():
    ref, plants, x0 = _robots(5)
    ctrls = [OmniModel(RobotParams(), p.form) for p in plants]
    dist = np.array([0.5, 0.5, 0.02])
    seeds = [11, 12, 13, 14, 15]
    lim = RobotParams().u_max
    b = simulate_batch(ref, plants, ctrls, dt=1e-3, duration=0.25, x0=x0,
                       actuator_limit=lim, disturbance_std=dist, seeds=seeds, threads=2)
    for i in range(5):
        c = HInfController(ctrls[i], dt=1e-3, backend="numba")
        pl = AnalyticPlant(plants[i], backend="numba")
        r = simulate(ref, c, pl, dt=1e-3, duration=0.25, x0=x0[i], actuator_limit=lim,
                     disturbance_std=dist, seed=seeds[i])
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
