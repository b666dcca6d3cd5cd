"""The ROS node's and simulated robot's logic, without DDS (deterministic clock)."""

import numpy as np
import pytest

from omnihinf.errors import ConfigError
from omnihinf.model.params import RobotParams
from omnihinf.ros import convert as cv
from omnihinf.ros.loop import simulated_loop
from omnihinf.ros.node import HInfNode, OdomSample, check_output, make_controller
from omnihinf.ros.robot import SimRobot
from omnihinf.sim.references import get_reference

P = RobotParams()


def _loop(mode, duration=4.0, stop_odom=None):
    return simulated_loop(get_reference("path1"), mode, P, duration=duration, odom_stop=stop_odom)


def _ref_spread(duration):
    ref = get_reference("path1")
    t = np.linspace(0, duration, 200)
    x, _ = ref.sample(t)
    return float(np.sqrt(np.mean((x[:, 0] - x[0, 0]) ** 2 + (x[:, 2] - x[0, 2]) ** 2)))


@pytest.mark.parametrize("mode", ["effort", "wheel-velocity", "twist"])
def test_each_output_mode_closes_the_loop(mode):
    node, rob, _ = _loop(mode)
    s = node.summary()
    assert s["accepted"] == rob.counts["odometry"] and s["dropped"] == {
        "nonfinite": 0,
        "out_of_order": 0,
        "stale": 0,
    }
    # omnihinf simulate with the same information (discrete design, the filter on a pose
    # 10 ms old, the command effective 10 ms later) tracks path1 to 2.0e-4 m position
    # RMSE over 20 s; this loop gives 2.3e-4 (effort) and 4.3e-4 m (a velocity drive's
    # lag) over these 4 s. 2e-3 m is the target and under a hundredth of the
    # path's own spread from its start over these 4 s (0.45 m RMS)
    assert s["tracking"]["rmse_position"] < 2e-3 < 0.01 * _ref_spread(4.0)
    assert rob.counts["dropped_commands"] == 0


def test_zero_command_after_odometry_stops():
    node, _, cmds = _loop("effort", duration=3.0, stop_odom=2.0)
    last_odom = max(t for t, *_ in node.stats.poses) + node.t0  # the last accepted stamp
    after = [(t, c, s) for t, c, s in cmds if t > last_odom]
    first_zero = next(t for t, c, s in after if s == "timeout")
    assert np.all(np.array([c for t, c, s in after if t >= first_zero]) == 0)
    # timeout 0.1 s after the last message's arrival (stamp + 10 ms latency), then the next tick
    assert first_zero - last_odom <= 0.1 + 0.01 + 0.01 + 1e-9
    assert node.stats.timeouts == 1


def test_bad_odometry_is_dropped_and_counted():
    node = HInfNode(P, get_reference("path1"), dt=0.01)
    ok = OdomSample(1.0, np.zeros(3), np.zeros(3))
    assert node.on_odometry(ok, 1.001)
    assert not node.on_odometry(OdomSample(1.01, np.array([np.nan, 0, 0]), np.zeros(3)), 1.011)
    assert not node.on_odometry(OdomSample(1.02, np.zeros(3), np.array([0, np.inf, 0])), 1.021)
    assert not node.on_odometry(OdomSample(0.99, np.zeros(3), np.zeros(3)), 1.03)  # older
    assert not node.on_odometry(OdomSample(1.0, np.zeros(3), np.zeros(3)), 1.03)  # repeated
    assert not node.on_odometry(OdomSample(1.5, np.zeros(3), np.zeros(3)), 1.7)  # 0.2 s old
    assert node.stats.dropped == {"nonfinite": 2, "out_of_order": 2, "stale": 1}
    cmd, state = node.tick(1.03)
    assert state == "running" and np.all(np.isfinite(cmd)) and cmd.shape == (4,)


def test_waiting_node_publishes_zero():
    node = HInfNode(P, get_reference("path1"), dt=0.01, output="twist")
    cmd, state = node.tick(0.0)
    assert state == "waiting" and cmd.shape == (3,) and not cmd.any()


def test_relative_reference_starts_at_the_first_pose():
    node = HInfNode(P, get_reference("path1"), dt=0.01, relative=True)
    node.on_odometry(OdomSample(5.0, np.array([1.0, -2.0, 0.5]), np.zeros(3)), 5.0)
    xr, _ = node.reference_at(0.0)
    assert np.allclose(xr[[0, 2, 4]], [1.0, -2.0, 0.5])


