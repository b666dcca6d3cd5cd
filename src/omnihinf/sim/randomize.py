"""Seeded random robots: each plant's parameters drawn around a nominal robot.

Robot ``i`` of a study with seed ``seed`` draws from its own generator
``numpy.random.default_rng([seed, i])``, so its numbers do not depend on how many robots
the study has or how it is cut into chunks (Monte-Carlo studies, sweeps, the Gymnasium
environment's ``randomize``).
"""

from __future__ import annotations

import numpy as np

from omnihinf.model.params import RobotParams

#: The parameters each plant draws (uniform within ``±spread`` of nominal).
VARIED = ("M", "J", "Bv", "Bvn", "Bw", "Cv", "Cvn", "Cw")


def robot_draws(nominal: RobotParams, spread: float, seed: int, i: int) -> tuple[RobotParams, int]:
    """Robot ``i``'s plant parameters and sensor-noise seed.

    Robot ``i``'s plant parameters and sensor-noise seed, from its own generator
    ``default_rng([seed, i])``: each of :data:`VARIED` times ``1 + spread * U`` with the first eight
    draws ``U`` uniform on [-1, 1], then the seed (the ninth draw).
    """
    rng = np.random.default_rng([seed, i])
    f = 1.0 + spread * rng.uniform(-1.0, 1.0, len(VARIED))
    p = nominal.replace(**{k: getattr(nominal, k) * float(v) for k, v in zip(VARIED, f)})
    return p, int(rng.integers(0, 2**31 - 1))


def draw_params(nominal: RobotParams, spread: float, seed: int, i: int) -> RobotParams:
    """Robot ``i``'s plant parameters (see :func:`robot_draws`)."""
    return robot_draws(nominal, spread, seed, i)[0]
