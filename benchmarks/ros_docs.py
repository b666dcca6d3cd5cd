"""Measure the ROS 2 closed loop and render its figures in docs/ros2.md.

``--run`` measures, on this machine, and stores ``docs/ros2_data/closed_loop.json``:

* the node and the simulated robot on a simulated clock (:func:`omnihinf.ros.loop.
  simulated_loop`: deterministic; the control design and the 10 ms latency only), and
  again with :data:`STALLS` (the whole machine starved, as a loaded host does) and with
  :data:`ODOM_STALLS` (the robot's process alone starved: odometry timeouts),
* the node and the robot as two processes over Cyclone DDS on loopback, each output
  mode, 100 Hz, 10 ms odometry latency, 20 s of path1, at the normal scheduling policy
  and with ``--rt-priority 50`` (SCHED_FIFO, where the machine grants it): position
  RMSE of the odometry against the reference and the odometry's age at the node
  (p50/p99), the node's missed periods and odometry timeouts (the effort loop
  :data:`REPEATS` times more under each policy),
* the machine's own stalls over :data:`PROBE_S` s: the gaps a 1 ms sleeper sees at each
  policy and the CPU time the hypervisor took (steal), to read the figures against,
* the delay from the publication of the last odometry to the first zero effort command
  received by a third participant (three runs whose robot stops its odometry after 10 s).

Without ``--run`` it rewrites the section of ``docs/ros2.md`` between
``<!-- ros-loop -->`` and ``<!-- /ros-loop -->`` from the stored file; ``--check``
exits 1 when the page differs (``tests/ros/test_ros_docs.py`` runs the same check).
``--simulated`` re-measures only the simulated-clock rows (seconds, deterministic),
``--zero`` only the delay of the zero command.

    python benchmarks/ros_docs.py --run      # about 9 minutes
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
#: Further runs of the effort loop over DDS per policy (the spread under the load).
REPEATS = 2
#: Whole-machine stalls of the simulated clock's second set of rows: (start s, length s).
STALLS = tuple((1.0 + 2.0 * i + 0.37 * (i % 3), 0.18) for i in range(9))
#: The robot's process alone starved (its odometry held back past the 0.1 s timeout).
ODOM_STALLS = tuple((a, 0.13) for a, _ in STALLS)
#: The SCHED_FIFO priority of the real-time runs (ros2_control's default).
RT_PRIORITY = 50
#: Seconds of the machine's stall probe.
PROBE_S = 10.0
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
        node, _, _ = simulated_loop(get_reference("path1"), mode, duration=DURATION, stalls=STALLS)
        out[f"{mode}_stalls"] = node.summary()
        node, _, _ = simulated_loop(
            get_reference("path1"), mode, duration=DURATION, odom_stalls=ODOM_STALLS
        )
        out[f"{mode}_odom_stalls"] = node.summary()
    out["stalls"] = [list(w) for w in STALLS]
    out["odom_stalls"] = [list(w) for w in ODOM_STALLS]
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


def _start(args, env, log, rt: bool = False):
    cmd = [sys.executable, "-m", "omnihinf", "ros", *args, "--loopback"]
    if rt:
        cmd += ["--rt-priority", str(RT_PRIORITY)]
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


def dds_loop(mode: str, domain: int, tmp: Path, rt: bool = False) -> dict:
    env = _env(domain)
    d = str(domain)
    tag = f"{mode}-{domain}"
    log = open(tmp / f"{tag}.log", "w")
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
            str(tmp / f"r-{tag}"),
        ],
        env,
        log,
        rt,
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
            str(tmp / f"n-{tag}"),
        ],
        env,
        log,
        rt,
    )
    try:
        node.wait(timeout=DURATION + 60)
    finally:
        _stop(node, robot)
    s = json.loads((tmp / f"n-{tag}" / "node.json").read_text())
    s["robot"] = json.loads((tmp / f"r-{tag}" / "robot.json").read_text())
    s["rt_priority"] = RT_PRIORITY if rt else None
    s["rt_granted"] = bool(rt) and "could not enable" not in (tmp / f"{tag}.log").read_text()
    return s


#: The stall probe: a 1 ms sleeper's gaps (ms) and the steal time over its run.
PROBE = """
import os, sys, time
if sys.argv[1] == "fifo":
    os.sched_setscheduler(0, os.SCHED_FIFO, os.sched_param(int(sys.argv[3])))
def steal():
    return int(open("/proc/stat").readline().split()[8])
s0, t0 = steal(), time.monotonic()
gaps, prev, end = [], t0, t0 + float(sys.argv[2])
while prev < end:
    time.sleep(0.001)
    now = time.monotonic()
    gaps.append(now - prev)
    prev = now
