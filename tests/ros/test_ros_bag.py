"""ROS 2 bags: written by simulate --bag / ros export, read back by rosbags, imported."""

import json

import numpy as np
import pytest
from click.testing import CliRunner

from omnihinf.cli import main
from omnihinf.errors import ConfigError
from omnihinf.model.params import RobotParams
from omnihinf.ros import convert as cv
from omnihinf.sim.experiment import RunConfig, run

pytestmark = pytest.mark.ros

P = RobotParams()


@pytest.fixture(scope="module")
def res():
    return run(RunConfig(path="path1", dt=0.01, duration=2.0, estimator="hinf"))


@pytest.fixture(scope="module")
def ts():
    from rosbags.typesys import Stores, get_typestore

    return get_typestore(Stores.ROS2_HUMBLE)


def _read_raw(bag, ts, topic):
    """(log time, message) of a topic read with rosbags' own reader."""
    from rosbags.rosbag2 import Reader

    with Reader(bag) as r:
        cons = [c for c in r.connections if c.topic == topic]
        return [(t, ts.deserialize_cdr(raw, c.msgtype)) for c, t, raw in r.messages(cons)]


def test_bag_round_trip_through_rosbags(res, ts, tmp_path):
    from omnihinf.ros.bag import TOPICS, write_bag

    bag = write_bag(res, tmp_path / "bag", P, epoch=1.7e9)
    assert (bag / "metadata.yaml").is_file() and list(bag.glob("*.mcap"))
    odom = _read_raw(bag, ts, "/odom")
    assert len(odom) == len(res.t)  # one message per step
    stamps = np.array([cv.from_stamp(m.header.stamp.sec, m.header.stamp.nanosec) for _, m in odom])
    assert np.all(np.diff(stamps) > 0)
    assert np.allclose(stamps - 1.7e9, res.t, atol=1e-6)
    pos = np.array([[m.pose.pose.position.x, m.pose.pose.position.y] for _, m in odom])
    assert np.abs(pos - res.x[:, [0, 2]]).max() <= 1e-9
    yaw = np.array(
        [cv.quaternion_yaw([getattr(m.pose.pose.orientation, a) for a in "xyzw"]) for _, m in odom]
    )
    assert np.abs(yaw - res.x[:, 4]).max() <= 1e-9
    assert {m.header.frame_id for _, m in odom} == {"odom"}
    assert {m.child_frame_id for _, m in odom} == {"base_link"}
    js = _read_raw(bag, ts, "/joint_states")
    assert len(js) == len(res.t) and list(js[0][1].name) == list(cv.WHEEL_JOINTS)
    assert np.allclose([m.effort for _, m in js], P.I * res.u, rtol=0, atol=1e-12)
    cmd = _read_raw(bag, ts, "/wheel_effort_controller/commands")
    assert np.allclose([m.data for _, m in cmd], P.I * res.u, rtol=0, atol=1e-12)
    for topic in TOPICS:
        assert _read_raw(bag, ts, topic), topic
    path = _read_raw(bag, ts, "/reference")
    assert len(path) == 1 and len(path[0][1].poses) == len(res.t)


def test_read_bag_gives_the_trajectory_back(res, tmp_path):
    from omnihinf.ros.bag import read_bag, write_bag

    r = read_bag(write_bag(res, tmp_path / "bag", P))
    assert np.allclose(r.t, res.t, atol=1e-9)
    assert np.abs(r.x - res.x).max() < 1e-12
    assert np.abs(r.x_hat - res.x_hat).max() < 1e-12
    assert np.abs(r.u - res.u).max() < 1e-15
    assert np.abs(r.x_ref[:, [0, 2, 4]] - res.x_ref[:, [0, 2, 4]]).max() < 1e-12
    assert r.info["torques"] == "commands"


