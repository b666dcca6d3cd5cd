r"""Reference trajectories: six built-in paths, six setpoint sequences, CSV paths.

Every reference gives all six reference states consistently, the velocities being the
exact time derivatives of the positions, plus their derivative ``dx_ref`` (with the
accelerations) for feed-forward:

``sample(t) -> (x_ref, dx_ref)``, each of shape ``(6,)`` (or ``(len(t), 6)``).

Built-in paths (the paper's figures are lost, so these are our own; ``docs/paths.md``
has the picture). Each coordinate is ``c0 + c1 phi + sum a_k sin(w_k phi + b_k)`` of
a phase ``phi(t)`` whose rate ramps smoothly from 0 to ``omega0`` over ``t_ramp =
3 s`` (``dphi/dt = omega0 (3 s^2 - 2 s^3)``, ``s = t / t_ramp``), so every path starts
at rest with zero acceleration and the robot, starting at rest on the initial pose,
has no initial error.

=========  ===============================================  ==================
name       x(phi), y(phi), theta(phi)                        omega0 (rad/s)
=========  ===============================================  ==================
path1      circle R=1: sin phi, 1 - cos phi; 0.5 sin phi     0.4
path2      figure-eight: 1.2 sin phi, 0.6 sin 2phi; phi/4    0.35
path3      diagonal line with spin: 0.3 phi, 0.15 phi; 0.8 phi  1.0
path4      ellipse: 1.5 (cos phi - 1), 0.8 sin phi; phi      0.3
path5      lane changes: 0.4 phi, 0.5 sin 0.8phi; 0.3 sin 0.8phi  0.8
path6      Lissajous: sin phi, 0.8 sin 1.5phi; 0.2 phi - 0.6 sin 0.5phi  0.3
=========  ===============================================  ==================

Setpoint sequences hold a pose and move to the next by a minimum-jerk (quintic) blend
``s(tau) = 10 tau^3 - 15 tau^4 + 6 tau^5`` over ``2.5 s``.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path

import numpy as np
from scipy.interpolate import CubicSpline

from omnihinf._validation import as_positive
from omnihinf.errors import ConfigError
from omnihinf.io import read_csv_columns

DEFAULT_DURATION = 20.0


class Reference:
    """Base class: subclasses implement :meth:`pose` (positions and derivatives)."""

    name: str = "reference"
    duration: float = DEFAULT_DURATION

    def pose(self, t: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Return ``(p, dp, ddp)``, each ``(len(t), 3)`` for ``(x, y, theta)``."""
        raise NotImplementedError

    def sample(self, t):
        """Reference state and its derivative at time(s) ``t`` (s)."""
        t_arr = np.atleast_1d(np.asarray(t, dtype=float))
        p, dp, ddp = self.pose(t_arr)
        x = np.empty((t_arr.size, 6))
        dx = np.empty((t_arr.size, 6))
        x[:, 0::2], x[:, 1::2] = p, dp
        dx[:, 0::2], dx[:, 1::2] = dp, ddp
        if np.ndim(t) == 0:
            return x[0], dx[0]
        return x, dx

    def initial_state(self) -> np.ndarray:
        """Pose at ``t = 0`` with zero velocities (the robot starts at rest)."""
        x0, _ = self.sample(0.0)
        x0 = x0.copy()
        x0[1::2] = 0.0
        return x0


@dataclass(frozen=True)
class Harmonic:
    """``c0 + c1 phi + sum_k a_k sin(w_k phi + b_k)``."""

    c0: float = 0.0
    c1: float = 0.0
    terms: tuple[tuple[float, float, float], ...] = ()  # (a, w, b)

    def __call__(self, phi):
        """``(v, dv/dphi, d2v/dphi2)`` of the harmonic series at the phase(s) ``phi`` (rad)."""
        v, d1, d2 = self.c0 + self.c1 * phi, np.full_like(phi, self.c1), np.zeros_like(phi)
        for a, w, b in self.terms:
            arg = w * phi + b
            v = v + a * np.sin(arg)
            d1 = d1 + a * w * np.cos(arg)
            d2 = d2 - a * w * w * np.sin(arg)
        return v, d1, d2


