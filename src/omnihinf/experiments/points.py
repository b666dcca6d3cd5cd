r"""Study points and chunks: what one chunk of robots computes, wherever it runs.

A **point** (:class:`Point`) is one setting of the swept keys (:data:`KEYS`): the
controller's weights ``Q = q_scale Q_0``, ``r`` and ``rho = rho_ratio rho_min(Q, r)``
(``Q_0`` the default tuning of :func:`omnihinf.control.tuning.tune`, ``rho_min`` of
:func:`omnihinf.riccati.rho_min` on the rest linearisation), the H-infinity KF's
``theta``, the robots' parameter ``spread``, the sensor ``noise`` (position std m;
heading std the same number in rad), the measurement ``delay`` (samples, a fault), the ``path``
(built-in or CSV), the nominal ``robot`` (a params TOML, ``""``: the built-in robot), the
control ``rate`` (Hz; 0: the study's ``dt``) and the plant's latency
(:mod:`omnihinf.sim.latency`): ``measurement_delay``, ``actuator_lag``, ``actuator_delay``,
``jitter`` (s) and ``compensate`` (1: latency compensation on, 0: the plain law).

A **chunk** (:class:`Chunk`) is robots ``lo..hi-1`` of one point. Robot ``i`` draws its
plant's mass, inertia and friction and its sensor seed from its own generator,
:func:`omnihinf.sim.randomize.robot_draws` (``default_rng([seed, i])``), so every point
sees the same robots (common random numbers) and a chunk's numbers depend only on its
robots' seeds: the same bit for bit whichever process or machine runs it and in
whatever order chunks finish. The controller and filter keep the nominal model.

Without delay a chunk is one :func:`omnihinf.sim.batch.simulate_batch` call (with the
latency, if any, in the compiled loop); with
``delay > 0`` (a measurement fault the batch does not model) every robot is one
:func:`omnihinf.sim.simulate.simulate` loop with an
:class:`omnihinf.sim.faults.FaultConfig` ``delay`` (the same closed loop, the same
sensor stream, slower). :func:`run_chunk` returns one row per robot (:data:`COLUMNS`).
"""

from __future__ import annotations

import math
import re
import time
import warnings
from dataclasses import asdict, dataclass
from typing import Any

import numpy as np

from omnihinf.errors import ConfigError, OmniHinfError
from omnihinf.model.params import RobotParams
from omnihinf.sim.randomize import VARIED, robot_draws

#: Keys of the control rate and the plant's latency (numbers >= 0).
LATENCY_KEYS = (
    "rate",
    "measurement_delay",
    "actuator_lag",
    "actuator_delay",
    "jitter",
    "compensate",
)
#: Sweepable keys and their defaults (the default tuning and the default sensor).
DEFAULTS: dict[str, Any] = {
    "q_scale": 1.0,
    "r": 1.0,
    "rho_ratio": 2.0,
    "theta": 0.002,
    "spread": 0.2,
    "noise": 0.002,
    "delay": 0,
    "path": "path3",
    "robot": "",
    "rate": 0.0,
    "measurement_delay": 0.0,
    "actuator_lag": 0.0,
    "actuator_delay": 0.0,
    "jitter": 0.0,
    "compensate": 1.0,
}
KEYS = tuple(DEFAULTS)
#: Keys that take numbers (the others take names: a path, a TOML file).
NUMERIC = ("q_scale", "r", "rho_ratio", "theta", "spread", "noise", "delay") + LATENCY_KEYS
#: Keys of the controller's tuning (the Pareto figure marks their default values).
TUNING = ("q_scale", "r", "rho_ratio")

#: One row per robot: the point's settings, the robot's draws and seed, the metrics.
COLUMNS = (
    ("point",)
    + KEYS
    + ("rho", "robot_index", "sensor_seed")
    + VARIED
    + tuple(f"rmse_x{i}" for i in range(1, 7))
    + (
        "rmse_pos",
        "rmse_heading",
        "energy",
        "peak_torque",
        "saturation_time",
        "diverged_at",
        "wall_s",
    )
)


