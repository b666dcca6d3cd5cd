r"""Latency of a real robot: late measurements, a slow drive, a sampling clock that jitters.

A :class:`LatencyConfig` (frozen, validated) describes the plant's latency and what
the controller assumes about it; given to :func:`omnihinf.sim.simulate.simulate`
(``latency=``), :func:`omnihinf.sim.batch.simulate_batch`, the Gymnasium env or
:class:`omnihinf.sim.experiment.RunConfig` it changes the loop so:

measurement delay ``d_m`` (s, any value)
    The sensor reading taken at the true sampling instant ``T_k`` is of the state at
    ``T_k - d_m``: the measured positions are the cubic Hermite interpolation of the
    logged states ``x_j`` at the instants ``T_j`` around it, their velocities being
    the derivatives (exact to ``O(dt^4)``; the state before ``t = 0`` is ``x_0``).
actuator dead time ``d_a`` (s) and lag ``tau`` (s)
    The torque commanded at ``T_k`` reaches the drive input at ``T_k + d_a``; the drive
    is a first-order lag, ``tau du/dt = c(t) - u`` with ``c`` the delayed command
    (:class:`Actuator`). Between switches the torque has the closed form
    ``u(s) = c + (u_0 - c) e^{-s/tau}``; the plant is advanced over sub-pieces of at
    most ``tau / 4`` with each one's exact mean torque.
sample jitter (s)
    The true instants are ``T_k = k dt + delta_k``, ``delta_k`` uniform in
    ``[-jitter, jitter]`` (``jitter < dt / 2``), drawn from the run's seed as the
    ``faults.jitter`` stage does (:func:`omnihinf.sim.faults.fault_rngs`).

Compensation (``compensate=True``, default): the estimator is told each measurement's
age (``estimator.update(y, age=d_m)``, applied at its own time and predicted forward,
:mod:`omnihinf.estimation.filters`), it predicts with the torque the assumed drive
delivers over the period, and the controller acts on the state predicted
``H = d_a + tau_assumed`` ahead through the model with the torques already committed
(:func:`predict_ahead`), against the reference at ``t + H``. ``compensate=False`` runs
the paper's plain law on the same plant: the late measurement taken as current and no
prediction.
"""

from __future__ import annotations

import math
from collections import deque
from dataclasses import asdict, dataclass

import numpy as np

from omnihinf._validation import as_finite
from omnihinf.errors import ConfigError
from omnihinf.estimation.late import HISTORY

#: Spawn index of the jitter stream among :func:`omnihinf.sim.faults.fault_rngs`.
_JITTER_STREAM = 2


def _seconds(value, name: str) -> float:
    v = as_finite(value, name)
    if v < 0:
        raise ConfigError(f"{name}: must be a time >= 0 s, got {v:g}")
    return v