class PhasePath(Reference):
    """A path ``(x, y, theta)(phi(t))`` with a smoothly ramped phase rate."""

    def __init__(
        self,
        name: str,
        x: Harmonic,
        y: Harmonic,
        th: Harmonic,
        omega0: float,
        t_ramp: float = 3.0,
        duration: float = DEFAULT_DURATION,
        description: str = "",
    ) -> None:
        self.name, self.coords = name, (x, y, th)
        self.omega0, self.t_ramp, self.duration = omega0, t_ramp, duration
        self.description = description

    def phase(self, t):
        """``(phi, dphi, ddphi)`` of the ramped phase."""
        w0, T = self.omega0, self.t_ramp
        s = np.clip(t / T, 0.0, 1.0)
        ramp = t < T
        phi = np.where(ramp, w0 * T * (s**3 - 0.5 * s**4), w0 * (t - 0.5 * T))
        dphi = w0 * (3 * s**2 - 2 * s**3)
        ddphi = np.where(ramp, w0 / T * (6 * s - 6 * s**2), 0.0)
        return phi, dphi, ddphi

    def pose(self, t):
        """``(p, dp, ddp)`` at times ``t`` (s), each ``(len(t), 3)`` for ``(x, y, theta)``.

        The chain rule on the ramped phase: ``dp = h'(phi) dphi`` and
        ``ddp = h''(phi) dphi^2 + h'(phi) ddphi``.
        """
        phi, dphi, ddphi = self.phase(t)
        p, dp, ddp = (np.empty((t.size, 3)) for _ in range(3))
        for i, h in enumerate(self.coords):
            v, d1, d2 = h(phi)
            p[:, i], dp[:, i], ddp[:, i] = v, d1 * dphi, d2 * dphi**2 + d1 * ddphi
        return p, dp, ddp


