"""Closed-loop simulation: reference -> controller -> plant -> sensor -> estimator.

Zero-order-hold control at period ``dt``; the plant advances between samples (RK4
with substeps, or an adaptive solver). One row is logged per control step ``k``:
the state ``x_k`` at ``t_k = k dt``, the reference, the state the controller used
(``x_hat``), and the torques ``u_k`` actually applied over ``[t_k, t_k + dt)``.
"""

from __future__ import annotations

import time
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from omnihinf._validation import as_array, as_positive
from omnihinf.errors import ConfigError, SimulationError
from omnihinf.protocols import Controller, Estimator, Plant
from omnihinf.sim.references import Reference


@dataclass
class SimResult:
    """Every logged signal of one run (arrays have one row per control step).

    Attributes
    ----------
    t : (K,) s.  x, x_ref, dx_ref, x_hat : (K, 6).  u, u_cmd : (K, 4) N m (applied,
    commanded).  y : (K, 3) measurements or NaN.  step_time : (K,) s, wall time of each
    ``controller.step`` call (compiled loop: the monotonic clock read in C around the
    core's step, see :func:`omnihinf.sim.loop.compiled_loop`).  x_final : (6,) state at
    ``t_K``.
    """

    t: np.ndarray
    x: np.ndarray
    x_ref: np.ndarray
    dx_ref: np.ndarray
    x_hat: np.ndarray
    u: np.ndarray
    u_cmd: np.ndarray
    y: np.ndarray
    step_time: np.ndarray
    x_final: np.ndarray
    dt: float
    u_max: float
    info: dict = field(default_factory=dict)

    HEADER = (
        ["t"]
        + [f"x{i}" for i in range(1, 7)]
        + [f"xd{i}" for i in range(1, 7)]
        + [f"xhat{i}" for i in range(1, 7)]
        + [f"u{i}" for i in range(1, 5)]
    )

    def __iter__(self):
        """``t, x, u = result``: time (K,) s, states (K, 6), applied torques (K, 4) N m."""
        return iter((self.t, self.x, self.u))

    def to_pandas(self):
        """Every logged signal as a ``pandas.DataFrame``, one row per control step.

        Columns: ``t`` (s), ``x1..x6`` (state), ``xd1..xd6`` (reference), ``xhat1..xhat6``
        (the state the controller used), ``u1..u4`` (applied torques, N m), as in
        ``trajectory.csv``, then ``dxd1..dxd6`` (reference derivative), ``ucmd1..ucmd4``
        (commanded torques, N m), ``y1..y3`` (measurements, NaN where none) and
        ``step_time`` (s). Needs pandas (the ``dist`` extra; else
        :class:`~omnihinf.errors.DependencyNotInstalled`).
        """
        from omnihinf.errors import require

        pd = require("pandas", "dist", "SimResult.to_pandas")
        cols = (
            self.HEADER
            + [f"dxd{i}" for i in range(1, 7)]
            + [f"ucmd{i}" for i in range(1, 5)]
            + [f"y{i}" for i in range(1, 4)]
            + ["step_time"]
        )
        data = np.column_stack([self.table(), self.dx_ref, self.u_cmd, self.y, self.step_time])
        return pd.DataFrame(data, columns=cols)

    def table(self) -> np.ndarray:
        """Rows of ``trajectory.csv``."""
        return np.column_stack([self.t, self.x, self.x_ref, self.x_hat, self.u])

    def to_csv(self, path: str | Path) -> None:
        """Write ``trajectory.csv`` (header ``t,x1..x6,xd1..xd6,xhat1..xhat6,u1..u4``)."""
        from omnihinf.sim.trajio import write_trajectory

        write_trajectory(self, path, fmt="csv")