def test_bad_options():
    with pytest.raises(ConfigError, match="output: unknown mode 'torque'"):
        check_output("torque")
    with pytest.raises(ConfigError, match="odom_timeout"):
        HInfNode(P, get_reference("path1"), odom_timeout=0)
    with pytest.raises(ConfigError, match="input: unknown mode"):
        SimRobot(P, input="torque")
    with pytest.raises(ConfigError, match="x0"):
        SimRobot(P, x0=(0, np.nan, 0))
    import inspect

    from omnihinf.control.hinf import HInfController

    if "design" not in inspect.signature(HInfController.__init__).parameters:
        with pytest.raises(ConfigError, match="design"):
            make_controller(P, 0.01, design="discrete")


def test_robot_drops_commands_of_the_wrong_length():
    rob = SimRobot(P, input="effort")
    assert not rob.on_command([0.1, 0.2, 0.3], 0.0)
    assert not rob.on_command([0.1, 0.2, np.nan, 0.3], 0.0)
    assert rob.on_command([0.1, 0.2, 0.3, 0.4], 0.0)
    assert rob.counts == {"commands": 1, "dropped_commands": 2, "steps": 0, "odometry": 0}
    rob.step(0.0, 0.01)
    assert np.allclose(rob.u, np.array([0.1, 0.2, 0.3, 0.4]) / P.I)
    rob.step(1.0, 0.01)  # no command for 1 s > cmd_timeout: zero input
    assert not rob.u.any()


def test_wheel_kinematics_round_trip():
    rng = np.random.default_rng(0)
    tw = rng.normal(size=(20, 3))
    om = cv.wheel_speeds(tw, P.r, P.d)
    assert np.allclose(cv.twist_from_wheels(om, P.r, P.d), tw)
    # power: wheel joint effort x wheel speed = force x velocity of the model's g(x)
    from omnihinf.model.equations import OmniModel

    x = np.array([0.3, 0.2, -0.1, 0.4, 0.7, 0.5])
    u = rng.normal(size=4)
    G = OmniModel(P).g(x)
    force = np.array([P.M * (G[1] @ u), P.M * (G[3] @ u), P.J * (G[5] @ u)])
    vel = x[[1, 3, 5]]
    om = cv.wheel_speeds(cv.body_twist(x), P.r, P.d)
    assert np.isclose(force @ vel, (P.I * u) @ om)
    th = np.linspace(-3, 3, 7)
    assert np.allclose(cv.quaternion_yaw(cv.yaw_quaternion(th)), th)
    assert cv.to_stamp(1.5) == (1, 500_000_000) and cv.from_stamp(1, 500_000_000) == 1.5


@pytest.mark.parametrize(
    "args, match",
    [
        (["node", "--path", "path1", "--output", "torque"], "'torque' is not one of"),
        (["node", "--path", "path1", "--dt", "0"], "--dt: must be > 0"),
        (["node"], "--path / --waypoints: give exactly one"),
        (["node", "--path", "path1", "--odom-timeout", "-1"], "--odom-timeout: must be > 0"),
        (["node", "--path", "path1", "--noise", "a,b"], "--noise"),
        (["node", "--path", "path1", "--domain-id", "999"], "--domain-id"),
        (["robot", "--x0", "1,2"], "--x0: expected three numbers"),
        (["robot", "--input", "torque"], "'torque' is not one of"),
        (["robot", "--plant", "mujoco", "--input", "twist"], "efforts"),
        (["robot", "--odom-latency", "-0.1"], "--odom-latency: must be >= 0"),
        (["robot", "--rt-priority", "0"], "--rt-priority"),
    ],
)
def test_bad_options_exit_2(args, match):
    from click.testing import CliRunner

    from omnihinf.cli import main

    r = CliRunner().invoke(main, ["ros", *args])
    assert r.exit_code == 2, r.output
    assert match in r.output and len(r.output.strip().splitlines()) == 1, r.output


def test_use_twist_measures_the_velocities_too():
    node, _, _ = simulated_loop(get_reference("path1"), "effort", P, duration=3.0, use_twist=True)
    s = node.summary()
    # 2.4e-4 m over these 3 s (2.3e-4 m with the pose only)
    assert s["tracking"]["rmse_position"] < 2e-3 and s["accepted"] > 250
    assert node.estimator.C.shape == (6, 6)


