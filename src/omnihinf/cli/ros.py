"""``omnihinf ros``: ROS 2 bags out and in, the controller node and a simulated robot over DDS."""

from __future__ import annotations

import json
import sys
from pathlib import Path

import click

from omnihinf.cli.app import console, err_console, friendly_errors, main
from omnihinf.cli.options import file_weights, load_params, params_option
from omnihinf.errors import ConfigError

RT_HELP = (
    "Run the loop under SCHED_FIFO at priority N, as ros2_control's controller manager "
    "(50 there); needs CAP_SYS_NICE or an rtprio limit, else a warning and the normal policy."
)
LOOPBACK_HELP = (
    "Cyclone DDS on the loopback interface only (no multicast, peer 127.0.0.1): "
    "for a node and a robot on this machine; nothing leaves it."
)


def _say(text: str) -> None:
    err_console.print(text, markup=False, highlight=False, soft_wrap=True)


def _dds_setup(loopback: bool, rt_priority: int | None = None) -> None:
    from omnihinf.errors import require
    from omnihinf.ros import dds

    require("cyclonedds", "ros", "the ROS 2 node over DDS")
    if loopback:
        dds.use_loopback()
    from omnihinf.ros.live import set_realtime

    warning = set_realtime(rt_priority)  # before the participant: its threads inherit it
    if warning:
        _say(warning)


def _rt_option(f):
    return click.option(
        "--rt-priority", type=click.IntRange(1, 99), default=None, metavar="N", help=RT_HELP
    )(f)


def _triple(text: str, flag: str) -> tuple[float, float, float]:
    try:
        vals = tuple(float(p) for p in text.split(","))
    except ValueError:
        vals = ()
    if len(vals) != 3 or not all(v == v and abs(v) != float("inf") for v in vals):
        raise ConfigError(f"{flag}: expected three numbers X,Y,THETA (m, m, rad), got {text!r}")
    return vals[0], vals[1], vals[2]


@main.group()
def ros() -> None:
    """ROS 2: bags out and in, the controller as a node, a simulated robot (extra 'ros')."""


@ros.command("export")
@click.argument("run_dir", type=click.Path(file_okay=False))
@click.option(
    "--out", default=None, type=click.Path(), help="The bag folder to write (default RUN_DIR/bag)."
)
@params_option("TOML with the robot (r, d, I for the joint states), as for simulate.")
@click.option("--epoch", type=float, default=0.0, show_default=True, help="Stamp of t = 0, s.")
@click.option(
    "--recursive",
    is_flag=True,
    help="A bag beside every run's trajectory.csv under RUN_DIR (a study's output); "
    "runs that have one are kept.",
)
@click.option("--overwrite", is_flag=True, help="With --recursive: rewrite existing bags.")
@friendly_errors
def export(run_dir, out, params_file, epoch, recursive, overwrite) -> None:
    """Write the ROS 2 bag (MCAP) of a simulate --out folder (or of every run under it)."""
    if not recursive:
        if overwrite:
            raise ConfigError("--overwrite: only with --recursive")
        from omnihinf.ros.bag import export_run

        path = export_run(run_dir, out, load_params(params_file), epoch)
        console.print(f"wrote {path}", markup=False, highlight=False)
        return
    if out is not None:
        raise ConfigError("--out: not with --recursive (each run's bag is RUN/bag)")
    from omnihinf.ros.bagwrite import export_tree

    def say(path, state):
        console.print(f"{state} {path}", markup=False, highlight=False)

    c = export_tree(run_dir, load_params(params_file), epoch, overwrite, report=say)
    console.print(
        f"{c['runs']} runs: bags written {c['wrote']}, kept {c['kept']}",
        markup=False,
        highlight=False,
    )


