"""Measure the ROS 2 closed loop and render its figures in docs/ros2.md.

``--run`` measures, on this machine, and stores ``docs/ros2_data/closed_loop.json``:

* the node and the simulated robot on a simulated clock (:func:`omnihinf.ros.loop.
  simulated_loop`: deterministic; the control design and the 10 ms latency only),
* the node and the robot as two processes over Cyclone DDS on loopback, each output
  mode, 100 Hz, 10 ms odometry latency, 20 s of path1: position RMSE of the odometry
  against the reference and the odometry's age at the node (p50/p99), the node's
  missed periods and odometry timeouts (the effort loop :data:`REPEATS` times more),
* the delay from the publication of the last odometry to the first zero effort command
  received by a third participant (three runs whose robot stops its odometry after 3 s).

Without ``--run`` it rewrites the section of ``docs/ros2.md`` between
``<!-- ros-loop -->`` and ``<!-- /ros-loop -->`` from the stored file; ``--check``
exits 1 when the page differs (``tests/test_ros_docs.py`` runs the same check).
``--simulated`` re-measures only the simulated-clock rows (seconds, deterministic),
``--zero`` only the delay of the zero command.

    python benchmarks/ros_docs.py --run      # about 4 minutes
    python benchmarks/ros_docs.py            # the page from the stored file
"""

from __future__ import annotations

import json
import os
import platform
import re
import subprocess
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
STORE = ROOT / "docs" / "ros2_data" / "closed_loop.json"
DOC = ROOT / "docs" / "ros2.md"
MARK = re.compile(r"(<!-- ros-loop -->\n)(.*?)(<!-- /ros-loop -->)", re.S)
MODES = ("effort", "wheel-velocity", "twist")
DURATION = 20.0
#: Further runs of the effort loop over DDS (the spread under the machine's load).
REPEATS = 3
#: The ``omnihinf simulate`` run the simulated clock is compared with.
SIMULATE = (
    "omnihinf simulate --path path1 --dt 0.01 --duration 20 --design discrete "
    "--estimator hinf --noise 0,0 --measurement-delay 0.01 --actuator-delay 0.01"
)


def simulated() -> dict:
    from omnihinf.ros.loop import simulated_loop
    from omnihinf.sim.experiment import RunConfig, run
    from omnihinf.sim.metrics import compute_metrics
    from omnihinf.sim.references import get_reference

    out = {}
    for mode in MODES:
        node, _, _ = simulated_loop(get_reference("path1"), mode, duration=DURATION)
        out[mode] = node.summary()
    from omnihinf.sim.latency import LatencyConfig

    # the same information as the node's: odometry of the state 10 ms old, the command
    # taking effect at the robot's next step (10 ms after the tick's grid time)
    lat = LatencyConfig(measurement_delay=0.01, actuator_delay=0.01)
    cfg = RunConfig(
        path="path1",
        dt=0.01,
        duration=DURATION,
        design="discrete",
        estimator="hinf",
        noise=(0.0, 0.0),
        latency=lat,
    )
    m = compute_metrics(run(cfg))
    out["simulate"] = {
        "rmse_position": m["rmse_pos"],
        "rmse_theta": m["rmse_heading"],
        "command": SIMULATE,
    }
    return out


def _env(domain: int) -> dict:
    from omnihinf.ros.dds import loopback_config

    env = os.environ.copy()
    env["CYCLONEDDS_URI"] = loopback_config()
    env["PYTHONPATH"] = str(ROOT / "src")
    return env


def _start(args, env, log):
    cmd = [sys.executable, "-m", "omnihinf", "ros", *args, "--loopback"]
    return subprocess.Popen(cmd, stdout=log, stderr=subprocess.STDOUT, env=env)


def _stop(*procs) -> None:
    for p in procs:
        if p.poll() is None:
            p.terminate()
    for p in procs:
        try:
            p.wait(timeout=10)
        except subprocess.TimeoutExpired:
            p.kill()