def simulate(
    reference: Reference,
    controller: Controller,
    plant: Plant,
    dt: float = 1e-3,
    duration: float | None = None,
    sensor=None,
    estimator: Estimator | None = None,
    x0=None,
    actuator_limit: float | bool | None = None,
    disturbance_std=None,
    seed: int = 0,
    progress: Callable[[int, int], None] | None = None,
    faults=None,
    loop: str = "auto",
    latency=None,
) -> SimResult:
    """Run one closed loop.

    Parameters
    ----------
    reference : Reference
    controller : Controller
    plant : Plant
    dt : float
        Control period, s.
    duration : float, optional
        Run length, s (default: the reference's duration).
    sensor : Sensor, optional
        Produces ``y = [x, y, theta] + noise``; needed by an estimator.
    estimator : Estimator, optional
        When given, the controller acts on its estimate; otherwise on the true state.
    x0 : array_like (6,), optional
        Initial state; default: at rest on the reference's initial pose.
    actuator_limit : float, False or None, optional
        Each torque is clipped to this magnitude, N m, before the plant (the controller
        is told through ``applied``). ``None`` (default): the plant's ``u_limit``
        (an :class:`~omnihinf.sim.plants.AnalyticPlant` made from parameters: their
        ``u_max``); ``False`` or ``numpy.inf``: no limit.
    disturbance_std : array_like (3,), optional
        Standard deviations of a random body force ``(Fx, Fy, Tz)`` (N, N, N m), in the
        inertial frame, drawn each period and held (seeded); needs a plant with
        ``set_disturbance`` (:mod:`omnihinf.protocols`).
    seed : int
        Seed of the disturbance generator.
    progress : callable, optional
        ``progress(k, K)`` called every 1000 steps.
    faults : omnihinf.sim.faults.FaultConfig, optional
        Faults injected during the run (:mod:`omnihinf.sim.faults`); their counts go to
        ``info["faults"]``.
    latency : omnihinf.sim.latency.LatencyConfig, optional
        Measurement delay, drive dead time and lag, sampling jitter and their
        compensation (:mod:`omnihinf.sim.latency`); runs in the compiled loop too. The
        settings and the late-measurement counts go to ``info["latency"]``.
    loop : {"auto", "python", "compiled"}
        ``"auto"``: the compiled whole-loop kernel (:func:`omnihinf.sim.loop.compiled_loop`)
        when the set-up allows it (analytic RK4 plant and H-infinity controller on the
        C backends, no feedforward, no faults, no estimator or the H-infinity KF on its
        C path), else this Python loop; ``"compiled"`` requires the core.
        Both give the same results (``tests/test_batch.py``); ``info["loop"]`` says
        which ran, and in the compiled loop ``step_time`` is read from the monotonic
        counter around the controller call (see ``compiled_loop``).
    """
    dt = as_positive(dt, "dt")
    duration = reference.duration if duration is None else as_positive(duration, "duration")
    K = int(round(duration / dt))
    if K < 1:
        raise ConfigError(f"dt: {dt:g} s is longer than the run ({duration:g} s); reduce dt")
    if estimator is not None and sensor is None:
        raise ConfigError("estimator: needs a sensor (measurements of x, y, theta)")
    t = np.arange(K) * dt
    x_ref, dx_ref = reference.sample(t)
    x = reference.initial_state() if x0 is None else as_array(x0, "x0", (6,))
    rng = np.random.default_rng(seed)
    dist = None if disturbance_std is None else as_array(disturbance_std, "disturbance_std", (3,))
    if dist is not None and not callable(getattr(plant, "set_disturbance", None)):
        raise ConfigError(
            f"disturbance_std: plant {getattr(plant, 'name', type(plant).__name__)!r} cannot "
            "take a disturbance force (no set_disturbance method); leave disturbance_std out "
            "or use a plant that has one (omnihinf.protocols)"
        )
    limit = _limit(actuator_limit, plant)
    lat = _latency(latency, dt, duration, estimator, faults)
    rt = None
    fr = None
    if faults is not None:  # fault stages (omnihinf.sim.faults)
        from omnihinf.sim.faults import FaultRuntime

        fr = FaultRuntime(faults, seed, dt)
        controller, estimator = fr.wrap(controller, estimator)

    X = np.empty((K, 6))
    Xh = np.empty((K, 6))
    U = np.empty((K, 4))
    Uc = np.empty((K, 4))
    Y = np.full((K, 3), np.nan)
    T = np.empty(K)
    x = plant.reset(x)
    controller.reset()
    if sensor is not None:
        sensor.reset()
    if estimator is not None:
        estimator.reset(x.copy())
    perf = time.perf_counter
    fast = None  # compiled whole loop (omnihinf.sim.batch), additive
    if loop not in ("auto", "python", "compiled"):
        raise ConfigError(f"loop: unknown {loop!r}; use 'auto', 'python' or 'compiled'")
    xrc, dxrc = x_ref, dx_ref  # the reference the controller gets
    if lat is not None:
        from omnihinf.sim.latency import LatencyRuntime

        model = getattr(controller, "lin_model", None) or getattr(controller, "model", None)
        if model is None:
            model = getattr(estimator, "model", None) or getattr(plant, "model", None)
        rt = LatencyRuntime(lat, dt, model, seed)
        if lat.horizon > 0:
            xrc, dxrc = reference.sample(t + lat.horizon)
    if loop != "python" and fr is None:
        from omnihinf.sim.loop import compiled_loop

        fast = compiled_loop(
            reference,
            controller,
            plant,
            dt,
            K,
            x_ref,
            x,
            sensor,
            estimator,
            limit,
            dist,
            rng,
            progress,
            latency=lat,
            x_ref_ctrl=xrc,
            jitter_rng=None if rt is None else rt.rng,
        )
        if fast is not None:
            X, Xh, U, Uc, Y, T, x = fast
    if fast is None and loop == "compiled":
        raise ConfigError(
            "loop: 'compiled' needs the analytic plant and H-infinity "
            "controller on the C core (see omnihinf.sim.loop.compiled_loop)"
        )
    for k in range(K if fast is None else 0):
        X[k] = x
        xs = x if rt is None else rt.sensed(k, x)
        if sensor is not None:
            Y[k] = y_k = sensor.measure(xs)
            if fr is not None:
                y_k = fr.measure(y_k)
                Y[k] = np.where(np.isfinite(y_k), y_k, np.nan)
        if estimator is None:
            x_hat = x
        elif rt is not None and lat.age > 0:
            x_hat = estimator.update(Y[k], age=lat.age)  # type: ignore[call-arg]  # a filter of omnihinf.estimation
        else:
            x_hat = estimator.update(y_k if fr is not None else Y[k])
        if fr is not None:
            fr.before_control(t[k])
        x_c = x_hat if rt is None or lat.horizon <= 0 else rt.ahead(k, x_hat)
        t0 = perf()
        u_cmd = controller.step(t[k], x_c, xrc[k], dxrc[k])
        T[k] = perf() - t0
        u = u_cmd
        if fr is not None:
            u = fr.act.limit(u_cmd, limit)
            if np.any(u != u_cmd):
                controller.applied(u)
        elif limit is not None:
            u = np.clip(u_cmd, -limit, limit)
            if np.any(u != u_cmd):
                controller.applied(u)
        u_ctrl = u
        if fr is not None:
            u = fr.act.wheels(t[k], u)
        Xh[k], Uc[k], U[k] = x_hat, u_cmd, u
        u_f = u if fr is None or faults.fault_aware else u_ctrl
        if rt is not None:
            u_f = rt.commanded(k, u_f)
        if estimator is not None:
            estimator.predict(u_f)
        if dist is not None:
            plant.set_disturbance(dist * rng.standard_normal(3))  # type: ignore[attr-defined]  # checked above
        h = dt if fr is None else fr.period()
        if rt is None:
            x = plant.advance(u, h)
        else:
            x = rt.advance(plant, h if lat.jitter == 0 else rt.period())
        if not np.all(np.isfinite(x)):
            raise SimulationError(
                f"simulation diverged at t = {t[k]:.3f} s (state not finite)", t=float(t[k])
            )
        if progress is not None and (k % 1000 == 0 or k == K - 1):
            progress(k + 1, K)
    info = {
        "reference": reference.name,
        "controller": getattr(controller, "name", type(controller).__name__),
        "plant": getattr(plant, "name", type(plant).__name__),
        "estimator": getattr(estimator, "name", "none"),
        "dt": dt,
        "duration": duration,
        "seed": seed,
        "loop": "python" if fast is None else "compiled",
    }
    stats = getattr(controller, "stats", None)
    if stats is not None:
        info["controller_fallbacks"] = int(getattr(stats, "fallbacks", 0))
    if fr is not None:
        info["faults"] = fr.counts()
    if lat is not None:
        info["latency"] = _latency_info(lat, estimator)
    rating = getattr(getattr(plant, "params", None), "u_max", np.inf)
    u_max = limit if limit is not None else rating
    return SimResult(t, X, x_ref, dx_ref, Xh, U, Uc, Y, T, x.copy(), dt, float(u_max), info)


def _limit(value, plant) -> float | None:
    """The actuator limit of a run in N m (``None``: none), see :func:`simulate`."""
    if value is None:
        value = getattr(plant, "u_limit", None)
        if value is None:
            return None
    if value is False:
        return None
    if value is True:
        raise ConfigError("actuator_limit: True is not a torque; give N m, or False for none")
    try:
        v = float(value)
    except (TypeError, ValueError):
        raise ConfigError(
            f"actuator_limit: expected a torque in N m, False or None, got {value!r}"
        ) from None
    if not v > 0:
        raise ConfigError(f"actuator_limit: must be > 0 N m (False: no limit), got {v}")
    return None if np.isinf(v) else v


def _latency(latency, dt: float, duration: float, estimator, faults):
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


def _latency_info(lat, estimator) -> dict:
    """``info["latency"]``: the settings and the estimator's late-measurement counts."""
    out = lat.as_dict()
    st = getattr(estimator, "stats", None)
    for name in ("late_updates", "dropped_old", "dropped_order", "skipped_updates"):
        if st is not None and hasattr(st, name):
            out[name] = int(getattr(st, name))
    return out