@ros.command("import")
@click.argument("bag", type=click.Path())
@click.option("--out", required=True, type=click.Path(file_okay=False), help="Run folder to write.")
@click.option("--odom-topic", default="/odom", show_default=True, help="nav_msgs/Odometry topic.")
@click.option("--joint-topic", default="/joint_states", show_default=True, help="JointState topic.")
@click.option("--estimate-topic", default="/estimate", show_default=True, help="Estimate topic.")
@click.option("--reference-topic", default="/reference", show_default=True, help="Path topic.")
@click.option(
    "--command-topic",
    default="/wheel_effort_controller/commands",
    show_default=True,
    help="Float64MultiArray of wheel efforts (N m).",
)
@click.option(
    "--joints",
    default="wheel_1,wheel_2,wheel_3,wheel_4",
    show_default=True,
    help="Names of the joints of wheels 1..4.",
)
@click.option(
    "--velocities",
    type=click.Choice(["auto", "twist", "pose"]),
    default="auto",
    show_default=True,
    help="Velocities from the odometry's twist, or from differences of its poses "
    "(auto: the twist unless it is zero while the robot moves).",
)
@params_option("TOML with the robot (gear ratio I: motor torque = joint effort / I).")
@friendly_errors
def import_(
    bag,
    out,
    odom_topic,
    joint_topic,
    estimate_topic,
    reference_topic,
    command_topic,
    joints,
    velocities,
    params_file,
) -> None:
    """Read a ROS 2 (or ROS 1) bag into a run folder (trajectory.csv, metrics.json)."""
    from omnihinf.ros.bag import BagTopics, import_bag

    names = tuple(j.strip() for j in joints.split(","))
    if len(names) != 4 or not all(names):
        raise ConfigError(f"--joints: expected four joint names, got {joints!r}")
    topics = BagTopics(
        odom_topic, joint_topic, estimate_topic, reference_topic, command_topic, names
    )
    use = {"auto": None, "twist": True, "pose": False}[velocities]
    res = import_bag(bag, out, topics, load_params(params_file), use)
    drop = res.info["dropped"]
    if any(drop.values()):
        _say(f"dropped messages: {drop}")
    console.print(
        f"read {len(res.t)} odometry samples over {res.t[-1]:.3f} s (torques: "
        f"{res.info['torques']}); wrote {Path(out) / 'trajectory.csv'} and metrics.json",
        markup=False,
        highlight=False,
    )


@ros.command()
@params_option()
@click.option("--path", default=None, help="Built-in path or a t,x,y,theta CSV (or --waypoints).")
@click.option(
    "--waypoints", type=click.Path(dir_okay=False), default=None, help="Route CSV to plan."
)
@click.option("--dt", type=float, default=0.01, show_default=True, help="Timer period, s.")
@click.option(
    "--output",
    type=click.Choice(["effort", "wheel-velocity", "twist"]),
    default="effort",
    show_default=True,
    help="Wheel efforts, wheel velocities one period ahead, or a body twist on /cmd_vel.",
)
@click.option("--duration", type=float, default=None, help="Stop after S s of running.")
@click.option("--wait", type=float, default=None, help="Fail when no odometry within S s.")
@click.option(
    "--odom-timeout",
    type=float,
    default=0.1,
    show_default=True,
    help="No odometry for S s: zero command.",
)
@click.option("--use-twist", is_flag=True, help="Also measure the odometry's twist.")
@click.option(
    "--relative",
    is_flag=True,
    help="Start the reference at the first odometry pose (moved and turned).",
)
@click.option(
    "--noise",
    default=None,
    metavar="POS_STD,HEADING_STD",
    help="Odometry noise the filter is tuned for, m and rad (default 0.002,0.002).",
)
@click.option(
    "--design",
    default="auto",
    show_default=True,
    help="The controller's design, where it has one (auto: discrete there).",
)
@click.option(
    "--domain-id", type=click.IntRange(0, 232), default=0, show_default=True, help="ROS_DOMAIN_ID."
)
@click.option("--loopback", is_flag=True, help=LOOPBACK_HELP)
@_rt_option
@click.option(
    "--out",
    default=None,
    type=click.Path(file_okay=False),
    help="Write node.json and trajectory.csv here.",
)
@friendly_errors
def node(
    params_file,
    path,
    waypoints,
    dt,
    output,
    duration,
    wait,
    odom_timeout,
    use_twist,
    relative,
    noise,
    design,
    domain_id,
    loopback,
    rt_priority,
    out,
) -> None:
    """Run the H-infinity controller as a ROS 2 node over DDS (/odom in, commands out)."""
    from omnihinf.cli.app import _parse_noise
    from omnihinf.ros.node import HInfNode, make_controller
    from omnihinf.sim.references import get_reference

    params = load_params(params_file)
    for flag, v in (
        ("--dt", dt),
        ("--odom-timeout", odom_timeout),
        ("--duration", duration),
        ("--wait", wait),
    ):
        if v is not None and not v > 0:
            raise ConfigError(f"{flag}: must be > 0, got {v:g}")
    if (path is None) == (waypoints is None):
        raise ConfigError("--path / --waypoints: give exactly one (a reference, or a route)")
    try:
        noise_v = _parse_noise(noise)
    except click.BadParameter as exc:
        raise ConfigError(f"--noise: {exc.message}") from None
    if waypoints is not None:
        from omnihinf.cli.plan import plan_from_options

        ref = plan_from_options(waypoints, params, 1.0, None, 2.0, None, 0.8, None).reference
    else:
        ref = get_reference(path)
    weights = file_weights(params, params_file, dt, "rigid")
    try:
        ctrl = make_controller(params, dt, design, weights)
    except ConfigError as exc:
        if not str(exc).startswith("design:"):
            raise
        raise ConfigError("--" + str(exc)) from None
    nd = HInfNode(
        params,
        ref,
        dt=dt,
        output=output,
        odom_timeout=odom_timeout,
        use_twist=use_twist,
        noise=noise_v,
        relative=relative,
        controller=ctrl,
    )
    if not nd.aged_update:
        _say("note: the estimator takes no measurement age; odometry latency is not compensated")
    _dds_setup(loopback, rt_priority)
    from omnihinf.ros.live import run_node, stop_on_sigterm

    stop_on_sigterm()
    summary = run_node(nd, domain_id, duration, wait, report=_say)
    if out:
        _write_node(nd, summary, Path(out))
    console.print(json.dumps(summary, indent=1), markup=False, highlight=False)


