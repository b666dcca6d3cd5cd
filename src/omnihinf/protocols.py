"""The contract of the closed loop: :class:`Controller`, :class:`Estimator`, :class:`Plant`.

:func:`omnihinf.sim.simulate.simulate` calls only the methods below, once per control
period ``dt`` (zero-order hold)::

    x = plant.reset(x0)                    # (6,) state [x, xdot, y, ydot, theta, thetadot]
    controller.reset()
    estimator.reset(x)                     # optional
    for k in range(K):
        x_hat = estimator.update(y_k)      # (6,) posterior; y_k (3,) = [x, y, theta] + noise
        u = controller.step(t_k, x_hat, x_ref_k, dx_ref_k)   # (4,) motor torques, N m
        controller.applied(u_clipped)      # only when the actuator limit changed u
        estimator.predict(u)               # (6,) prior of the next period
        x = plant.advance(u, dt)           # hold u for dt seconds; (6,) new state

Every object has a ``name`` (a ``str``, recorded in the run's ``info``). Arrays are
float64; every returned array is a new array (the loop keeps them), never a view of
the object's internal state.

Optional capabilities
---------------------
An object may declare more; :func:`~omnihinf.sim.simulate.simulate` uses a capability
when it is there and never tests an object's type.

Controller
    ``core_buffer``: the compiled core's controller struct
    (:class:`omnihinf.core.CtrlBuffer`) or ``None``; with a plant's ``core_model`` it
    selects the compiled loop (:func:`omnihinf.sim.loop.compiled_loop`).
    ``stats.fallbacks``: a count of fallback steps, reported in ``info``.
Estimator
    ``core_filter()``: the core's filter struct or ``None`` (the compiled loop).
Plant
    ``u_limit``: the actuator limit in N m (``None``: none) that ``simulate`` applies
    when it is not given ``actuator_limit``.
    ``set_disturbance(force)``: hold a body force ``(Fx, Fy, Tz)`` (N, N, N m,
    inertial frame; ``None`` clears it) over the following ``advance`` calls; needed
    by ``simulate(..., disturbance_std=...)``, which refuses a plant without it.
    ``params``: the plant's :class:`~omnihinf.model.params.RobotParams` (its torque
    rating ``u_max`` is reported as ``SimResult.u_max`` when no limit applies).
    ``core_model``: the core's model block or ``None`` (the compiled loop; such a plant
    also has ``substeps``, ``x`` and ``disturbance``, see
    :class:`~omnihinf.sim.plants.AnalyticPlant`).

A new controller, estimator or plant needs only the methods of its protocol; run
:func:`check_controller`, :func:`check_estimator` or :func:`check_plant` on it (as
Gymnasium's ``check_env``): each exercises the object and raises
:class:`~omnihinf.errors.ConfigError` naming what is wrong and how to fix it, and warns
(:class:`ContractWarning`) about softer issues.
"""

from __future__ import annotations

import warnings
from typing import Protocol, runtime_checkable

import numpy as np

from omnihinf.errors import ConfigError

__all__ = [
    "ContractWarning",
    "Controller",
    "Estimator",
    "Plant",
    "check_controller",
    "check_estimator",
    "check_plant",
]


@runtime_checkable
class Controller(Protocol):
    """Structural type of a controller (see the module docstring)."""

    name: str

    def reset(self) -> None:
        """Forget every internal state (integrators, warm starts, last input)."""

    def step(
        self, t: float, x_hat: np.ndarray, x_ref: np.ndarray, dx_ref: np.ndarray | None = None
    ) -> np.ndarray:
        """Motor torques (4,) N m for the state ``x_hat`` (6,) at time ``t`` s.

        ``x_ref`` (6,) is the reference state and ``dx_ref`` (6,) its time derivative.
        """

    def applied(self, u: np.ndarray) -> None:
        """Be told the torques (4,) the actuators really applied (after a limit)."""


@runtime_checkable
class Estimator(Protocol):
    """Structural type of a state estimator (see the module docstring)."""

    name: str

    def reset(self, x0: np.ndarray) -> None:
        """Start at the state ``x0`` (6,)."""

    def update(self, y: np.ndarray | None) -> np.ndarray:
        """Measurement update with ``y`` (3,) (``None`` or NaN: none); returns (6,)."""

    def predict(self, u: np.ndarray) -> np.ndarray:
        """Time update over one period with ``u`` (4,) held; returns the prior (6,)."""


