"""Named experiment set-ups shared by the CLI, ``reproduce`` and the tests.

:class:`RunConfig` is the one description of a run; :func:`run` turns it into a
:class:`~omnihinf.sim.simulate.SimResult`.
"""

from __future__ import annotations

from dataclasses import dataclass, field

from omnihinf._validation import as_positive
from omnihinf.control import HInfController
from omnihinf.control.tuning import HInfWeights, tune
from omnihinf.errors import ConfigError
from omnihinf.model.equations import OmniModel, check_form
from omnihinf.model.params import RobotParams
from omnihinf.protocols import Plant
from omnihinf.sim.faults import FaultConfig
from omnihinf.sim.latency import LatencyConfig
from omnihinf.sim.plants import AnalyticPlant
from omnihinf.sim.references import Reference, get_reference
from omnihinf.sim.simulate import simulate


@dataclass(frozen=True)
class RunConfig:
    """Everything that defines one closed-loop run.

    Attributes
    ----------
    path : str
        Built-in reference name or CSV file.
    params : RobotParams or path
        The controller's (nominal) parameters, or a TOML file of them
        (:meth:`RobotParams.from_toml`).
    plant_params : RobotParams, path or None
        The plant's parameters (``None``: the same as ``params``).
    model, plant : {"rigid", "paper"}
        Controller-model and plant forms (``plant`` also ``"mujoco"``: the MuJoCo robot
        of :mod:`omnihinf.mujoco.plant`).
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
    estimator : {"none", "hinf", "ekf"}
        State estimator the controller acts on (``"none"``: the true state).
    noise : (float, float) or None
        Measurement noise ``(position std m, heading std rad)`` of the seeded sensor
        (``None``: :data:`omnihinf.estimation.tuning.DEFAULT_NOISE` when an estimator is on).
    theta : float or None
        H-infinity filter ``theta`` (``None``: :data:`omnihinf.estimation.filters.DEFAULT_THETA`).
    filter_prediction : {"linear", "extended"}
        State prediction of the filter (:mod:`omnihinf.estimation.filters`).
    faults : omnihinf.sim.faults.FaultConfig or None
        Faults injected during the run (:mod:`omnihinf.sim.faults`).
    weights : omnihinf.control.tuning.HInfWeights or None
        The controller's ``Q``, ``r``, ``rho`` (``None``: the default tuning).
    design : {"discrete", "continuous"}
        The H-infinity controller's design (:mod:`omnihinf.control.sampled`).
    latency : omnihinf.sim.latency.LatencyConfig or None
        Measurement delay, drive dead time and lag, jitter and their compensation
        (:mod:`omnihinf.sim.latency`).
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
    estimator: str = "none"
    noise: tuple[float, float] | None = None
    theta: float | None = None
    filter_prediction: str = "linear"
    faults: FaultConfig | None = None
    weights: HInfWeights | None = None
    design: str = "continuous"
    latency: LatencyConfig | None = None

    def __post_init__(self) -> None:
        for name in ("params", "plant_params"):
            object.__setattr__(self, name, _as_params(getattr(self, name), name))
        check_form(self.model, "model")
        if self.plant != "mujoco":  # "mujoco": the physics-engine plant (omnihinf.mujoco.plant)
            check_form(self.plant, "plant")
        as_positive(self.dt, "dt")
        if self.duration is not None:
            as_positive(self.duration, "duration")
        if self.estimator not in ("none", "hinf", "ekf"):
            raise ConfigError(
                f"estimator: unknown estimator {self.estimator!r}; use none, hinf or ekf"
            )
        if self.noise is not None:
            if len(self.noise) != 2:
                raise ConfigError("noise: expected (position std, heading std) in (m, rad)")
            as_positive(self.noise[0], "noise position std", allow_zero=True)
            as_positive(self.noise[1], "noise heading std", allow_zero=True)
            if self.estimator == "none":
                raise ConfigError(
                    "noise: measurement noise needs an estimator; set estimator to 'hinf' or 'ekf'"
                )
        if self.theta is not None:
            as_positive(self.theta, "theta", allow_zero=True)
        if self.faults is not None and not isinstance(self.faults, FaultConfig):
            raise ConfigError(f"faults: expected a FaultConfig, got {type(self.faults).__name__}")
        if self.latency is not None and not isinstance(self.latency, LatencyConfig):
            raise ConfigError(
                f"latency: expected a LatencyConfig, got {type(self.latency).__name__}"
            )
        if self.weights is not None and not isinstance(self.weights, HInfWeights):
            raise ConfigError(f"weights: expected HInfWeights, got {type(self.weights).__name__}")
        if self.filter_prediction not in ("linear", "extended"):
            raise ConfigError(
                f"filter_prediction: unknown option {self.filter_prediction!r};"
                " use 'linear' or 'extended'"
            )

    @property
    def noise_levels(self) -> tuple[float, float]:
        """The sensor's ``(position std m, heading std rad)`` actually used."""
        from omnihinf.estimation.filters import DEFAULT_NOISE

        return (self.noise[0], self.noise[1]) if self.noise is not None else DEFAULT_NOISE


