"""Figures like the paper's: xy plane, states against references, control inputs.

Colours follow the paper: reference red, real blue, estimate green.
"""

from __future__ import annotations

from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402

from .io import atomic_savefig  # noqa: E402

REF, REAL, EST = "tab:red", "tab:blue", "tab:green"


def plot_xy(res, path: str | Path, title: str = "", show_estimate: bool = True) -> None:
    """Tracking in the xy plane."""
    fig, ax = plt.subplots(figsize=(5, 5))
    ax.plot(res.x_ref[:, 0], res.x_ref[:, 2], color=REF, lw=2.5, label="reference")
    ax.plot(res.x[:, 0], res.x[:, 2], color=REAL, lw=1.2, label="real")
    if show_estimate and res.info.get("estimator", "none") != "none":
        ax.plot(res.x_hat[:, 0], res.x_hat[:, 2], color=EST, lw=0.8, ls="--", label="estimate")
    ax.set_xlabel("x (m)")
    ax.set_ylabel("y (m)")
    ax.set_aspect("equal", adjustable="datalim")
    ax.grid(alpha=0.3)
    ax.legend(loc="best", fontsize=8)
    ax.set_title(title or f"{res.info.get('reference', '')}: xy tracking")
    fig.tight_layout()
    atomic_savefig(fig, path, dpi=110)
    plt.close(fig)


def plot_states(res, path: str | Path, title: str = "") -> None:
    """x1, x3, x5 real / estimated / reference against time."""
    labels = ("x1 = x (m)", "x3 = y (m)", "x5 = theta (rad)")
    fig, axes = plt.subplots(3, 1, figsize=(7, 6), sharex=True)
    has_est = res.info.get("estimator", "none") != "none"
    for ax, i, lab in zip(axes, (0, 2, 4), labels):
        ax.plot(res.t, res.x_ref[:, i], color=REF, lw=2.5, label="reference")
        ax.plot(res.t, res.x[:, i], color=REAL, lw=1.2, label="real")
        if has_est:
            ax.plot(res.t, res.x_hat[:, i], color=EST, lw=0.8, ls="--", label="estimate")
        ax.set_ylabel(lab)
        ax.grid(alpha=0.3)
    axes[0].legend(loc="best", fontsize=8)
    axes[-1].set_xlabel("t (s)")
    axes[0].set_title(title or f"{res.info.get('reference', '')}: states")
    fig.tight_layout()
    atomic_savefig(fig, path, dpi=110)
    plt.close(fig)


def plot_inputs(res, path: str | Path, title: str = "") -> None:
    """The four motor torques against time."""
    fig, ax = plt.subplots(figsize=(7, 3.5))
    for i in range(4):
        ax.plot(res.t, res.u[:, i], lw=1.0, label=f"u{i + 1}")
    ax.set_xlabel("t (s)")
    ax.set_ylabel("motor torque (N m)")
    ax.grid(alpha=0.3)
    ax.legend(loc="best", fontsize=8, ncol=4)
    ax.set_title(title or f"{res.info.get('reference', '')}: control inputs")
    fig.tight_layout()
    atomic_savefig(fig, path, dpi=110)
    plt.close(fig)


def plot_run(res, out_dir: str | Path, stem: str = "") -> list[Path]:
    """All three figures of one run into ``out_dir``; returns the files written."""
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    stem = stem or res.info.get("reference", "run")
    files = [out / f"{stem}_xy.png", out / f"{stem}_states.png", out / f"{stem}_inputs.png"]
    plot_xy(res, files[0])
    plot_states(res, files[1])
    plot_inputs(res, files[2])
    return files
