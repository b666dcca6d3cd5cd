"""The node and the simulated robot in two processes over Cyclone DDS, on loopback only.

Every process here (the two subprocesses and this one) uses the Cyclone configuration
of :func:`omnihinf.ros.dds.loopback_config` (interface ``lo``, no multicast, unicast
peer 127.0.0.1 only) and a domain id of its own per test: nothing is sent to any other
address. Each run is bounded (``--duration`` / ``--wait`` and a hard timeout) and the
subprocesses are always ended.
"""

import json
import os
import subprocess
import sys
import time

import numpy as np
import pytest

pytestmark = pytest.mark.ros

_DOMAIN = [150 + (os.getpid() % 20) * 4]


def _domain() -> int:
    _DOMAIN[0] += 1
    return _DOMAIN[0]


@pytest.fixture(autouse=True)
def loopback_env(monkeypatch):
    from omnihinf.ros.dds import loopback_config

    monkeypatch.setenv("CYCLONEDDS_URI", loopback_config())
    monkeypatch.setenv("PYTHONPATH", os.pathsep.join(p for p in sys.path if p))


def _start(args, log):
    # SCHED_FIFO where the machine grants it (a warning and the normal policy elsewhere)
    cmd = [sys.executable, "-m", "omnihinf", "ros", *args, "--loopback", "--rt-priority", "50"]
    return subprocess.Popen(cmd, stdout=log, stderr=subprocess.STDOUT, env=os.environ.copy())


def _end(*procs):
    for p in procs:
        if p.poll() is None:
            p.terminate()
    for p in procs:
        try:
            p.wait(timeout=5)
        except subprocess.TimeoutExpired:
            p.kill()
            p.wait()


def _pair(tmp_path, mode, node_s=3.0, extra_robot=(), extra_node=()):
    d = str(_domain())
    rlog = open(tmp_path / "robot.log", "w")
    nlog = open(tmp_path / "node.log", "w")
    robot = _start(
        [
            "robot",
            "--input",
            mode,
            "--odom-latency",
            "0.01",
            "--rate",
            "100",
            "--duration",
            "30",
            "--domain-id",
            d,
            "--out",
            str(tmp_path / "robot"),
            *extra_robot,
        ],
        rlog,
    )
    node = _start(
        [
            "node",
            "--path",
            "path1",
            "--dt",
            "0.01",
            "--output",
            mode,
            "--duration",
            str(node_s),
            "--wait",
            "15",
            "--domain-id",
            d,
            "--out",
            str(tmp_path / "node"),
            *extra_node,
        ],
        nlog,
    )
    return robot, node, d


def _node_summary(tmp_path):
    return json.loads((tmp_path / "node" / "node.json").read_text())


@pytest.mark.parametrize("mode", ["effort", "wheel-velocity", "twist"])
def test_each_output_mode_closes_the_loop_over_dds(tmp_path, mode):
    robot, node, _ = _pair(tmp_path, mode)
    try:
        rc = node.wait(timeout=60)
    finally:
        _end(node, robot)
    assert rc == 0, (tmp_path / "node.log").read_text()
    s = _node_summary(tmp_path)
    assert s["accepted"] > 100 and s["output"] == mode
    # path1 moves 0.26 m RMS from its start in these 3 s: an idle robot's error. On the
    # simulated clock the loop gives 2.3e-4 m (effort) and 4.6e-4 m (a velocity drive)
    # over these 3 s, and with nine whole-machine stalls of 0.18 s over 20 s 3.4e-4 and
    # 7.0e-4 m (tests/ros/test_ros_node.py). The bounds leave a factor of 9 (effort: the
    # issue's 2e-3 m) and 20 (a velocity drive, whose held speed drifts from the path
    # while the node is starved). A machine so loaded that the node missed more than a
    # tenth of its periods, or that timed the odometry out, is no measurement of the
    # loop (on 2 cores at load 11, normal policy: 63 % missed, 2.7e-2 m): then only the
    # loop closing is checked, against the idle 0.26 m.
    starved = s["timeouts"] or s["missed_periods"] > 0.1 * s["ticks"]
    if starved:
        limit = 0.2
    else:
        limit = 2e-3 if mode == "effort" else 1e-2
    assert s["tracking"]["rmse_position"] < limit, s
    assert s["odom_age_s"]["p50"] >= 0.01  # the robot's 10 ms latency is in every age
    counts = json.loads((tmp_path / "robot" / "robot.json").read_text())
    assert counts["commands"] > 100 and counts["dropped_commands"] == 0


