r"""Faults during a run: bad measurements, failed solves, saturation, a dead wheel.

A :class:`FaultConfig` (frozen, validated) describes the faults of one run; given to
:func:`omnihinf.sim.simulate.simulate` (``faults=``) or :class:`omnihinf.sim.experiment.
RunConfig` (``faults=``) it wraps the parts of the loop's
:class:`~omnihinf.sim.stepper.Stepper` (as Gymnasium's wrappers wrap an environment):
the sensor (:class:`FaultySensor`), the estimator, the controller (and
:class:`WheelNotice` for a fault-aware one) and the actuators (:class:`FaultyActuators`),
all seeded from the run's seed (:func:`fault_rngs`, ``numpy.random.SeedSequence``):

measurement stage (sensor -> estimator), :class:`MeasurementFaults`
    ``delay`` k samples (the estimator sees ``y_{k-delay}``; nothing before),
    ``dropout`` (a fraction of samples missing: the filter does a predict-only step),
    ``nonfinite`` (a fraction of samples with a NaN or infinite component) and
    ``outliers`` (a fraction of samples with a gross error of standard deviation
    ``outlier_std`` on every component).
estimator guard, :class:`GuardedEstimator`
    A non-finite measurement is treated as missing (counted). The innovation
    ``nu = wrap(y - C x^-)`` is gated by a chi-square test on its three components,
    ``nu' (C P^- C' + R)^{-1} nu > chi2_3(1 - gate_alpha)`` rejects the sample
    (counted); after ``gate_reset`` consecutive rejections the next sample is accepted
    anyway, so a filter that has lost track recovers. A filter failure in a step
    (:class:`~omnihinf.errors.FilterError`, a singular matrix, a non-finite result)
    restores the prior and does a predict-only step (counted).
controller guard, :class:`GuardedController`
    A Riccati failure in a step (:class:`~omnihinf.errors.RiccatiError`, a singular
    matrix, non-finite torques) applies the last good gain to the present error
    (counted). ``riccati_fail`` injects such failures in a fraction of the steps.
actuator stage, :class:`ActuatorFaults`
    ``saturation="heading"``: torques above the limit are reduced by scaling the
    translational part first (:func:`saturate_heading`), so the yaw torque is kept
    while any torque margin is left; ``"clip"`` (default) clips each wheel. Then each
    :class:`WheelFault` zeroes its wheel's torque from its time on. With
    ``fault_aware`` the controller is told at that time
    (``controller.set_wheel_mask``): its linearisation's ``B`` loses the wheel's
    column, so the Riccati equation is solved for the three remaining wheels and the
    gain allocates to them (the robot is over-actuated: any three wheels span the
    three body wrenches). Without it the controller keeps commanding four wheels and
    one of them does nothing.

``sample jitter``: the true sampling instants are ``k dt + delta_k`` with ``delta_k``
uniform in ``[-jitter, jitter]`` (``jitter < dt / 2``); the plant advances by the true
interval while the controller and the filter assume ``dt``.

Counts go to ``SimResult.info["faults"]`` and so to the ``faults`` section of
``metrics.json``.
"""

from __future__ import annotations

import re
from dataclasses import asdict, dataclass
from typing import cast

import numpy as np

from omnihinf._validation import as_finite, as_positive
from omnihinf.control.guard import GuardedController
from omnihinf.control.saturation import saturate_heading
from omnihinf.errors import ConfigError
from omnihinf.estimation.gating import (
    DEFAULT_GATE_ALPHA,
    DEFAULT_GATE_RESET,
    GuardedEstimator,
    gate_threshold,
)
from omnihinf.model.angles import wrap

#: Default standard deviation of a gross measurement error (m and rad).
DEFAULT_OUTLIER_STD = 0.1
#: Spawn key of the fault streams under the run's seed.
_FAULT_KEY = 0xFA17

_WHEEL_RE = re.compile(r"^\s*wheel([1-4])-off@([^\s]+)\s*$")


