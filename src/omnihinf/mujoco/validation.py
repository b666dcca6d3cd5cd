r"""Open-loop validation of the analytic model forms against the MuJoCo robot.

Each scenario holds constant motor torques from a given initial state for a few
seconds and runs the same inputs through three plants: :class:`MujocoPlant`, and
:class:`~omnihinf.sim.plants.AnalyticPlant` with the ``rigid`` and the ``paper`` form
(exact ``sign`` Coulomb friction, RK4). The difference of each analytic response to
MuJoCo's is summarised by its RMSE over time,

.. math::
    \mathrm{RMSE}_j = \sqrt{\frac{1}{K}\sum_k (x_{j,k}^{form} - x_{j,k}^{mujoco})^2},

for the positions (m), velocities (m/s), heading (rad) and yaw rate (rad/s); the form
with the smaller position RMSE matches MuJoCo better in that scenario (``tie`` when
the two differ by less than 1 %).

Run ``python -m omnihinf.mujoco.validation OUT_DIR`` to write ``validation.csv``,
``validation.md`` and ``validation.png``.
"""

from __future__ import annotations

import sys
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from omnihinf.model.angles import wrap
from omnihinf.model.equations import OmniModel
from omnihinf.model.params import RobotParams
from omnihinf.sim.plants import AnalyticPlant


@dataclass(frozen=True)
class Scenario:
    """One open-loop test: constant torques ``u`` (N m) from ``x0`` for ``duration`` s."""

    name: str
    u: tuple[float, float, float, float]
    x0: tuple[float, ...] = (0.0, 0.0, 0.0, 0.0, 0.0, 0.0)
    duration: float = 2.0
    description: str = ""


def scenarios(a: float = 0.005) -> list[Scenario]:
    """The standard set: torque steps on each wheel pair, spin, diagonal, spin + translate.

    ``a`` is the torque step per wheel, N m (0.005 N m gives 2 N of traction per wheel
    on the default robot: a few tenths of m/s in 2 s).
    """
    return [
        Scenario("pair24_x", (0.0, -a, 0.0, a), description="wheels 2, 4: body x"),
        Scenario("pair13_y", (a, 0.0, -a, 0.0), description="wheels 1, 3: body y"),
        Scenario("spin", (a, a, a, a), description="all four: pure spin"),
        Scenario("diagonal", (a, -a, -a, a), description="both pairs: diagonal"),
        Scenario(
            "spin_translate",
            (0.4 * a, -a + 0.4 * a, 0.4 * a, a + 0.4 * a),
            description="pair 2, 4 plus spin",
        ),
        Scenario(
            "spin_translate_moving",
            (0.0, -0.2 * a, 0.0, 0.2 * a),
            x0=(0.0, 0.4, 0.0, 0.0, 0.0, 2.0),
            description="coasting at 0.4 m/s, 2 rad/s",
        ),
    ]


def run_open_loop(plant, sc: Scenario, dt: float = 1e-3) -> np.ndarray:
    """States ``(K + 1, 6)`` of ``plant`` under scenario ``sc`` at period ``dt``."""
    K = int(round(sc.duration / dt))
    X = np.empty((K + 1, 6))
    X[0] = plant.reset(np.array(sc.x0, dtype=float))
    u = np.array(sc.u, dtype=float)
    for k in range(K):
        X[k + 1] = plant.advance(u, dt)
    return X


def rmse_columns(X: np.ndarray, Xref: np.ndarray) -> dict[str, float]:
    """RMSE of the difference: position (both axes), velocity, heading, yaw rate."""
    e = X - Xref
    e[:, 4] = wrap(e[:, 4])
    ms = np.mean(e * e, axis=0)
    return {
        "pos": float(np.sqrt(ms[0] + ms[2])),
        "vel": float(np.sqrt(ms[1] + ms[3])),
        "theta": float(np.sqrt(ms[4])),
        "omega": float(np.sqrt(ms[5])),
    }