def test_bad_messages_are_dropped_and_zero_efforts_follow_lost_odometry(tmp_path):
    """Bad odometry and commands from a third participant; then the odometry stops."""
    from omnihinf.ros import convert as cv
    from omnihinf.ros import dds
    from omnihinf.ros import msgs as m
    from omnihinf.ros.live import odometry_msg

    robot, node, d = _pair(
        tmp_path, "effort", node_s=30, extra_robot=["--odom-stop", "8.0"], extra_node=[]
    )
    try:
        part = dds.Participant(int(d))
        bad_odom = part.writer(dds.ODOM_TOPIC, m.Odometry)
        bad_cmd = part.writer(dds.EFFORT_TOPIC, m.Float64MultiArray)
        odom_in = part.reader(dds.ODOM_TOPIC, m.Odometry)
        est_in = part.reader(dds.ESTIMATE_TOPIC, m.Odometry)
        estimates = 0
        cmd_in = part.reader(dds.EFFORT_TOPIC, m.Float64MultiArray)
        last_odom, zero_at, running_seen = None, None, False
        t_end = time.time() + 25
        last_sent = 0.0
        confirmed = False
        while time.time() < t_end and not confirmed:
            now = time.time()
            for s in odom_in.take(N=100):  # the robot's (not the bad ones sent below)
                if isinstance(s, m.Odometry) and np.isfinite(s.pose.pose.position.x):
                    if abs(now - cv.from_stamp(s.header.stamp.sec, s.header.stamp.nanosec)) < 0.5:
                        last_odom, zero_at = now, None  # a zero before: a transient timeout
            estimates += sum(isinstance(s, m.Odometry) for s in est_in.take(N=100))
            for s in cmd_in.take(N=100):
                if isinstance(s, m.Float64MultiArray) and len(s.data) == 4:
                    if any(s.data):
                        running_seen, zero_at = True, None
                    elif running_seen and zero_at is None and last_odom is not None:
                        zero_at = now
            # the odometry stopped for good: none for 1 s after the first zero command
            confirmed = zero_at is not None and now - zero_at > 1.0
            if running_seen and now - last_sent > 0.02:  # until the end: discovery may lag
                last_sent = now
                x = np.array([np.nan, 0, 0, 0, 0, 0])
                bad_odom.write(odometry_msg(now, x))  # NaN pose
                bad_odom.write(odometry_msg(now - 1.0, np.zeros(6)))  # a stale stamp
                bad_cmd.write(m.Float64MultiArray(data=[0.1, 0.2, 0.3]))  # three values
            time.sleep(0.002)
        assert running_seen, (tmp_path / "node.log").read_text()
        assert zero_at is not None, "no zero efforts after the odometry stopped"
        assert estimates > 10
        delay = zero_at - last_odom
        # 0.1 s odometry timeout + one 10 ms tick on an idle machine (measured in
        # docs/ros2.md); the bound leaves room for a loaded CI machine
        assert delay < 0.5, delay
    finally:
        _end(node, robot)
    s = _node_summary(tmp_path)
    assert (
        s["dropped"]["nonfinite"] >= 1 and s["dropped"]["out_of_order"] + s["dropped"]["stale"] >= 1
    )
    assert s["timeouts"] >= 1
    counts = json.loads((tmp_path / "robot" / "robot.json").read_text())
    assert counts["dropped_commands"] >= 1 and counts["commands"] > 50