@dataclass(frozen=True)
class WheelFault:
    """Wheel ``wheel`` (1..4) delivers no torque from time ``t`` (s) on."""

    wheel: int
    t: float = 0.0

    def __post_init__(self) -> None:
        if isinstance(self.wheel, bool) or self.wheel not in (1, 2, 3, 4):
            raise ConfigError(
                f"faults.wheel_faults: wheel must be 1, 2, 3 or 4, got {self.wheel!r}"
            )
        object.__setattr__(
            self, "t", as_positive(self.t, "faults.wheel_faults time", allow_zero=True)
        )

    @classmethod
    def parse(cls, text: str) -> WheelFault:
        """Parse ``"wheelN-off@T"`` (N = 1..4, T in s)."""
        m = _WHEEL_RE.match(str(text))
        if m is None:
            raise ConfigError(
                f"faults.wheel_faults: {text!r} is not a wheel fault; use wheelN-off@T "
                "with N in 1..4 and T in seconds, e.g. wheel3-off@5"
            )
        try:
            t = float(m.group(2))
        except ValueError:
            raise ConfigError(
                f"faults.wheel_faults: time {m.group(2)!r} in {text!r} is not a number; "
                "use e.g. wheel3-off@5"
            ) from None
        return cls(int(m.group(1)), t)


def _fraction(value, name: str) -> float:
    v = as_finite(value, name)
    if not 0.0 <= v < 1.0:
        raise ConfigError(f"{name}: must be a fraction in [0, 1), got {v}")
    return v


@dataclass(frozen=True)
class FaultConfig:
    """The faults of one run (all off by default).

    Attributes
    ----------
    dropout : float
        Fraction of measurement samples missing, in [0, 1).
    outliers : float
        Fraction of samples with a gross error, in [0, 1).
    outlier_std : float
        Standard deviation of the gross error on each component (m, m, rad).
    nonfinite : float
        Fraction of samples with a NaN or infinite component, in [0, 1).
    delay : int
        Measurement delay, samples (>= 0).
    jitter : float
        Half-width of the uniform sampling-instant jitter, s (``< dt / 2``).
    wheel_faults : tuple of WheelFault
        Wheels that fail during the run.
    fault_aware : bool
        Tell the controller when a wheel fails (it re-allocates to the others).
    saturation : {"clip", "heading"}
        Actuator limit: clip each wheel, or scale the translation first.
    riccati_fail : float
        Fraction of control steps whose Riccati solve is forced to fail, in [0, 1).
    gate : bool
        Chi-square gating of the innovation.
    gate_alpha : float
        False-rejection probability of the gate, in (0, 1).
    gate_reset : int
        Consecutive rejections after which a sample is accepted anyway (>= 1).
    """

    dropout: float = 0.0
    outliers: float = 0.0
    outlier_std: float = DEFAULT_OUTLIER_STD
    nonfinite: float = 0.0
    delay: int = 0
    jitter: float = 0.0
    wheel_faults: tuple[WheelFault, ...] = ()
    fault_aware: bool = False
    saturation: str = "clip"
    riccati_fail: float = 0.0
    gate: bool = True
    gate_alpha: float = DEFAULT_GATE_ALPHA
    gate_reset: int = DEFAULT_GATE_RESET

    def __post_init__(self) -> None:
        for name in ("dropout", "outliers", "nonfinite", "riccati_fail"):
            field = "faults." + name
            object.__setattr__(self, name, _fraction(getattr(self, name), field))
        object.__setattr__(self, "outlier_std", as_positive(self.outlier_std, "faults.outlier_std"))
        if (
            isinstance(self.delay, bool)
            or not isinstance(self.delay, (int, np.integer))
            or self.delay < 0
        ):
            raise ConfigError(
                f"faults.delay: must be a whole number of samples >= 0, got {self.delay!r}"
            )
        object.__setattr__(self, "delay", int(self.delay))
        object.__setattr__(
            self, "jitter", as_positive(self.jitter, "faults.jitter", allow_zero=True)
        )
        wf = tuple(
            w if isinstance(w, WheelFault) else WheelFault.parse(w) for w in self.wheel_faults
        )
        if len({w.wheel for w in wf}) != len(wf):
            raise ConfigError("faults.wheel_faults: each wheel may fail once; remove the duplicate")
        if len(wf) > 1:
            raise ConfigError(
                "faults.wheel_faults: at most one wheel may fail (three wheels are the "
                "fewest that steer x, y and heading); give one"
            )
        object.__setattr__(self, "wheel_faults", wf)
        if self.saturation not in ("clip", "heading"):
            raise ConfigError(
                f"faults.saturation: unknown mode {self.saturation!r}; use 'clip' or 'heading'"
            )
        a = as_finite(self.gate_alpha, "faults.gate_alpha")
        if not 0.0 < a < 1.0:
            raise ConfigError(f"faults.gate_alpha: must be in (0, 1), got {a}")
        object.__setattr__(self, "gate_alpha", a)
        if (
            isinstance(self.gate_reset, bool)
            or int(self.gate_reset) != self.gate_reset
            or self.gate_reset < 1
        ):
            raise ConfigError(
                f"faults.gate_reset: must be a whole number >= 1, got {self.gate_reset!r}"
            )
        object.__setattr__(self, "gate_reset", int(self.gate_reset))
        if self.fault_aware and not wf:
            raise ConfigError("faults.fault_aware: needs a wheel fault (wheelN-off@T)")

    @property
    def measurement_faults(self) -> bool:
        """Whether any fault acts on the measurements (these need an estimator)."""
        return bool(self.dropout or self.outliers or self.nonfinite or self.delay)

    def as_dict(self) -> dict:
        """JSON-friendly settings (``metrics.json``)."""
        d = asdict(self)
        d["wheel_faults"] = [f"wheel{w.wheel}-off@{w.t:g}" for w in self.wheel_faults]
        return d