def _foreign_bag(res, path, ts, storage):
    """A bag as a robot's driver would log it, written with rosbags (not by omnihinf)."""
    from rosbags.rosbag2 import Writer

    T = ts.types
    epoch = 1_700_000_000  # whole seconds: the stamps are exact, as a driver's are
    with Writer(path, version=8, storage_plugin=storage) as w:
        co = w.add_connection("/odom", "nav_msgs/msg/Odometry", typestore=ts)
        cj = w.add_connection("/joint_states", "sensor_msgs/msg/JointState", typestore=ts)
        for k, t in enumerate(res.t):
            sec, ns = cv.to_stamp(t)
            sec += epoch
            hdr = T["std_msgs/msg/Header"](
                stamp=T["builtin_interfaces/msg/Time"](sec=sec, nanosec=ns), frame_id="odom"
            )
            x = res.x[k]
            q = cv.yaw_quaternion(x[4])
            v, vn, om = cv.body_twist(x)
            msg = T["nav_msgs/msg/Odometry"](
                header=hdr,
                child_frame_id="base_link",
                pose=T["geometry_msgs/msg/PoseWithCovariance"](
                    pose=T["geometry_msgs/msg/Pose"](
                        position=T["geometry_msgs/msg/Point"](x=x[0], y=x[2], z=0.0),
                        orientation=T["geometry_msgs/msg/Quaternion"](x=0, y=0, z=q[2], w=q[3]),
                    ),
                    covariance=np.zeros(36),
                ),
                twist=T["geometry_msgs/msg/TwistWithCovariance"](
                    twist=T["geometry_msgs/msg/Twist"](
                        linear=T["geometry_msgs/msg/Vector3"](x=v, y=vn, z=0.0),
                        angular=T["geometry_msgs/msg/Vector3"](x=0.0, y=0.0, z=om),
                    ),
                    covariance=np.zeros(36),
                ),
            )
            tns = epoch * 1_000_000_000 + int(round(t * 1e9))
            w.write(co, tns, ts.serialize_cdr(msg, "nav_msgs/msg/Odometry"))
            # the driver lists its joints in its own order
            names = ["wheel_3", "wheel_1", "wheel_4", "wheel_2"]
            eff = P.I * res.u[k][[2, 0, 3, 1]]
            js = T["sensor_msgs/msg/JointState"](
                header=hdr,
                name=names,
                position=np.zeros(4),
                velocity=np.zeros(4),
                effort=eff,
            )
            w.write(cj, tns, ts.serialize_cdr(js, "sensor_msgs/msg/JointState"))


@pytest.mark.parametrize("storage", ["mcap", "sqlite3"])
def test_foreign_bag_imports_like_the_csv(res, ts, tmp_path, storage):
    from rosbags.rosbag2 import StoragePlugin

    from omnihinf.ros.bag import read_pose_log
    from omnihinf.sim.trajlog import read_trajectory

    res.to_csv(tmp_path / "trajectory.csv")
    csv = read_trajectory(tmp_path / "trajectory.csv")
    bag = tmp_path / "driver_bag"
    _foreign_bag(res, bag, ts, StoragePlugin.MCAP if storage == "mcap" else StoragePlugin.SQLITE3)
    out = tmp_path / "imported"
    r = CliRunner().invoke(main, ["ros", "import", str(bag), "--out", str(out)])
    assert r.exit_code == 0, r.output
    imp = read_trajectory(out / "trajectory.csv")
    assert np.allclose(imp.t, csv.t, atol=2e-9)
    # the CSV keeps 9 significant digits
    assert np.allclose(imp.x, csv.x, rtol=1e-8, atol=1e-12)
    assert np.allclose(imp.u, csv.u, rtol=1e-8, atol=1e-15)
    log = read_pose_log(bag)
    assert set(log) == {"t", "x", "y", "theta", "effort1", "effort2", "effort3", "effort4"}
    assert np.allclose(log["x"], res.x[:, 0], atol=1e-12)
    assert np.allclose(log["theta"], res.x[:, 4], atol=1e-12)
    for j in range(4):
        assert np.allclose(log[f"effort{j + 1}"], P.I * res.u[:, j], atol=1e-12)
    m = json.loads((out / "metrics.json").read_text())
    assert m["torques"] == "joint efforts" and m["epoch"] == pytest.approx(1.7e9)
    assert np.isnan(m["rmse"]["x1"])  # no reference in a driver's bag


