"""ROS 2 bags out of a run (rosbag2 folders, MCAP storage; extra ``ros``).

:func:`write_bag` writes a rosbag2 folder (``metadata.yaml`` + ``<name>.mcap``) of a
:class:`~omnihinf.sim.simulate.SimResult` with standard message types, one message per
logged step on each per-step topic (:data:`TOPICS`); stamps and log times are the run's
time plus ``epoch`` (s). Frames: REP 105 (``odom`` -> ``base_link``). :func:`export_run`
does it for a run folder. Reading is :mod:`omnihinf.ros.bag`.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from omnihinf.errors import ConfigError, require
from omnihinf.model.params import RobotParams
from omnihinf.ros import convert as cv

#: Topics and message types a bag written by :func:`write_bag` holds.
TOPICS = {
    "/odom": "nav_msgs/msg/Odometry",
    "/odom_measured": "nav_msgs/msg/Odometry",
    "/estimate": "nav_msgs/msg/Odometry",
    "/joint_states": "sensor_msgs/msg/JointState",
    "/reference": "nav_msgs/msg/Path",
    "/tf": "tf2_msgs/msg/TFMessage",
    "/wheel_effort_controller/commands": "std_msgs/msg/Float64MultiArray",
}
#: Poses at most in the one ``/reference`` message (the reference is sampled evenly).
MAX_PATH_POSES = 2000


def _typestore():
    ts_mod = require("rosbags.typesys", "ros", "ROS 2 bags")
    return ts_mod.get_typestore(ts_mod.Stores.ROS2_HUMBLE)


class _Msgs:
    """Builders of the standard messages from a rosbags typestore."""

    def __init__(self, ts) -> None:
        self.ts = ts
        self.T = ts.types

    def header(self, t: float, frame: str):
        sec, ns = cv.to_stamp(t)
        T = self.T
        return T["std_msgs/msg/Header"](
            stamp=T["builtin_interfaces/msg/Time"](sec=sec, nanosec=ns), frame_id=frame
        )

    def pose(self, x, y, theta):
        T = self.T
        q = cv.yaw_quaternion(theta)
        return T["geometry_msgs/msg/Pose"](
            position=T["geometry_msgs/msg/Point"](x=float(x), y=float(y), z=0.0),
            orientation=T["geometry_msgs/msg/Quaternion"](
                x=0.0, y=0.0, z=float(q[2]), w=float(q[3])
            ),
        )

    def vec(self, x=0.0, y=0.0, z=0.0):
        return self.T["geometry_msgs/msg/Vector3"](x=float(x), y=float(y), z=float(z))

    def odometry(self, t: float, state) -> object:
        T = self.T
        v, vn, w = cv.body_twist(state)
        zeros = np.zeros(36)
        return T["nav_msgs/msg/Odometry"](
            header=self.header(t, cv.ODOM_FRAME),
            child_frame_id=cv.BASE_FRAME,
            pose=T["geometry_msgs/msg/PoseWithCovariance"](
                pose=self.pose(state[0], state[2], state[4]), covariance=zeros
            ),
            twist=T["geometry_msgs/msg/TwistWithCovariance"](
                twist=T["geometry_msgs/msg/Twist"](
                    linear=self.vec(v, vn), angular=self.vec(0.0, 0.0, w)
                ),
                covariance=zeros,
            ),
        )

    def joint_state(self, t, names, position, velocity, effort):
        return self.T["sensor_msgs/msg/JointState"](
            header=self.header(t, ""),
            name=list(names),
            position=np.asarray(position, dtype=float),
            velocity=np.asarray(velocity, dtype=float),
            effort=np.asarray(effort, dtype=float),
        )

    def tf(self, t, state):
        T = self.T
        q = cv.yaw_quaternion(state[4])
        tr = T["geometry_msgs/msg/TransformStamped"](
            header=self.header(t, cv.ODOM_FRAME),
            child_frame_id=cv.BASE_FRAME,
            transform=T["geometry_msgs/msg/Transform"](
                translation=self.vec(state[0], state[2], 0.0),
                rotation=T["geometry_msgs/msg/Quaternion"](
                    x=0.0, y=0.0, z=float(q[2]), w=float(q[3])
                ),
            ),
        )
        return T["tf2_msgs/msg/TFMessage"](transforms=[tr])

    def float_array(self, values):
        T = self.T
        layout = T["std_msgs/msg/MultiArrayLayout"](dim=[], data_offset=0)
        return T["std_msgs/msg/Float64MultiArray"](
            layout=layout, data=np.asarray(values, dtype=float)
        )

    def path(self, t0: float, ts, xs):
        T = self.T
        poses = [
            T["geometry_msgs/msg/PoseStamped"](
                header=self.header(tk, cv.ODOM_FRAME), pose=self.pose(xk[0], xk[2], xk[4])
            )
            for tk, xk in zip(ts, xs)
        ]
        return T["nav_msgs/msg/Path"](header=self.header(t0, cv.ODOM_FRAME), poses=poses)


def wheel_log(x, params: RobotParams, t):
    """Wheel angles (rad, from 0, trapezoidal integral) and speeds (rad/s) along states ``x``."""
    om = cv.wheel_speeds(cv.body_twist(x), params.r, params.d)
    ang = np.zeros_like(om)
    if len(t) > 1:
        dt = np.diff(np.asarray(t, dtype=float))[:, None]
        ang[1:] = np.cumsum(0.5 * (om[1:] + om[:-1]) * dt, axis=0)
    return ang, om


def write_bag(
    res,
    folder: str | Path,
    params: RobotParams | None = None,
    epoch: float = 0.0,
    every: int = 1,
    overwrite: bool = False,
) -> Path:
    """Write a run as a rosbag2 folder (MCAP storage); returns the folder.

    Parameters
    ----------
    res : omnihinf.sim.simulate.SimResult
        The run (``y`` NaN rows: no ``/odom_measured`` message at that step).
    folder : path
        The bag folder to create; it must not exist.
    params : RobotParams, optional
        Wheel radius ``r``, distance ``d`` and gear ratio ``I`` of the joint states
        (default :class:`RobotParams`).
    epoch : float
        Stamp of the run's ``t = 0``, s (e.g. a Unix time).
    every : int
        Keep every ``every``-th step (1: all).
    overwrite : bool
        Replace an existing bag folder (one with a ``metadata.yaml``).

    Raises
    ------
    ConfigError
        The folder exists (and is not a bag to overwrite), or ``every`` < 1.

    Notes
    -----
    The bag is written beside ``folder`` (in ``.<name>.partial/``) and moved when complete.
    DependencyNotInstalled
        rosbags is not installed (extra ``ros``).
    """
    rb = require("rosbags.rosbag2", "ros", "ROS 2 bags")
    import shutil

    folder = Path(folder)
    if folder.exists() and not (overwrite and (folder / "metadata.yaml").is_file()):
        raise ConfigError(f"bag: {folder} exists; remove it or choose another folder")
    if int(every) < 1:
        raise ConfigError(f"every: must be a whole number >= 1, got {every}")
    if not np.isfinite(epoch):
        raise ConfigError(f"epoch: must be finite, got {epoch}")
    params = params if params is not None else RobotParams()
    ts = _typestore()
    mk = _Msgs(ts)
    idx = np.arange(0, len(res.t), int(every))
    t = np.asarray(res.t, dtype=float)[idx] + float(epoch)
    x, xh, u = res.x[idx], res.x_hat[idx], res.u[idx]
    y = res.y[idx] if res.y is not None else np.full((len(idx), 3), np.nan)
    ang, om = wheel_log(x, params, t)
    folder.parent.mkdir(parents=True, exist_ok=True)
    ns = cv.to_nanoseconds(t)
    work = folder.with_name(f".{folder.name}.partial")
    if work.exists():
        shutil.rmtree(work)
    work.mkdir()
    tmp = work / folder.name  # rosbags names the storage file after the folder
    with rb.Writer(tmp, version=8, storage_plugin=rb.StoragePlugin.MCAP) as w:
        con = {k: w.add_connection(k, v, typestore=ts) for k, v in TOPICS.items()}

        def put(topic, k, msg):
            w.write(con[topic], int(ns[k]), ts.serialize_cdr(msg, TOPICS[topic]))

        ref_idx = np.unique(np.linspace(0, len(idx) - 1, min(len(idx), MAX_PATH_POSES)).astype(int))
        put("/reference", 0, mk.path(t[0], t[ref_idx], res.x_ref[idx][ref_idx]))
        for k in range(len(idx)):
            put("/odom", k, mk.odometry(t[k], x[k]))
            if np.all(np.isfinite(y[k])):
                meas = np.array([y[k, 0], 0.0, y[k, 1], 0.0, y[k, 2], 0.0])
                put("/odom_measured", k, mk.odometry(t[k], meas))
            put("/estimate", k, mk.odometry(t[k], xh[k]))
            put(
                "/joint_states",
                k,
                mk.joint_state(t[k], cv.WHEEL_JOINTS, ang[k], om[k], params.I * u[k]),
            )
            put("/tf", k, mk.tf(t[k], x[k]))
            put("/wheel_effort_controller/commands", k, mk.float_array(params.I * u[k]))
    if folder.exists():
        shutil.rmtree(folder)
    tmp.rename(folder)
    work.rmdir()
    return folder


def export_run(run_dir: str | Path, out: str | Path | None = None, params=None, epoch=0.0):
    """Write the bag of an existing run folder (its ``trajectory.csv``); returns the folder.

    The bag goes to ``out`` (default ``RUN_DIR/bag``); a trajectory file holds no
    measurements, so the bag has no ``/odom_measured``.
    """
    from omnihinf.sim.trajlog import read_trajectory

    run_dir = Path(run_dir)
    res = read_trajectory(run_dir / "trajectory.csv")
    return write_bag(res, Path(out) if out is not None else run_dir / "bag", params, epoch)


def find_runs(root: str | Path) -> list[Path]:
    """Every run folder under ``root`` (one holding a ``trajectory.csv``), sorted.

    Bag folders (with a ``metadata.yaml``) and hidden folders are not searched.
    """
    root = Path(root)
    if not root.is_dir():
        raise ConfigError(f"run_dir: {root} is not a folder")
    runs = []
    for csv in sorted(root.rglob("trajectory.csv")):
        rel = csv.parent.relative_to(root).parts
        if any(p.startswith(".") for p in rel):
            continue
        if any((root.joinpath(*rel[: i + 1]) / "metadata.yaml").is_file() for i in range(len(rel))):
            continue
        runs.append(csv.parent)
    return runs


def export_tree(
    root: str | Path,
    params=None,
    epoch: float = 0.0,
    overwrite: bool = False,
    report=None,
) -> dict:
    """Write a bag beside every run's ``trajectory.csv`` under ``root`` (a study's output).

    Each run's bag is ``RUN/bag`` (:func:`export_run`). A run whose bag already exists
    is kept (an interrupted export resumes) unless ``overwrite``. ``report(path, state)``
    is called per run with state ``"wrote"`` or ``"kept"``. Returns the counts
    ``{"runs", "wrote", "kept"}``.

    Raises
    ------
    ConfigError
        ``root`` is not a folder or holds no ``trajectory.csv``.
    """
    runs = find_runs(root)
    if not runs:
        raise ConfigError(f"run_dir: no trajectory.csv under {root}")
    counts = {"runs": len(runs), "wrote": 0, "kept": 0}
    for run in runs:
        bag = run / "bag"
        if (bag / "metadata.yaml").is_file() and not overwrite:
            counts["kept"] += 1
            state = "kept"
        else:
            from omnihinf.sim.trajlog import read_trajectory

            res = read_trajectory(run / "trajectory.csv")
            write_bag(res, bag, params, epoch, overwrite=overwrite)
            counts["wrote"] += 1
            state = "wrote"
        if report is not None:
            report(bag, state)
    return counts
