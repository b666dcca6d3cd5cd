r"""One control period of the closed loop, shared by ``simulate()`` and the Gymnasium envs.

A :class:`Stepper` holds the stages of one run and steps them in this order at
``t_k = k dt``:

:meth:`~Stepper.observe`
    the sensor reads the state (``measurement_delay`` s ago under latency,
    :class:`~omnihinf.sim.latency.LatencyRuntime`), the estimator updates with it (told
    its age when compensating); ``x_hat`` is the estimate, or the true state without
    an estimator.
:meth:`~Stepper.control`
    the state predicted ``horizon`` s ahead (latency compensation) goes to
    ``controller.step``.
:meth:`~Stepper.actuate`
    the actuators limit the torque (the controller is told through ``applied``) and
    deliver it to the wheels; the estimator predicts with the torque it assumes
    applied; the disturbance force is drawn; the plant advances over the period (held
    torque, or through the drive's dead time and lag; the jittered period).

:func:`omnihinf.sim.simulate.simulate` runs ``step`` = observe, control, actuate; the
Gymnasium environment is the same loop with the agent in place of ``control``.
Faults are wrappers around the four parts (:mod:`omnihinf.sim.faults`): the sensor
(:class:`~omnihinf.sim.faults.FaultySensor`), the actuators
(:class:`~omnihinf.sim.faults.FaultyActuators`), the controller
(:class:`~omnihinf.control.guard.GuardedController`, and
:class:`~omnihinf.sim.faults.WheelNotice` for a fault-aware one) and the estimator
(:class:`~omnihinf.estimation.gating.GuardedEstimator`); the stepper itself has no
fault branch.
"""

from __future__ import annotations

import time
from typing import TYPE_CHECKING, NamedTuple

import numpy as np

from omnihinf._validation import as_array
from omnihinf.errors import ConfigError

if TYPE_CHECKING:
    from omnihinf.sim.faults import FaultyActuators


class Actuators:
    """The motors: each torque clipped to ``limit`` N m (``None``: no limit).

    ``fault_aware`` is whether the estimator predicts with the delivered torque (always
    here: what is commanded after the limit is what the wheels get).
    """

    fault_aware = True

    def __init__(self, limit: float | None = None) -> None:
        self.limit = limit

    def saturate(self, u: np.ndarray) -> np.ndarray:
        """The torque after the motors' limit, ``clip(u, -limit, limit)``, N m."""
        return u if self.limit is None else np.clip(u, -self.limit, self.limit)

    def deliver(self, t: float, u: np.ndarray) -> np.ndarray:
        """The torque the wheels get at ``t`` (s) from the limited torque ``u``."""
        return u


class StepRecord(NamedTuple):
    """What one period logged: the measurement (or ``None``), estimate, torques, state.

    ``y`` (3,) as the sensor stage gave it (may be non-finite under faults), ``x_hat``
    (6,) the estimate at ``t_k``, ``u_cmd`` and ``u`` (4,) N m commanded and delivered,
    ``step_time`` s the wall time of ``controller.step``, ``x`` (6,) the state at
    ``t_{k+1}``.
    """

    y: np.ndarray | None
    x_hat: np.ndarray
    u_cmd: np.ndarray
    u: np.ndarray
    step_time: float
    x: np.ndarray


def check_latency(latency, dt: float, duration: float, estimator, faults):
    """The active, checked latency of a run, or ``None`` (see :func:`simulate`)."""
    if latency is None:
        return None
    from omnihinf.sim.latency import LatencyConfig

    if not isinstance(latency, LatencyConfig):
        raise ConfigError(f"latency: expected a LatencyConfig, got {type(latency).__name__}")
    latency.check(dt, duration)
    if not latency.active:
        return None
    if latency.measurement_delay > 0 and estimator is None:
        raise ConfigError(
            "latency.measurement_delay: acts on measurements and needs an estimator "
            "(estimator 'hinf' or 'ekf')"
        )
    if faults is not None:
        if latency.jitter and faults.jitter:
            raise ConfigError("latency.jitter: faults.jitter is set too; give the jitter once")
        if latency.age > 0:
            raise ConfigError(
                "latency.measurement_delay: the guarded estimator of a fault run takes no "
                "measurement age; run the latency without faults, or compensate=False"
            )
    return latency