def test_node_resumes_after_a_timeout():
    node = HInfNode(P, get_reference("path1"), dt=0.01)
    node.on_odometry(OdomSample(0.0, np.zeros(3), np.zeros(3)), 0.001)
    assert node.tick(0.005)[1] == "running"
    states = [node.tick(0.005 + 0.01 * k)[1] for k in range(1, 21)]  # to 0.205 s
    assert states.index("timeout") == 9  # the tick at 0.105 s: 0.1 s after the last odometry
    node.on_odometry(OdomSample(0.3, np.array([0.5, 0.1, 0.2]), np.zeros(3)), 0.301)
    cmd, state = node.tick(0.305)
    assert state == "running" and np.all(np.isfinite(cmd))
    assert np.allclose(node.log[-1][13:19][[0, 2, 4]], [0.5, 0.1, 0.2], atol=1e-3)


def test_the_node_uses_the_discrete_design_and_the_odometrys_age():
    node = HInfNode(P, get_reference("path1"), dt=0.01)
    assert node.controller.design == "discrete" and node.aged_update


def test_a_late_tick_predicts_the_missed_periods_with_the_held_torque():
    """The filter's clock stays the wall clock's when the timer misses periods."""
    node = HInfNode(P, get_reference("path1"), dt=0.01, command_delay=0.0)
    for k in range(3):  # odometry at 0, 10, 20 ms, each received 10 ms late
        node.on_odometry(OdomSample(0.01 * k, np.zeros(3), np.zeros(3)), 0.01 * k + 0.01)
        node.tick(0.01 * k + 0.011)
    n = node.estimator.stats.predicts
    assert node.stats.missed == 0
    node.on_odometry(OdomSample(0.05, np.zeros(3), np.zeros(3)), 0.061)
    node.tick(0.061)  # three periods after the last tick's grid time
    assert node.stats.missed == 2 and node.estimator.stats.predicts == n + 3
    assert node.estimator.stats.dropped_old == 0 and node.estimator.stats.dropped_order == 0


def test_the_command_delay_is_the_time_to_the_robots_next_sample():
    node = HInfNode(P, get_reference("path1"), dt=0.01)
    for k in range(4):  # robot samples at 3 ms + k 10 ms
        node.on_odometry(OdomSample(0.003 + 0.01 * k, np.zeros(3), np.zeros(3)), 0.013 + 0.01 * k)
    # the next sample after the tick and the command's 1 ms transport: 43 or 53 ms
    assert node._delay(0.0415, 0.043) == pytest.approx(0.0)
    assert node._delay(0.0435, 0.043) == pytest.approx(0.01)
    assert node._delay(0.0435, 0.045) == pytest.approx(0.008)
    assert HInfNode(P, get_reference("path1"), command_delay=0.004)._delay(0.0, 0.0) == 0.004


def test_a_starved_node_waits_a_little_for_the_odometry_before_a_timeout():
    """A tick that finds the node starved of the CPU gives the odometry two periods."""
    node = HInfNode(P, get_reference("path1"), dt=0.01)
    node.on_odometry(OdomSample(0.0, np.zeros(3), np.zeros(3)), 0.001)
    assert node.tick(0.005)[1] == "running"
    assert node.tick(0.185)[1] == "running"  # starved for 0.18 s: no odometry seen yet
    assert node.tick(0.195)[1] == "running"
    assert node.tick(0.205)[1] == "timeout"  # two periods awake without odometry
    assert node.stats.starved == 1 and node.stats.timeouts == 1
    # the odometry of the starved time arrives: running again, no timeout counted
    node2 = HInfNode(P, get_reference("path1"), dt=0.01)
    node2.on_odometry(OdomSample(0.0, np.zeros(3), np.zeros(3)), 0.001)
    node2.tick(0.005)
    node2.tick(0.185)
    node2.on_odometry(OdomSample(0.17, np.zeros(3), np.zeros(3)), 0.19)
    assert node2.tick(0.195)[1] == "running" and node2.stats.timeouts == 0


def test_a_node_starved_again_and_again_still_times_out():
    """The grace is once per silence: ticks 30 ms apart still zero the command in time."""
    node = HInfNode(P, get_reference("path1"), dt=0.01)
    node.on_odometry(OdomSample(0.0, np.zeros(3), np.zeros(3)), 0.001)
    node.tick(0.005)
    t, state = 0.005, "running"
    for _ in range(100):  # 3 s at most
        t += 0.03  # every tick finds the node starved
        state = node.tick(t)[1]
        if state != "running":
            break
    assert state == "timeout" and t - 0.001 <= 0.1 + 0.03 + 1e-9, t