@dataclass(frozen=True)
class LatencyConfig:
    """The latency of the plant and what the controller assumes about it.

    Attributes
    ----------
    measurement_delay : float
        Age of every measurement when it reaches the estimator, s (>= 0).
    actuator_lag : float
        Time constant of the first-order drive lag, s (>= 0).
    actuator_delay : float
        Dead time from command to drive input, s (>= 0).
    jitter : float
        Half-width of the uniform sampling-instant jitter, s (``< dt / 2``).
    assumed_actuator_lag, assumed_actuator_delay : float or None
        What the compensation assumes (``None``: the plant's values).
    mismatch : bool
        The assumed lag is meant to differ from a plant that has none (a study of a
        wrong assumption); without it such a set-up is refused.
    compensate : bool
        Latency compensation on (see the module docstring); ``False``: the plain law.
    """

    measurement_delay: float = 0.0
    actuator_lag: float = 0.0
    actuator_delay: float = 0.0
    jitter: float = 0.0
    assumed_actuator_lag: float | None = None
    assumed_actuator_delay: float | None = None
    mismatch: bool = False
    compensate: bool = True

    def __post_init__(self) -> None:
        for name in ("measurement_delay", "actuator_lag", "actuator_delay", "jitter"):
            object.__setattr__(self, name, _seconds(getattr(self, name), "latency." + name))
        for name in ("assumed_actuator_lag", "assumed_actuator_delay"):
            v = getattr(self, name)
            if v is not None:
                object.__setattr__(self, name, _seconds(v, "latency." + name))
        a = self.assumed_actuator_lag
        if a is not None and a > 0 and self.actuator_lag == 0 and not self.mismatch:
            raise ConfigError(
                f"latency.assumed_actuator_lag: {a:g} s assumed but the plant has no "
                "actuator lag (actuator_lag = 0); give the plant's lag, or set mismatch "
                "to study a wrong assumption on purpose"
            )

    @property
    def active(self) -> bool:
        """Whether the loop differs from the ideal one (delays, lag or jitter)."""
        return bool(
            self.measurement_delay
            or self.actuator_lag
            or self.actuator_delay
            or self.jitter
            or self.assumed_lag
            or self.assumed_delay
        )

    @property
    def assumed_lag(self) -> float:
        """The lag the compensation assumes, s."""
        return self.actuator_lag if self.assumed_actuator_lag is None else self.assumed_actuator_lag

    @property
    def assumed_delay(self) -> float:
        """The dead time the compensation assumes, s."""
        return (
            self.actuator_delay
            if self.assumed_actuator_delay is None
            else self.assumed_actuator_delay
        )

    @property
    def horizon(self) -> float:
        """Prediction horizon of the controller, ``d_a + tau`` (assumed), s (0 if off)."""
        return (self.assumed_delay + self.assumed_lag) if self.compensate else 0.0

    @property
    def age(self) -> float:
        """Age the estimator is told, s (0 without compensation)."""
        return self.measurement_delay if self.compensate else 0.0

    def check(self, dt: float, duration: float) -> None:
        """Raise :class:`ConfigError` when the set-up cannot run at ``dt`` for ``duration``."""
        if self.jitter >= 0.5 * dt:
            raise ConfigError(
                f"latency.jitter: {self.jitter:g} s must be below dt / 2 = {0.5 * dt:g} s"
            )
        for name in ("measurement_delay", "actuator_lag", "actuator_delay"):
            v = getattr(self, name)
            if v >= duration:
                raise ConfigError(
                    f"latency.{name}: {v:g} s is not shorter than the run ({duration:g} s); "
                    "use a shorter one or a longer run"
                )
        span = (HISTORY - 2) * dt
        for name, v in (
            ("measurement_delay", self.measurement_delay),
            ("actuator_delay", max(self.actuator_delay, self.assumed_delay)),
        ):
            if v + self.jitter > span:
                raise ConfigError(
                    f"latency.{name}: {v:g} s exceeds the {HISTORY - 2}-period history "
                    f"({span:g} s at dt = {dt:g} s); use a shorter delay or a longer dt"
                )

    def as_dict(self) -> dict:
        """JSON-friendly settings (``metrics.json``)."""
        d = asdict(self)
        d["horizon"] = self.horizon
        return d


def jitter_rng(seed: int) -> np.random.Generator:
    """The generator of the sampling jitter of a run (the ``faults.jitter`` stream)."""
    from omnihinf.sim.faults import fault_rngs

    return fault_rngs(seed)[_JITTER_STREAM]


def lag_pieces(length: float, tau: float) -> int:
    """Sub-pieces of a constant-command piece: 1 without lag, else ``ceil(4 l / tau)`` <= 8."""
    if tau <= 0:
        return 1
    return int(min(8, max(1, math.ceil(4.0 * length / tau - 1e-9))))


