"""``ResidualHInf``: the agent's action is added to the H-infinity torques.

``u = u_max * clip(a_hinf + scale * a, -1, 1)`` with ``a_hinf`` the action of
:class:`~omnihinf.gym.HInfPolicy` on the current observation, so a zero action is the
paper's controller and a learned residual corrects it. ``scale`` (fraction of
``u_max``) bounds how far the residual may move the torques.
"""

from __future__ import annotations

import gymnasium as gym
import numpy as np

from omnihinf._validation import as_positive
from omnihinf.gym.policy import HInfPolicy


class ResidualHInf(gym.ActionWrapper):
    """Residual-action wrapper around an ``OmniRobotEnv``.

    Parameters
    ----------
    env : gymnasium.Env
    scale : float
        Residual authority, a fraction of ``u_max`` per unit action (> 0).
    **controller_kw
        Passed to :class:`HInfPolicy`.
    """

    def __init__(self, env, scale: float = 0.5, **controller_kw) -> None:
        super().__init__(env)
        self.scale = as_positive(scale, "scale")
        self.policy = HInfPolicy(env, **controller_kw)
        self._obs = None

    def reset(self, **kwargs):
        """Reset the environment and the H-infinity policy; returns ``(obs, info)``."""
        obs, info = self.env.reset(**kwargs)
        self.policy.reset()
        self._obs = obs
        return obs, info

    def step(self, action):
        """Step with the residual ``action``; ``info["hinf_action"]`` is the policy's action."""
        obs, reward, terminated, truncated, info = super().step(action)
        info["hinf_action"] = self._last_base
        self._obs = obs
        return obs, reward, terminated, truncated, info

    def action(self, action):
        """The applied action ``clip(u_hinf + scale * action, -1, 1)`` (normalised torques)."""
        self._last_base = self.policy(self._obs)
        a = self._last_base + self.scale * np.asarray(action, dtype=float)
        return np.clip(a, -1.0, 1.0)
