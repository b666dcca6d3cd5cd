"""``simulate_batch`` with one RunConfig per robot: robot n is ``run(configs[n])``."""

import dataclasses

import numpy as np
import pytest

from omnihinf import RunConfig, run
from omnihinf.errors import ConfigError
from omnihinf.model.params import PRESETS, RobotParams
from omnihinf.sim.batch import simulate_batch
from omnihinf.sim.faults import FaultConfig
from omnihinf.sim.latency import LatencyConfig
from omnihinf.sim.references import get_reference

pytestmark = pytest.mark.core


def _configs(**kw):
    base = RunConfig(path="path2", duration=0.08, estimator="hinf", **kw)
    return [
        base,
        dataclasses.replace(base, seed=3, plant_params=PRESETS["heavy"]),
        dataclasses.replace(base, seed=9, params=PRESETS["light"], noise=(2e-3, 1e-3)),
    ]


@pytest.mark.parametrize(
    "kw",
    [{}, {"latency": LatencyConfig(measurement_delay=0.002, actuator_lag=0.003, jitter=1e-4)}],
    ids=["nominal", "latency"],
)
def test_each_robot_is_its_run(kw):
    cfgs = _configs(**kw)
    b = simulate_batch(cfgs)
    assert b.x is not None and b.x_hat is not None
    for i, c in enumerate(cfgs):
        r = run(c)
        np.testing.assert_allclose(b.x[i], r.x, rtol=0, atol=1e-12)
        np.testing.assert_allclose(b.x_hat[i], r.x_hat, rtol=0, atol=1e-12)
        np.testing.assert_allclose(b.u[i], r.u, rtol=0, atol=1e-12)
    assert not np.allclose(b.x[0], b.x[1])  # the robots differ


def test_configs_refused_where_the_batch_cannot_run_them():
    cfgs = _configs()
    with pytest.raises(ConfigError, match=r"configs\[1\]\.dt"):
        simulate_batch([cfgs[0], dataclasses.replace(cfgs[1], dt=2e-3)])
    with pytest.raises(ConfigError, match=r"configs\[0\]\.faults"):
        simulate_batch([dataclasses.replace(cfgs[0], faults=FaultConfig(dropout=0.1))])
    with pytest.raises(ConfigError, match=r"configs\[0\]\.estimator"):
        simulate_batch([dataclasses.replace(cfgs[0], estimator="ekf")])
    with pytest.raises(ConfigError, match="plant_models"):
        simulate_batch(cfgs, plant_models=RobotParams())
    with pytest.raises(ConfigError, match="plant_models: give"):
        simulate_batch(get_reference("path1"))