class Stepper:
    """The stages of one closed-loop run, one control period at a time.

    Parameters
    ----------
    plant : Plant
    dt : float
        Control period, s.
    controller : Controller, optional
        ``None``: the caller commands the torques (:meth:`actuate`), as an agent does.
    sensor, estimator : optional
        As :func:`~omnihinf.sim.simulate.simulate`.
    limit : float or None
        Actuator limit, N m (``None``: none).
    disturbance_std : array_like (3,), optional
        Random body force ``(Fx, Fy, Tz)`` std (N, N, N m), drawn each period from
        ``default_rng(seed)``.
    seed : int
        The run's seed (disturbance; fault and jitter streams).
    faults : FaultConfig, optional
        Wraps the sensor, actuators, controller and estimator (module docstring).
    latency : LatencyConfig, optional
        An active, checked configuration (:func:`check_latency`).
    model : OmniModel, optional
        The model the latency compensation predicts through (default: the
        controller's, else the estimator's or the plant's).
    """

    def __init__(
        self,
        plant,
        dt: float,
        controller=None,
        sensor=None,
        estimator=None,
        limit: float | None = None,
        disturbance_std=None,
        seed: int = 0,
        faults=None,
        latency=None,
        model=None,
    ) -> None:
        self.plant, self.dt, self.seed = plant, float(dt), seed
        self.rng = np.random.default_rng(seed)
        dist = None
        if disturbance_std is not None:
            dist = as_array(disturbance_std, "disturbance_std", (3,))
        if dist is not None and not callable(getattr(plant, "set_disturbance", None)):
            raise ConfigError(
                f"disturbance_std: plant {getattr(plant, 'name', type(plant).__name__)!r} "
                "cannot take a disturbance force (no set_disturbance method); leave "
                "disturbance_std out or use a plant that has one (omnihinf.protocols)"
            )
        self.dist = dist
        actuators: Actuators | FaultyActuators = Actuators(limit)
        self.faults = None
        if faults is not None:
            from omnihinf.sim.faults import FaultRuntime

            self.faults = FaultRuntime(faults, seed, dt)
            controller, estimator = self.faults.wrap(controller, estimator)
            sensor = self.faults.wrap_sensor(sensor)
            actuators = self.faults.wrap_actuators(actuators)
        self.controller, self.sensor, self.estimator = controller, sensor, estimator
        self.actuators = actuators
        self.latency = None
        if latency is not None:
            from omnihinf.sim.latency import LatencyRuntime

            if model is None:
                model = getattr(controller, "lin_model", None) or getattr(controller, "model", None)
            if model is None:
                model = getattr(estimator, "model", None) or getattr(plant, "model", None)
            self.latency = LatencyRuntime(latency, dt, model, seed)

    @property
    def horizon(self) -> float:
        """How far ahead the controller's state and reference are, s (0: none)."""
        return 0.0 if self.latency is None else max(self.latency.cfg.horizon, 0.0)

    def reset(self, x0) -> np.ndarray:
        """Reset the plant to ``x0`` and every stage; the plant's state."""
        x = self.plant.reset(x0)
        if self.controller is not None:
            self.controller.reset()
        if self.sensor is not None:
            self.sensor.reset()
        if self.estimator is not None:
            self.estimator.reset(x.copy())
        return x

    def observe(self, k: int, x: np.ndarray) -> tuple[np.ndarray, np.ndarray | None]:
        """Sensor and estimator at ``t_k`` with the true state ``x``; ``(x_hat, y)``."""
        rt = self.latency
        xs = x if rt is None else rt.sensed(k, x)
        if self.sensor is None:
            return np.array(x, dtype=float), None
        y = self.sensor.measure(xs)
        if self.estimator is None:
            x_hat = x
        elif rt is not None and rt.cfg.age > 0:
            x_hat = self.estimator.update(y, age=rt.cfg.age)
        else:
            x_hat = self.estimator.update(y)
        return np.array(x_hat, dtype=float), y

    def control(self, k: int, x_hat, x_ref, dx_ref) -> tuple[np.ndarray, float]:
        """``controller.step`` on ``x_hat`` (predicted ahead); ``(u_cmd, wall time s)``."""
        rt = self.latency
        x_c = x_hat if rt is None or rt.cfg.horizon <= 0 else rt.ahead(k, x_hat)
        t0 = time.perf_counter()
        u_cmd = self.controller.step(k * self.dt, x_c, x_ref, dx_ref)
        return u_cmd, time.perf_counter() - t0

    def actuate(self, k: int, u_cmd: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Apply ``u_cmd`` (N m) over period ``k``; ``(delivered torque, state at t_{k+1})``."""
        act, rt = self.actuators, self.latency
        u = act.saturate(u_cmd)
        if self.controller is not None and np.any(u != u_cmd):
            self.controller.applied(u)
        u_ctrl = u
        u = act.deliver(k * self.dt, u)
        u_f = u if act.fault_aware else u_ctrl  # the torque the estimator assumes
        if rt is not None:
            u_f = rt.commanded(k, u_f, u)
        if self.estimator is not None:
            self.estimator.predict(u_f)
        if self.dist is not None:
            self.plant.set_disturbance(self.dist * self.rng.standard_normal(3))
        h = self.dt if self.faults is None else self.faults.period()
        if rt is None:
            return u, self.plant.advance(u, h)
        return u, rt.advance(self.plant, h if rt.cfg.jitter == 0 else rt.period())

    def step(self, k: int, x: np.ndarray, x_ref, dx_ref) -> StepRecord:
        """One period from the state ``x`` at ``t_k`` (reference as the controller gets it)."""
        x_hat, y = self.observe(k, x)
        u_cmd, wall = self.control(k, x_hat, x_ref, dx_ref)
        u, x_next = self.actuate(k, u_cmd)
        return StepRecord(y, x_hat, u_cmd, u, wall, x_next)


__all__ = ["Actuators", "StepRecord", "Stepper", "check_latency"]
