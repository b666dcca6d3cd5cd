r"""Read and check the logs that identification fits.

A log is a time series of poses ``(x, y, theta)`` (m, m, rad) and the motor torques
``u1..u4`` (N m, at the motor shaft) applied from each sample to the next. Three
formats are read:

* a CSV with the header ``t,x,y,theta,u1,u2,u3,u4`` (any order; extra columns
  allowed; velocity columns ``xdot,ydot,thetadot`` or ``vx,vy,omega`` are used when
  present);
* the project's ``trajectory.csv`` (``t,x1..x6,xd1..xd6,xhat1..xhat6,u1..u4``: the
  poses are ``x1, x3, x5``, the velocities ``x2, x4, x6``);
* a ROS 2 bag folder (a directory holding ``metadata.yaml``), read by
  ``omnihinf.ros.bag.read_pose_log``; its joint efforts are wheel torques, so
  ``u = effort / I``.

Headings are unwrapped. A time step longer than ``gap_factor`` times the median step
splits the log into segments, each fitted on its own time axis; segments shorter than
``min_segment`` samples are dropped.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np

from omnihinf.errors import ConfigError, DependencyNotInstalled

#: Fewest samples of a segment that is fitted.
MIN_SEGMENT = 50
#: Velocity column names accepted in a pose CSV (world frame, m/s and rad/s).
VELOCITY_COLUMNS = (("xdot", "ydot", "thetadot"), ("vx", "vy", "omega"))


@dataclass
class PoseLog:
    """One gap-free stretch of a log.

    Attributes
    ----------
    t : (K,) s
        Strictly increasing sample times.
    pose : (K, 3)
        Measured ``x, y, theta`` (m, m, rad), heading unwrapped.
    u : (K, 4) N m
        Motor torques applied from ``t_k`` to ``t_{k+1}``.
    vel : (K, 3) or None
        Logged world-frame velocities ``xdot, ydot, thetadot`` (m/s, rad/s), if any.
    source : str
        Where it came from (file name and segment).
    """

    t: np.ndarray
    pose: np.ndarray
    u: np.ndarray
    vel: np.ndarray | None = None
    source: str = "log"

    @property
    def n(self) -> int:
        """Number of samples."""
        return int(self.t.size)

    @property
    def dt(self) -> float:
        """Median sample period, s."""
        return float(np.median(np.diff(self.t)))

    @property
    def duration(self) -> float:
        """``t[-1] - t[0]``, s."""
        return float(self.t[-1] - self.t[0])


def check_log(log: PoseLog, min_samples: int = 10) -> PoseLog:
    """Validate shapes, finiteness and time order; unwrap the heading; returns ``log``."""
    t = np.asarray(log.t, dtype=float)
    pose = np.asarray(log.pose, dtype=float)
    u = np.asarray(log.u, dtype=float)
    src = log.source
    if t.ndim != 1 or pose.shape != (t.size, 3) or u.shape != (t.size, 4):
        raise ConfigError(
            f"{src}: need t (K,), pose (K, 3) and u (K, 4) of one length K, got "
            f"{t.shape}, {pose.shape}, {u.shape}"
        )
    for name, a in (("t", t), ("pose", pose), ("torques", u)):
        if not np.all(np.isfinite(a)):
            raise ConfigError(f"{src}: {name} contains NaN or infinity; drop those rows")
    if t.size < min_samples:
        raise ConfigError(f"{src}: {t.size} samples; need at least {min_samples}")
    bad = np.flatnonzero(np.diff(t) <= 0)
    if bad.size:
        raise ConfigError(
            f"{src}: time must increase strictly; t[{bad[0] + 1}] = {t[bad[0] + 1]:g} s "
            f"follows {t[bad[0]]:g} s (sort the log or drop repeated rows)"
        )
    pose = pose.copy()
    pose[:, 2] = np.unwrap(pose[:, 2])
    vel = None if log.vel is None else np.asarray(log.vel, dtype=float)
    if vel is not None and (vel.shape != (t.size, 3) or not np.all(np.isfinite(vel))):
        raise ConfigError(f"{src}: velocities must be finite with shape ({t.size}, 3)")
    return PoseLog(t, pose, u, vel, src)


def split_gaps(
    log: PoseLog, gap_factor: float = 3.0, min_segment: int = MIN_SEGMENT
) -> list[PoseLog]:
    """Split ``log`` where a step exceeds ``gap_factor`` x the median step.

    Returns the segments of at least ``min_segment`` samples (possibly none).
    """
    dt = np.diff(log.t)
    cut = np.flatnonzero(dt > gap_factor * np.median(dt)) + 1
    bounds = np.concatenate([[0], cut, [log.n]])
    out = []
    for j, (a, b) in enumerate(zip(bounds[:-1], bounds[1:], strict=True)):
        if b - a < min_segment:
            continue
        name = log.source if cut.size == 0 else f"{log.source} (segment {j + 1})"
        vel = None if log.vel is None else log.vel[a:b]
        out.append(PoseLog(log.t[a:b], log.pose[a:b], log.u[a:b], vel, name))
    return out


def _read_header(path: Path) -> list[str]:
    try:
        with path.open() as fh:
            return [c.strip() for c in fh.readline().strip().split(",")]
    except FileNotFoundError:
        raise ConfigError(f"log: file not found: {path}") from None
    except UnicodeDecodeError:
        raise ConfigError(f"log: {path} is not a text CSV file") from None


def read_csv_log(path: str | Path) -> PoseLog:
    """Read a pose CSV or a ``trajectory.csv`` (module docstring)."""
    path = Path(path)
    header = _read_header(path)
    torques = [f"u{i}" for i in range(1, 5)]
    if "x1" in header and "x5" in header:  # the project's trajectory.csv
        pose_cols, vel_cols = ["x1", "x3", "x5"], ["x2", "x4", "x6"]
    else:
        pose_cols = ["x", "y", "theta"]
        vel_cols = next((list(v) for v in VELOCITY_COLUMNS if set(v) <= set(header)), [])
    missing = [c for c in ["t", *pose_cols] if c not in header]
    if missing:
        raise ConfigError(
            f"log: {path} lacks columns {', '.join(missing)}; expected a header "
            "t,x,y,theta,u1,u2,u3,u4 or the trajectory.csv of 'omnihinf simulate --out'"
        )
    no_u = [c for c in torques if c not in header]
    if no_u:
        raise ConfigError(
            f"log: {path} has no motor torques (columns {', '.join(no_u)} missing); "
            "identification needs the torques applied, log them as u1..u4 in N m"
        )
    try:
        data = np.loadtxt(path, delimiter=",", skiprows=1, ndmin=2)
    except ValueError as exc:
        raise ConfigError(f"log: {path} has non-numeric rows ({exc})") from None
    if data.shape[0] == 0:
        raise ConfigError(f"log: {path} has no data rows")
    col = {c: header.index(c) for c in header}
    if "x1" in header and not all(c in header for c in vel_cols):
        vel_cols = []
    vel = data[:, [col[c] for c in vel_cols]] if vel_cols else None
    return PoseLog(
        data[:, col["t"]],
        data[:, [col[c] for c in pose_cols]],
        data[:, [col[c] for c in torques]],
        vel,
        path.name,
    )


def read_bag_log(path: str | Path, gear_ratio: float) -> PoseLog:
    """Read a ROS 2 bag folder through ``omnihinf.ros.bag.read_pose_log``.

    The bag's joint efforts are wheel torques; dividing by ``gear_ratio`` (``I``) gives
    the motor torques.
    """
    path = Path(path)
    import importlib

    try:
        bag = importlib.import_module("omnihinf.ros.bag")
    except ImportError as exc:
        if getattr(exc, "name", "") in ("omnihinf.ros", "omnihinf.ros.bag"):
            raise ConfigError(
                f"log: {path} is a ROS 2 bag, but this omnihinf has no ROS 2 bag reader "
                "(omnihinf.ros.bag); export the log as CSV t,x,y,theta,u1..u4"
            ) from None
        raise DependencyNotInstalled("rosbags", "ros", f"reading the ROS 2 bag {path}") from None
    d = bag.read_pose_log(path)
    need = [f"effort{i}" for i in range(1, 5)]
    missing = [k for k in need if k not in d]
    if missing:
        raise ConfigError(
            f"log: the bag {path} has no wheel efforts ({', '.join(missing)}); record the "
            "joint states with effort, identification needs the torques applied"
        )
    u = np.column_stack([np.asarray(d[k], dtype=float) for k in need]) / float(gear_ratio)
    pose = np.column_stack([np.asarray(d[k], dtype=float) for k in ("x", "y", "theta")])
    return PoseLog(np.asarray(d["t"], dtype=float), pose, u, None, path.name)


def read_log(path: str | Path, gear_ratio: float = 1.0) -> PoseLog:
    """Read one log of any supported format (module docstring) and check it."""
    path = Path(path)
    if path.is_dir():
        if not (path / "metadata.yaml").is_file():
            raise ConfigError(
                f"log: {path} is a folder but not a ROS 2 bag (no metadata.yaml); give a "
                "CSV file or a bag folder"
            )
        log = read_bag_log(path, gear_ratio)
    else:
        log = read_csv_log(path)
    return check_log(log)