def test_simulate_bag_and_export(tmp_path):
    out = tmp_path / "run"
    args = ["simulate", "--path", "path2", "--dt", "0.02", "--duration", "1", "--out", str(out)]
    r = CliRunner().invoke(main, args + ["--bag", "--bag-epoch", "100"])
    assert r.exit_code == 0, r.output
    from omnihinf.ros.bag import read_bag
    from omnihinf.sim.trajlog import read_trajectory

    b = read_bag(out / "bag")
    csv = read_trajectory(out / "trajectory.csv")
    assert len(b.t) == len(csv.t) == 50 and b.info["epoch"] == pytest.approx(100.0)
    assert np.allclose(b.x[:, [0, 2, 4]], csv.x[:, [0, 2, 4]], rtol=1e-8, atol=1e-12)
    r = CliRunner().invoke(main, args + ["--bag"])  # again: the bag is replaced
    assert r.exit_code == 0, r.output
    r = CliRunner().invoke(main, ["ros", "export", str(out), "--out", str(tmp_path / "exp")])
    assert r.exit_code == 0, r.output
    assert len(read_bag(tmp_path / "exp").t) == 50
    r = CliRunner().invoke(main, ["ros", "export", str(out), "--out", str(tmp_path / "exp")])
    assert r.exit_code == 2 and "exists" in r.output
    r = CliRunner().invoke(main, ["simulate", "--path", "path2", "--duration", "1", "--bag"])
    assert r.exit_code == 2 and "--bag: needs --out" in r.output


def test_animate_and_report_take_a_bag(res, tmp_path):
    from omnihinf.ros.bag import write_bag

    bag = write_bag(res, tmp_path / "bag", P)
    args = ["animate", str(bag), "--out", str(tmp_path / "a.gif"), "--speed", "4", "--fps", "4"]
    r = CliRunner().invoke(main, args + ["--dpi", "20"])
    assert r.exit_code == 0, r.output
    assert (tmp_path / "a.gif").stat().st_size > 100
    pytest.importorskip("plotly")
    r = CliRunner().invoke(main, ["report", str(bag)])
    assert r.exit_code == 0, r.output
    assert (tmp_path / "bag_report.html").is_file()


def test_bad_bags(res, ts, tmp_path):
    from rosbags.rosbag2 import Writer

    from omnihinf.ros.bag import read_bag, read_pose_log

    with pytest.raises(ConfigError, match="bag: not found"):
        read_bag(tmp_path / "nothing")
    (tmp_path / "plain").mkdir()
    with pytest.raises(ConfigError, match="not a readable ROS bag"):
        read_bag(tmp_path / "plain")
    T = ts.types
    nood = tmp_path / "no_odom"
    with Writer(nood, version=8) as w:
        c = w.add_connection("/chatter", "std_msgs/msg/String", typestore=ts)
        w.write(c, 1, ts.serialize_cdr(T["std_msgs/msg/String"](data="hi"), "std_msgs/msg/String"))
    with pytest.raises(
        ConfigError, match=r"odom_topic: the bag has no messages on '/odom' \(topics: /chatter\)"
    ):
        read_pose_log(nood)
    r = CliRunner().invoke(main, ["ros", "import", str(nood), "--out", str(tmp_path / "o")])
    assert r.exit_code == 2 and "--odom-topic" in r.output
    # NaN poses and wrong effort lengths: dropped and counted
    from omnihinf.sim.simulate import SimResult

    bad = SimResult(**{**res.__dict__, "x": res.x.copy(), "u": res.u.copy()})
    bad.x[5, 0] = np.nan
    bag = tmp_path / "nan_bag"
    from omnihinf.ros.bag import write_bag

    write_bag(bad, bag, P)
    b = read_bag(bag)
    assert len(b.t) == len(res.t) - 1 and b.info["dropped"]["odom"] == 1
    allnan = SimResult(**{**res.__dict__, "x": np.full_like(res.x, np.nan)})
    write_bag(allnan, tmp_path / "all_nan", P)
    with pytest.raises(ConfigError, match="usable message"):
        read_bag(tmp_path / "all_nan")
    with pytest.raises(
        ConfigError, match=r"wheel_joints: /joint_states has no joint\(s\) \['w1'\]"
    ):
        from omnihinf.ros.bag import BagTopics

        read_bag(bag, BagTopics(wheel_joints=("w1", "wheel_2", "wheel_3", "wheel_4")))
    short = tmp_path / "short"
    with Writer(short, version=8) as w:
        co = w.add_connection("/odom", "nav_msgs/msg/Odometry", typestore=ts)
        cj = w.add_connection("/joint_states", "sensor_msgs/msg/JointState", typestore=ts)
        for k in range(3):
            hdr = T["std_msgs/msg/Header"](
                stamp=T["builtin_interfaces/msg/Time"](sec=k, nanosec=0), frame_id="odom"
            )
            od = T["nav_msgs/msg/Odometry"](
                header=hdr,
                child_frame_id="base_link",
                pose=T["geometry_msgs/msg/PoseWithCovariance"](
                    pose=T["geometry_msgs/msg/Pose"](
                        position=T["geometry_msgs/msg/Point"](x=0.1 * k, y=0.0, z=0.0),
                        orientation=T["geometry_msgs/msg/Quaternion"](x=0, y=0, z=0, w=1),
                    ),
                    covariance=np.zeros(36),
                ),
                twist=T["geometry_msgs/msg/TwistWithCovariance"](
                    twist=T["geometry_msgs/msg/Twist"](
                        linear=T["geometry_msgs/msg/Vector3"](x=0, y=0, z=0),
                        angular=T["geometry_msgs/msg/Vector3"](x=0, y=0, z=0),
                    ),
                    covariance=np.zeros(36),
                ),
            )
            w.write(co, k * 10**9, ts.serialize_cdr(od, "nav_msgs/msg/Odometry"))
            js = T["sensor_msgs/msg/JointState"](
                header=hdr,
                name=list(cv.WHEEL_JOINTS),
                position=np.zeros(4),
                velocity=np.zeros(4),
                effort=np.zeros(3),  # one short
            )
            w.write(cj, k * 10**9, ts.serialize_cdr(js, "sensor_msgs/msg/JointState"))
    b = read_bag(short)
    assert b.info["dropped"]["joint_states"] == 3 and b.info["torques"] == "none"
    assert np.all(np.isnan(b.u))
    # zero twist while the pose moves (a driver that leaves it empty): velocity from poses
    assert np.allclose(b.x[:, 1], 0.1)
    assert "effort1" not in read_pose_log(short)