@dataclass(frozen=True)
class Point:
    """One setting of the study (see the module docstring for the keys' meaning)."""

    q_scale: float = DEFAULTS["q_scale"]
    r: float = DEFAULTS["r"]
    rho_ratio: float = DEFAULTS["rho_ratio"]
    theta: float = DEFAULTS["theta"]
    spread: float = DEFAULTS["spread"]
    noise: float = DEFAULTS["noise"]
    delay: int = DEFAULTS["delay"]
    path: str = DEFAULTS["path"]
    robot: str = DEFAULTS["robot"]
    rate: float = DEFAULTS["rate"]
    measurement_delay: float = DEFAULTS["measurement_delay"]
    actuator_lag: float = DEFAULTS["actuator_lag"]
    actuator_delay: float = DEFAULTS["actuator_delay"]
    jitter: float = DEFAULTS["jitter"]
    compensate: float = DEFAULTS["compensate"]

    def __post_init__(self) -> None:
        for k in ("q_scale", "r", "rho_ratio", "theta", "spread", "noise"):
            v = getattr(self, k)
            if (
                isinstance(v, bool)
                or not isinstance(v, (int, float, np.number))
                or not math.isfinite(v)
            ):
                raise ConfigError(f"{k}: need a finite number, got {v!r}")
            object.__setattr__(self, k, float(v))
        for k in ("q_scale", "r"):
            if getattr(self, k) <= 0:
                raise ConfigError(f"{k}: need a number > 0, got {getattr(self, k)!r}")
        if self.rho_ratio <= 1.0:
            raise ConfigError(f"rho_ratio: need rho/rho_min > 1, got {self.rho_ratio!r}")
        if self.theta < 0 or self.noise < 0:
            raise ConfigError("theta, noise: need numbers >= 0")
        if not 0.0 <= self.spread < 1.0:
            raise ConfigError(
                f"spread: need 0 <= spread < 1 (a fraction of the nominal "
                f"value), got {self.spread!r}"
            )
        d = self.delay
        if isinstance(d, bool) or not float(d).is_integer() or d < 0:
            raise ConfigError(f"delay: need a whole number of samples >= 0, got {d!r}")
        object.__setattr__(self, "delay", int(d))
        for k in LATENCY_KEYS:
            v = getattr(self, k)
            if isinstance(v, bool) or not isinstance(v, (int, float, np.number)):
                raise ConfigError(f"{k}: need a number >= 0, got {v!r}")
            if not (math.isfinite(v) and v >= 0):
                raise ConfigError(f"{k}: need a finite number >= 0, got {v!r}")
            object.__setattr__(self, k, float(v))
        if self.compensate not in (0.0, 1.0):
            raise ConfigError(f"compensate: need 1 (on) or 0 (off), got {self.compensate!r}")
        if self.delay and self.measurement_delay:
            raise ConfigError(
                "delay, measurement_delay: give one (delay: the fault in samples; "
                "measurement_delay: the plant's latency in s)"
            )
        object.__setattr__(self, "path", str(self.path))
        object.__setattr__(self, "robot", str(self.robot))

    def as_dict(self) -> dict:
        """The point's fields as a plain dict."""
        return asdict(self)

    def latency(self):
        """The point's :class:`~omnihinf.sim.latency.LatencyConfig`, or ``None``."""
        from omnihinf.sim.latency import LatencyConfig

        cfg = LatencyConfig(
            self.measurement_delay,
            self.actuator_lag,
            self.actuator_delay,
            self.jitter,
            compensate=bool(self.compensate),
        )
        return cfg if cfg.active else None

    def dt(self, study_dt: float) -> float:
        """The point's control period: ``1 / rate``, or the study's ``dt``."""
        return 1.0 / self.rate if self.rate else float(study_dt)

    def is_default_tuning(self) -> bool:
        """Whether the controller's weights are the default tuning."""
        return all(getattr(self, k) == DEFAULTS[k] for k in TUNING)


@dataclass(frozen=True)
class Chunk:
    """Robots ``lo..hi-1`` of point number ``index`` (``seed``: the study's seed).

    ``design``: the H-infinity controller's design (:mod:`omnihinf.control.sampled`);
    ``plant_params``: the robot the plants are drawn around (``None``: the point's
    nominal robot, the one the controller and filter keep).
    """

    index: int
    point: Point
    lo: int
    hi: int
    seed: int
    dt: float
    duration: float | None
    estimator: str = "hinf"
    design: str = "continuous"
    plant_params: RobotParams | None = None

    @property
    def robots(self) -> int:
        """Number of robots in the chunk, ``hi - lo``."""
        return self.hi - self.lo


