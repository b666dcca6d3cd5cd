"""Gymnasium environment, H-infinity policy, residual wrapper and vector env."""

from __future__ import annotations

import warnings

import numpy as np
import pytest

gymnasium = pytest.importorskip("gymnasium")

from gymnasium.utils.env_checker import check_env  # noqa: E402

import omnihinf.gym as og  # noqa: E402
from omnihinf.errors import ConfigError  # noqa: E402
from omnihinf.model.params import PRESETS, RobotParams  # noqa: E402
from omnihinf.sim.experiment import RunConfig, run  # noqa: E402
from omnihinf.sim.faults import FaultConfig  # noqa: E402
from omnihinf.sim.latency import LatencyConfig  # noqa: E402
from omnihinf.sim.metrics import rmse  # noqa: E402

pytestmark = pytest.mark.gym


def episode(env, policy, seed=0):
    """Run one episode; the logged true states and references (one row per step)."""
    obs, info = env.reset(seed=seed)
    policy.reset()
    X, XR = [info["x"]], [info["x_ref"]]
    while True:
        obs, _, term, trunc, info = env.step(policy(obs))
        assert env.observation_space.contains(obs)
        if term or trunc:
            return np.array(X), np.array(XR), term, trunc
        X.append(info["x"])
        XR.append(info["x_ref"])


def test_check_env_without_warnings():
    env = gymnasium.make(og.ENV_ID, path="path2", duration=0.05)
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        check_env(env.unwrapped)


# path1 runs its full 20 s; the other paths their first 3 s (the phase ramp and the
# start of the cruise), to keep the suite fast. Estimator runs: the filter's seeded noise.
CASES = (
    [("path1", None, "none")]
    + [(f"path{i}", 3.0, "none") for i in range(2, 7)]
    + [("path4", 2.0, "hinf")]
)


@pytest.mark.parametrize("path,duration,estimator", CASES)
def test_hinf_policy_reproduces_simulate(path, duration, estimator):
    env = gymnasium.make(og.ENV_ID, path=path, duration=duration, estimator=estimator)
    X, XR, term, trunc = episode(env, og.HInfPolicy(env), seed=5)
    assert trunc and not term
    ref = run(RunConfig(path=path, duration=duration, estimator=estimator, seed=5))
    assert X.shape == ref.x.shape
    np.testing.assert_allclose(rmse(X, XR), rmse(ref.x, ref.x_ref), rtol=0, atol=1e-9)
    assert np.abs(X - ref.x).max() < 1e-9


def test_reset_is_reproducible_and_options_switch_path_and_robot():
    env = gymnasium.make(og.ENV_ID, path="path1", duration=0.1, estimator="hinf", randomize=0.2)
    a = np.full(4, 0.3)
    runs = []
    for _ in range(2):
        obs, info = env.reset(seed=11)
        out = [obs]
        for _ in range(20):
            out.append(env.step(a)[0])
        runs.append(np.array(out))
    np.testing.assert_array_equal(runs[0], runs[1])
    p1 = env.unwrapped.plant_params
    env.reset(seed=12)
    assert env.unwrapped.plant_params != p1  # a new draw per episode seed
    assert env.unwrapped.plant_params.u_max == RobotParams().u_max
    obs, _ = env.reset(seed=0, options={"path": "path3", "params": PRESETS["light"]})
    assert env.unwrapped.reference.name == "path3"
    assert env.unwrapped.params == PRESETS["light"]
    with pytest.raises(ConfigError, match="options"):
        env.reset(options={"robot": "light"})


def test_randomize_reuses_montecarlo_draws():
    from omnihinf.sim.randomize import draw_params

    env = og.OmniRobotEnv(duration=0.01, randomize=0.3)
    env.reset(seed=4)
    assert env.plant_params == draw_params(RobotParams(), 0.3, 4, 0)


def test_termination_on_error_bound_and_bad_input():
    env = og.OmniRobotEnv(path="path3", duration=5.0, max_position_error=0.05)
    env.reset(seed=0)
    for k in range(5000):
        _, r, term, trunc, info = env.step(np.array([1.0, -1.0, -1.0, 1.0]))
        assert r <= 0
        if term:
            break
    assert term and not trunc and np.hypot(info["error"][0], info["error"][2]) > 0.05
    with pytest.raises(ConfigError, match="randomize"):
        og.OmniRobotEnv(randomize=1.5)
    with pytest.raises(ConfigError, match="render_mode"):
        og.OmniRobotEnv(render_mode="video")
    with pytest.raises(ConfigError, match="noise"):
        og.OmniRobotEnv(noise=(0.01, 0.01))
    with pytest.raises(ConfigError, match="path"):
        og.OmniRobotEnv(path="nowhere")