def fault_rngs(seed: int, n: int = 4) -> list[np.random.Generator]:
    """``n`` independent generators derived from the run's ``seed`` (SeedSequence)."""
    ss = np.random.SeedSequence([int(seed), _FAULT_KEY])
    return [np.random.default_rng(s) for s in ss.spawn(n)]


# --------------------------------------------------------------------------- measurement
class MeasurementFaults:
    """Delay, dropouts, non-finite samples and outliers between sensor and estimator.

    Every call draws the same amount of random numbers, so the pattern of one fault
    does not depend on the rate of another.
    """

    def __init__(self, cfg: FaultConfig, rng: np.random.Generator) -> None:
        self.cfg, self.rng = cfg, rng
        self.buffer: list[np.ndarray] = []
        self.counts = {
            "delayed_missing": 0,
            "dropouts": 0,
            "nonfinite_injected": 0,
            "outliers_injected": 0,
        }

    def apply(self, y: np.ndarray) -> np.ndarray:
        """The measurement the estimator receives this step (NaN: missing)."""
        c = self.cfg
        r = self.rng.random(4)
        g = self.rng.standard_normal(3)
        y = np.array(y, dtype=float)
        if c.delay:
            self.buffer.append(y)
            if len(self.buffer) <= c.delay:
                self.counts["delayed_missing"] += 1
                return np.full(3, np.nan)
            y = self.buffer.pop(0)
        if r[0] < c.dropout:
            self.counts["dropouts"] += 1
            return np.full(3, np.nan)
        if r[1] < c.nonfinite:
            self.counts["nonfinite_injected"] += 1
            y[int(r[3] * 3) % 3] = np.inf if r[3] < 0.5 else np.nan
            return y
        if r[2] < c.outliers:
            self.counts["outliers_injected"] += 1
            y = y + c.outlier_std * g
            y[2] = wrap(y[2])
        return y


class FaultySensor:
    """Sensor wrapper: the measurement stage (:class:`MeasurementFaults`) after ``sensor``."""

    def __init__(self, sensor, faults: MeasurementFaults) -> None:
        self.inner, self.faults = sensor, faults

    def __getattr__(self, item):
        return getattr(self.__dict__["inner"], item)

    def reset(self) -> None:
        """Reset the sensor (its noise stream)."""
        self.inner.reset()

    def measure(self, x: np.ndarray) -> np.ndarray:
        """The measurement the estimator receives (NaN: missing; may be non-finite)."""
        return self.faults.apply(self.inner.measure(x))