class Actuator:
    """Dead time ``delay`` and first-order lag ``lag`` between command and torque.

    ``command(t, u)`` issues ``u`` at time ``t``; it drives the lag from ``t + delay``.
    :meth:`advance` goes through ``[t, t + h)``: each piece of constant delayed command
    ``c`` in :func:`lag_pieces` sub-pieces of length ``l``, each with the mean torque
    ``c + (u_a - c) tau (1 - e^{-l/tau}) / l`` and the lag state then
    ``c + (u_a - c) e^{-l/tau}``. Before the first command the command is zero.
    """

    def __init__(self, delay: float = 0.0, lag: float = 0.0) -> None:
        self.delay, self.lag = float(delay), float(lag)
        self.reset()

    def reset(self) -> None:
        """Zero torque and command; no pending commands."""
        self.ua = np.zeros(4)
        self.cur = np.zeros(4)
        self.queue: deque[tuple[float, np.ndarray]] = deque()

    def copy(self) -> Actuator:
        """An independent copy (for a prediction)."""
        a = Actuator(self.delay, self.lag)
        a.ua, a.cur, a.queue = self.ua.copy(), self.cur.copy(), deque(self.queue)
        return a

    def command(self, t: float, u) -> None:
        """Issue torque ``u`` (N m) at time ``t`` (s)."""
        self.queue.append((t + self.delay, np.array(u, dtype=float)))

    def advance(self, t: float, h: float, step=None) -> np.ndarray:
        """Go from ``t`` to ``t + h``; ``step(m, l)`` is called per sub-piece; mean torque."""
        tol = 1e-9 * max(h, 1e-12)
        q = self.queue
        while q and q[0][0] <= t + tol:
            self.cur = q.popleft()[1]
        s, end, acc = t, t + h, np.zeros(4)
        while s < end - tol:
            nxt = end
            if q and q[0][0] < end - tol:
                nxt = q[0][0]
            acc += self._piece(nxt - s, h, step)
            s = nxt
            while q and q[0][0] <= s + tol:
                self.cur = q.popleft()[1]
        return acc / h

    def _piece(self, length: float, h: float, step) -> np.ndarray:
        c, tau = self.cur, self.lag
        n = lag_pieces(length, tau)
        ls = length / n
        acc = np.zeros(4)
        for _ in range(n):
            if tau > 0:
                e = math.exp(-ls / tau)
                m = c + (self.ua - c) * (tau * (1.0 - e) / ls)
                self.ua = c + (self.ua - c) * e
            else:
                m = c.copy()
                self.ua = c.copy()
            if step is not None:
                step(m, ls)
            acc += m * ls
        return acc


class StateHistory:
    """The states at the last sampling instants, for a measurement of the past."""

    def __init__(self, n: int = HISTORY) -> None:
        self.T: deque[float] = deque(maxlen=n)
        self.X: deque[np.ndarray] = deque(maxlen=n)

    def push(self, T: float, x: np.ndarray) -> None:
        """Log the state ``x`` at the true instant ``T``."""
        self.T.append(float(T))
        self.X.append(np.array(x, dtype=float))

    def at(self, T: float) -> np.ndarray:
        """The state at ``T``: positions by cubic Hermite interpolation, velocities linear."""
        Ts, Xs = self.T, self.X
        if T <= Ts[0]:
            return Xs[0].copy()
        j = len(Ts) - 1
        while j > 0 and Ts[j - 1] > T:
            j -= 1
        if j == 0:
            return Xs[0].copy()
        return hermite(Ts[j - 1], Xs[j - 1], Ts[j], Xs[j], min(T, Ts[j]))


def hermite(T0: float, x0: np.ndarray, T1: float, x1: np.ndarray, T: float) -> np.ndarray:
    """State at ``T`` in ``[T0, T1]``: Hermite positions (x1, x3, x5), linear velocities."""
    h = T1 - T0
    s = (T - T0) / h
    s2, s3 = s * s, s * s * s
    h00, h10, h01, h11 = 2 * s3 - 3 * s2 + 1, s3 - 2 * s2 + s, -2 * s3 + 3 * s2, s3 - s2
    out = x0 + s * (x1 - x0)
    for i in (0, 2, 4):
        out[i] = h00 * x0[i] + h10 * h * x0[i + 1] + h01 * x1[i] + h11 * h * x1[i + 1]
    return out