@runtime_checkable
class Plant(Protocol):
    """Structural type of a plant (see the module docstring)."""

    name: str

    def reset(self, x0: np.ndarray) -> np.ndarray:
        """Put the plant at the state ``x0`` (6,); returns the state (6,)."""

    def advance(self, u: np.ndarray, dt: float) -> np.ndarray:
        """Hold the torques ``u`` (4,) N m for ``dt`` s; returns the new state (6,)."""


class ContractWarning(UserWarning):
    """A soft issue found by a ``check_*`` function (the object still runs)."""


# ----------------------------------------------------------------- helpers
def _members(obj, role: str, methods: tuple[str, ...], protocol: str) -> None:
    for m in methods:
        if not callable(getattr(obj, m, None)):
            raise ConfigError(
                f"{role}: missing method {m!r}; define {m}() as omnihinf.{protocol} describes"
            )
    name = getattr(obj, "name", None)
    if name is None:
        raise ConfigError(f"{role}.name: missing; set a str attribute name (e.g. 'mine')")
    if not isinstance(name, str):
        raise ConfigError(f"{role}.name: must be a str, got {type(name).__name__}")
    if not name:
        warnings.warn(f"{role}.name: is empty; runs record it", ContractWarning, stacklevel=3)


def _fmt(a) -> str:
    """An array on one line (messages are one line)."""
    return np.array2string(
        np.asarray(a, dtype=float), precision=6, max_line_width=10**9, separator=", "
    )


def _out(value, what: str, n: int) -> np.ndarray:
    """Check one returned array: numeric, shape ``(n,)``, finite."""
    if value is None:
        raise ConfigError(f"{what}: returned None; return a float array of shape ({n},)")
    try:
        arr = np.asarray(value, dtype=float)
    except (TypeError, ValueError):
        raise ConfigError(
            f"{what}: returned {type(value).__name__}, not numbers; "
            f"return a float array of shape ({n},)"
        ) from None
    if arr.shape != (n,):
        raise ConfigError(f"{what}: must return shape ({n},), got {arr.shape}")
    if not np.all(np.isfinite(arr)):
        raise ConfigError(f"{what}: returned NaN or infinity ({_fmt(arr)}); return finite values")
    if not isinstance(value, np.ndarray) or value.dtype != np.float64:
        kind = type(value).__name__ if not isinstance(value, np.ndarray) else str(value.dtype)
        warnings.warn(
            f"{what}: returned {kind}; return a float64 numpy array",
            ContractWarning,
            stacklevel=3,
        )
    return arr


def _fresh(value, others, what: str) -> None:
    """Raise when a returned array shares memory with an earlier one or an input."""
    if not isinstance(value, np.ndarray):
        return
    for o in others:
        if isinstance(o, np.ndarray) and np.shares_memory(value, o):
            raise ConfigError(
                f"{what}: returns a view of an array it returned or was given before "
                "(the loop keeps every result); return a copy, e.g. x.copy()"
            )


class _Kept:
    """Every array a checker was given back, with a copy taken when it was returned."""

    def __init__(self) -> None:
        self.items: list[tuple[str, object, np.ndarray]] = []

    def add(self, what: str, value) -> None:
        self.items.append((what, value, np.array(value, dtype=float)))

    def check(self) -> None:
        for what, value, snap in self.items:
            if not np.array_equal(np.asarray(value, dtype=float), snap, equal_nan=True):
                raise ConfigError(
                    f"{what}: an array it returned changed on a later call (a view of its "
                    "internal state); return a copy, e.g. x.copy()"
                )


def _untouched(before: np.ndarray, after: np.ndarray, what: str) -> None:
    if not np.array_equal(before, after, equal_nan=True):
        raise ConfigError(f"{what}: modified its argument in place; work on a copy")


def _same(a: list[np.ndarray], b: list[np.ndarray], what: str, fix: str) -> None:
    for k, (u, v) in enumerate(zip(a, b, strict=True)):
        if not np.allclose(u, v, rtol=1e-9, atol=1e-12):
            raise ConfigError(
                f"{what}: call {k + 1} after reset gave {_fmt(v)}, the first run {_fmt(u)}; {fix}"
            )


