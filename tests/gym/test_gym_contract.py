"""What users of the Gymnasium env rely on, pinned: the documented termination bounds,
the step at which an episode terminates (single and vector env alike), the reward's
weights, and the way to make the env without importing omnihinf first."""

from __future__ import annotations

import math
import re
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

pytestmark = pytest.mark.gym

ROOT = Path(__file__).resolve().parents[2]
DOC = ROOT / "docs" / "ecosystem.md"
#: A constant action that drives the robot off path3 (it leaves the 0.5 m bound in < 1 s).
PUSH = np.array([1.0, -1.0, -1.0, 1.0])


def _documented_bounds() -> tuple[float, float]:
    """The defaults docs/ecosystem.md states: ``max_position_error`` (m), heading (rad)."""
    text = DOC.read_text()
    pos = re.search(r"max_position_error` \(([\d.]+) m\)", text)
    head = re.search(r"max_heading_error` \((pi/2|[\d.]+) rad\)", text)
    assert pos and head, "docs/ecosystem.md no longer states the termination bounds"
    h = head.group(1)
    return float(pos.group(1)), (math.pi / 2 if h == "pi/2" else float(h))


def test_default_termination_bounds_are_the_documented_ones():
    import omnihinf.gym as og

    pos, head = _documented_bounds()
    assert (pos, head) == (0.5, math.pi / 2)
    env = og.OmniRobotEnv()
    assert env.max_position_error == pos and env.max_heading_error == head
    vec = og.OmniRobotVectorEnv(num_envs=2)
    assert vec.template.max_position_error == pos
    assert vec.template.max_heading_error == head


def _single_termination(duration: float = 3.0) -> tuple[int, list[float]]:
    import omnihinf.gym as og

    env = og.OmniRobotEnv(path="path3", duration=duration)
    env.reset(seed=0)
    errs = []
    for _ in range(int(duration / env.dt)):
        _, _, term, trunc, info = env.step(PUSH)
        errs.append(float(np.hypot(info["error"][0], info["error"][2])))
        if term or trunc:
            assert term and not trunc, "the push did not leave the bound"
            return int(info["step"]), errs
    raise AssertionError("no termination")


def test_episode_terminates_at_the_first_step_beyond_the_bound():
    """The step that terminates is the first whose position error exceeds 0.5 m (not
    some step later, not earlier)."""
    k, errs = _single_termination()
    assert errs[-1] > 0.5 >= max(errs[:-1])
    assert k == len(errs)


def test_single_and_vector_env_terminate_at_the_same_step():
    import omnihinf.gym as og

    k_single, _ = _single_termination()
    vec = og.OmniRobotVectorEnv(num_envs=2, path="path3", duration=3.0)
    vec.reset(seed=0)
    for _ in range(3000):
        _, _, term, trunc, infos = vec.step(np.tile(PUSH, (2, 1)))
        if term.any() or trunc.any():
            break
    assert term.all() and not trunc.any()
    assert list(infos["step"]) == [k_single, k_single]


def test_reward_is_the_papers_cost_with_the_default_weights():
    """``r_k = -(1/2) (e' Q e + r u' u) dt`` with ``Q``, ``r`` of ``tune()`` for the
    nominal robot, computed here independently of the env, in both envs."""
    import omnihinf.gym as og
    from omnihinf.control.tuning import tune
    from omnihinf.model.angles import state_error
    from omnihinf.model.params import RobotParams

    dt = 1e-3
    w = tune(RobotParams(), dt, "rigid")
    env = og.OmniRobotEnv(path="path5", duration=0.2, dt=dt)
    _, info = env.reset(seed=1)
    vec = og.OmniRobotVectorEnv(num_envs=1, path="path5", duration=0.2, dt=dt)
    vec.reset(seed=1)
    rng = np.random.default_rng(2)
    for _ in range(20):
        a = rng.uniform(-1, 1, 4)
        e = state_error(info["x"], info["x_ref"])
        u = RobotParams().u_max * a
        want = -0.5 * (e @ w.Q @ e + w.r * (u @ u)) * dt
        _, r, _, _, info = env.step(a)
        _, rv, _, _, _ = vec.step(a[None, :])
        assert r == pytest.approx(want, rel=1e-12, abs=1e-300)
        assert rv[0] == pytest.approx(want, rel=1e-12, abs=1e-300)
    assert want < 0


def test_gymnasium_make_without_importing_omnihinf_first():
    """Gymnasium 1.x has no plugin entry points: ``gymnasium.make`` imports the module
    named before ``:`` (``omnihinf.gym:omnihinf/OmniRobot-v0``), in a fresh process."""
    code = (
        "import gymnasium\n"
        "env = gymnasium.make('omnihinf.gym:omnihinf/OmniRobot-v0', duration=0.01)\n"
        "env.reset(seed=0)\n"
        "print(env.spec.id)\n"
    )
    out = subprocess.run(
        [sys.executable, "-c", code], capture_output=True, text=True, timeout=120, check=True
    )
    assert out.stdout.strip() == "omnihinf/OmniRobot-v0"
