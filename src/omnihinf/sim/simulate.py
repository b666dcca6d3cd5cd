"""Closed-loop simulation: reference -> controller -> plant -> sensor -> estimator.

Zero-order-hold control at period ``dt``; the plant advances between samples (RK4
with substeps, or an adaptive solver). One row is logged per control step ``k``:
the state ``x_k`` at ``t_k = k dt``, the reference, the state the controller used
(``x_hat``), and the torques ``u_k`` actually applied over ``[t_k, t_k + dt)``.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from omnihinf._validation import as_array, as_positive
from omnihinf.errors import ConfigError, SimulationError
from omnihinf.protocols import Controller, Estimator, Plant
from omnihinf.sim.references import Reference
from omnihinf.sim.stepper import Stepper, check_latency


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
        Both give the same results (``tests/sim/test_batch.py``); ``info["loop"]`` says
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
    if loop not in ("auto", "python", "compiled"):
        raise ConfigError(f"loop: unknown {loop!r}; use 'auto', 'python' or 'compiled'")
    t = np.arange(K) * dt
    x_ref, dx_ref = reference.sample(t)
    x0 = reference.initial_state() if x0 is None else as_array(x0, "x0", (6,))
    limit = _limit(actuator_limit, plant)
    stepper = Stepper(
        plant,
        dt,
        controller,
        sensor,
        estimator,
        limit=limit,
        disturbance_std=disturbance_std,
        seed=seed,
        faults=faults,
        latency=check_latency(latency, dt, duration, estimator, faults),
    )
    x = stepper.reset(x0)
    xrc, dxrc = x_ref, dx_ref  # the reference the controller gets
    if stepper.horizon > 0:
        xrc, dxrc = reference.sample(t + stepper.horizon)
    fast = None
    if loop != "python" and faults is None:
        fast = _compiled(reference, stepper, K, x_ref, x, xrc, progress)
    if fast is None and loop == "compiled":
        raise ConfigError(
            "loop: 'compiled' needs the analytic plant and H-infinity "
            "controller on the C core (see omnihinf.sim.loop.compiled_loop)"
        )
    if fast is None:
        X, Xh, U, Uc, Y, T, x = _python_loop(stepper, K, x, xrc, dxrc, progress)
    else:
        X, Xh, U, Uc, Y, T, x = fast
    info = _info(stepper, reference, duration, "python" if fast is None else "compiled")
    rating = getattr(getattr(plant, "params", None), "u_max", np.inf)
    u_max = limit if limit is not None else rating
    return SimResult(t, X, x_ref, dx_ref, Xh, U, Uc, Y, T, x.copy(), dt, float(u_max), info)


def _python_loop(stepper: Stepper, K: int, x, xrc, dxrc, progress):
    """The Python loop: ``K`` periods of ``stepper``; the logged arrays and final state."""
    X = np.empty((K, 6))
    Xh = np.empty((K, 6))
    U = np.empty((K, 4))
    Uc = np.empty((K, 4))
    Y = np.full((K, 3), np.nan)
    T = np.empty(K)
    for k in range(K):
        X[k] = x
        rec = stepper.step(k, x, xrc[k], dxrc[k])
        if rec.y is not None:
            Y[k] = np.where(np.isfinite(rec.y), rec.y, np.nan)
        Xh[k], Uc[k], U[k], T[k] = rec.x_hat, rec.u_cmd, rec.u, rec.step_time
        x = rec.x
        if not np.all(np.isfinite(x)):
            tk = k * stepper.dt
            raise SimulationError(f"simulation diverged at t = {tk:.3f} s (state not finite)", t=tk)
        if progress is not None and (k % 1000 == 0 or k == K - 1):
            progress(k + 1, K)
    return X, Xh, U, Uc, Y, T, x


def _compiled(reference, st: Stepper, K: int, x_ref, x, xrc, progress):
    """The compiled whole loop of ``st``'s set-up, or ``None`` where it cannot run it."""
    from omnihinf.sim.loop import compiled_loop

    rt = st.latency
    return compiled_loop(
        reference,
        st.controller,
        st.plant,
        st.dt,
        K,
        x_ref,
        x,
        st.sensor,
        st.estimator,
        st.actuators.limit,
        st.dist,
        st.rng,
        progress,
        latency=None if rt is None else rt.cfg,
        x_ref_ctrl=xrc,
        jitter_rng=None if rt is None else rt.rng,
    )


def _info(st: Stepper, reference, duration: float, loop: str) -> dict:
    """``SimResult.info`` of a run of ``st``."""
    controller, estimator = st.controller, st.estimator
    info = {
        "reference": reference.name,
        "controller": getattr(controller, "name", type(controller).__name__),
        "plant": getattr(st.plant, "name", type(st.plant).__name__),
        "estimator": getattr(estimator, "name", "none"),
        "dt": st.dt,
        "duration": duration,
        "seed": st.seed,
        "loop": loop,
    }
    stats = getattr(controller, "stats", None)
    if stats is not None:
        info["controller_fallbacks"] = int(getattr(stats, "fallbacks", 0))
    if st.faults is not None:
        info["faults"] = st.faults.counts()
    if st.latency is not None:
        info["latency"] = _latency_info(st.latency.cfg, estimator)
    return info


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


def _latency_info(lat, estimator) -> dict:
    """``info["latency"]``: the settings and the estimator's late-measurement counts."""
    out = lat.as_dict()
    st = getattr(estimator, "stats", None)
    for name in ("late_updates", "dropped_old", "dropped_order", "skipped_updates"):
        if st is not None and hasattr(st, name):
            out[name] = int(getattr(st, name))
    return out