class SetpointSequence(Reference):
    """Hold each pose, move to the next with a quintic blend of ``t_move`` seconds."""

    def __init__(
        self,
        name: str,
        poses: Sequence[Sequence[float]],
        t_hold: float = 2.5,
        t_move: float = 2.5,
        description: str = "",
    ) -> None:
        self.name, self.description = name, description
        self.poses = np.asarray(poses, dtype=float)
        self.t_hold, self.t_move = t_hold, t_move
        self.duration = len(self.poses) * t_hold + (len(self.poses) - 1) * t_move

    def pose(self, t):
        """``(p, dp, ddp)`` at times ``t`` (s), each ``(len(t), 3)`` for ``(x, y, theta)``.

        Each move from pose ``a`` to ``b`` follows the quintic ``a + (b - a) s(tau)`` with
        ``s = 10 tau^3 - 15 tau^4 + 6 tau^5`` and ``tau = (t - t_start) / t_move``, zero
        velocity and acceleration at both ends.
        """
        seg = self.t_hold + self.t_move
        k = np.clip((t // seg).astype(int), 0, len(self.poses) - 1)
        tau = np.clip((t - k * seg - self.t_hold) / self.t_move, 0.0, 1.0)
        moving = (tau > 0) & (tau < 1) & (k < len(self.poses) - 1)
        s = 10 * tau**3 - 15 * tau**4 + 6 * tau**5
        ds = (30 * tau**2 - 60 * tau**3 + 30 * tau**4) / self.t_move
        dds = (60 * tau - 180 * tau**2 + 120 * tau**3) / self.t_move**2
        a = self.poses[k]
        b = self.poses[np.minimum(k + 1, len(self.poses) - 1)]
        delta = b - a
        p = a + delta * s[:, None]
        dp = np.where(moving[:, None], delta * ds[:, None], 0.0)
        ddp = np.where(moving[:, None], delta * dds[:, None], 0.0)
        return p, dp, ddp


class CSVPath(Reference):
    """A user path from samples ``t, x, y, theta``, interpolated by C2 cubic splines.

    The heading is unwrapped before interpolation (samples may be wrapped to
    (-pi, pi]). Velocities and accelerations are the spline's derivatives.
    """

    def __init__(self, t, x, y, theta, name: str = "csv") -> None:
        t = np.asarray(t, dtype=float)
        self.name = name
        self.t0 = float(t[0])
        self.duration = float(t[-1] - t[0])
        th = np.unwrap(np.asarray(theta, dtype=float))
        #: the rows as given (t from 0, heading unwrapped) and the heading as given
        self.rows = np.column_stack(
            [t - self.t0, np.asarray(x, dtype=float), np.asarray(y, dtype=float), th]
        )
        self.theta_given = np.asarray(theta, dtype=float)
        self.splines = [
            CubicSpline(t - self.t0, np.asarray(c, dtype=float), bc_type="natural")
            for c in (x, y, th)
        ]

    def pose(self, t):
        """``(p, dp, ddp)`` at times ``t`` (s), each ``(len(t), 3)`` for ``(x, y, theta)``.

        The splines and their first two derivatives, ``t`` clipped to ``[0, duration]``.
        """
        tt = np.clip(t, 0.0, self.duration)
        p = np.stack([s(tt) for s in self.splines], axis=1)
        dp = np.stack([s(tt, 1) for s in self.splines], axis=1)
        ddp = np.stack([s(tt, 2) for s in self.splines], axis=1)
        return p, dp, ddp

    @classmethod
    def from_csv(cls, path: str | Path) -> CSVPath:
        """Read a CSV with header ``t,x,y,theta`` (s, m, m, rad), >= 4 rows."""
        path = Path(path)
        if not path.is_file():
            raise ConfigError(f"path: file not found: {path}")
        _, data = read_csv_columns(
            path,
            ("t", "x", "y", "theta"),
            header_of="t,x,y,theta and >= 4 rows",
            contains="t,x,y,theta",
        )
        if len(data) < 4:
            raise ConfigError(f"{path}: has {len(data)} data rows; need at least 4")
        arr = np.asarray(data)
        dt = np.diff(arr[:, 0])
        if np.any(dt <= 0):
            k = int(np.argmax(dt <= 0)) + 3
            raise ConfigError(f"{path}: column 't' must be strictly increasing (row {k})")
        return cls(arr[:, 0], arr[:, 1], arr[:, 2], arr[:, 3], name=path.stem)


def _H(c0=0.0, c1=0.0, *terms):
    return Harmonic(c0, c1, tuple(terms))


PATHS: dict[str, PhasePath] = {
    "path1": PhasePath(
        "path1",
        _H(0, 0, (1.0, 1, 0)),
        _H(1.0, 0, (-1.0, 1, np.pi / 2)),
        _H(0, 0, (0.5, 1, 0)),
        0.4,
        description="circle with heading oscillation",
    ),
    "path2": PhasePath(
        "path2",
        _H(0, 0, (1.2, 1, 0)),
        _H(0, 0, (0.6, 2, 0)),
        _H(0, 0.25),
        0.35,
        description="figure-eight with slow spin",
    ),
    "path3": PhasePath(
        "path3",
        _H(0, 0.3),
        _H(0, 0.15),
        _H(0, 0.8),
        1.0,
        description="diagonal line while spinning",
    ),
    "path4": PhasePath(
        "path4",
        _H(-1.5, 0, (1.5, 1, np.pi / 2)),
        _H(0, 0, (0.8, 1, 0)),
        _H(0, 1.0),
        0.3,
        description="ellipse, one turn of heading per lap",
    ),
    "path5": PhasePath(
        "path5",
        _H(0, 0.4),
        _H(0, 0, (0.5, 0.8, 0)),
        _H(0, 0, (0.3, 0.8, 0)),
        0.8,
        description="lane changes with heading sway",
    ),
    "path6": PhasePath(
        "path6",
        _H(0, 0, (1.0, 1, 0)),
        _H(0, 0, (0.8, 1.5, 0)),
        _H(0, 0.2, (-0.6, 0.5, 0)),
        0.3,
        description="Lissajous 2:3 with spin",
    ),
}

SETPOINTS: dict[str, SetpointSequence] = {
    "setpoint1": SetpointSequence(
        "setpoint1",
        [(0, 0, 0), (1, 0, 0), (1, 1, 0), (0, 1, 0)],
        description="square corners, fixed heading",
    ),
    "setpoint2": SetpointSequence(
        "setpoint2",
        [(0, 0, 0), (0, 0, np.pi / 2), (0, 0, -np.pi / 2), (0, 0, 0)],
        description="turns on the spot",
    ),
    "setpoint3": SetpointSequence(
        "setpoint3",
        [(0, 0, 0), (1, 1, np.pi / 2), (2, 0, np.pi), (1, -1, 3 * np.pi / 2)],
        description="translate and turn together",
    ),
    "setpoint4": SetpointSequence(
        "setpoint4",
        [(0, 0, 0), (0.5, 0, 0), (0.5, 0.5, 0.5), (0, 0.5, 1.0)],
        description="small steps",
    ),
    "setpoint5": SetpointSequence(
        "setpoint5",
        [(0, 0, 0), (1.5, 0, 0), (0, 0, 0), (-1.5, 0, 0)],
        description="back and forth along x",
    ),
    "setpoint6": SetpointSequence(
        "setpoint6",
        [(0, 0, 0), (-1, 0.5, -1.0), (0.5, -0.5, 1.0), (0, 0, 0)],
        description="mixed moves",
    ),
}

BUILTIN: dict[str, Reference] = {**PATHS, **SETPOINTS}


def get_reference(name_or_file: str, duration: float | None = None) -> Reference:
    """A built-in reference by name, or a CSV path file."""
    if name_or_file in BUILTIN:
        ref = BUILTIN[name_or_file]
    elif str(name_or_file).lower().endswith(".csv") or Path(name_or_file).is_file():
        ref = CSVPath.from_csv(name_or_file)
    else:
        raise ConfigError(
            f"path: unknown path {name_or_file!r}; use one of {', '.join(BUILTIN)} "
            "or a CSV file with header t,x,y,theta"
        )
    if duration is not None:
        as_positive(duration, "duration")
    return ref
