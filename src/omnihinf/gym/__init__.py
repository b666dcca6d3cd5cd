"""Gymnasium interface (extra ``gym``).

``import omnihinf.gym`` registers ``"omnihinf/OmniRobot-v0"``.

* :class:`OmniRobotEnv` (:mod:`omnihinf.gym.env`): the closed loop of
  :func:`omnihinf.simulate` with the controller as the agent;
* :class:`HInfPolicy`: the paper's controller as ``policy(obs) -> action``;
* :class:`ResidualHInf`: a residual-action wrapper on top of it;
* :class:`OmniRobotVectorEnv` (:mod:`omnihinf.gym.vector`): ``N`` plants stepped at once,
  made by ``gymnasium.make_vec(ENV_ID, num_envs=N, vectorization_mode="vector_entry_point")``.
"""

from __future__ import annotations

from omnihinf.errors import require

_gymnasium = require("gymnasium", "gym", "omnihinf.gym")

from omnihinf.gym.env import OBS_BOUND, OBS_DIM, OmniRobotEnv  # noqa: E402
from omnihinf.gym.policy import HInfPolicy, split_observation  # noqa: E402
from omnihinf.gym.vector import OmniRobotVectorEnv  # noqa: E402
from omnihinf.gym.wrappers import ResidualHInf  # noqa: E402

#: The registered environment id.
ENV_ID = "omnihinf/OmniRobot-v0"

if ENV_ID not in _gymnasium.registry:
    _gymnasium.register(
        id=ENV_ID,
        entry_point="omnihinf.gym.env:OmniRobotEnv",
        vector_entry_point="omnihinf.gym.vector:OmniRobotVectorEnv",
    )

__all__ = [
    "ENV_ID",
    "OBS_BOUND",
    "OBS_DIM",
    "HInfPolicy",
    "OmniRobotEnv",
    "OmniRobotVectorEnv",
    "ResidualHInf",
    "split_observation",
]