def nominal_params(point: Point) -> RobotParams:
    """The nominal robot of a point (its TOML file, or the built-in robot)."""
    return RobotParams.from_toml(point.robot) if point.robot else RobotParams()


def weights_for(point: Point, params: RobotParams, dt: float, design: str = "continuous"):
    """The controller's :class:`~omnihinf.control.tuning.HInfWeights` of a point.

    ``Q = q_scale Q_0``, ``rho = rho_ratio rho_min(Q, r)`` with ``Q_0`` the default
    tuning of ``design`` at ``dt`` and ``rho_min`` that design's
    (:func:`omnihinf.control.tuning.design_rho_min`); the weights carry the design.
    """
    from omnihinf.control.sampled import check_design
    from omnihinf.control.tuning import HInfWeights, design_rho_min, tune
    from omnihinf.model.equations import OmniModel
    from omnihinf.model.linearisation import linearise

    design = check_design(design)
    base = tune(params, dt, design=design)
    Q = point.q_scale * base.Q
    if point.q_scale == 1.0 and point.r == base.r:
        rmin = base.rho_min
    else:
        A, B = linearise(OmniModel(params, "rigid", "sign"), np.zeros(6), np.zeros(4))
        try:
            rmin = float(design_rho_min(A, B, Q, point.r, design, dt))
        except OmniHinfError as exc:
            raise ConfigError(f"q_scale, r: no feasible rho ({exc})") from None
    return HInfWeights(
        Q, point.r, point.rho_ratio * rmin, rho_min=rmin, source="user", design=design
    )


def _effort(u: np.ndarray, u_max: float, dt: float) -> tuple[float, float, float]:
    """Energy, peak torque and time at the limit of the applied torques.

    Energy ``sum u_i^2 dt`` (N^2 m^2 s), peak ``|u_i|`` (N m) and the time (s) some applied torque
    sat at the limit (the applied torque is the clipped command).
    """
    sat = np.any(np.abs(u) >= u_max, axis=1)
    return float(np.sum(u * u) * dt), float(np.abs(u).max()), float(sat.sum() * dt)


def _diverged_step(exc: Exception, dt: float) -> int:
    t = getattr(exc, "t", None)  # a SimulationError's time of divergence, s
    if t is not None:
        return int(round(t / dt))
    m = re.search(r"diverged at t = ([0-9.eE+-]+) s", str(exc))
    return int(round(float(m.group(1)) / dt)) if m else 0


