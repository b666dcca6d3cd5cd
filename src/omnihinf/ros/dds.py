"""Cyclone DDS plumbing with ROS 2's wire conventions (extra ``ros``).

ROS 2 (rmw_cyclonedds) maps a topic ``/odom`` to the DDS topic ``rt/odom``, a message
type ``nav_msgs/msg/Odometry`` to ``nav_msgs::msg::dds_::Odometry_``
(:mod:`omnihinf.ros.msgs`), and uses by default the QoS reliable, volatile, keep last 10
(:func:`default_qos`). :func:`loopback_config` is a Cyclone configuration that binds to
the loopback interface ``lo`` only, without multicast, with the unicast peer
``127.0.0.1``: nothing leaves the machine (the tests use it; ``--loopback``).
"""

from __future__ import annotations

import os

from omnihinf.errors import ConfigError, require

#: The topics the node and the simulated robot exchange (ROS names).
ODOM_TOPIC = "/odom"
JOINT_TOPIC = "/joint_states"
EFFORT_TOPIC = "/wheel_effort_controller/commands"
VELOCITY_TOPIC = "/wheel_velocity_controller/commands"
TWIST_TOPIC = "/cmd_vel"
#: The node's filter estimate (nav_msgs/Odometry, stamped when computed).
ESTIMATE_TOPIC = "/estimate"
#: Output mode -> the topic it publishes on.
OUTPUT_TOPICS = {"effort": EFFORT_TOPIC, "wheel-velocity": VELOCITY_TOPIC, "twist": TWIST_TOPIC}
#: ROS 2 domain ids a participant may use (``ROS_DOMAIN_ID``; 0..232 per the ROS 2 docs).
MAX_DOMAIN_ID = 232


def dds_topic(name: str) -> str:
    """The DDS topic name of a ROS topic (``/odom`` -> ``rt/odom``)."""
    if not name.startswith("/") or name.endswith("/") or "//" in name or " " in name:
        raise ConfigError(f"topic: {name!r} is not an absolute ROS topic name like /odom")
    return "rt" + name


def loopback_config(max_participants: int = 10) -> str:
    """A Cyclone DDS configuration (XML) on ``lo`` only: no multicast, peer 127.0.0.1."""
    return (
        '<CycloneDDS xmlns="https://cdds.io/config"><Domain id="any">'
        '<General><Interfaces><NetworkInterface name="lo"/></Interfaces>'
        "<AllowMulticast>false</AllowMulticast></General>"
        "<Discovery><ParticipantIndex>auto</ParticipantIndex>"
        f"<MaxAutoParticipantIndex>{int(max_participants)}</MaxAutoParticipantIndex>"
        '<Peers><Peer address="127.0.0.1"/></Peers></Discovery>'
        "</Domain></CycloneDDS>"
    )


def use_loopback() -> None:
    """Make this process's Cyclone DDS use :func:`loopback_config` (before any participant)."""
    os.environ["CYCLONEDDS_URI"] = loopback_config()


def check_domain(domain_id: int) -> int:
    """A valid ROS 2 domain id, or :class:`ConfigError`."""
    d = int(domain_id)
    if not 0 <= d <= MAX_DOMAIN_ID:
        raise ConfigError(f"domain_id: must be in 0..{MAX_DOMAIN_ID}, got {domain_id}")
    return d


def default_qos():
    """ROS 2's default QoS (reliable, volatile, keep last 10) and plain CDR (XCDR1)."""
    qos = require("cyclonedds.qos", "ros", "the ROS 2 node over DDS")
    from cyclonedds.util import duration

    P = qos.Policy
    return qos.Qos(
        P.Reliability.Reliable(max_blocking_time=duration(milliseconds=100)),
        P.Durability.Volatile,
        P.History.KeepLast(10),
        P.DataRepresentation(use_cdrv0_representation=True),
    )


class Participant:
    """A DDS participant with readers and writers of ROS topics (default QoS)."""

    def __init__(self, domain_id: int = 0) -> None:
        require("cyclonedds", "ros", "the ROS 2 node over DDS")
        from cyclonedds.domain import DomainParticipant

        self.domain_id = check_domain(domain_id)
        self.dp = DomainParticipant(self.domain_id)
        self.qos = default_qos()

    def writer(self, ros_topic: str, msg_type):
        """A data writer of ``msg_type`` on the ROS topic ``ros_topic``."""
        from cyclonedds.pub import DataWriter
        from cyclonedds.topic import Topic

        return DataWriter(self.dp, Topic(self.dp, dds_topic(ros_topic), msg_type), qos=self.qos)

    def reader(self, ros_topic: str, msg_type):
        """A data reader of ``msg_type`` on the ROS topic ``ros_topic``."""
        from cyclonedds.sub import DataReader
        from cyclonedds.topic import Topic

        return DataReader(self.dp, Topic(self.dp, dds_topic(ros_topic), msg_type), qos=self.qos)