# --------------------------------------------------------------------------- controller
class WheelNotice:
    """Controller wrapper: tells a fault-aware controller when its wheel fails.

    Before each ``step`` at ``t``, every wheel failed by ``t`` is reported once through
    ``set_wheel_mask`` of the runtime's controller (:meth:`FaultRuntime.before_control`).
    """

    def __init__(self, controller, runtime: FaultRuntime) -> None:
        self.inner, self.runtime = controller, runtime

    def __getattr__(self, item):
        return getattr(self.__dict__["inner"], item)

    def reset(self) -> None:
        """Reset the wrapped controller."""
        self.inner.reset()

    def applied(self, u) -> None:
        """Forward what the actuators applied."""
        self.inner.applied(u)

    def step(self, t, x_hat, x_ref, dx_ref=None) -> np.ndarray:
        """Report failed wheels, then the wrapped controller's step."""
        self.runtime.before_control(t)
        return self.inner.step(t, x_hat, x_ref, dx_ref)


# --------------------------------------------------------------------------- actuators


class ActuatorFaults:
    """Actuator limit (``clip`` or ``heading``) and wheel failures on the plant input."""

    def __init__(self, cfg: FaultConfig) -> None:
        self.cfg = cfg
        self.mask = np.ones(4)
        self.counts = {"saturated_steps": 0, "wheel_off_steps": 0}

    def limit(self, u: np.ndarray, limit: float | None) -> np.ndarray:
        """The torque limit of the motors (before any wheel failure)."""
        if limit is None or not np.isfinite(limit):
            return u
        if np.any(np.abs(u) > limit):
            self.counts["saturated_steps"] += 1
            if self.cfg.saturation == "heading":
                return saturate_heading(u, limit)
            return np.clip(u, -limit, limit)
        return u

    def wheels(self, t: float, u: np.ndarray) -> np.ndarray:
        """Zero the torque of every wheel failed by time ``t``."""
        for w in self.cfg.wheel_faults:
            if t >= w.t - 1e-12:
                self.mask[w.wheel - 1] = 0.0
        if self.mask.min() < 1.0:
            self.counts["wheel_off_steps"] += 1
            return u * self.mask
        return u


class FaultyActuators:
    """Actuator wrapper: the fault's limit mode and wheel failures (:class:`ActuatorFaults`).

    ``actuators`` gives the limit (:class:`omnihinf.sim.stepper.Actuators`);
    ``fault_aware``: the estimator predicts with the delivered torque (the controller
    knows the failed wheel), else with the limited command.
    """

    def __init__(self, actuators, faults: ActuatorFaults) -> None:
        self.inner, self.faults = actuators, faults
        self.fault_aware = faults.cfg.fault_aware

    @property
    def limit(self) -> float | None:
        """The motors' torque limit, N m."""
        return self.inner.limit

    def saturate(self, u: np.ndarray) -> np.ndarray:
        """The torque after the limit (``clip`` or ``heading``), counted."""
        return self.faults.limit(u, self.inner.limit)

    def deliver(self, t: float, u: np.ndarray) -> np.ndarray:
        """The torque the wheels get at ``t``: failed wheels give none."""
        return self.faults.wheels(t, self.inner.deliver(t, u))


def check_faults(cfg: FaultConfig, dt: float, has_estimator: bool) -> None:
    """Raise :class:`ConfigError` when ``cfg`` cannot run.

    Raise :class:`ConfigError` when ``cfg`` cannot run at ``dt`` (jitter too large) or has
    measurement faults but no estimator.
    """
    if not isinstance(cfg, FaultConfig):
        raise ConfigError(f"faults: expected a FaultConfig, got {type(cfg).__name__}")
    if cfg.jitter >= 0.5 * dt:
        raise ConfigError(f"faults.jitter: {cfg.jitter:g} s must be below dt / 2 = {0.5 * dt:g} s")
    if cfg.measurement_faults and not has_estimator:
        raise ConfigError(
            "faults.dropout/outliers/nonfinite/delay: act on measurements "
            "and need an estimator (estimator 'hinf')"
        )