def run_chunk(chunk: Chunk, engine: str = "auto") -> dict[str, list]:
    """Run one chunk; returns its columns (:data:`COLUMNS`), one entry per robot.

    ``engine``: ``"auto"`` (the batch without delay, the simulation loop with it) or
    ``"loop"`` (always the loop: the same numbers, slower; for checks). ``wall_s`` is
    the chunk's wall time divided by its robots (the only entry that is not a function
    of the robots' seeds).
    """
    from omnihinf.model.equations import OmniModel
    from omnihinf.sim.references import get_reference

    t0 = time.perf_counter()
    p = chunk.point
    nominal = nominal_params(p)
    ref = get_reference(p.path)
    w = weights_for(p, nominal, chunk.dt, chunk.design)
    plant = nominal if chunk.plant_params is None else chunk.plant_params
    draws = [robot_draws(plant, p.spread, chunk.seed, i) for i in range(chunk.lo, chunk.hi)]
    noise = (p.noise, p.noise)
    hinf = chunk.estimator == "hinf"
    results = []  # (rmse(6), energy, peak, sat, diverged_at)
    if engine not in ("auto", "loop"):
        raise ConfigError(f"engine: unknown {engine!r}; use 'auto' or 'loop'")
    if p.delay == 0 and engine == "auto":
        from omnihinf.sim.batch import simulate_batch

        kw: dict[str, Any] = (
            {
                "estimator": "hinf",
                "sensor_seeds": [s for _, s in draws],
                "noise": noise,
                "theta": p.theta,
            }
            if hinf
            else {}
        )
        res = simulate_batch(
            ref,
            [OmniModel(q) for q, _ in draws],
            OmniModel(nominal),
            dt=chunk.dt,
            duration=chunk.duration,
            weights=w,
            actuator_limit=[q.u_max for q, _ in draws],
            store=True,
            on_diverge="record",
            latency=p.latency(),
            **kw,
        )
        diverged_at, u = res.diverged_at, res.u
        assert diverged_at is not None and u is not None  # on_diverge="record", store=True
        for j, (q, _) in enumerate(draws):
            d = int(diverged_at[j])
            if d >= 0:
                results.append((np.full(6, np.nan), np.nan, np.nan, np.nan, d))
            else:
                results.append((res.rmse[j], *_effort(u[j], q.u_max, chunk.dt), -1))
        del res, diverged_at, u
    else:
        results = [_one_delayed(ref, q, s, nominal, w, chunk, noise) for q, s in draws]
    wall = (time.perf_counter() - t0) / max(chunk.robots, 1)
    cols: dict[str, list] = {c: [] for c in COLUMNS}
    for j, ((q, s), (r, e, pk, st, d)) in enumerate(zip(draws, results)):
        row = {
            "point": chunk.index,
            **p.as_dict(),
            "rho": float(w.rho),
            "robot_index": chunk.lo + j,
            "sensor_seed": int(s),
            **{k: float(getattr(q, k)) for k in VARIED},
            **{f"rmse_x{i + 1}": float(r[i]) for i in range(6)},
            "rmse_pos": float(math.hypot(r[0], r[2])),
            "rmse_heading": float(r[4]),
            "energy": e,
            "peak_torque": pk,
            "saturation_time": st,
            "diverged_at": int(d),
            "wall_s": wall,
        }
        for c in COLUMNS:
            cols[c].append(row[c])
    return cols


def _one_delayed(
    ref, q: RobotParams, sensor_seed: int, nominal: RobotParams, w, chunk: Chunk, noise
) -> tuple:
    """One robot with a measurement delay: the closed loop of ``simulate``."""
    from omnihinf.control import HInfController
    from omnihinf.control.tuning import TuningWarning
    from omnihinf.estimation.filters import make_estimator
    from omnihinf.model.equations import OmniModel
    from omnihinf.sim.faults import FaultConfig
    from omnihinf.sim.plants import AnalyticPlant
    from omnihinf.sim.sensors import Sensor
    from omnihinf.sim.simulate import simulate

    p = chunk.point
    model = OmniModel(nominal)
    sensor = est = None
    if chunk.estimator == "hinf":
        sensor = Sensor(noise[0], noise[1], seed=int(sensor_seed))
        est = make_estimator("hinf", model, chunk.dt, noise, theta=p.theta)
    with warnings.catch_warnings():  # the bandwidth check of user weights: the batch
        warnings.simplefilter("ignore", TuningWarning)  # path runs the same law silently
        ctrl = HInfController(model, dt=chunk.dt, weights=w)
    faults = FaultConfig(delay=p.delay) if p.delay else None
    try:
        res = simulate(
            ref,
            ctrl,
            AnalyticPlant(OmniModel(q)),
            dt=chunk.dt,
            duration=chunk.duration,
            actuator_limit=q.u_max,
            sensor=sensor,
            estimator=est,
            faults=faults,
            latency=p.latency(),
        )
    except OmniHinfError as exc:
        return (np.full(6, np.nan), np.nan, np.nan, np.nan, _diverged_step(exc, chunk.dt))
    from omnihinf.sim.metrics import rmse

    return (rmse(res.x, res.x_ref), *_effort(res.u, q.u_max, chunk.dt), -1)


def chunks_of(
    points: list[Point],
    robots: int,
    chunk: int,
    seed: int,
    dt: float,
    duration: float | None,
    estimator: str = "hinf",
    design: str = "continuous",
    plant_params: RobotParams | None = None,
) -> list[Chunk]:
    """Every chunk of a study, point by point (robots ``0..robots-1`` at each point)."""
    return [
        Chunk(
            k,
            pt,
            lo,
            min(robots, lo + chunk),
            seed,
            pt.dt(dt),
            duration,
            estimator,
            design,
            plant_params,
        )
        for k, pt in enumerate(points)
        for lo in range(0, robots, chunk)
    ]
