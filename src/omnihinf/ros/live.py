"""The node and the simulated robot on DDS in real time (extra ``ros``).

:func:`run_node` runs an :class:`~omnihinf.ros.node.HInfNode` at its timer period (an
absolute timer, :func:`next_deadline`; ``--rt-priority``: :func:`set_realtime`):
it takes the ``/odom`` messages that arrived, ticks the node, publishes its command
on the output mode's topic (:data:`omnihinf.ros.dds.OUTPUT_TOPICS`) and, while running,
its filter's estimate on ``/estimate`` (``nav_msgs/Odometry``), and reports
changes of its state (waiting, running, odometry timed out) through ``report``.
:func:`run_robot` runs a :class:`~omnihinf.ros.robot.SimRobot` at ``rate`` Hz:
it applies each valid command from when it was written (:func:`write_time`), publishes
``/joint_states`` at once and ``/odom``
``odom_latency`` s after the state it describes. Both stop after ``duration`` s
(the node: of running, from the first odometry) or on :class:`KeyboardInterrupt`
(SIGINT, or SIGTERM through :func:`stop_on_sigterm`); the node then publishes a zero
command before it returns. Stamps are the system clock (``time.time``), as ROS 2's.
"""

from __future__ import annotations

import os
import signal
import time
from collections.abc import Callable
from typing import Any

import numpy as np

from omnihinf.errors import SimulationError
from omnihinf.ros import convert as cv
from omnihinf.ros import dds
from omnihinf.ros.node import HInfNode, OdomSample
from omnihinf.ros.robot import SimRobot


def _msgs() -> Any:
    """:mod:`omnihinf.ros.msgs` (imported on use: it needs cyclonedds)."""
    from omnihinf.ros import msgs

    return msgs


#: The SCHED_FIFO priority ros2_control's controller manager asks for by default.
RT_PRIORITY = 50


def set_realtime(priority: int | None) -> str | None:
    """Run this process under SCHED_FIFO at ``priority`` (1..99), as ros2_control does.

    Call it before the DDS participant is made: Cyclone's threads, started then,
    inherit the policy. Returns ``None`` when it took effect (or ``priority`` is
    ``None``), else a one-line warning: the process then keeps the normal policy.
    """
    if priority is None:
        return None
    p = int(priority)
    if not 1 <= p <= 99:
        from omnihinf.errors import ConfigError

        raise ConfigError(f"rt_priority: must be in 1..99, got {priority}")
    setter = getattr(os, "sched_setscheduler", None)
    if setter is None:
        return "warning: no SCHED_FIFO on this system; running at the normal policy"
    try:
        setter(0, os.SCHED_FIFO, os.sched_param(p))
    except OSError as exc:
        return (
            f"warning: could not enable SCHED_FIFO priority {p} ({exc.strerror}); running "
            "at the normal policy (grant an rtprio limit or CAP_SYS_NICE)"
        )
    return None


def stop_on_sigterm() -> None:
    """Turn SIGTERM into :class:`KeyboardInterrupt` (a clean stop, like Ctrl-C)."""

    def _raise(signum, frame):
        raise KeyboardInterrupt

    signal.signal(signal.SIGTERM, _raise)


def odom_sample(msg) -> OdomSample:
    """The :class:`OdomSample` of a DDS ``nav_msgs/Odometry``."""
    p, o = msg.pose.pose.position, msg.pose.pose.orientation
    tw = msg.twist.twist
    return OdomSample(
        stamp=cv.from_stamp(msg.header.stamp.sec, msg.header.stamp.nanosec),
        pose=np.array([p.x, p.y, float(cv.quaternion_yaw([o.x, o.y, o.z, o.w]))]),
        twist=np.array([tw.linear.x, tw.linear.y, tw.angular.z]),
    )


def odometry_msg(stamp: float, x: np.ndarray):
    """A DDS ``nav_msgs/Odometry`` of the state ``x`` (6,) stamped ``stamp`` s (REP 105)."""
    m = _msgs()

    sec, ns = cv.to_stamp(stamp)
    q = cv.yaw_quaternion(x[4])
    v, vn, w = cv.body_twist(x)
    return m.Odometry(
        header=m.Header(m.Time(sec, ns), cv.ODOM_FRAME),
        child_frame_id=cv.BASE_FRAME,
        pose=m.PoseWithCovariance(
            pose=m.Pose(m.Point(float(x[0]), float(x[2]), 0.0), m.Quaternion(0, 0, q[2], q[3]))
        ),
        twist=m.TwistWithCovariance(
            twist=m.Twist(m.Vector3(float(v), float(vn), 0.0), m.Vector3(0.0, 0.0, float(w)))
        ),
    )


def command_msg(output: str, values: np.ndarray):
    """The DDS message of a command (``Float64MultiArray``, or ``Twist`` for ``twist``)."""
    m = _msgs()

    if output == "twist":
        return m.Twist(
            m.Vector3(float(values[0]), float(values[1]), 0.0), m.Vector3(0, 0, float(values[2]))
        )
    return m.Float64MultiArray(data=[float(v) for v in values])


def command_values(output: str, msg) -> list[float]:
    """The values of a received command message (the inverse of :func:`command_msg`)."""
    if output == "twist":
        return [msg.linear.x, msg.linear.y, msg.angular.z]
    return list(msg.data)


