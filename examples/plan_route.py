"""Worked example of docs/planning.md: a 10-waypoint route to a tracked run.

``python examples/plan_route.py compute`` plans ``examples/route10.csv`` for the default
robot, tracks the plan (with and without the feed-forward) and stores the results in
``docs/planning_data/``; ``python examples/plan_route.py figures`` draws the figures
of ``docs/figures/`` from those stored files only. Without an argument it does both.
"""

from __future__ import annotations

import csv
import json
import sys
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
ROUTE = ROOT / "examples" / "route10.csv"
RES = ROOT / "docs" / "planning_data"
FIG = ROOT / "docs" / "figures"


def compute() -> None:
    from omnihinf import RunConfig, plan, run
    from omnihinf.io import atomic_write_json, atomic_write_text
    from omnihinf.sim.metrics import compute_metrics

    pl = plan(ROUTE, name="route10")
    pl.to_csv(RES / "route10_plan.csv")
    pr = pl.profiles(dt=0.01)
    rows = ["t,speed,yaw_rate,u1,u2,u3,u4," + ",".join(k.replace(" ", "_") for k in pr["ratios"])]
    for k in range(len(pr["t"])):
        vals = [
            pr["t"][k],
            np.hypot(*pr["dq"][k, :2]),
            pr["dq"][k, 2],
            *pr["u"][k],
            *(r[k] for r in pr["ratios"].values()),
        ]
        rows.append(",".join(f"{v:.9g}" for v in vals))
    atomic_write_text(RES / "profiles.csv", "\n".join(rows) + "\n")
    out = {"plan": pl.summary(), "runs": {}}
    for ff in (True, False):
        res = run(RunConfig(feedforward=ff, dt=1e-3), reference=pl.reference)
        m = compute_metrics(res)
        e = res.x[:, [0, 2]] - res.x_ref[:, [0, 2]]
        key = "feedforward" if ff else "feedback_only"
        out["runs"][key] = {
            "position_rmse": float(np.sqrt(np.mean(np.sum(e**2, axis=1)))),
            "heading_rmse": m["rmse"]["x5"],
            "peak_torque_ratio": m["peak_torque"] / res.u_max,
            "saturation_time": m["saturation_time"],
        }
        if ff:
            step = 10
            track = ["t,x,y,theta,x_ref,y_ref,theta_ref,u1,u2,u3,u4"]
            for k in range(0, len(res.t), step):
                vals = [res.t[k], *res.x[k, 0::2], *res.x_ref[k, 0::2], *res.u[k]]
                track.append(",".join(f"{v:.9g}" for v in vals))
            atomic_write_text(RES / "tracking.csv", "\n".join(track) + "\n")
    atomic_write_json(RES / "results.json", out)


def _read(path: Path) -> dict[str, np.ndarray]:
    with path.open() as fh:
        data = list(csv.DictReader(fh))
    return {k: np.array([float(r[k]) for r in data]) for k in data[0]}


def figures() -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from omnihinf.io import atomic_savefig
    from omnihinf.planning.plan import read_route

    res = json.loads((RES / "results.json").read_text())
    lim, umax = res["plan"]["limits"], 0.15  # RobotParams() default u_max
    pr, tr, wp = _read(RES / "profiles.csv"), _read(RES / "tracking.csv"), read_route(ROUTE)
    fig, axes = plt.subplots(2, 2, figsize=(10, 7))
    ax = axes[0, 0]
    ax.plot(tr["x_ref"], tr["y_ref"], color="tab:red", lw=2.5, label="plan")
    ax.plot(tr["x"], tr["y"], color="tab:blue", lw=1, label="robot (feed-forward)")
    ax.plot(wp[:, 0], wp[:, 1], "ko", ms=4, label="waypoints")
    ax.set_aspect("equal", adjustable="datalim")
    ax.set_xlabel("x (m)")
    ax.set_ylabel("y (m)")
    ax.legend(fontsize=8)
    ax.set_title(f"route10: {res['plan']['path_length']:.2f} m in {res['plan']['duration']:.2f} s")
    ax = axes[0, 1]
    ax.plot(pr["t"], pr["speed"], label="speed (m/s)")
    ax.plot(pr["t"], np.abs(pr["yaw_rate"]), label="|yaw rate| (rad/s)")
    ax.axhline(lim["vmax"], color="tab:blue", ls="--", lw=0.8)
    ax.axhline(lim["wmax"], color="tab:orange", ls="--", lw=0.8)
    ax.set_xlabel("t (s)")
    ax.legend(fontsize=8)
    ax.set_title("planned speed and yaw rate (dashed: limits)")
    ax = axes[1, 0]
    for i in range(1, 5):
        ax.plot(pr["t"], pr[f"u{i}"], lw=1, label=f"u{i}")
    for sgn in (1, -1):
        ax.axhline(sgn * lim["torque_margin"] * umax, color="k", ls="--", lw=0.8)
        ax.axhline(sgn * umax, color="tab:red", ls=":", lw=0.8)
    ax.set_xlabel("t (s)")
    ax.set_ylabel("N m")
    ax.legend(fontsize=8, ncol=4)
    ax.set_title("planned torques (dashed: 0.8 u_max, dotted: u_max)")
    ax = axes[1, 1]
    for k in ("torque", "speed", "yaw_rate"):
        ax.plot(pr["t"], pr[k], lw=1, label=k.replace("_", " "))
    ax.axhline(1.0, color="k", ls="--", lw=0.8)
    ax.set_ylim(0, 1.1)
    ax.set_xlabel("t (s)")
    ax.legend(fontsize=8)
    ax.set_title(
        f"limit use (a limit active {100 * res['plan']['active_fraction']:.0f}% of the time)"
    )
    fig.tight_layout()
    atomic_savefig(fig, FIG / "planning_route10.png", dpi=110)
    plt.close(fig)

    fig, axes = plt.subplots(2, 1, figsize=(8, 5), sharex=True)
    e = np.hypot(tr["x"] - tr["x_ref"], tr["y"] - tr["y_ref"])
    axes[0].plot(tr["t"], 1e6 * e)
    axes[0].set_ylabel("position error (um)")
    run = res["runs"]["feedforward"]
    axes[0].set_title(f"tracking with feed-forward: RMSE {1e6 * run['position_rmse']:.1f} um")
    for i in range(1, 5):
        axes[1].plot(tr["t"], tr[f"u{i}"], lw=1, label=f"u{i}")
    axes[1].axhline(umax, color="tab:red", ls=":", lw=0.8)
    axes[1].axhline(-umax, color="tab:red", ls=":", lw=0.8)
    axes[1].set_ylabel("applied torque (N m)")
    axes[1].set_xlabel("t (s)")
    axes[1].legend(fontsize=8, ncol=4)
    fig.tight_layout()
    atomic_savefig(fig, FIG / "planning_tracking.png", dpi=110)
    plt.close(fig)


if __name__ == "__main__":
    what = sys.argv[1] if len(sys.argv) > 1 else "all"
    if what in ("compute", "all"):
        compute()
    if what in ("figures", "all"):
        figures()