def validate(
    params: RobotParams | None = None,
    opts=None,
    dt: float = 1e-3,
    scenario_list: list[Scenario] | None = None,
    a: float = 0.005,
) -> dict:
    """Run every scenario on MuJoCo and both analytic forms.

    Returns
    -------
    dict
        ``{"rows": [...], "traces": {name: {"t", "mujoco", "rigid", "paper"}}}``; each
        row holds the scenario name and ``rigid_pos``, ``paper_pos``, ... RMSEs and
        ``better`` (the form with the smaller position RMSE, ``tie`` within 1 %).
    """
    from omnihinf.mujoco.plant import MujocoPlant

    params = params if params is not None else RobotParams()
    mj = MujocoPlant(params, opts)
    forms = {f: AnalyticPlant(OmniModel(params, f), substeps=4) for f in ("rigid", "paper")}
    rows, traces = [], {}
    for sc in scenario_list if scenario_list is not None else scenarios(a):
        Xm = run_open_loop(mj, sc, dt)
        tr = {"t": np.arange(Xm.shape[0]) * dt, "mujoco": Xm}
        row: dict = {"scenario": sc.name, "description": sc.description}
        for f, pl in forms.items():
            Xf = run_open_loop(pl, sc, dt)
            tr[f] = Xf
            for k, v in rmse_columns(Xf, Xm).items():
                row[f"{f}_{k}"] = v
        a, b = row["rigid_pos"], row["paper_pos"]
        row["better"] = "tie" if abs(a - b) <= 0.01 * max(a, b) else ("rigid" if a < b else "paper")
        rows.append(row)
        traces[sc.name] = tr
    return {"rows": rows, "traces": traces}


COLUMNS = (
    "rigid_pos",
    "paper_pos",
    "rigid_vel",
    "paper_vel",
    "rigid_theta",
    "paper_theta",
    "rigid_omega",
    "paper_omega",
)


def to_markdown(rows: list[dict]) -> str:
    """Markdown table of the RMSEs (m, m/s, rad, rad/s)."""
    head = "| scenario | " + " | ".join(c.replace("_", " ") for c in COLUMNS) + " | better |"
    lines = [head, "|" + "---|" * (len(COLUMNS) + 2)]
    for r in rows:
        lines.append(
            f"| {r['scenario']} | "
            + " | ".join(f"{r[c]:.2e}" for c in COLUMNS)
            + f" | {r['better']} |"
        )
    return "\n".join(lines) + "\n"


def to_csv(rows: list[dict]) -> str:
    """CSV of the RMSEs."""
    lines = ["scenario," + ",".join(COLUMNS) + ",better"]
    for r in rows:
        lines.append(
            r["scenario"] + "," + ",".join(f"{r[c]:.6e}" for c in COLUMNS) + "," + r["better"]
        )
    return "\n".join(lines) + "\n"


def plot_validation(result: dict, path: str | Path) -> None:
    """One column per scenario: xy path, body velocities and yaw rate; three plants."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    traces = result["traces"]
    n = len(traces)
    fig, axes = plt.subplots(3, n, figsize=(3.2 * n, 8), squeeze=False)
    style = {
        "mujoco": ("k", "-", 2.0),
        "rigid": ("tab:blue", "--", 1.2),
        "paper": ("tab:red", ":", 1.4),
    }
    for j, (name, tr) in enumerate(traces.items()):
        for key, (col, ls, lw) in style.items():
            X = tr[key]
            axes[0, j].plot(X[:, 0], X[:, 2], color=col, ls=ls, lw=lw, label=key)
            axes[1, j].plot(tr["t"], np.hypot(X[:, 1], X[:, 3]), color=col, ls=ls, lw=lw)
            axes[2, j].plot(tr["t"], X[:, 5], color=col, ls=ls, lw=lw)
        axes[0, j].set_title(name, fontsize=9)
        axes[0, j].set_xlabel("x (m)")
        axes[0, j].set_aspect("equal", adjustable="datalim")
        axes[2, j].set_xlabel("t (s)")
    axes[0, 0].set_ylabel("y (m)")
    axes[1, 0].set_ylabel("speed (m/s)")
    axes[2, 0].set_ylabel("yaw rate (rad/s)")
    axes[0, 0].legend(fontsize=7)
    for ax in axes.flat:
        ax.grid(alpha=0.3)
    fig.tight_layout()
    fig.savefig(path, dpi=100)
    plt.close(fig)


def main(argv: list[str] | None = None) -> int:
    """``python -m omnihinf.mujoco.validation [OUT_DIR]``: write the table and the figure."""
    from omnihinf.io import atomic_write_text

    argv = sys.argv[1:] if argv is None else argv
    out = Path(argv[0] if argv else "validation")
    res = validate()
    atomic_write_text(out / "validation.csv", to_csv(res["rows"]))
    atomic_write_text(out / "validation.md", to_markdown(res["rows"]))
    plot_validation(res, out / "validation.png")
    print(to_markdown(res["rows"]))
    return 0


if __name__ == "__main__":  # pragma: no cover
    raise SystemExit(main())