class FaultRuntime:
    """All fault stages of one run and the wrappers that insert them.

    Built by :class:`omnihinf.sim.stepper.Stepper`: :meth:`wrap` (controller, estimator),
    :meth:`wrap_sensor`, :meth:`wrap_actuators`; :meth:`period` is the jittered period.
    """

    def __init__(self, cfg: FaultConfig, seed: int, dt: float) -> None:
        check_faults(cfg, dt, True)
        self.cfg, self.dt = cfg, dt
        r_meas, r_ctrl, r_jit, _ = fault_rngs(seed)
        self.meas = MeasurementFaults(cfg, r_meas)
        self.r_ctrl, self.r_jit = r_ctrl, r_jit
        self.act = ActuatorFaults(cfg)
        self.controller: GuardedController | None = None
        self.estimator: GuardedEstimator | None = None
        self.delta = 0.0
        self.notified = False

    def wrap(self, controller, estimator):
        """Guarded controller and estimator (either may be ``None``: left out).

        A fault-aware controller is wrapped once more in :class:`WheelNotice`.
        """
        check_faults(self.cfg, self.dt, estimator is not None)
        if controller is not None:
            if self.cfg.fault_aware and not hasattr(controller, "set_wheel_mask"):
                raise ConfigError(
                    f"faults.fault_aware: controller {getattr(controller, 'name', '?')!r} "
                    "cannot re-allocate; use the hinf controller"
                )
            self.controller = GuardedController(controller, self.r_ctrl, self.cfg.riccati_fail)
            controller = self.controller
            if self.cfg.fault_aware:
                controller = WheelNotice(controller, self)
        if estimator is not None:
            self.estimator = GuardedEstimator(
                estimator, self.cfg.gate, self.cfg.gate_alpha, self.cfg.gate_reset
            )
        return controller, self.estimator

    def wrap_sensor(self, sensor):
        """The sensor followed by the measurement stage (``None`` stays ``None``)."""
        return None if sensor is None else FaultySensor(sensor, self.meas)

    def wrap_actuators(self, actuators) -> FaultyActuators:
        """The actuators with the limit mode and wheel failures of the faults."""
        return FaultyActuators(actuators, self.act)

    def measure(self, y: np.ndarray) -> np.ndarray:
        """Measurement stage."""
        return self.meas.apply(y)

    def before_control(self, t: float) -> None:
        """Tell a fault-aware controller about failed wheels."""
        if not self.cfg.fault_aware or self.notified:
            return
        for w in self.cfg.wheel_faults:
            if t >= w.t - 1e-12:
                mask = np.ones(4)
                mask[w.wheel - 1] = 0.0
                ctrl = cast(GuardedController, self.controller)  # wrap() made it
                ctrl.inner.set_wheel_mask(mask)
                self.notified = True

    def period(self) -> float:
        """True length of this sampling interval (jitter), s."""
        if not self.cfg.jitter:
            return self.dt
        d_next = self.cfg.jitter * (2.0 * self.r_jit.random() - 1.0)
        h = self.dt + d_next - self.delta
        self.delta = d_next
        return h

    def counts(self) -> dict:
        """Every counter, for ``metrics.json``."""
        out: dict = {"config": self.cfg.as_dict()}
        out.update(self.meas.counts)
        if self.estimator is not None:
            out.update(self.estimator.counts)
        if self.controller is not None:
            out.update(self.controller.counts)
            st = getattr(self.controller.inner, "stats", None)
            out["riccati_fallbacks"] = int(getattr(st, "fallbacks", 0))
        out.update(self.act.counts)
        return out


__all__ = [
    "ActuatorFaults",
    "FaultConfig",
    "FaultRuntime",
    "FaultyActuators",
    "FaultySensor",
    "GuardedController",
    "GuardedEstimator",
    "MeasurementFaults",
    "WheelFault",
    "WheelNotice",
    "check_faults",
    "fault_rngs",
    "gate_threshold",
    "saturate_heading",
]