# ----------------------------------------------------------------- checkers
def check_controller(controller, n_trials: int = 5, seed: int = 0) -> None:
    """Check that a controller follows :class:`Controller` (in the way of ``check_env``).

    Calls ``reset``, then ``step`` on ``n_trials`` seeded random states near rest and
    ``applied`` with each result, twice, and checks: the members and ``name`` exist;
    ``step`` returns a finite float array of shape ``(4,)``, a new array each call,
    and leaves its arguments unchanged; after ``reset`` the same calls give the same
    torques. The controller is left reset.

    Parameters
    ----------
    controller : object
        The object to check.
    n_trials : int
        Calls of ``step`` per run.
    seed : int
        Seed of the random states.

    Raises
    ------
    ConfigError
        Naming the member that is wrong and how to fix it.

    Warns
    -----
    ContractWarning
        Softer issues (an empty name, a result that is not a float64 array).
    """
    _members(controller, "controller", ("reset", "step", "applied"), "Controller")
    rng = np.random.default_rng(seed)
    states = [rng.normal(scale=0.05, size=6) for _ in range(n_trials)]
    refs = [rng.normal(scale=0.05, size=6) for _ in range(n_trials)]
    dref = np.zeros(6)
    runs = []
    kept = _Kept()
    for _ in range(2):
        controller.reset()
        outs: list[np.ndarray] = []
        for k in range(n_trials):
            x, r = states[k].copy(), refs[k].copy()
            u = controller.step(0.001 * k, x, r, dref.copy())
            _untouched(states[k], x, "controller.step (x_hat)")
            _untouched(refs[k], r, "controller.step (x_ref)")
            arr = _out(u, "controller.step", 4)
            _fresh(u, outs + [x, r], "controller.step")
            kept.add("controller.step", u)
            outs.append(u)
            controller.applied(arr.copy())
        runs.append([np.array(u, dtype=float) for u in outs])
    kept.check()
    _same(
        runs[0],
        runs[1],
        "controller.reset",
        "reset() must clear every internal state (integrators, warm starts, last input)",
    )
    controller.reset()


def check_estimator(estimator, n_trials: int = 5, seed: int = 0) -> None:
    """Check that an estimator follows :class:`Estimator` (in the way of ``check_env``).

    Calls ``reset(x0)``, then ``update(y)`` and ``predict(u)`` ``n_trials`` times with
    seeded measurements near ``x0`` and small torques, twice, and checks: the members
    and ``name`` exist; ``update`` and ``predict`` return finite float arrays of shape
    ``(6,)``, new arrays each call, and leave their arguments unchanged; after
    ``reset(x0)`` the same calls give the same estimates. It also tries ``update(None)``
    and ``update`` with NaN (no measurement, as with measurement faults) and warns when
    they fail. The estimator is left reset at ``x0``.

    Parameters
    ----------
    estimator : object
        The object to check.
    n_trials : int
        Update/predict pairs per run.
    seed : int
        Seed of the random measurements.

    Raises
    ------
    ConfigError
        Naming the member that is wrong and how to fix it.

    Warns
    -----
    ContractWarning
        Softer issues (no-measurement updates refused, a result that is not float64).
    """
    _members(estimator, "estimator", ("reset", "update", "predict"), "Estimator")
    rng = np.random.default_rng(seed)
    x0 = rng.normal(scale=0.05, size=6)
    ys = [x0[[0, 2, 4]] + rng.normal(scale=1e-3, size=3) for _ in range(n_trials)]
    us = [rng.normal(scale=0.05, size=4) for _ in range(n_trials)]
    runs = []
    kept = _Kept()
    for _ in range(2):
        x0c = x0.copy()
        estimator.reset(x0c)
        _untouched(x0, x0c, "estimator.reset (x0)")
        outs: list[np.ndarray] = []
        given: list[np.ndarray] = [x0c]
        for k in range(n_trials):
            y, u = ys[k].copy(), us[k].copy()
            xp = estimator.update(y)
            _untouched(ys[k], y, "estimator.update (y)")
            _out(xp, "estimator.update", 6)
            _fresh(xp, outs + given + [y], "estimator.update")
            kept.add("estimator.update", xp)
            outs.append(xp)
            xq = estimator.predict(u)
            _untouched(us[k], u, "estimator.predict (u)")
            _out(xq, "estimator.predict", 6)
            _fresh(xq, outs + given + [u], "estimator.predict")
            kept.add("estimator.predict", xq)
            outs.append(xq)
            given += [y, u]
        runs.append([np.array(v, dtype=float) for v in outs])
    kept.check()
    _same(
        runs[0],
        runs[1],
        "estimator.reset",
        "reset(x0) must restore every internal state (estimate, covariance, counters)",
    )
    for y, label in ((None, "None"), (np.full(3, np.nan), "NaN")):
        estimator.reset(x0.copy())
        try:
            _out(estimator.update(y), "estimator.update", 6)
        except Exception as exc:  # noqa: BLE001 - reported, not raised: a soft issue
            warnings.warn(
                f"estimator.update: fails for y = {label} (no measurement: {exc}); accept "
                "None and NaN and return the prior to run with measurement faults",
                ContractWarning,
                stacklevel=2,
            )
    estimator.reset(x0.copy())


