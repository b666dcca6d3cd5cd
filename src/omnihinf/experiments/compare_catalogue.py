"""Scenario catalogue and settings of :mod:`omnihinf.experiments.compare`.

The experimental conditions (:data:`SCENARIOS`), the limits and noise they use, the
training path of the gain search and :class:`CompareSettings`, the hashed definition of
a comparison run. The runner is :func:`omnihinf.experiments.compare.run_compare`.
"""

from __future__ import annotations

import hashlib
import json
from dataclasses import asdict, dataclass, field
from typing import TYPE_CHECKING

from omnihinf.model.params import RobotParams
from omnihinf.provenance import code_stamp
from omnihinf.sim.references import PATHS, Harmonic, PhasePath

if TYPE_CHECKING:
    from omnihinf.sim.faults import FaultConfig
    from omnihinf.sim.latency import LatencyConfig

#: Position RMSE a controller must reach in the nominal scenario, m.
TRACK_TOL = 1e-2
#: Actuator limit of the ``torque`` scenario, N m.
TORQUE_LIMIT = 0.0075
#: Measurement noise of the ``noise`` scenario: position std (m), heading std (rad).
NOISE = (2e-3, 2e-3)
DEFAULT_DT = 2e-3
DEFAULT_DURATION = 6.0
DEFAULT_PATHS = tuple(PATHS)
#: Scenarios in which ``nmpc-ipopt`` runs by default (time budget, module docstring).
IPOPT_SCENARIOS = ("nominal",)

#: Training path of the gain search: not one of path1..path6.
TRAIN_PATH = PhasePath(
    "train",
    Harmonic(0.0, 0.0, ((0.8, 1.0, 0.0), (0.15, 3.0, 0.4))),
    Harmonic(0.0, 0.0, ((0.6, 2.0, 0.3),)),
    Harmonic(0.0, 0.3, ((0.4, 1.3, 0.0),)),
    omega0=0.5,
    description="training path: two-harmonic loop with heading sway and drift",
)


@dataclass(frozen=True)
class Scenario:
    """One experimental condition.

    Attributes
    ----------
    name, description : str
    plant_scale : tuple of (field, factor)
        Multipliers of the plant's parameters (the controllers keep the nominal ones).
    noise : bool
        Noisy measurements and the H-infinity Kalman filter in the loop.
    torque_limit : float or None
        Actuator limit, N m (``None``: the robot's ``u_max``).
    """

    name: str
    description: str
    plant_scale: tuple[tuple[str, float], ...] = ()
    noise: bool = False
    torque_limit: float | None = None


SCENARIOS: dict[str, Scenario] = {
    s.name: s
    for s in (
        Scenario("nominal", "plant = model, limit u_max, state feedback"),
        Scenario("bw+60", "plant Bw x 1.6", (("Bw", 1.6),)),
        Scenario("mj+30", "plant M, J x 1.3", (("M", 1.3), ("J", 1.3))),
        Scenario("mj-30", "plant M, J x 0.7", (("M", 0.7), ("J", 0.7))),
        Scenario("noise", "2 mm / 2 mrad noise, H-inf KF in the loop", noise=True),
        Scenario("torque", f"actuator limit {TORQUE_LIMIT} N m", torque_limit=TORQUE_LIMIT),
    )
}


# --------------------------------------------------------------------------- settings
@dataclass(frozen=True)
class CompareSettings:
    """Everything that defines a comparison run (hashed into every case file).

    Attributes
    ----------
    dt : float
        Control period, s (all controllers).
    duration : float
        Run length per case, s.
    seed : int
        Seed of the sensor noise and of the gain search.
    n_search : int
        Random draws per searched controller (PID, SMC).
    ipopt_scenarios : tuple of str
        Scenarios in which ``nmpc-ipopt`` runs.
    faults : omnihinf.sim.faults.FaultConfig or None
        Faults injected in every case (``None``: none; then left out of the key, so
        case files written before faults existed stay valid).
    plant : {"rigid", "mujoco"}
        The plant of every case: :class:`~omnihinf.sim.plants.AnalyticPlant` (the rigid
        model) or the MuJoCo
        robot of :mod:`omnihinf.mujoco.plant` (extra ``mujoco``).
    plant_params : dict or None
        The plant's robot (``None``: ``params``, the controllers' robot); the scenarios'
        changes apply to it (left out of the key when ``None``).
    design : {"continuous", "discrete"}
        The H-infinity laws' design (:mod:`omnihinf.control.sampled`) and the bandwidth
        rule of the shared tuning (:func:`omnihinf.control.tuning.target_bandwidth`);
        left out of the key when ``"continuous"``, so older case files stay valid.
    latency : omnihinf.sim.latency.LatencyConfig or None
        The plant's latency in every case, and its compensation for every controller
        (``None``: none; then left out of the key). With a measurement delay every case
        acts on the H-infinity KF's estimate (a noise-free sensor where the scenario has
        no noise).
    """

    dt: float = DEFAULT_DT
    duration: float = DEFAULT_DURATION
    seed: int = 0
    n_search: int = 12
    ipopt_scenarios: tuple[str, ...] = IPOPT_SCENARIOS
    params: dict = field(default_factory=lambda: RobotParams().as_dict())
    faults: FaultConfig | None = None
    plant: str = "rigid"
    plant_params: dict | None = None
    design: str = "continuous"
    latency: LatencyConfig | None = None

    def key(self) -> str:
        """Short hash of what determines a case's result.

        A case file with another key is recomputed (``ipopt_scenarios`` only selects
        cases, so it is left out: a rerun with more IPOPT scenarios runs only the missing
        cases). The package version and code hash
        (:func:`omnihinf.provenance.code_stamp`) are part of the key.
        """
        d = asdict(self)
        d.pop("ipopt_scenarios")
        d["code"] = code_stamp()
        d.pop("faults")
        if self.plant_params is None:
            d.pop("plant_params")
        if d.get("design") == "continuous":
            d.pop("design")
        if self.faults is not None:
            d["faults"] = self.faults.as_dict()
        d.pop("latency")
        if self.latency is not None:
            d["latency"] = self.latency.as_dict()
        blob = json.dumps(d, sort_keys=True)
        return hashlib.sha256(blob.encode()).hexdigest()[:12]
