"""ROS 2 bags out of a run and back in (rosbag2 folders, MCAP storage; extra ``ros``).

Bags out
--------
:func:`write_bag` and :func:`export_run` (from :mod:`omnihinf.ros.bagwrite`) write a
rosbag2 folder of a run with the topics of :data:`TOPICS`; :func:`export_tree` one
beside every run's ``trajectory.csv`` under a study's output folder.

Bags in
-------
:func:`read_bag` reads the odometry (required), joint states, estimate, reference and
wheel commands of any rosbag2 (or ROS 1) bag into the project's trajectory format
(:class:`~omnihinf.sim.simulate.SimResult`, ``t, x1..x6, xd1..xd6, xhat1..xhat6,
u1..u4``) on the odometry's stamps; :func:`read_pose_log` gives the poses and joint
efforts as plain arrays (for identification). Torques come from the effort command
topic, else from the joint efforts divided by the gear ratio ``I``; a bag without
either has NaN torques. Without a reference topic the reference columns are NaN.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np

from omnihinf.errors import ConfigError, require
from omnihinf.model.params import RobotParams
from omnihinf.ros import convert as cv
from omnihinf.ros.bagwrite import TOPICS, _typestore, export_run, export_tree, write_bag

__all__ = [
    "TOPICS",
    "BagTopics",
    "export_run",
    "export_tree",
    "import_bag",
    "is_bag",
    "read_bag",
    "read_pose_log",
    "write_bag",
]


@dataclass(frozen=True)
class BagTopics:
    """Topic and joint names :func:`read_bag` looks for (defaults: :data:`TOPICS`)."""

    odom: str = "/odom"
    joints: str = "/joint_states"
    estimate: str = "/estimate"
    reference: str = "/reference"
    command: str = "/wheel_effort_controller/commands"
    wheel_joints: tuple[str, ...] = cv.WHEEL_JOINTS


# --------------------------------------------------------------------------- bags in
def _bag_path(path: str | Path) -> Path:
    p = Path(path)
    if not p.exists():
        raise ConfigError(f"bag: not found: {p}")
    if p.is_file() and p.suffix in (".mcap", ".db3") and (p.parent / "metadata.yaml").is_file():
        return p.parent
    return p


def _read_topics(path: str | Path, topics: dict[str, str]) -> tuple[dict[str, list], list[str]]:
    """``{key: [(log time ns, message), ...]}`` of the topics present, and all topic names."""
    hl = require("rosbags.highlevel", "ros", "ROS 2 bags")
    p = _bag_path(path)
    out: dict[str, list] = {k: [] for k in topics}
    try:
        with hl.AnyReader([p], default_typestore=_typestore()) as reader:
            names = sorted({c.topic for c in reader.connections})
            by_topic = {v: k for k, v in topics.items()}
            conns = [c for c in reader.connections if c.topic in by_topic]
            # (an empty list of connections would read every topic)
            for conn, stamp, raw in reader.messages(connections=conns) if conns else ():
                out[by_topic[conn.topic]].append((stamp, reader.deserialize(raw, conn.msgtype)))
    except ConfigError:
        raise
    except Exception as exc:  # rosbags' reader errors: not a bag, unreadable storage
        raise ConfigError(f"bag: {p} is not a readable ROS bag ({exc})") from None
    return out, names


def _stamp(msg) -> int:
    """A message's header stamp in integer nanoseconds.

    Exact, where a float of an epoch stamp in s keeps only ~0.2 us.
    """
    return int(msg.header.stamp.sec) * 1_000_000_000 + int(msg.header.stamp.nanosec)


def _seconds(ns, ns0: int):
    """Stamps ``ns`` (integer ns) as seconds since ``ns0``."""
    return (np.asarray(ns, dtype=np.int64) - np.int64(ns0)) * 1e-9


def _odometry(items, topic: str):
    """Stamps (integer ns), poses and twists of odometry messages.

    Non-finite and out-of-order messages are dropped.
    """
    t: list[int] = []
    pose: list[list[float]] = []
    twist: list[list[float]] = []
    dropped = 0
    for _, m in items:
        p, o = m.pose.pose.position, m.pose.pose.orientation
        tw = m.twist.twist
        row = [p.x, p.y, cv.quaternion_yaw([o.x, o.y, o.z, o.w])]
        vel = [tw.linear.x, tw.linear.y, tw.angular.z]
        ts = _stamp(m)
        if not (np.all(np.isfinite(row)) and np.all(np.isfinite(vel))) or (t and ts <= t[-1]):
            dropped += 1
            continue
        t.append(ts)
        pose.append(row)
        twist.append(vel)
    if len(t) < 2:
        raise ConfigError(
            f"odom_topic: {topic} has {len(t)} usable message(s) ({dropped} with a non-finite "
            "pose or twist or an out-of-order stamp dropped); need at least two"
        )
    pose_a = np.asarray(pose)
    pose_a[:, 2] = np.unwrap(pose_a[:, 2])
    return np.asarray(t, dtype=np.int64), pose_a, np.asarray(twist), dropped


def _states(t, pose, twist, use_twist: bool | None):
    """Full states ``(K, 6)`` from poses and body twists (or pose differences)."""
    moving = np.ptp(pose[:, :2], axis=0).max() > 0 or np.ptp(pose[:, 2]) > 0
    if use_twist is None:
        use_twist = not (moving and not np.any(twist))
    if use_twist:
        vel = cv.world_velocity(pose[:, 2], twist)
    else:
        vel = np.gradient(pose, t, axis=0)
    return np.column_stack([pose[:, 0], vel[:, 0], pose[:, 1], vel[:, 1], pose[:, 2], vel[:, 2]])


def _joint_efforts(items, names, t, topic: str, ns0: int):
    """Joint efforts ``(K, 4)`` of the wheels on the times ``t``.

    ``t`` is in s since the stamp ``ns0`` (integer ns); ``None``: no efforts in the bag.
    """
    ts, eff, bad = [], [], 0
    for _, m in items:
        missing = [n for n in names if n not in m.name]
        if missing:
            raise ConfigError(
                f"wheel_joints: {topic} has no joint(s) {missing} (joints: {list(m.name)}); "
                "name the wheel joints"
            )
        e = np.asarray(m.effort, dtype=float)
        if len(e) == 0:
            continue
        if len(e) != len(m.name):
            bad += 1
            continue
        row = e[[list(m.name).index(n) for n in names]]
        if np.all(np.isfinite(row)):
            ts.append(_stamp(m))
            eff.append(row)
    if len(ts) < 1:
        return None, bad
    ts_a, eff_a = _seconds(ts, ns0), np.asarray(eff)
    order = np.argsort(ts_a, kind="stable")
    return np.column_stack([np.interp(t, ts_a[order], eff_a[order, j]) for j in range(4)]), bad


def _commands(items, t, t0_ns):
    """Effort commands ``(K, 4)`` held from their log times onto ``t`` (``None``: none)."""
    lt, val, bad = [], [], 0
    for stamp, m in items:
        d = np.asarray(m.data, dtype=float)
        if d.shape != (4,) or not np.all(np.isfinite(d)):
            bad += 1
            continue
        lt.append((stamp - t0_ns) * 1e-9)
        val.append(d)
    if not lt:
        return None, bad
    k = np.searchsorted(np.asarray(lt), t + 1e-12, side="right") - 1
    out = np.asarray(val)[np.clip(k, 0, None)]
    out[k < 0] = np.nan
    return out, bad


def _reference(items, t, ns0: int):
    """Reference states ``(K, 6)`` on ``t`` from the last Path message (NaN: none)."""
    if not items:
        return np.full((len(t), 6), np.nan)
    msg = items[-1][1]
    if len(msg.poses) < 2:
        return np.full((len(t), 6), np.nan)
    rt = _seconds([_stamp(p) for p in msg.poses], ns0)
    rp = np.array(
        [
            [
                p.pose.position.x,
                p.pose.position.y,
                cv.quaternion_yaw(
                    [
                        p.pose.orientation.x,
                        p.pose.orientation.y,
                        p.pose.orientation.z,
                        p.pose.orientation.w,
                    ]
                ),
            ]
            for p in msg.poses
        ]
    )
    rp[:, 2] = np.unwrap(rp[:, 2])
    pos = np.column_stack([np.interp(t, rt, rp[:, j]) for j in range(3)])
    vel = np.gradient(pos, t, axis=0) if len(t) > 1 else np.zeros_like(pos)
    return np.column_stack([pos[:, 0], vel[:, 0], pos[:, 1], vel[:, 1], pos[:, 2], vel[:, 2]])


def is_bag(path: str | Path) -> bool:
    """Whether ``path`` looks like a bag: a folder with ``metadata.yaml`` or a storage file."""
    p = Path(path)
    if p.is_dir():
        return (p / "metadata.yaml").is_file()
    return p.is_file() and p.suffix in (".mcap", ".db3", ".bag")


def read_bag(
    path: str | Path,
    topics: BagTopics | None = None,
    params: RobotParams | None = None,
    use_twist: bool | None = None,
):
    """A bag's odometry, efforts, estimate and reference as a ``SimResult``.

    Parameters
    ----------
    path : path
        A rosbag2 folder (or its ``.mcap``/``.db3`` file), or a ROS 1 ``.bag``.
    topics : BagTopics, optional
        Topic and wheel joint names (default :data:`TOPICS`, ``wheel_1..wheel_4``).
    params : RobotParams, optional
        Gear ratio ``I`` (motor torque = joint effort / ``I``) and ``u_max``.
    use_twist : bool, optional
        Velocities from the odometry's body twist (``True``) or from differences of the
        poses (``False``); default: the twist unless it is zero while the robot moves.

    Returns
    -------
    SimResult
        ``t`` from 0 at the first odometry stamp (``info["epoch"]``: that stamp, s);
        ``x`` the odometry; ``x_ref`` the reference (NaN without one); ``x_hat`` the
        estimate (the odometry without one); ``u`` the motor torques (NaN without
        efforts); ``info["dropped"]``: counts of messages dropped.

    Raises
    ------
    ConfigError
        No such bag, no odometry topic, fewer than two usable odometry messages, or a
        wheel joint missing from the joint states.
    """
    from omnihinf.sim.simulate import SimResult

    topics = topics if topics is not None else BagTopics()
    params = params if params is not None else RobotParams()
    want = {
        "odom": topics.odom,
        "joints": topics.joints,
        "estimate": topics.estimate,
        "reference": topics.reference,
        "command": topics.command,
    }
    msgs, names = _read_topics(path, want)
    if not msgs["odom"]:
        raise ConfigError(
            f"odom_topic: the bag has no messages on {topics.odom!r} (topics: "
            f"{', '.join(names) or 'none'}); name the nav_msgs/msg/Odometry topic"
        )
    ts, pose, twist, dropped = _odometry(msgs["odom"], topics.odom)
    ns0 = int(ts[0])
    t = _seconds(ts, ns0)
    x = _states(t, pose, twist, use_twist)
    t0_ns = msgs["odom"][0][0] - (_stamp(msgs["odom"][0][1]) - ns0)
    u, bad_cmd = _commands(msgs["command"], t, t0_ns)
    eff, bad_js = _joint_efforts(msgs["joints"], list(topics.wheel_joints), t, topics.joints, ns0)
    if u is None:
        u = eff / params.I if eff is not None else np.full((len(t), 4), np.nan)
    else:
        u = u / params.I
    x_hat = x.copy()
    if msgs["estimate"]:
        te, pe, twe, _ = _odometry(msgs["estimate"], topics.estimate)
        te_s = _seconds(te, ns0)
        xe = _states(te_s, pe, twe, True)
        x_hat = np.column_stack([np.interp(t, te_s, xe[:, j]) for j in range(6)])
    x_ref = _reference(msgs["reference"], t, ns0)
    dt = float(np.median(np.diff(t)))
    info = {
        "reference": Path(path).name or "bag",
        "estimator": "bag" if msgs["estimate"] else "none",
        "dt": dt,
        "u_max": params.u_max,
        "epoch": ns0 * 1e-9,
        "source": str(path),
        "torques": "commands"
        if msgs["command"] and bad_cmd < len(msgs["command"])
        else ("joint efforts" if eff is not None else "none"),
        "dropped": {"odom": dropped, "joint_states": bad_js, "commands": bad_cmd},
    }
    return SimResult(
        t=t,
        x=x,
        x_ref=x_ref,
        dx_ref=np.full((len(t), 6), np.nan),
        x_hat=x_hat,
        u=u,
        u_cmd=u.copy(),
        y=np.full((len(t), 3), np.nan),
        step_time=np.zeros(len(t)),
        x_final=x[-1].copy(),
        dt=dt,
        u_max=params.u_max,
        info=info,
    )


def read_pose_log(
    path: str | Path,
    odom_topic: str = "/odom",
    joint_topic: str = "/joint_states",
    wheel_joints: tuple[str, ...] = cv.WHEEL_JOINTS,
) -> dict[str, np.ndarray]:
    """Poses and wheel joint efforts of a bag as plain arrays (for identification).

    Parameters
    ----------
    path : path
        A rosbag2 folder (or its storage file) or a ROS 1 bag.
    odom_topic, joint_topic : str
        The nav_msgs/msg/Odometry and sensor_msgs/msg/JointState topics.
    wheel_joints : tuple of str
        Names of the joints of wheels 1..4.

    Returns
    -------
    dict of numpy arrays
        ``"t"`` (s, from 0 at the first odometry stamp), ``"x"``, ``"y"`` (m),
        ``"theta"`` (rad, unwrapped) on the odometry's stamps; when the bag has joint
        efforts also ``"effort1"`` .. ``"effort4"`` (N m at the wheel, i.e. gear ratio
        ``I`` times the motor torque), linearly interpolated onto those stamps.
        Non-finite and out-of-order odometry messages are dropped.

    Raises
    ------
    ConfigError
        No such bag, no odometry on ``odom_topic``, or a wheel joint missing.
    """
    msgs, names = _read_topics(path, {"odom": odom_topic, "joints": joint_topic})
    if not msgs["odom"]:
        raise ConfigError(
            f"odom_topic: the bag has no messages on {odom_topic!r} (topics: "
            f"{', '.join(names) or 'none'}); name the nav_msgs/msg/Odometry topic"
        )
    ts, pose, _, _ = _odometry(msgs["odom"], odom_topic)
    t = _seconds(ts, int(ts[0]))
    out = {"t": t, "x": pose[:, 0], "y": pose[:, 1], "theta": pose[:, 2]}
    eff, _ = _joint_efforts(msgs["joints"], list(wheel_joints), t, joint_topic, int(ts[0]))
    if eff is not None:
        for j in range(4):
            out[f"effort{j + 1}"] = eff[:, j]
    return out


def import_bag(path, out, topics=None, params=None, use_twist=None):
    """Read a bag (:func:`read_bag`) and write ``trajectory.csv`` and ``metrics.json`` to ``out``.

    ``metrics.json`` holds :func:`omnihinf.sim.metrics.compute_metrics` of the run (NaN
    tracking errors without a reference, NaN energy without torques) and ``info``.

    Returns the :class:`~omnihinf.sim.simulate.SimResult`.
    """
    from omnihinf.io import atomic_write_json
    from omnihinf.sim.trajio import write_trajectory

    res = read_bag(path, topics, params, use_twist)
    outp = Path(out)
    outp.mkdir(parents=True, exist_ok=True)
    write_trajectory(res, outp / "trajectory.csv")
    from omnihinf.sim.metrics import compute_metrics

    atomic_write_json(outp / "metrics.json", compute_metrics(res))
    return res