def check_plant(plant, dt: float = 1e-3, n_trials: int = 5, seed: int = 0) -> None:
    """Check that a plant follows :class:`Plant` (in the way of ``check_env``).

    Calls ``reset(x0)`` at a seeded state near rest, then ``advance(u, dt)``
    ``n_trials`` times with held seeded torques, twice, and checks: the members and
    ``name`` exist; ``reset`` and ``advance`` return finite float arrays of shape
    ``(6,)``, new arrays each call, and leave their arguments unchanged; after
    ``reset(x0)`` the same calls give the same states; ``advance`` integrates over
    ``dt`` (one ``advance(u, 2 dt)`` agrees with two ``advance(u, dt)``); the optional
    capabilities ``u_limit`` and ``set_disturbance`` are well formed. Warns when
    ``reset(x0)`` does not return ``x0`` or the state does not move under torque. The
    plant is left reset at rest.

    Parameters
    ----------
    plant : object
        The object to check.
    dt : float
        Control period of the check, s.
    n_trials : int
        ``advance`` calls per run.
    seed : int
        Seed of the state and torques.

    Raises
    ------
    ConfigError
        Naming the member that is wrong and how to fix it.

    Warns
    -----
    ContractWarning
        Softer issues.
    """
    _members(plant, "plant", ("reset", "advance"), "Plant")
    lim = getattr(plant, "u_limit", None)
    if lim is not None and not (
        isinstance(lim, (int, float, np.floating, np.integer)) and float(lim) > 0
    ):
        raise ConfigError(
            f"plant.u_limit: must be a torque > 0 in N m or None (no limit), got {lim!r}"
        )
    if hasattr(plant, "set_disturbance") and not callable(plant.set_disturbance):
        raise ConfigError("plant.set_disturbance: must be a method set_disturbance(force)")
    scale = 0.1 * float(lim) if lim is not None and np.isfinite(float(lim)) else 0.05
    rng = np.random.default_rng(seed)
    x0 = np.zeros(6)
    x0[[1, 3, 5]] = rng.normal(scale=0.02, size=3)
    us = [rng.normal(scale=scale, size=4) for _ in range(n_trials)]
    runs = []
    kept = _Kept()
    for _ in range(2):
        x0c = x0.copy()
        xs = plant.reset(x0c)
        _untouched(x0, x0c, "plant.reset (x0)")
        _out(xs, "plant.reset", 6)
        _fresh(xs, [x0c], "plant.reset")
        outs = [xs]
        kept.add("plant.reset", xs)
        for k in range(n_trials):
            u = us[k].copy()
            x = plant.advance(u, dt)
            _untouched(us[k], u, "plant.advance (u)")
            _out(x, "plant.advance", 6)
            _fresh(x, outs + [x0c, u], "plant.advance")
            kept.add("plant.advance", x)
            outs.append(x)
        runs.append([np.array(v, dtype=float) for v in outs])
    kept.check()
    _same(
        runs[0],
        runs[1],
        "plant.reset",
        "reset(x0) must restore every internal state of the plant",
    )
    if not np.allclose(runs[0][0], x0, atol=1e-6):
        warnings.warn(
            f"plant.reset: returned {_fmt(runs[0][0])} for x0 = {_fmt(x0)}; "
            "return the state it starts at",
            ContractWarning,
            stacklevel=2,
        )
    # advance holds u over dt: one period of 2 dt against two of dt
    u = np.full(4, scale) * np.array([1.0, -1.0, 1.0, -1.0])
    plant.reset(x0.copy())
    one = np.array(plant.advance(u.copy(), 2.0 * dt), dtype=float)
    plant.reset(x0.copy())
    plant.advance(u.copy(), dt)
    two = np.array(plant.advance(u.copy(), dt), dtype=float)
    moved = float(np.max(np.abs(two - x0)))
    if moved == 0.0:
        warnings.warn(
            f"plant.advance: the state did not change under the torques {_fmt(u)} N m; "
            "does advance apply u?",
            ContractWarning,
            stacklevel=2,
        )
    elif float(np.max(np.abs(one - two))) > 0.05 * moved:
        raise ConfigError(
            f"plant.advance: advance(u, {2 * dt:g}) gives {_fmt(one)}, two advance(u, {dt:g}) "
            f"give {_fmt(two)}; advance must hold u for dt seconds (integrate over dt)"
        )
    plant.reset(np.zeros(6))
