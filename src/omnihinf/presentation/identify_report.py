"""Figures and JSON report of an identification (``omnihinf identify --report``).

``identify_parameters.png``: every fitted parameter relative to its nominal value with
its 95 % interval (not excited ones marked); ``identify_residuals.png``: the fit's
residual by axis; ``identify_validation.png``: measured and predicted poses of the
validation windows with the nominal and the fitted model.
"""

from __future__ import annotations

from pathlib import Path

import matplotlib
import numpy as np

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402

from omnihinf.identification.fit import FitResult  # noqa: E402
from omnihinf.identification.validate import Validation  # noqa: E402
from omnihinf.io import atomic_savefig, atomic_write_json  # noqa: E402

AXES = ("x (m)", "y (m)", "theta (rad)")


def plot_parameters(fit: FitResult, path: str | Path) -> Path:
    """Fitted / nominal (left) and the 95 % half-interval relative to the value (right)."""
    names = list(fit.free)
    fig, (ax, bx) = plt.subplots(1, 2, figsize=(9, 3.2))
    for i, k in enumerate(names):
        nom = getattr(fit.nominal, k)
        v, s = fit.value[k], 1.96 * fit.stderr[k]
        color = "C0" if fit.excited[k] else "C3"
        ax.errorbar(i, v / nom, yerr=s / nom, fmt="o", color=color, capsize=4)
        rel = 100 * s / abs(v) if v else np.inf
        bx.bar(i, min(rel, 1e3), color=color)
        if not fit.excited[k]:
            ax.annotate("not excited", (i, v / nom), textcoords="offset points", xytext=(4, 6))
    ax.axhline(1.0, color="0.6", lw=0.8)
    bx.axhline(100 * 1.96 * fit.rel_tol, color="C3", lw=0.8, ls="--")
    for a in (ax, bx):
        a.set_xticks(range(len(names)), names)
    ax.set_ylabel("fitted / nominal")
    ax.set_title("fitted parameters (95 % intervals)")
    bx.set_yscale("log")
    bx.set_ylabel("95 % half-interval / value (%)")
    bx.set_title("uncertainty (dashed: not-excited threshold)")
    fig.tight_layout()
    atomic_savefig(fig, path, dpi=110)
    plt.close(fig)
    return Path(path)


def plot_residuals(fit: FitResult, residuals: np.ndarray, path: str | Path) -> Path:
    """Histogram of the fit's pose residuals by axis."""
    fig, axs = plt.subplots(1, 3, figsize=(9, 2.8))
    for j, ax in enumerate(axs):
        ax.hist(residuals[:, j], bins=60, color="C0")
        ax.set_xlabel(AXES[j])
        ax.set_title(f"RMS {fit.sigma[j]:.3g}")
    fig.suptitle("fit residuals (measured - predicted)")
    fig.tight_layout()
    atomic_savefig(fig, path, dpi=110)
    plt.close(fig)
    return Path(path)


def plot_validation(runs: dict[str, Validation], path: str | Path) -> Path:
    """Measured and open-loop predicted poses of the validation windows."""
    fig, axs = plt.subplots(3, 1, figsize=(8, 6.5), sharex=True)
    first = next(iter(runs.values()))
    for j, ax in enumerate(axs):
        ax.plot(first.t, first.measured[:, j], color="k", lw=0.8, label="measured")
        for i, (name, v) in enumerate(runs.items()):
            rms = v.open_loop_rms[j]
            y = v.predicted[:, j].copy()
            if v.window_of is not None:  # one line per window: no jumps drawn between them
                y[np.flatnonzero(np.diff(v.window_of)) + 1] = np.nan
            ax.plot(v.t, y, color=f"C{i}", lw=0.8, label=f"{name} (RMS {rms:.3g})")
        ax.set_ylabel(AXES[j])
        ax.legend(fontsize=7, loc="upper right")
    axs[-1].set_xlabel(f"t (s); open-loop windows of {first.window:g} s")
    fig.tight_layout()
    atomic_savefig(fig, path, dpi=110)
    plt.close(fig)
    return Path(path)


def write_report(
    folder: str | Path,
    fit: FitResult,
    validation: dict[str, Validation] | None = None,
) -> list[Path]:
    """Write ``identify.json`` and the figures into ``folder``; returns the paths."""
    out = Path(folder)
    out.mkdir(parents=True, exist_ok=True)
    data = {"fit": fit.summary()}
    if validation:
        data["validation"] = {k: v.summary() for k, v in validation.items()}
    atomic_write_json(out / "identify.json", data)
    paths = [out / "identify.json"]
    paths.append(plot_parameters(fit, out / "identify_parameters.png"))
    paths.append(plot_residuals(fit, fit.residuals, out / "identify_residuals.png"))
    if validation:
        paths.append(plot_validation(validation, out / "identify_validation.png"))
    return paths
