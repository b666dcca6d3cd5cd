"""ROS 2 without a ROS install: bags out and in, the controller as a node over DDS.

* :mod:`~omnihinf.ros.convert`: REP 105 frames, quaternions, body twists, wheel speeds,
  stamps (NumPy only).
* :mod:`~omnihinf.ros.bagwrite`, :mod:`~omnihinf.ros.bag`: rosbag2 (MCAP) bags of a run,
  and any ROS bag back in (rosbags).
* :mod:`~omnihinf.ros.msgs`: the ROS 2 message types as Cyclone DDS IDL structs.
* :mod:`~omnihinf.ros.dds`: ROS 2's topic names, type names and default QoS; a
  loopback-only Cyclone configuration.
* :mod:`~omnihinf.ros.node`: :class:`HInfNode`, the node's logic (filter, controller,
  output modes, safety).
* :mod:`~omnihinf.ros.robot`: :class:`SimRobot`, a simulated robot for the other side.
* :mod:`~omnihinf.ros.live`: both on DDS in real time.

Everything but :mod:`convert`, :mod:`node` and :mod:`robot` needs the extra ``ros``
(``pip install 'omnihinf[ros]'``: rosbags, cyclonedds); see ``docs/ros2.md``.
"""

from omnihinf.ros.node import HInfNode, OdomSample
from omnihinf.ros.robot import SimRobot

__all__ = ["HInfNode", "OdomSample", "SimRobot"]
