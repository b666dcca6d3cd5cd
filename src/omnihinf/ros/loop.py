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
    for k in range(int(round(duration / h))):
        now = k * h
        for st, x in rob.due_odometry(now):
            if odom_stop is None or st < odom_stop:
                node.on_odometry(OdomSample(st, x[[0, 2, 4]], cv.body_twist(x)), now)
        if k % 2 == 0:
            rob.step(now, dt)
        else:
            cmd, state = node.tick(now)
            cmds.append((now, np.asarray(cmd), state))
            rob.on_command(cmd, now)
    return node, rob, cmds