def dds_loop(mode: str, domain: int, tmp: Path) -> dict:
    env = _env(domain)
    d = str(domain)
    log = open(tmp / f"{mode}.log", "w")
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
            str(DURATION + 30),
            "--domain-id",
            d,
            "--out",
            str(tmp / f"r-{mode}"),
        ],
        env,
        log,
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
            str(DURATION),
            "--wait",
            "20",
            "--domain-id",
            d,
            "--out",
            str(tmp / f"n-{mode}"),
        ],
        env,
        log,
    )
    try:
        node.wait(timeout=DURATION + 60)
    finally:
        _stop(node, robot)
    s = json.loads((tmp / f"n-{mode}" / "node.json").read_text())
    s["robot"] = json.loads((tmp / f"r-{mode}" / "robot.json").read_text())
    return s


def _brief(s: dict) -> dict:
    """The figures of a repeated run: RMSE, ages, missed periods, timeouts."""
    return {
        "rmse_position": s["tracking"]["rmse_position"],
        "odom_age_p50": s["odom_age_s"]["p50"],
        "odom_age_p99": s["odom_age_s"]["p99"],
        "missed_periods": s.get("missed_periods"),
        "timeouts": s["timeouts"],
    }


def zero_delay(domain: int, tmp: Path) -> float:
    """Seconds from the publication of the last odometry to the first zero effort command seen.

    The last odometry is published at its stamp plus the robot's latency (10 ms; the
    same system clock), the zero command is when this process receives it.
    """
    import numpy as np

    env = _env(domain)
    os.environ["CYCLONEDDS_URI"] = env["CYCLONEDDS_URI"]
    from omnihinf.ros import dds
    from omnihinf.ros import msgs as m

    d = str(domain)
    log = open(tmp / f"stop{domain}.log", "w")
    robot = _start(["robot", "--duration", "30", "--odom-stop", "3", "--domain-id", d], env, log)
    node = _start(["node", "--path", "path1", "--duration", "30", "--domain-id", d], env, log)
    try:
        part = dds.Participant(domain)
        odom_in = part.reader(dds.ODOM_TOPIC, m.Odometry)
        cmd_in = part.reader(dds.EFFORT_TOPIC, m.Float64MultiArray)
        last, running, found = None, False, None
        t_end = time.time() + 30
        while time.time() < t_end:
            now = time.time()
            for s in odom_in.take(N=100):
                if isinstance(s, m.Odometry):
                    last = s.header.stamp.sec + 1e-9 * s.header.stamp.nanosec + 0.01
                    found = None  # odometry again: that zero was a transient timeout
            for s in cmd_in.take(N=100):
                if not isinstance(s, m.Float64MultiArray):
                    continue
                if any(s.data):
                    running, found = True, None
                elif running and found is None and last is not None and not np.any(s.data):
                    found = (now - last, now)
            if found is not None and now - found[1] > 1.0:  # no odometry for 1 s more
                return found[0]
            time.sleep(0.001)
        raise RuntimeError("no zero command after the odometry stopped")
    finally:
        _stop(node, robot)


def run(only_simulated: bool = False, only_zero: bool = False) -> dict:
    import cyclonedds  # noqa: F401
    import rosbags  # noqa: F401

    old = json.loads(STORE.read_text()) if STORE.exists() else {}
    commit = subprocess.run(
        ["git", "rev-parse", "--short", "HEAD"], cwd=ROOT, capture_output=True, text=True
    ).stdout.strip()
    import inspect

    from omnihinf.control.hinf import HInfController
    from omnihinf.estimation.filters import HInfKalmanFilter

    res = dict(old)
    if only_zero:
        with tempfile.TemporaryDirectory() as tmp:
            res["zero_delay_s"] = [zero_delay(210 + i, Path(tmp)) for i in range(3)]
        res["meta"]["zero_delay_commit"] = commit
        STORE.write_text(json.dumps(res, indent=1) + "\n")
        return res
    res["simulated"] = simulated()
    res["simulated_meta"] = {"commit": commit}
    if not only_simulated:
        load0 = os.getloadavg()
        with tempfile.TemporaryDirectory() as tmp:
            res["dds"] = {m: dds_loop(m, 200 + i, Path(tmp)) for i, m in enumerate(MODES)}
            # the effort loop again: how much the load moves it
            res["dds_effort_repeats"] = [
                _brief(dds_loop("effort", 204 + i, Path(tmp))) for i in range(REPEATS)
            ]
            res["zero_delay_s"] = [zero_delay(210 + i, Path(tmp)) for i in range(3)]
        res["meta"] = {
            "commit": commit,
            "date": time.strftime("%Y-%m-%d", time.gmtime()),
            "cpus": os.cpu_count(),
            "load_average_1min": [round(load0[0], 2), round(os.getloadavg()[0], 2)],
            "python": platform.python_version(),
            "latency_compensation": "age" in inspect.signature(HInfKalmanFilter.update).parameters,
            "controller_design_option": "design" in inspect.signature(HInfController).parameters,
        }
    STORE.parent.mkdir(parents=True, exist_ok=True)
    STORE.write_text(json.dumps(res, indent=1) + "\n")
    return res