def test_a_ros1_bag_imports(tmp_path):
    from rosbags.rosbag1 import Writer
    from rosbags.typesys import Stores, get_typestore

    from omnihinf.ros.bag import is_bag, read_bag

    ts1 = get_typestore(Stores.ROS1_NOETIC)
    T = ts1.types
    path = tmp_path / "log.bag"
    with Writer(path) as w:
        c = w.add_connection("/odom", "nav_msgs/msg/Odometry", typestore=ts1)
        for k in range(5):
            hdr = T["std_msgs/msg/Header"](
                seq=k, stamp=T["builtin_interfaces/msg/Time"](sec=k, nanosec=0), frame_id="odom"
            )
            vec = T["geometry_msgs/msg/Vector3"]
            od = T["nav_msgs/msg/Odometry"](
                header=hdr,
                child_frame_id="base_link",
                pose=T["geometry_msgs/msg/PoseWithCovariance"](
                    pose=T["geometry_msgs/msg/Pose"](
                        position=T["geometry_msgs/msg/Point"](x=0.1 * k, y=0.0, z=0.0),
                        orientation=T["geometry_msgs/msg/Quaternion"](x=0.0, y=0.0, z=0.0, w=1.0),
                    ),
                    covariance=np.zeros(36),
                ),
                twist=T["geometry_msgs/msg/TwistWithCovariance"](
                    twist=T["geometry_msgs/msg/Twist"](
                        linear=vec(x=0.1, y=0.0, z=0.0), angular=vec(x=0.0, y=0.0, z=0.0)
                    ),
                    covariance=np.zeros(36),
                ),
            )
            w.write(c, k * 10**9, ts1.serialize_ros1(od, "nav_msgs/msg/Odometry"))
    assert is_bag(path)
    r = read_bag(path)
    assert np.allclose(r.x[:, 0], 0.1 * np.arange(5)) and np.allclose(r.x[:, 1], 0.1)
    assert r.info["torques"] == "none" and np.all(np.isnan(r.u))