def _as_params(value, name: str):
    """``RobotParams`` from a ``RobotParams``, a TOML path or (``plant_params`` only) ``None``.

    Anything else is a :class:`ConfigError`.
    """
    from pathlib import Path

    if isinstance(value, RobotParams) or (value is None and name == "plant_params"):
        return value
    if isinstance(value, (str, Path)):
        return RobotParams.from_toml(value)
    raise ConfigError(
        f"{name}: expected RobotParams or the path of a TOML file, got {type(value).__name__}"
    )


def build_estimator(cfg: RunConfig):
    """``(sensor, estimator)`` of a configuration (``(None, None)`` without estimator).

    The filter uses the controller's nominal model and parameters and the default
    tuning of :func:`omnihinf.estimation.tuning.default_filter_tuning` for the sensor's noise;
    the sensor's seed is derived from ``cfg.seed`` (its own stream).
    """
    if cfg.estimator == "none":
        return None, None
    from omnihinf.estimation.filters import DEFAULT_THETA, make_estimator
    from omnihinf.sim.sensors import Sensor

    noise = cfg.noise_levels
    sensor = Sensor(noise[0], noise[1], seed=_sensor_seed(cfg.seed))
    theta = DEFAULT_THETA if cfg.theta is None else cfg.theta
    est = make_estimator(
        cfg.estimator,
        OmniModel(cfg.params, check_form(cfg.model, "model")),
        cfg.dt,
        noise,
        theta=theta,
        prediction=cfg.filter_prediction,
    )
    if theta > 0 and hasattr(est, "theta_bound"):
        bound = est.theta_bound()
        if theta >= bound:
            raise ConfigError(
                f"theta: {theta:g} is infeasible at the filter's start "
                f"(inv(P0) - theta W + C' inv(R) C must be positive definite; "
                f"largest feasible theta_max = {bound:.4g}); use a theta "
                f"well below it, e.g. the default {DEFAULT_THETA:g}"
            )
    return sensor, est


def build(cfg: RunConfig, reference: Reference | None = None):
    """Reference, controller and plant of a configuration."""
    ref = reference if reference is not None else get_reference(cfg.path)
    ctrl = HInfController(
        OmniModel(cfg.params, check_form(cfg.model, "model")),
        dt=cfg.dt,
        method=cfg.method,
        feedforward=cfg.feedforward,
        saturate=cfg.saturate,
        weights=cfg.weights,
        design=cfg.design,
    )
    pp = cfg.plant_params if cfg.plant_params is not None else cfg.params
    plant: Plant
    if cfg.plant == "mujoco":
        from omnihinf.mujoco.plant import MujocoPlant

        plant = MujocoPlant(pp)
    else:
        plant = AnalyticPlant(OmniModel(pp, check_form(cfg.plant, "plant")), substeps=cfg.substeps)
    return ref, ctrl, plant


def run(cfg: RunConfig, progress=None, reference: Reference | None = None):
    """Run one configuration; returns a :class:`SimResult`."""
    ref, ctrl, plant = build(cfg, reference)
    pp = cfg.plant_params if cfg.plant_params is not None else cfg.params
    sensor, est = build_estimator(cfg)
    res = simulate(
        ref,
        ctrl,
        plant,
        dt=cfg.dt,
        duration=cfg.duration,
        actuator_limit=pp.u_max,
        seed=cfg.seed,
        progress=progress,
        sensor=sensor,
        estimator=est,
        faults=cfg.faults,
        latency=cfg.latency,
    )
    if est is not None:
        res.info.update(
            {
                "noise_pos_std": sensor.pos_std,
                "noise_heading_std": sensor.heading_std,
                "filter_prediction": est.prediction,
                "filter_backend": est.backend,
                "filter_theta": float(getattr(est, "theta", 0.0)),
                "filter_theta_reductions": int(est.stats.theta_reductions),
            }
        )
    res.info.update(
        {
            "model": cfg.model,
            "feedforward": cfg.feedforward,
            "rho": ctrl.weights.rho,
            "rho_min": ctrl.weights.rho_min,
            "omega_c": ctrl.weights.omega_c,
            "design": ctrl.design,
            "r_weight": ctrl.weights.r,
            "Q": [[float(v) for v in row] for row in ctrl.weights.Q],
        }
    )
    return res