def _command_type(mode: str):
    m = _msgs()

    return m.Twist if mode == "twist" else m.Float64MultiArray


def _sleep_until(deadline: float) -> None:
    dt = deadline - time.monotonic()
    if dt > 0:
        time.sleep(dt)


def next_deadline(k: int, origin: float, period: float, now: float) -> int:
    """The index of the next period's deadline ``origin + k period`` after tick ``k``.

    An absolute timer, as rclcpp's wall timer: the deadlines stay on the grid whatever
    the tick took; deadlines already past (the process was starved) are skipped, not
    run in a burst, and the grid's phase is kept.
    """
    nxt = k + 1
    late = int(np.floor((now - origin) / period)) + 1
    return max(nxt, late)


def write_time(sample, now: float) -> float:
    """When a received DDS sample was written (its source timestamp), at most ``now``, s."""
    info = getattr(sample, "sample_info", None)
    ts = getattr(info, "source_timestamp", None)
    if not ts or ts <= 0:
        return now
    return min(now, ts * 1e-9)


def run_node(
    node: HInfNode,
    domain_id: int = 0,
    duration: float | None = None,
    wait: float | None = None,
    report: Callable[[str], None] | None = None,
) -> dict:
    """Run the node on DDS until ``duration`` s of running; returns :meth:`HInfNode.summary`.

    Raises
    ------
    SimulationError
        No odometry arrived within ``wait`` s of the start.
    """
    m = _msgs()

    part = dds.Participant(domain_id)
    reader = part.reader(dds.ODOM_TOPIC, m.Odometry)
    writer = part.writer(dds.OUTPUT_TOPICS[node.output], _command_type(node.output))
    est_w = part.writer(dds.ESTIMATE_TOPIC, m.Odometry)
    say = report or (lambda s: None)
    start, state = time.time(), ""
    origin, k = time.monotonic(), 0

    try:
        while True:
            now = time.time()
            for s in reader.take(N=100):
                if isinstance(s, m.Odometry):
                    node.on_odometry(odom_sample(s), now)
            cmd, new = node.tick(now)
            writer.write(command_msg(node.output, cmd))
            if new == "running" and node.x_hat is not None:
                est_w.write(odometry_msg(now, node.x_hat))
            if new != state:
                say(
                    {
                        "waiting": f"waiting for odometry on {dds.ODOM_TOPIC}",
                        "running": f"running: {node.output} on {dds.OUTPUT_TOPICS[node.output]}",
                        "timeout": f"no odometry for {node.odom_timeout:g} s: zero command",
                    }[new]
                )
                state = new
            if node.t0 is None and wait is not None and now - start > wait:
                raise SimulationError(f"odom: no odometry on {dds.ODOM_TOPIC} within {wait:g} s")
            if node.t0 is not None and duration is not None and now - node.t0 >= duration:
                break
            k = next_deadline(k, origin, node.dt, time.monotonic())
            _sleep_until(origin + k * node.dt)
    except KeyboardInterrupt:
        say("stopped")
    finally:
        writer.write(command_msg(node.output, node.zero_command()))
    return node.summary()


def run_robot(
    robot: SimRobot,
    domain_id: int = 0,
    rate: float = 100.0,
    duration: float | None = None,
    odom_stop: float | None = None,
) -> dict:
    """Run the simulated robot on DDS for ``duration`` s; returns its counts.

    ``odom_stop``: stop publishing odometry after this many s (a sensor failure).
    """
    m = _msgs()

    part = dds.Participant(domain_id)
    reader = part.reader(dds.OUTPUT_TOPICS[robot.input], _command_type(robot.input))
    odom_w = part.writer(dds.ODOM_TOPIC, m.Odometry)
    js_w = part.writer(dds.JOINT_TOPIC, m.JointState)
    h = 1.0 / rate
    start = time.time()
    mono0 = time.monotonic()
    k = 0
    try:
        while duration is None or time.time() - start < duration:
            now = time.time()
            for s in reader.take(N=100):
                if isinstance(s, (m.Twist, m.Float64MultiArray)):
                    # applied from when it was written: a robot process that was starved
                    # and catches up holds each command over the periods it held it in
                    robot.on_command(command_values(robot.input, s), write_time(s, now))
            if time.monotonic() >= mono0 + k * h:
                # the sample's time is its place on the grid, also when this process was
                # late (the state then is of that time, not of when it was computed)
                tk = start + k * h
                robot.step(tk, h)
                k += 1
                ang, om, eff = robot.joint_state()
                sec, ns = cv.to_stamp(tk + h)
                js_w.write(
                    m.JointState(
                        header=m.Header(m.Time(sec, ns), ""),
                        name=list(cv.WHEEL_JOINTS),
                        position=[float(a) for a in ang],
                        velocity=[float(w) for w in om],
                        effort=[float(e) for e in eff],
                    )
                )
            for stamp, x in robot.due_odometry(time.time()):
                if odom_stop is None or stamp - start < odom_stop:
                    odom_w.write(odometry_msg(stamp, x))
            nxt = mono0 + k * h
            if robot.queue:
                nxt = min(nxt, time.monotonic() + robot.queue[0][0] + robot.odom_latency - now)
            _sleep_until(min(nxt, time.monotonic() + h))
    except KeyboardInterrupt:
        pass
    return dict(robot.counts)
