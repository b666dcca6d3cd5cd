r"""Plausibility of a reference for a robot, before a run.

A reference whose speed, yaw rate or acceleration is far beyond anything the robot can do
is almost always a units mistake (heading in degrees wrapping at +-180, positions in mm,
time in ms), and running it only produces a spinning, saturated robot. :func:`check_reference`
refuses such references with a :class:`ReferenceError` naming the row (CSV paths: the
file's row numbering, header = row 1) or the time, and the likely cause.

Bounds (:class:`ReferenceBounds`, defaults)
-------------------------------------------
* speed ``|v| <= 5 m/s`` and yaw rate ``|omega| <= 2 pi rad/s`` (one turn per second):
  about three times what research and service omni bases reach (a heading in degrees
  turns 57 times faster than meant, so even a slow sway of 0.2 rad/s breaks the bound);
* linear acceleration ``|a| <= 3 a_u`` and yaw acceleration ``|alpha| <= 3 alpha_u``, where
  ``a_u = 2 (I / r) u_max / M`` (two wheels push along each body axis) and ``alpha_u = 4 d
  (I / r) u_max / J`` are the accelerations the motors' torque limit gives without
  friction (default robot: 12 m/s^2 and 137 rad/s^2). A reference up to three times
  beyond the torque limit is still accepted (saturation studies).

A CSV heading that jumps by more than 300 between rows (a heading in degrees wrapping at
+-180) is refused as well. For a CSV path the bounds apply to the finite differences
between consecutive rows (velocity between two rows, acceleration between two such
velocities); for other references to the sampled velocities and accelerations (every
10 ms).

:func:`start_mismatch` describes a reference that does not start at rest (or at a given
initial pose) and :func:`start_cost` measures the peak torque the start cost in a run.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from omnihinf._validation import as_positive
from omnihinf.errors import ConfigError
from omnihinf.model.params import RobotParams, plausibility

#: Factor on the torque-limited accelerations of the default bounds.
ACCEL_FACTOR = 3.0
#: Sample spacing (s) of references that are not CSV rows.
SAMPLE_DT = 0.01
#: Start window (s) of :func:`start_cost`.
START_WINDOW = 1.0


class ReferenceError(ConfigError):
    """A reference is beyond the plausibility bounds of the robot."""


class ImplausibleRobotError(ReferenceError):
    """The robot's own parameters are implausible (a unit mistake), not the reference.

    Raised by :func:`check_reference` in place of a bound violation when
    :func:`omnihinf.model.params.plausibility` finds the robot itself implausible: the
    bounds are derived from the robot, so they say nothing about the reference then.
    """


def torque_limited_accel(params: RobotParams) -> tuple[float, float]:
    """``(a_u, alpha_u)``: acceleration at the torque limit.

    ``(a_u, alpha_u)``: linear (m/s^2) and yaw (rad/s^2) acceleration at the torque limit without
    friction (module docstring).
    """
    k = params.I / params.r
    return 2.0 * k * params.u_max / params.M, 4.0 * params.d * k * params.u_max / params.J


@dataclass(frozen=True)
class ReferenceBounds:
    """Largest plausible reference speed, yaw rate and accelerations.

    Largest plausible reference speed (m/s), yaw rate (rad/s), acceleration (m/s^2) and yaw
    acceleration (rad/s^2).
    """

    speed: float = 5.0
    yaw_rate: float = 2.0 * math.pi
    accel: float = 36.0
    yaw_accel: float = 411.0

    def __post_init__(self) -> None:
        for name in ("speed", "yaw_rate", "accel", "yaw_accel"):
            object.__setattr__(self, name, as_positive(getattr(self, name), f"bounds.{name}"))

    @classmethod
    def for_robot(cls, params: RobotParams | None = None, **overrides: float) -> ReferenceBounds:
        """The default bounds of a robot (module docstring), some fields overridden."""
        a, alpha = torque_limited_accel(params if params is not None else RobotParams())
        base = {"accel": ACCEL_FACTOR * a, "yaw_accel": ACCEL_FACTOR * alpha}
        base.update({k: v for k, v in overrides.items() if v is not None})
        return cls(**base)

    @classmethod
    def parse(cls, text: str, params: RobotParams | None = None) -> ReferenceBounds:
        """``"SPEED,YAW_RATE,ACCEL,YAW_ACCEL"``; an empty field keeps the default."""
        parts = [p.strip() for p in str(text).split(",")]
        if len(parts) != 4:
            raise ConfigError(
                f"reference limits: expected four values SPEED,YAW_RATE,ACCEL,"
                f"YAW_ACCEL (m/s, rad/s, m/s^2, rad/s^2), got {text!r}"
            )
        vals = {}
        for name, p in zip(("speed", "yaw_rate", "accel", "yaw_accel"), parts):
            if p:
                try:
                    vals[name] = float(p)
                except ValueError:
                    raise ConfigError(f"reference limits: {name} {p!r} is not a number") from None
        return cls.for_robot(params, **vals)


def _kinematics(ref):
    """``(t, where, speed, yaw_rate, accel, yaw_accel, is_rows)``.

    ``where[i]`` labels sample ``i`` (CSV: row number).
    """
    rows = getattr(ref, "rows", None)
    if rows is not None and len(rows) >= 3:
        t, p = rows[:, 0], rows[:, 1:4]
        dt = np.diff(t)
        v = np.diff(p, axis=0) / dt[:, None]  # between rows i, i+1
        tm = 0.5 * (t[1:] + t[:-1])
        acc = np.diff(v, axis=0) / np.diff(tm)[:, None]  # at row i+1
        # velocity i (rows i, i+1) is reported at row i+1, acceleration i at row i+1 too;
        # data row j (0-based) is the file's row j + 2
        speed = np.hypot(v[:, 0], v[:, 1])
        w = np.abs(v[:, 2])
        a = np.hypot(acc[:, 0], acc[:, 1])
        alpha = np.abs(acc[:, 2])
        return (
            t[1:],
            np.arange(len(v)) + 3,
            speed,
            w,
            t[1:-1],
            np.arange(len(acc)) + 3,
            a,
            alpha,
            True,
        )
    t = np.arange(0.0, ref.duration + 0.5 * SAMPLE_DT, SAMPLE_DT)
    x, dx = ref.sample(t)
    speed = np.hypot(x[:, 1], x[:, 3])
    w = np.abs(x[:, 5])
    a = np.hypot(dx[:, 1], dx[:, 3])
    alpha = np.abs(dx[:, 5])
    return t, None, speed, w, t, None, a, alpha, False


def _cause(ref, quantity: str) -> str:
    """The likely cause of a bound violation."""
    th = getattr(ref, "theta_given", None)
    rows = getattr(ref, "rows", None)
    if quantity in ("yaw rate", "yaw acceleration") and th is not None:
        top = float(np.max(np.abs(th)))
        if top > 2 * math.pi + 0.1:
            return f"heading in degrees? (theta reaches {top:.4g}; the column must be in radians)"
        return "a jump in theta between rows? (theta must be in radians)"
    if rows is not None:
        top = float(np.max(np.abs(rows[:, 1:3])))
        if top > 100.0:
            return f"positions in mm or cm? (x, y reach {top:.4g}; they must be in metres)"
        return "a jump in x or y between rows, or t not in seconds? (columns: t in s, x and y in m)"
    return "the reference is faster than this robot can follow"


def check_reference(
    ref, params: RobotParams | None = None, bounds: ReferenceBounds | None = None
) -> None:
    """Raise :class:`ReferenceError` when ``ref`` exceeds the plausible bounds.

    Raise :class:`ReferenceError` when ``ref`` exceeds ``bounds`` (default
    :meth:`ReferenceBounds.for_robot` of ``params``), naming the first offending row (CSV) or time,
    the value, the bound and the likely cause. When the robot itself is implausible
    (:func:`omnihinf.model.params.plausibility`: ``M = 14000`` reads as grams) the bounds
    derived from it are meaningless and :class:`ImplausibleRobotError` names the robot's
    parameter instead.
    """
    bounds = bounds if bounds is not None else ReferenceBounds.for_robot(params)
    t1, r1, speed, w, t2, r2, a, alpha, is_rows = _kinematics(ref)
    th = getattr(ref, "theta_given", None)
    if th is not None and th.size > 1:
        jump = np.flatnonzero(np.abs(np.diff(th)) > 300.0)
        if jump.size:
            i = int(jump[0])
            raise ReferenceError(
                f"path {getattr(ref, 'name', 'reference')!r}: row {i + 3} (t = "
                f"{ref.rows[i + 1, 0]:.6g} s): theta jumps by {th[i + 1] - th[i]:.4g}; "
                "heading in degrees wrapping at +-180? (the column must be in radians)"
            )
    checks = (
        ("speed", speed, bounds.speed, "m/s", t1, r1),
        ("yaw rate", w, bounds.yaw_rate, "rad/s", t1, r1),
        ("acceleration", a, bounds.accel, "m/s^2", t2, r2),
        ("yaw acceleration", alpha, bounds.yaw_accel, "rad/s^2", t2, r2),
    )
    for name, vals, lim, unit, tt, rr in checks:
        bad = np.flatnonzero(vals > lim)
        if bad.size == 0:
            continue
        i = int(bad[0])
        robot = plausibility(params if params is not None else RobotParams())
        if robot:  # the bounds come from the robot: blame the robot first
            raise ImplausibleRobotError(
                f"{robot[0]} (the reference's {name} then looks beyond what this robot can "
                "follow; fix the robot first)"
            )
        where = f"row {int(rr[i])} (t = {tt[i]:.6g} s)" if rr is not None else f"t = {tt[i]:.6g} s"
        between = " between rows" if is_rows else ""
        raise ReferenceError(
            f"path {getattr(ref, 'name', 'reference')!r}: {where}: {name}{between} "
            f"{vals[i]:.4g} {unit} is beyond the plausible {lim:.4g} {unit} for this robot; "
            f"{_cause(ref, name)}"
        )


def start_mismatch(ref, x0=None, tol: float = 1e-3) -> str | None:
    """Describe how the run's start differs from the reference at ``t = 0``, or ``None``.

    The robot starts at ``x0`` (default: at rest on the reference's initial pose, as
    :func:`omnihinf.sim.simulate.simulate` does). Differences above ``tol`` (m, rad, m/s,
    rad/s) are reported.
    """
    xr, _ = ref.sample(0.0)
    x0 = ref.initial_state() if x0 is None else np.asarray(x0, dtype=float)
    parts = []
    dpos = math.hypot(xr[0] - x0[0], xr[2] - x0[2])
    dth = abs(math.remainder(xr[4] - x0[4], 2 * math.pi))
    if dpos > tol or dth > tol:
        parts.append(f"{dpos:.3g} m and {dth:.3g} rad away from the robot's pose")
    dv = math.hypot(xr[1] - x0[1], xr[3] - x0[3])
    dw = abs(xr[5] - x0[5])
    if dv > tol or dw > tol:
        parts.append(
            f"moving at {dv:.3g} m/s and {dw:.3g} rad/s while the robot is at rest"
            if not np.any(x0[1::2])
            else f"{dv:.3g} m/s and {dw:.3g} rad/s off the robot's velocity"
        )
    return "; ".join(parts) or None


def start_cost(res, window: float = START_WINDOW) -> tuple[float, float]:
    """``(peak_start, peak_rest)``: the peak commanded torque at the start and after.

    Largest commanded |torque| (N m) in the first ``window`` seconds of a run and after it (``nan``
    when the run is shorter).
    """
    start = res.t < window
    u = np.abs(res.u_cmd)
    p0 = float(u[start].max()) if start.any() else float("nan")
    p1 = float(u[~start].max()) if (~start).any() else float("nan")
    return p0, p1
