"""Named experiment set-ups shared by the CLI, ``reproduce`` and the tests.

:class:`RunConfig` is the one description of a run; :func:`run` turns it into a
:class:`~omnihinf.simulation.SimResult`.
"""

from __future__ import annotations

from dataclasses import dataclass, field

from ._validation import as_positive
from .controllers import HInfController
from .model import OmniModel, check_form
from .params import RobotParams
from .plants import AnalyticPlant
from .simulation import simulate
from .trajectories import Reference, get_reference


@dataclass(frozen=True)
class RunConfig:
    """Everything that defines one closed-loop run.

    Attributes
    ----------
    path : str
        Built-in reference name or CSV file.
    params : RobotParams
        The controller's (nominal) parameters.
    plant_params : RobotParams or None
        The plant's parameters (``None``: the same as ``params``).
    model, plant : {"rigid", "paper"}
        Controller-model and plant forms (``plant`` also ``"mujoco"``: the MuJoCo robot
        of :mod:`omnihinf.mujoco_plant`).
    dt : float
        Control period, s.
    duration : float or None
        Run length, s (``None``: the reference's own).
    seed : int
        Seed of every random draw in the run.
    feedforward, saturate : bool
        Controller options beyond the paper.
    method : str
        Riccati backend of the controller.
    substeps : int
        RK4 substeps of the plant per period.
    """

    path: str = "path1"
    params: RobotParams = field(default_factory=RobotParams)
    plant_params: RobotParams | None = None
    model: str = "rigid"
    plant: str = "rigid"
    dt: float = 1e-3
    duration: float | None = None
    seed: int = 0
    feedforward: bool = False
    saturate: bool = False
    method: str = "newton"
    substeps: int = 4

    def __post_init__(self) -> None:
        check_form(self.model, "--model")
        if self.plant != "mujoco":  # "mujoco": the physics-engine plant (mujoco_plant.py)
            check_form(self.plant, "--plant")
        as_positive(self.dt, "--dt")
        if self.duration is not None:
            as_positive(self.duration, "--duration")


def build(cfg: RunConfig, reference: Reference | None = None):
    """Reference, controller and plant of a configuration."""
    ref = reference if reference is not None else get_reference(cfg.path)
    ctrl = HInfController(OmniModel(cfg.params, cfg.model), dt=cfg.dt, method=cfg.method,
                          feedforward=cfg.feedforward, saturate=cfg.saturate)
    pp = cfg.plant_params if cfg.plant_params is not None else cfg.params
    if cfg.plant == "mujoco":
        from .mujoco_plant import MujocoPlant

        plant = MujocoPlant(pp)
    else:
        plant = AnalyticPlant(OmniModel(pp, cfg.plant), substeps=cfg.substeps)
    return ref, ctrl, plant


def run(cfg: RunConfig, progress=None, reference: Reference | None = None):
    """Run one configuration; returns a :class:`SimResult`."""
    ref, ctrl, plant = build(cfg, reference)
    pp = cfg.plant_params if cfg.plant_params is not None else cfg.params
    res = simulate(ref, ctrl, plant, dt=cfg.dt, duration=cfg.duration,
                   actuator_limit=pp.u_max, seed=cfg.seed, progress=progress)
    res.info.update({"model": cfg.model, "feedforward": cfg.feedforward,
                     "rho": ctrl.weights.rho, "rho_min": ctrl.weights.rho_min,
                     "omega_c": ctrl.weights.omega_c, "r": ctrl.weights.r})
    return res
