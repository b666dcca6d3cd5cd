"""The node and the simulated robot on a simulated clock (deterministic, no DDS).

:func:`simulated_loop` runs :class:`~omnihinf.ros.node.HInfNode` against
:class:`~omnihinf.ros.robot.SimRobot` in one process on an event grid of half a
period: the robot steps at ``t = k dt``, the node ticks half a period later, and each
odometry message arrives ``odom_latency`` s after the state it describes (as in the
two-process loop over DDS, without its scheduling and transport delays). It isolates
what the control design and the latency cost from what the operating system adds.
"""

from __future__ import annotations

import numpy as np

from omnihinf.model.params import RobotParams
from omnihinf.ros import convert as cv
from omnihinf.ros.node import HInfNode, OdomSample
from omnihinf.ros.robot import SimRobot


def simulated_loop(
    reference,
    output: str = "effort",
    params: RobotParams | None = None,
    dt: float = 0.01,
    odom_latency: float = 0.01,
    duration: float = 20.0,
    odom_stop: float | None = None,
    stalls=(),
    odom_stalls=(),
    **node_kw,
):
    """Run node and robot for ``duration`` s; returns ``(node, robot, commands)``.

    Parameters
    ----------
    reference : omnihinf.sim.references.Reference
    output : {"effort", "wheel-velocity", "twist"}
        The node's output mode and the robot's input mode.
    params : RobotParams, optional
    dt : float
        Node period and robot step, s.
    odom_latency : float
        Delay of each odometry message, s (rounded to the grid of ``dt / 2``).
    duration : float
        Length of the run, s.
    odom_stop : float, optional
        No odometry stamped after this time, s.
    stalls : sequence of (float, float)
        ``(start, length)`` windows (s) in which the machine is starved of the CPU
        (a host that takes its virtual CPUs away): the node neither ticks nor
        receives, and the odometry due meanwhile arrives only after the node's first
        tick after the window (the simulated robot catches up later than the node).
        The robot's motion is that of a real-time robot holding the last command.
    odom_stalls : sequence of (float, float)
        ``(start, length)`` windows (s) in which only the robot's process is starved:
        its odometry is released at the window's end while the node runs on (a timeout
        when longer than the node's ``odom_timeout``).
    **node_kw
        Further arguments of :class:`HInfNode`.

    Returns
    -------
    tuple
        The node (its :meth:`~HInfNode.summary`), the robot, and the list of
        ``(time s, command, node state)`` of every tick.
    """
    params = params if params is not None else RobotParams()
    node = HInfNode(params, reference, dt=dt, output=output, **node_kw)
    rob = SimRobot(params, input=output, odom_latency=odom_latency)
    h = dt / 2
    cmds = []
    windows = [(float(a), float(a) + float(b)) for a, b in stalls]
    quiet = [(float(a), float(a) + float(b)) for a, b in odom_stalls]
    inbox: list = []
    held = False  # odometry held back by a stall until the node's next tick
    for k in range(int(round(duration / h))):
        now = k * h
        starved = any(a <= now < b for a, b in windows)
        if not any(a <= now < b for a, b in quiet):
            inbox.extend(rob.due_odometry(now))
        held = (held or starved) and bool(inbox)
        if not starved and not held:
            for st, x in inbox:
                if odom_stop is None or st < odom_stop:
                    node.on_odometry(OdomSample(st, x[[0, 2, 4]], cv.body_twist(x)), now)
            inbox.clear()
        if k % 2 == 0:
            rob.step(now, dt)
        elif not starved:
            held = False
            cmd, state = node.tick(now)
            cmds.append((now, np.asarray(cmd), state))
            rob.on_command(cmd, now)
    return node, rob, cmds
