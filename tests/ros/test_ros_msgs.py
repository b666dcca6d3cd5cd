"""The DDS message types are byte-compatible with ROS 2's CDR; names and QoS as ROS 2's."""

import numpy as np
import pytest

pytestmark = pytest.mark.ros


@pytest.fixture(scope="module")
def ts():
    from rosbags.typesys import Stores, get_typestore

    return get_typestore(Stores.ROS2_HUMBLE)


def _ros(ts, name, **kw):
    return ts.types[name](**kw)


def test_odometry_bytes_equal_ros2_cdr(ts):
    from omnihinf.ros.live import odometry_msg

    x = np.array([1.25, 0.5, -0.75, 0.1, 2.5, -0.3])
    ours = bytes(odometry_msg(1234.5678, x).serialize())
    from omnihinf.ros import convert as cv

    T = ts.types
    sec, ns = cv.to_stamp(1234.5678)
    v, vn, w = cv.body_twist(x)
    q = cv.yaw_quaternion(x[4])
    ref = T["nav_msgs/msg/Odometry"](
        header=T["std_msgs/msg/Header"](
            stamp=T["builtin_interfaces/msg/Time"](sec=sec, nanosec=ns), frame_id="odom"
        ),
        child_frame_id="base_link",
        pose=T["geometry_msgs/msg/PoseWithCovariance"](
            pose=T["geometry_msgs/msg/Pose"](
                position=T["geometry_msgs/msg/Point"](x=1.25, y=-0.75, z=0.0),
                orientation=T["geometry_msgs/msg/Quaternion"](x=0.0, y=0.0, z=q[2], w=q[3]),
            ),
            covariance=np.zeros(36),
        ),
        twist=T["geometry_msgs/msg/TwistWithCovariance"](
            twist=T["geometry_msgs/msg/Twist"](
                linear=T["geometry_msgs/msg/Vector3"](x=v, y=vn, z=0.0),
                angular=T["geometry_msgs/msg/Vector3"](x=0.0, y=0.0, z=w),
            ),
            covariance=np.zeros(36),
        ),
    )
    theirs = bytes(ts.serialize_cdr(ref, "nav_msgs/msg/Odometry"))
    assert ours == theirs
    from omnihinf.ros.msgs import Odometry

    back = Odometry.deserialize(theirs)
    assert back.pose.pose.position.x == 1.25 and back.header.stamp.sec == sec


def test_joint_state_float_array_twist_bytes(ts):
    from omnihinf.ros import msgs as m

    T = ts.types
    js = m.JointState(
        header=m.Header(m.Time(7, 11), "base_link"),
        name=["wheel_1", "wheel_2", "wheel_3", "wheel_4"],
        position=[0.1, 0.2, 0.3, 0.4],
        velocity=[1.0, -1.0, 2.0, -2.0],
        effort=[],
    )
    ref = T["sensor_msgs/msg/JointState"](
        header=T["std_msgs/msg/Header"](
            stamp=T["builtin_interfaces/msg/Time"](sec=7, nanosec=11), frame_id="base_link"
        ),
        name=["wheel_1", "wheel_2", "wheel_3", "wheel_4"],
        position=np.array([0.1, 0.2, 0.3, 0.4]),
        velocity=np.array([1.0, -1.0, 2.0, -2.0]),
        effort=np.zeros(0),
    )
    assert bytes(js.serialize()) == bytes(ts.serialize_cdr(ref, "sensor_msgs/msg/JointState"))
    fa = m.Float64MultiArray(
        layout=m.MultiArrayLayout([m.MultiArrayDimension("wheels", 4, 4)], 0),
        data=[0.5, -0.25, 1e-3, 3.0],
    )
    fref = T["std_msgs/msg/Float64MultiArray"](
        layout=T["std_msgs/msg/MultiArrayLayout"](
            dim=[T["std_msgs/msg/MultiArrayDimension"](label="wheels", size=4, stride=4)],
            data_offset=0,
        ),
        data=np.array([0.5, -0.25, 1e-3, 3.0]),
    )
    assert bytes(fa.serialize()) == bytes(ts.serialize_cdr(fref, "std_msgs/msg/Float64MultiArray"))
    tw = m.Twist(m.Vector3(0.5, -0.1, 0.0), m.Vector3(0.0, 0.0, 0.3))
    tref = T["geometry_msgs/msg/Twist"](
        linear=T["geometry_msgs/msg/Vector3"](x=0.5, y=-0.1, z=0.0),
        angular=T["geometry_msgs/msg/Vector3"](x=0.0, y=0.0, z=0.3),
    )
    assert bytes(tw.serialize()) == bytes(ts.serialize_cdr(tref, "geometry_msgs/msg/Twist"))


def test_ros2_type_and_topic_names_and_qos():
    from cyclonedds.qos import Policy

    from omnihinf.errors import ConfigError
    from omnihinf.ros import dds
    from omnihinf.ros import msgs as m

    assert m.Odometry.__idl_typename__ == "nav_msgs::msg::dds_::Odometry_"
    assert m.JointState.__idl_typename__ == "sensor_msgs::msg::dds_::JointState_"
    assert m.Float64MultiArray.__idl_typename__ == "std_msgs::msg::dds_::Float64MultiArray_"
    assert m.Twist.__idl_typename__ == "geometry_msgs::msg::dds_::Twist_"
    assert dds.dds_topic("/odom") == "rt/odom"
    assert dds.dds_topic(dds.EFFORT_TOPIC) == "rt/wheel_effort_controller/commands"
    with pytest.raises(ConfigError, match="topic"):
        dds.dds_topic("odom")
    qos = dds.default_qos()
    assert qos[Policy.History] == Policy.History.KeepLast(10)
    assert qos[Policy.Durability] == Policy.Durability.Volatile
    assert isinstance(qos[Policy.Reliability], Policy.Reliability.Reliable)
    assert qos[Policy.DataRepresentation] == Policy.DataRepresentation(
        use_cdrv0_representation=True
    )
    xml = dds.loopback_config()
    assert '<NetworkInterface name="lo"/>' in xml and "<AllowMulticast>false" in xml
    assert '<Peer address="127.0.0.1"/>' in xml
    with pytest.raises(ConfigError, match="domain_id"):
        dds.check_domain(300)