def _write_node(nd, summary: dict, out: Path) -> None:
    import numpy as np

    from omnihinf.io import atomic_write_json, atomic_write_text
    from omnihinf.sim.simulate import SimResult

    out.mkdir(parents=True, exist_ok=True)
    atomic_write_json(out / "node.json", summary)
    if nd.log:
        rows = np.asarray(nd.log)
        text = (
            ",".join(SimResult.HEADER)
            + "\n"
            + "\n".join(",".join(f"{v:.9g}" for v in r) for r in rows)
            + "\n"
        )
        atomic_write_text(out / "trajectory.csv", text)


@ros.command()
@params_option()
@click.option(
    "--plant",
    type=click.Choice(["rigid", "mujoco"]),
    default="rigid",
    show_default=True,
    help="Plant of the effort input (MuJoCo: extra 'mujoco').",
)
@click.option(
    "--input",
    "input_",
    type=click.Choice(["effort", "wheel-velocity", "twist"]),
    default="effort",
    show_default=True,
    help="What the robot takes (the node's --output).",
)
@click.option(
    "--odom-latency",
    type=float,
    default=0.0,
    show_default=True,
    help="Odometry published S s after the state it describes.",
)
@click.option("--rate", type=float, default=100.0, show_default=True, help="Simulation rate, Hz.")
@click.option("--duration", type=float, default=None, help="Stop after S s.")
@click.option("--odom-stop", type=float, default=None, help="Stop the odometry after S s.")
@click.option("--x0", default="0,0,0", show_default=True, help="Start pose X,Y,THETA.")
@click.option(
    "--domain-id", type=click.IntRange(0, 232), default=0, show_default=True, help="ROS_DOMAIN_ID."
)
@click.option("--loopback", is_flag=True, help=LOOPBACK_HELP)
@_rt_option
@click.option("--out", default=None, type=click.Path(file_okay=False), help="Write robot.json.")
@friendly_errors
def robot(
    params_file,
    plant,
    input_,
    odom_latency,
    rate,
    duration,
    odom_stop,
    x0,
    domain_id,
    loopback,
    rt_priority,
    out,
) -> None:
    """A simulated robot over DDS: /odom and /joint_states out, commands in, in real time."""
    from omnihinf.ros.robot import SimRobot

    params = load_params(params_file)
    for flag, v in (("--rate", rate), ("--duration", duration), ("--odom-stop", odom_stop)):
        if v is not None and not v > 0:
            raise ConfigError(f"{flag}: must be > 0, got {v:g}")
    if not odom_latency >= 0:
        raise ConfigError(f"--odom-latency: must be >= 0, got {odom_latency:g}")
    rb = SimRobot(
        params, plant=plant, input=input_, odom_latency=odom_latency, x0=_triple(x0, "--x0")
    )
    _dds_setup(loopback, rt_priority)
    from omnihinf.ros.live import run_robot, stop_on_sigterm

    stop_on_sigterm()
    counts = run_robot(rb, domain_id, rate, duration, odom_stop)
    if out:
        from omnihinf.io import atomic_write_json

        Path(out).mkdir(parents=True, exist_ok=True)
        atomic_write_json(Path(out) / "robot.json", counts)
    console.print(json.dumps(counts), markup=False, highlight=False)
    sys.stdout.flush()