def test_render_rgb_array():
    env = gymnasium.make(og.ENV_ID, path="path1", duration=0.05, render_mode="rgb_array")
    env.reset(seed=0)
    env.step(env.action_space.sample())
    frame = env.render()
    assert frame.dtype == np.uint8 and frame.ndim == 3 and frame.shape[2] == 3
    assert frame.std() > 0  # something was drawn
    env.close()


def test_residual_wrapper_zero_action_is_the_hinf_policy():
    kw = dict(path="path5", duration=0.5)
    base = gymnasium.make(og.ENV_ID, **kw)
    X0, _, _, _ = episode(base, og.HInfPolicy(base))
    env = og.ResidualHInf(gymnasium.make(og.ENV_ID, **kw), scale=0.2)
    obs, _ = env.reset(seed=0)
    X = []
    while True:
        X.append(env.unwrapped.x.copy())
        obs, _, term, trunc, info = env.step(np.zeros(4))
        if term or trunc:
            break
    np.testing.assert_array_equal(np.array(X), X0)
    obs, _ = env.reset(seed=0)
    obs, _, _, _, info = env.step(np.ones(4))
    np.testing.assert_array_equal(obs[18:22], np.clip(info["hinf_action"] + 0.2, -1, 1))


# ---------------------------------------------------------------- vector env
def make_pair(n, **kw):
    ve = gymnasium.make_vec(og.ENV_ID, num_envs=n, vectorization_mode="vector_entry_point", **kw)
    se = gymnasium.make_vec(og.ENV_ID, num_envs=n, vectorization_mode="sync", **kw)
    return ve, se


@pytest.mark.parametrize(
    "kw",
    [
        dict(path="path1", duration=0.06),
        dict(path="path2", duration=0.04, randomize=0.2, estimator="hinf"),
        dict(
            path="path1",
            duration=0.06,
            estimator="hinf",
            latency=LatencyConfig(measurement_delay=0.0025, actuator_lag=0.002, jitter=1e-4),
        ),
        dict(
            path="path3",
            duration=0.05,
            estimator="hinf",
            randomize=0.1,
            faults=FaultConfig(
                dropout=0.1, outliers=0.05, jitter=2e-4, wheel_faults=("wheel3-off@0.02",)
            ),
        ),
    ],
    ids=["plain", "randomized-filter", "latency", "faults"],
)
def test_vector_env_matches_sync_vector_env(kw):
    n = 5
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        ve, se = make_pair(n, **kw)
    assert isinstance(ve.unwrapped, og.OmniRobotVectorEnv)
    assert ve.observation_space == se.observation_space
    assert ve.action_space == se.action_space
    assert ve.single_observation_space == se.single_observation_space
    assert ve.metadata["autoreset_mode"] == se.metadata["autoreset_mode"]
    o1, i1 = ve.reset(seed=7)
    o2, i2 = se.reset(seed=7)
    np.testing.assert_allclose(o1, o2, rtol=0, atol=1e-12)
    np.testing.assert_array_equal(i1["episode_seed"], i2["episode_seed"])
    rng = np.random.default_rng(0)
    ends = 0
    for _ in range(130):  # runs through a truncation and the next-step autoreset
        a = rng.uniform(-1, 1, (n, 4)).astype(np.float32)
        r1, r2 = ve.step(a), se.step(a)
        assert ve.observation_space.contains(r1[0])
        np.testing.assert_allclose(r1[0], r2[0], rtol=1e-9, atol=1e-9)
        np.testing.assert_allclose(r1[1], r2[1], rtol=1e-9, atol=1e-15)
        np.testing.assert_array_equal(r1[2], r2[2])
        np.testing.assert_array_equal(r1[3], r2[3])
        ends += int(np.sum(r1[2] | r1[3]))
    assert ends >= n
    # reproducible reset
    o3, _ = ve.reset(seed=7)
    np.testing.assert_array_equal(o1, o3)
    ve.close()
    se.close()


def test_vector_env_latency_and_faults_act():
    """The stages change what the copies see (so the comparison above compares them)."""
    kw = dict(path="path1", duration=0.03, estimator="hinf")
    lat = LatencyConfig(measurement_delay=0.004, actuator_delay=0.003)
    flt = FaultConfig(wheel_faults=("wheel1-off@0",))
    runs = []
    for extra in ({}, {"latency": lat}, {"faults": flt}):
        ve = og.OmniRobotVectorEnv(num_envs=2, **kw, **extra)
        ve.reset(seed=1)
        for _ in range(20):
            obs, *_ = ve.step(np.full((2, 4), 0.5, dtype=np.float32))
        runs.append(obs)
    assert not np.allclose(runs[0], runs[1]) and not np.allclose(runs[0], runs[2])


def test_vector_env_bad_input():
    with pytest.raises(ConfigError, match="num_envs"):
        og.OmniRobotVectorEnv(num_envs=0)
    with pytest.raises(ConfigError, match="plant"):
        og.OmniRobotVectorEnv(num_envs=2, plant="mujoco")