#: Settings that one batch shares (every robot's configuration must agree on them).
BATCH_SHARED = ("path", "dt", "duration", "substeps", "estimator", "theta", "latency")


#: simulate_batch's arguments that the configurations give (none may be given besides).
BATCH_FROM_CONFIGS = (
    "plant_models",
    "ctrl_models",
    "n",
    "duration",
    "x0",
    "actuator_limit",
    "disturbance_std",
    "seeds",
    "weights",
    "noise",
    "sensor_seeds",
    "theta",
    "latency",
    "design",
)


def batch_arguments(configs, given: dict | None = None) -> dict:
    """The :func:`~omnihinf.sim.batch.simulate_batch` arguments of one RunConfig per robot.

    Robot ``n`` is then the run :func:`run` makes of ``configs[n]``: its controller model
    ``OmniModel(params, model)`` with ``weights`` (default: the tuning of its ``design``),
    its plant ``OmniModel(plant_params, plant)`` with the actuator limit
    ``plant_params.u_max``, its seed (jitter) and the sensor seed :func:`build_estimator`
    derives from it, its noise. The settings in :data:`BATCH_SHARED` must agree; what the
    compiled batch does not run (faults, feed-forward, saturation, other Riccati methods
    or filter predictions, the EKF, MuJoCo) is refused, and so is any argument of
    :data:`BATCH_FROM_CONFIGS` in ``given`` (simulate_batch's other arguments) that is
    not ``None``.
    """
    cfgs = list(configs)
    if not cfgs or not all(isinstance(c, RunConfig) for c in cfgs):
        raise ConfigError("configs: expected a non-empty sequence of RunConfig, one per robot")
    extra = [k for k in BATCH_FROM_CONFIGS if (given or {}).get(k) is not None]
    if extra:
        raise ConfigError(
            f"simulate_batch: {', '.join(extra)} given with one RunConfig per robot; "
            "set them in the configurations instead"
        )
    c0 = cfgs[0]
    for name in BATCH_SHARED:
        for i, c in enumerate(cfgs[1:], 1):
            if getattr(c, name) != getattr(c0, name):
                raise ConfigError(
                    f"configs[{i}].{name}: {getattr(c, name)!r} differs from configs[0]'s "
                    f"{getattr(c0, name)!r}; the robots of one batch share {name}"
                )
    for i, c in enumerate(cfgs):
        _check_batchable(c, f"configs[{i}]")
    pps = [c.plant_params if c.plant_params is not None else c.params for c in cfgs]
    hinf = c0.estimator == "hinf"
    return dict(
        reference=get_reference(c0.path),
        plant_models=[OmniModel(pp, c.plant) for pp, c in zip(pps, cfgs, strict=True)],
        ctrl_models=[OmniModel(c.params, c.model) for c in cfgs],
        dt=c0.dt,
        duration=c0.duration,
        substeps=c0.substeps,
        actuator_limit=[pp.u_max for pp in pps],
        seeds=[c.seed for c in cfgs],
        weights=[
            c.weights if c.weights is not None else tune(c.params, c.dt, c.model, design=c.design)
            for c in cfgs
        ],
        estimator="hinf" if hinf else None,
        noise=[c.noise_levels for c in cfgs] if hinf else None,
        sensor_seeds=[_sensor_seed(c.seed) for c in cfgs] if hinf else None,
        theta=c0.theta,
        latency=c0.latency,
    )


def _sensor_seed(seed: int) -> int:
    """The sensor's seed of a run with ``seed`` (its own stream, :func:`build_estimator`)."""
    import numpy as np

    return int(np.random.SeedSequence([seed, 3]).generate_state(1)[0])


def _check_batchable(c: RunConfig, name: str) -> None:
    """Raise :class:`ConfigError` where the compiled batch cannot run ``c`` as :func:`run`."""
    refused = {
        "plant": (c.plant == "mujoco", "'rigid' or 'paper' (the analytic plants)"),
        "estimator": (c.estimator == "ekf", "'none' or 'hinf'"),
        "faults": (c.faults is not None, "None (run fault studies one by one)"),
        "feedforward": (c.feedforward, "False"),
        "saturate": (c.saturate, "False"),
        "method": (c.method != "newton", "'newton'"),
        "filter_prediction": (c.filter_prediction != "linear", "'linear'"),
    }
    for field_name, (bad, fix) in refused.items():
        if bad:
            raise ConfigError(
                f"{name}.{field_name}: {getattr(c, field_name)!r} is not batched; use {fix}"
            )