def test_starved_machine_keeps_the_loop_without_timeouts():
    """Whole-machine stalls of 0.15 s (node and robot starved): no timeout, the loop holds."""
    stalls = [(1.0 + 1.3 * i, 0.15) for i in range(4)]
    for mode in ("effort", "wheel-velocity"):
        node, rob, _ = simulated_loop(get_reference("path1"), mode, P, duration=6.0, stalls=stalls)
        s = node.summary()
        assert s["timeouts"] == 0 and s["starved_ticks"] == 4, s
        assert s["missed_periods"] >= 4 * 14
        # measured 3.4e-4 m (effort) and 7.0e-4 m (a held speed) with nine 0.18 s stalls
        # over 20 s; 2e-3 m is the target
        assert s["tracking"]["rmse_position"] < 2e-3, s


def test_the_robot_applies_a_command_from_when_it_was_sent():
    """A robot that catches up holds each command over the steps it held it in real time."""
    rob = SimRobot(P, input="effort")
    rob.on_command([0.1, 0.2, 0.3, 0.4], 0.015)
    rob.step(0.0, 0.01)
    rob.step(0.01, 0.01)
    assert not rob.u.any()
    rob.step(0.02, 0.01)
    assert np.allclose(rob.u, np.array([0.1, 0.2, 0.3, 0.4]) / P.I)
    rob.on_command([0.0, 0.0, 0.0, 0.0], 0.035)
    rob.step(0.03, 0.01)  # still the first: the second was sent after this step
    assert rob.u.any()


def test_realtime_priority_is_validated():
    from omnihinf.ros.live import set_realtime

    assert set_realtime(None) is None
    with pytest.raises(ConfigError, match="rt_priority: must be in 1..99"):
        set_realtime(100)


def test_the_timer_keeps_its_grid_and_skips_missed_deadlines():
    from omnihinf.ros.live import next_deadline

    assert next_deadline(0, 10.0, 0.01, 10.0034) == 1  # on time: the next period
    assert next_deadline(1, 10.0, 0.01, 10.0191) == 2
    # starved to 10.0351 s: the deadlines at 10.02 and 10.03 s are skipped, 10.04 s kept
    assert next_deadline(2, 10.0, 0.01, 10.0351) == 4


def test_a_starved_robot_times_the_odometry_out_and_a_velocity_drive_pays_more():
    """Odometry held back 0.13 s (the robot's process starved): a timeout each time.

    Zero efforts let the robot coast; zero speeds brake it, so the velocity drive loses
    more per timeout (measured over 20 s with nine: 2.3e-4 m effort, 3.2e-3 m speeds).
    """
    stalls = [(1.0, 0.13), (2.3, 0.13)]
    out = {}
    for mode in ("effort", "wheel-velocity"):
        node, _, cmds = simulated_loop(
            get_reference("path1"), mode, P, duration=3.5, odom_stalls=stalls
        )
        s = node.summary()
        assert s["timeouts"] == 2, s
        assert any(t > 1.1 and st == "timeout" and not c.any() for t, c, st in cmds)
        out[mode] = s["tracking"]["rmse_position"]
    assert out["effort"] < 2e-3 and out["effort"] < out["wheel-velocity"] < 0.05


def test_the_silence_counts_from_when_the_odometry_should_have_arrived():
    """A node that took the last odometry late does not hold its command longer for it."""
    node = HInfNode(P, get_reference("path1"), dt=0.01)
    for k in range(20):  # stamped k 10 ms, taken 10 ms later
        node.on_odometry(OdomSample(0.01 * k, np.zeros(3), np.zeros(3)), 0.01 * k + 0.01)
        node.tick(0.01 * k + 0.011)
    node.on_odometry(OdomSample(0.2, np.zeros(3), np.zeros(3)), 0.28)  # taken 70 ms late
    assert node.last_rx == pytest.approx(0.21)
    states = [node.tick(0.281 + 0.01 * k)[1] for k in range(7)]  # 0.281 .. 0.341 s
    assert states[:3] == ["running"] * 3 and states[3] == "timeout"  # 0.311 > 0.21 + 0.1 s