@pytest.mark.core
def test_identify_reads_a_driver_bag_like_the_csv(ts, tmp_path):
    from rosbags.rosbag2 import StoragePlugin

    from omnihinf.model.params import PRESETS

    true = PRESETS["light"]
    r = CliRunner().invoke(
        main,
        ["excite", "--duration", "8", "--out", str(tmp_path / "ex.csv"), "--half-width", "0.8"],
    )
    assert r.exit_code == 0, r.output
    run_ = run(RunConfig(path=str(tmp_path / "ex.csv"), params=true, dt=4e-3, duration=6.0))
    rows = np.column_stack([run_.t, run_.x[:, [0, 2, 4]], run_.u])
    csv = tmp_path / "log.csv"
    np.savetxt(csv, rows, delimiter=",", header="t,x,y,theta,u1,u2,u3,u4", comments="", fmt="%.17g")
    bag = tmp_path / "driver_bag"
    global P
    saved, P = P, true  # _foreign_bag logs joint efforts as the robot's I x motor torque
    try:
        _foreign_bag(run_, bag, ts, StoragePlugin.MCAP)
    finally:
        P = saved
    known = tmp_path / "known.toml"
    known.write_text("".join(f"{k} = {getattr(true, k)}\n" for k in ("r", "d", "I", "u_max")))
    fitted = {}
    for name, log in (("csv", csv), ("bag", bag)):
        out = tmp_path / f"{name}.toml"
        r = CliRunner().invoke(
            main, ["identify", str(log), "--known", str(known), "--out", str(out)]
        )
        assert r.exit_code == 0, r.output
        fitted[name] = RobotParams.from_toml(out)
    for k in ("M", "J", "Bv", "Bvn", "Bw", "Cv", "Cvn", "Cw"):
        a, b = getattr(fitted["csv"], k), getattr(fitted["bag"], k)
        assert b == pytest.approx(a, rel=1e-6), k
    assert fitted["bag"].M == pytest.approx(true.M, rel=0.02)


def test_export_recursive_writes_a_bag_beside_every_run_and_resumes(res, tmp_path):
    """A study's output tree: a bag beside every trajectory.csv; a second pass keeps them."""
    from omnihinf.ros.bag import read_bag
    from omnihinf.sim.trajlog import read_trajectory

    study = tmp_path / "study"
    runs = [study / "runs" / "0001", study / "runs" / "0002", study / "extra" / "a" / "run"]
    for d in runs:  # the same run in each
        d.mkdir(parents=True)
        res.to_csv(d / "trajectory.csv")
    (study / "summary.csv").write_text("no run here\n")
    r = CliRunner().invoke(main, ["ros", "export", str(study), "--recursive", "--epoch", "5"])
    assert r.exit_code == 0, r.output
    assert "3 runs: bags written 3, kept 0" in r.output
    csv = read_trajectory(runs[0] / "trajectory.csv")
    for d in runs:
        b = read_bag(d / "bag")
        assert len(b.t) == len(csv.t) and b.info["epoch"] == pytest.approx(5.0)
        assert np.allclose(b.x[:, [0, 2, 4]], csv.x[:, [0, 2, 4]], rtol=1e-8, atol=1e-12)
    # interrupted: one bag missing; the next pass writes it and keeps the others
    import shutil

    shutil.rmtree(runs[1] / "bag")
    mtime = (runs[0] / "bag" / "metadata.yaml").stat().st_mtime_ns
    r = CliRunner().invoke(main, ["ros", "export", str(study), "--recursive"])
    assert r.exit_code == 0 and "3 runs: bags written 1, kept 2" in r.output, r.output
    assert (runs[0] / "bag" / "metadata.yaml").stat().st_mtime_ns == mtime
    assert (runs[1] / "bag" / "metadata.yaml").is_file()
    r = CliRunner().invoke(main, ["ros", "export", str(study), "--recursive", "--overwrite"])
    assert r.exit_code == 0 and "3 runs: bags written 3, kept 0" in r.output, r.output


def test_export_recursive_bad_input(tmp_path):
    empty = tmp_path / "empty"
    empty.mkdir()
    r = CliRunner().invoke(main, ["ros", "export", str(empty), "--recursive"])
    assert r.exit_code == 2 and "no trajectory.csv under" in r.output, r.output
    r = CliRunner().invoke(main, ["ros", "export", str(empty), "--recursive", "--out", "x"])
    assert r.exit_code == 2 and "--out: not with --recursive" in r.output, r.output
    r = CliRunner().invoke(main, ["ros", "export", str(empty), "--overwrite"])
    assert r.exit_code == 2 and "--overwrite: only with --recursive" in r.output, r.output