def predict_ahead(model, x, actuator: Actuator, t: float, horizon: float, substeps: int = 2):
    """The state ``horizon`` s after ``t`` through ``model`` with the committed torques.

    A copy of the assumed ``actuator`` is advanced with no new command (the pending ones
    switch in as they come due); the model is integrated over every sub-piece with its
    mean torque (RK4, ``substeps`` steps per piece).
    """
    from omnihinf.sim.plants import integrate

    if horizon <= 0:
        return np.array(x, dtype=float)
    state = [np.array(x, dtype=float)]

    def step(m, ls):
        state[0] = integrate(model, state[0], m, ls, substeps)

    actuator.copy().advance(t, horizon, step)
    return state[0]


class LatencyRuntime:
    """The latency stages of one run of the Python loop.

    Built by :class:`omnihinf.sim.stepper.Stepper`.

    Parameters
    ----------
    cfg : LatencyConfig
        An active, checked configuration.
    dt : float
        Control period, s.
    model : OmniModel
        The model the controller's prediction runs through (its internal model).
    seed : int
        The run's seed (the jitter stream, :func:`jitter_rng`).
    """

    def __init__(self, cfg: LatencyConfig, dt: float, model, seed: int) -> None:
        self.cfg, self.dt, self.model = cfg, float(dt), model
        self.hist = StateHistory()
        self.act = Actuator(cfg.actuator_delay, cfg.actuator_lag)
        self.actm = Actuator(cfg.assumed_delay, cfg.assumed_lag)
        self.rng = jitter_rng(seed) if cfg.jitter else None
        self.delta = 0.0
        self.T = 0.0

    def sensed(self, k: int, x: np.ndarray) -> np.ndarray:
        """Log ``x`` at the true instant of step ``k``; the state the sensor reads."""
        self.T = k * self.dt + self.delta
        self.hist.push(self.T, x)
        if self.cfg.measurement_delay > 0:
            return self.hist.at(self.T - self.cfg.measurement_delay)
        return x

    def ahead(self, k: int, x_hat: np.ndarray) -> np.ndarray:
        """The state the controller acts on: ``x_hat`` predicted ``horizon`` s ahead."""
        return predict_ahead(self.model, x_hat, self.actm, k * self.dt, self.cfg.horizon)

    def commanded(self, k: int, u: np.ndarray, u_plant: np.ndarray | None = None) -> np.ndarray:
        """Issue ``u`` to the assumed drive and ``u_plant`` (default ``u``) to the plant's.

        ``u`` is the torque the controller believes applied, ``u_plant`` what the wheels
        get (they differ after a wheel failure the controller is not told of); returns
        the torque the filter predicts with.
        """
        self.act.command(self.T, u if u_plant is None else u_plant)
        tk = k * self.dt
        self.actm.command(tk, u)
        um = self.actm.advance(tk, self.dt)
        return um if self.cfg.compensate else u

    def period(self) -> float:
        """True length of this sampling interval (jitter), s."""
        if self.rng is None:
            return self.dt
        d_next = self.cfg.jitter * (2.0 * self.rng.random() - 1.0)
        h = self.dt + d_next - self.delta
        self.delta = d_next
        return h

    def advance(self, plant, h: float) -> np.ndarray:
        """Advance ``plant`` over ``h`` s through its drive; the new state."""
        out = [np.empty(0)]

        def step(m, ls):
            out[0] = plant.advance(m, ls)

        self.act.advance(self.T, h, step)
        return out[0]


__all__ = [
    "LatencyRuntime",
    "HISTORY",
    "Actuator",
    "LatencyConfig",
    "StateHistory",
    "hermite",
    "jitter_rng",
    "lag_pieces",
    "predict_ahead",
]
