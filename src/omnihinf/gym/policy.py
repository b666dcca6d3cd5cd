"""``HInfPolicy``: the paper's H-infinity controller acting on observations.

The policy reads ``x_hat``, ``x_ref``, ``dx_ref`` and the last applied action from the
observation (:mod:`omnihinf.gym.env`), tells its
:class:`~omnihinf.control.HInfController` the torques the environment applied last
(``u_max * a_prev``, the next linearisation point) and returns
``clip(u / u_max, -1, 1)``. With the environment's plant and the controller built as
:func:`omnihinf.sim.experiment.build` builds them, an episode is the run of ``omnihinf
simulate`` with the same settings (tested on path1..6).
"""

from __future__ import annotations

import numpy as np

from omnihinf.control import HInfController
from omnihinf.errors import ConfigError


def split_observation(obs):
    """``(x_hat, x_ref, dx_ref, a_prev)`` views of observations ``(..., 22)``."""
    obs = np.asarray(obs, dtype=float)
    if obs.shape[-1] != 22:
        raise ConfigError(f"obs: expected 22 entries in the last axis, got {obs.shape}")
    return obs[..., 0:6], obs[..., 6:12], obs[..., 12:18], obs[..., 18:22]


class HInfPolicy:
    """``policy(obs) -> action`` of the paper's controller for an ``OmniRobotEnv``.

    Call :meth:`reset` at the start of each episode (it rebuilds the controller when
    ``reset(options=...)`` changed the robot).

    Parameters
    ----------
    env : gymnasium.Env
        The environment (wrappers allowed); its nominal robot, model form and ``dt``
        define the controller.
    **controller_kw
        Passed to :class:`~omnihinf.control.HInfController` (``weights``,
        ``method``, ``feedforward``, ``saturate``, ``backend``, ...).
    """

    def __init__(self, env, **controller_kw) -> None:
        self.env = env.unwrapped
        self.controller_kw = controller_kw
        self._key: tuple | None = None
        self.reset()

    def reset(self) -> None:
        """Forget the warm start and the last input (new episode)."""
        env = self.env
        key = (env.params, env._opts["model"], env.dt)
        if key != self._key:
            self.controller = HInfController(env.model, dt=env.dt, **self.controller_kw)
            self.u_max = env.params.u_max
            self._key = key
        self.controller.reset()
        self.t = 0.0

    def torques(self, obs) -> np.ndarray:
        """The controller's torques (N m) for one observation, before normalisation."""
        x_hat, x_ref, dx_ref, a_prev = split_observation(obs)
        self.controller.applied(self.u_max * a_prev)
        u = self.controller.step(
            self.t,
            np.ascontiguousarray(x_hat),
            np.ascontiguousarray(x_ref),
            np.ascontiguousarray(dx_ref),
        )
        self.t += self.env.dt
        return u

    def __call__(self, obs) -> np.ndarray:
        """Normalised action ``clip(u / u_max, -1, 1)`` (``float64``, shape ``(4,)``)."""
        return np.clip(self.torques(obs) / self.u_max, -1.0, 1.0)