def _row(kind: str, mode: str, s: dict) -> str:
    tr = s["tracking"]
    age = s.get("odom_age_s")
    age_s = f"{1e3 * age['p50']:.1f} / {1e3 * age['p99']:.1f}" if age else "-"
    drop = sum(s["dropped"].values())
    missed = s.get("missed_periods", "-")
    return (
        f"| {kind} | {mode} | {tr['rmse_position']:.2e} | {tr['rmse_theta']:.2e} | "
        f"{age_s} | {s['accepted']} | {drop} | {missed} | {s['timeouts']} |"
    )


def render(res: dict) -> str:
    lines = [
        "| loop | output | position RMSE (m) | heading RMSE (rad) | odometry age p50 / p99 (ms)"
        " | odometry used | dropped | missed periods | timeouts |",
        "|---|---|---|---|---|---|---|---|---|",
    ]
    sim = res["simulated"].get("simulate")
    if sim:
        label = f"`{sim['command']}`" if "command" in sim else "`omnihinf simulate --dt 0.01`"
        lines.append(
            f"| {label} | effort | "
            f"{sim['rmse_position']:.2e} | {sim['rmse_theta']:.2e} | - | - | - | - | - |"
        )
    for mode in MODES:
        lines.append(_row("simulated clock", mode, res["simulated"][mode]))
    for mode in MODES:
        if mode in res.get("dds", {}):
            lines.append(_row("two processes, DDS", mode, res["dds"][mode]))
    lines.append("")
    reps = res.get("dds_effort_repeats")
    if reps:
        runs = "; ".join(
            f"{r['rmse_position']:.2e} m ({r['timeouts']} timeouts, {r['missed_periods']} "
            f"missed periods)"
            for r in reps
        )
        lines.append(f"The effort loop over DDS {len(reps)} times more, position RMSE: {runs}.")
        lines.append("")
    if "zero_delay_s" in res:
        z = ", ".join(f"{1e3 * v:.0f}" for v in res["zero_delay_s"])
        zc = res.get("meta", {}).get("zero_delay_commit")
        on = f", commit {zc}" if zc else ""
        lines.append(
            f"Last odometry published to the first zero effort command received by a third "
            f"participant: {z} ms (three runs{on}; odometry timeout 100 ms, period 10 ms)."
        )
        lines.append("")
    meta = res.get("meta")
    if meta:
        lines.append(
            f"Measured with `python benchmarks/ros_docs.py --run` on commit {meta['commit']} "
            f"({meta['date']}), {meta['cpus']} CPUs, 1-minute load average "
            f"{meta['load_average_1min'][0]} before and {meta['load_average_1min'][1]} after "
            f"the runs; latency compensation in the filter: "
            f"{'yes' if meta['latency_compensation'] else 'no'}; controller design option: "
            f"{'yes' if meta['controller_design_option'] else 'no'}. The simulated-clock rows "
            f"are deterministic (commit {res['simulated_meta']['commit']})."
        )
        lines.append("")
    return "\n".join(lines)


def main(argv: list[str] | None = None) -> int:
    argv = sys.argv[1:] if argv is None else argv
    if "--run" in argv or "--simulated" in argv or "--zero" in argv:
        run(only_simulated="--simulated" in argv, only_zero="--zero" in argv)
    res = json.loads(STORE.read_text())
    text = DOC.read_text()
    m = MARK.search(text)
    if m is None:
        print(f"{DOC}: no <!-- ros-loop --> section", file=sys.stderr)
        return 1
    new = text[: m.start(2)] + render(res) + text[m.end(2) :]
    if "--check" in argv:
        if new != text:
            print(f"{DOC} differs from {STORE}; run python benchmarks/ros_docs.py", file=sys.stderr)
            return 1
        return 0
    DOC.write_text(new)
    print(f"wrote {DOC}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