gaps.sort()
ticks = os.sysconf("SC_CLK_TCK") * (prev - t0) * os.cpu_count()
print(len(gaps), 1e3 * gaps[len(gaps) // 2], 1e3 * gaps[int(0.999 * len(gaps))],
      1e3 * gaps[-1], sum(g > 0.02 for g in gaps), sum(g > 0.05 for g in gaps),
      (steal() - s0) / ticks)
"""


def machine_stalls() -> dict:
    """The gaps of a 1 ms sleeper at each policy (run side by side) and the steal share."""
    procs = {
        pol: subprocess.Popen(
            [sys.executable, "-c", PROBE, pol, str(PROBE_S), str(RT_PRIORITY)],
            stdout=subprocess.PIPE,
            stderr=subprocess.PIPE,
            text=True,
        )
        for pol in ("normal", "fifo")
    }
    out: dict = {"seconds": PROBE_S}
    for pol, p in procs.items():
        so, se = p.communicate(timeout=PROBE_S + 30)
        if p.returncode != 0:
            out[pol] = {"error": (se.strip().splitlines() or ["?"])[-1]}
            continue
        n, p50, p999, mx, g20, g50, steal = so.split()
        out[pol] = {
            "wakeups": int(n),
            "gap_p50_ms": float(p50),
            "gap_p999_ms": float(p999),
            "gap_max_ms": float(mx),
            "gaps_over_20ms": int(g20),
            "gaps_over_50ms": int(g50),
            "steal_share": float(steal),
        }
    return out


def _brief(s: dict) -> dict:
    """The figures of a repeated run: RMSE, ages, missed periods, timeouts."""
    return {
        "rmse_position": s["tracking"]["rmse_position"],
        "odom_age_p50": s["odom_age_s"]["p50"],
        "odom_age_p99": s["odom_age_s"]["p99"],
        "missed_periods": s.get("missed_periods"),
        "timeouts": s["timeouts"],
    }


def zero_delay(domain: int, tmp: Path, rt: bool = False) -> float:
    """Seconds from the publication of the last odometry to the first zero effort command seen.

    Both times are the DDS source timestamps (when the robot wrote its last odometry,
    when the node wrote its first zero command after it; one system clock), so that
    this observer's own stalls do not count. ``rt``: node,
    robot and this observer under SCHED_FIFO (where granted; the policy is restored).
    """
    import numpy as np

    if rt:
        try:
            os.sched_setscheduler(0, os.SCHED_FIFO, os.sched_param(RT_PRIORITY))
        except (AttributeError, OSError):
            pass
        try:
            return zero_delay(domain, tmp)
        finally:
            try:
                os.sched_setscheduler(0, os.SCHED_OTHER, os.sched_param(0))
            except (AttributeError, OSError):
                pass

    env = _env(domain)
    os.environ["CYCLONEDDS_URI"] = env["CYCLONEDDS_URI"]
    from omnihinf.ros import dds
    from omnihinf.ros import msgs as m

    d = str(domain)
    log = open(tmp / f"stop{domain}.log", "w")
    robot = _start(["robot", "--duration", "45", "--odom-stop", "10", "--domain-id", d], env, log)
    node = _start(["node", "--path", "path1", "--duration", "45", "--domain-id", d], env, log)
    # (under SCHED_FIFO the children inherit this process's policy)
    try:
        part = dds.Participant(domain)
        odom_in = part.reader(dds.ODOM_TOPIC, m.Odometry)
        cmd_in = part.reader(dds.EFFORT_TOPIC, m.Float64MultiArray)
        last, running, found = None, False, None
        t_end = time.time() + 40
        while time.time() < t_end:
            now = time.time()
            for s in odom_in.take(N=100):
                if isinstance(s, m.Odometry):
                    last = 1e-9 * s.sample_info.source_timestamp  # when the robot wrote it
                    found = None  # odometry again: that zero was a transient timeout
            for s in cmd_in.take(N=100):
                if not isinstance(s, m.Float64MultiArray):
                    continue
                if any(s.data):
                    running, found = True, None
                elif running and found is None and last is not None and not np.any(s.data):
                    # when the node wrote it: this observer's own stalls do not count
                    found = (1e-9 * s.sample_info.source_timestamp - last, now)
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
            res["zero_delay_rt_s"] = [zero_delay(214 + i, Path(tmp), rt=True) for i in range(3)]
        res["meta"]["zero_delay_commit"] = commit
        res["meta"]["zero_delay_load_1min"] = round(os.getloadavg()[0], 2)
        STORE.write_text(json.dumps(res, indent=1) + "\n")
        return res
    res["simulated"] = simulated()
    res["simulated_meta"] = {"commit": commit}
    if not only_simulated:
        load0 = os.getloadavg()
        with tempfile.TemporaryDirectory() as tmp:
            res["machine"] = machine_stalls()
            res["dds"] = {m: dds_loop(m, 200 + i, Path(tmp)) for i, m in enumerate(MODES)}
            res["dds_rt"] = {
                m: dds_loop(m, 220 + i, Path(tmp), rt=True) for i, m in enumerate(MODES)
            }
            # the effort loop again: how much the load moves it
            res["dds_effort_repeats"] = [
                _brief(dds_loop("effort", 204 + i, Path(tmp))) for i in range(REPEATS)
            ]
            res["dds_rt_effort_repeats"] = [
                _brief(dds_loop("effort", 224 + i, Path(tmp), rt=True)) for i in range(REPEATS)
            ]
            res["zero_delay_s"] = [zero_delay(210 + i, Path(tmp)) for i in range(3)]
            res["zero_delay_rt_s"] = [zero_delay(214 + i, Path(tmp), rt=True) for i in range(3)]
        res["meta"] = {
            "commit": commit,
            "date": time.strftime("%Y-%m-%d", time.gmtime()),
            "cpus": os.cpu_count(),
            "load_average_1min": [round(load0[0], 2), round(os.getloadavg()[0], 2)],
            "python": platform.python_version(),
            "latency_compensation": "age" in inspect.signature(HInfKalmanFilter.update).parameters,
            "controller_design_option": "design"
            in inspect.signature(HInfController.__init__).parameters,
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


def _rt_label(res: dict) -> str:
    runs = list(res.get("dds_rt", {}).values())
    if not runs:
        return f"--rt-priority {RT_PRIORITY}"
    granted = all(r.get("rt_granted") for r in runs)
    return f"`--rt-priority {RT_PRIORITY}`" + ("" if granted else " (not granted: normal policy)")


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
    stalls = res["simulated"].get("stalls")
    for mode in MODES:
        if stalls and f"{mode}_stalls" in res["simulated"]:
            kind = f"simulated clock, {len(stalls)} machine stalls of {stalls[0][1]:g} s"
            lines.append(_row(kind, mode, res["simulated"][f"{mode}_stalls"]))
    ostalls = res["simulated"].get("odom_stalls")
    for mode in MODES:
        if ostalls and f"{mode}_odom_stalls" in res["simulated"]:
            kind = f"simulated clock, {len(ostalls)} robot stalls of {ostalls[0][1]:g} s"
            lines.append(_row(kind, mode, res["simulated"][f"{mode}_odom_stalls"]))
    rt = _rt_label(res)
    for key, kind in (("dds", "two processes, DDS"), ("dds_rt", f"two processes, DDS, {rt}")):
        for mode in MODES:
            if mode in res.get(key, {}):
                lines.append(_row(kind, mode, res[key][mode]))
    lines.append("")
    for key, kind in (("dds_effort_repeats", "normal policy"), ("dds_rt_effort_repeats", rt)):
        reps = res.get(key)
        if not reps:
            continue
        runs = "; ".join(
            f"{r['rmse_position']:.2e} m ({r['timeouts']} timeouts, {r['missed_periods']} "
            f"missed periods)"
            for r in reps
        )
        lines.append(
            f"The effort loop over DDS ({kind}) {len(reps)} times more, position RMSE: {runs}."
        )
        lines.append("")
    mach = res.get("machine")
    if mach:
        parts = []
        for pol, name in (("normal", "normal policy"), ("fifo", "SCHED_FIFO")):
            g = mach.get(pol, {})
            if "gap_max_ms" in g:
                parts.append(
                    f"{name}: {g['gaps_over_20ms']} gaps over 20 ms, {g['gaps_over_50ms']} over "
                    f"50 ms, longest {g['gap_max_ms']:.0f} ms"
                )
            elif g:
                parts.append(f"{name}: not measured ({g.get('error', '?')})")
        steal = mach.get("normal", {}).get("steal_share")
        st = f"; the hypervisor took {100 * steal:.1f} % of the CPU time (steal)" if steal else ""
        lines.append(
            f"The machine over {mach['seconds']:g} s before the runs, a 1 ms sleeper's wake-ups: "
            + "; ".join(parts)
            + st
            + "."
        )
        lines.append("")
    if "zero_delay_s" in res:
        z = ", ".join(f"{1e3 * v:.0f}" for v in res["zero_delay_s"])
        zc = res.get("meta", {}).get("zero_delay_commit")
        on = f", commit {zc}" if zc else ""
        zr = res.get("zero_delay_rt_s")
        rt_s = (
            f"; all three processes under SCHED_FIFO: {', '.join(f'{1e3 * v:.0f}' for v in zr)} ms"
            if zr
            else ""
        )
        zl = res.get("meta", {}).get("zero_delay_load_1min")
        ld = f", load average {zl}" if zl is not None else ""
        lines.append(
            f"Last odometry written by the robot to the first zero effort command written by "
            f"the node (DDS source timestamps, seen by a third participant): {z} ms at the "
            f"normal policy{rt_s} (three runs each{on}{ld}; "
            f"odometry timeout 100 ms, period 10 ms)."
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
