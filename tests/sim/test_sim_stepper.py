"""The loop stepper that simulate() and the Gymnasium envs share, and its fault wrappers."""

import numpy as np
import pytest

from omnihinf import RunConfig
from omnihinf.sim.experiment import build, build_estimator
from omnihinf.sim.faults import FaultConfig, FaultyActuators, FaultySensor, WheelNotice
from omnihinf.sim.latency import LatencyConfig
from omnihinf.sim.simulate import simulate
from omnihinf.sim.stepper import Actuators, Stepper


def _setup(**kw):
    cfg = RunConfig(path="path3", duration=0.1, estimator="hinf", seed=4, **kw)
    ref, ctrl, plant = build(cfg)
    sensor, est = build_estimator(cfg)
    return cfg, ref, ctrl, plant, sensor, est


@pytest.mark.parametrize(
    "extra",
    [
        {},
        {"faults": FaultConfig(dropout=0.2, outliers=0.05, wheel_faults=("wheel2-off@0.05",))},
        {"latency": LatencyConfig(measurement_delay=0.003, actuator_lag=0.002, jitter=1e-4)},
    ],
    ids=["plain", "faults", "latency"],
)
def test_stepping_by_hand_is_simulate(extra):
    """A Stepper stepped by hand gives simulate()'s Python loop, number for number."""
    cfg, ref, ctrl, plant, sensor, est = _setup()
    kw = dict(sensor=sensor, estimator=est, duration=cfg.duration, seed=4, loop="python")
    res = simulate(ref, ctrl, plant, **kw, **extra)
    cfg, ref, ctrl, plant, sensor, est = _setup()
    st = Stepper(plant, cfg.dt, ctrl, sensor, est, limit=plant.u_limit, seed=4, **extra)
    K = len(res.t)
    t = np.arange(K) * cfg.dt
    xr, dxr = ref.sample(t + st.horizon)
    x = st.reset(ref.initial_state())
    for k in range(K):
        np.testing.assert_array_equal(x, res.x[k])
        rec = st.step(k, x, xr[k], dxr[k])
        np.testing.assert_array_equal(rec.u, res.u[k])
        np.testing.assert_array_equal(rec.x_hat, res.x_hat[k])
        x = rec.x
    np.testing.assert_array_equal(x, res.x_final)


def test_faults_wrap_the_four_parts():
    cfg, ref, ctrl, plant, sensor, est = _setup()
    faults = FaultConfig(dropout=0.1, wheel_faults=("wheel1-off@0.1",), fault_aware=True)
    st = Stepper(plant, cfg.dt, ctrl, sensor, est, limit=0.02, faults=faults)
    assert isinstance(st.sensor, FaultySensor) and st.sensor.inner is sensor
    assert isinstance(st.actuators, FaultyActuators) and st.actuators.limit == 0.02
    assert isinstance(st.controller, WheelNotice)
    assert st.controller.inner.inner is ctrl  # WheelNotice(GuardedController(ctrl))
    assert st.estimator.inner is est  # GuardedEstimator
    plain = Stepper(plant, cfg.dt, ctrl, sensor, est, limit=0.02)
    assert type(plain.actuators) is Actuators and plain.sensor is sensor


def test_a_failed_wheel_stays_failed_behind_a_slow_drive():
    """With actuator lag, the plant's drive gets the failed wheel's zero torque too."""
    lat = LatencyConfig(actuator_lag=0.003)
    out = []
    for faults in (None, FaultConfig(wheel_faults=("wheel1-off@0.02",))):
        cfg, ref, ctrl, plant, sensor, est = _setup()
        out.append(
            simulate(ref, ctrl, plant, 0.001, 0.1, sensor, est, latency=lat, faults=faults, seed=4)
        )
    healthy, failed = out
    assert np.all(failed.u[20:, 0] == 0.0)
    assert np.max(np.abs(failed.x - healthy.x)) > 1e-6
