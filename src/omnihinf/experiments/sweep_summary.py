"""Summary table and figures of a sweep's dataset (:mod:`omnihinf.experiments.sweep`).

Per point (:func:`summarise`): robots, diverged robots and the divergence rate, the
median / p90 / max position RMSE ``hypot(rmse_x1, rmse_x3)`` (m) over the robots that
did not diverge, the median energy ``sum u_i^2 dt`` (N^2 m^2 s), the largest peak torque
(N m) and the mean saturation time (s).

Figures (:func:`write_report`):

``fig_pareto.png``
    Median energy against p90 position RMSE of every tuning (the points grouped by
    ``q_scale``, ``r``, ``rho_ratio``; worst case over the other keys), the
    non-dominated ones joined (the accuracy-energy Pareto front), the default tuning
    marked.
``fig_map_<x>_<y>.png``
    Robustness maps over two swept axes: divergence rate and p90 position RMSE (worst
    case over the other keys, e.g. the paths) on an ``x`` by ``y`` grid.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np

from omnihinf.experiments.points import COLUMNS, DEFAULTS, KEYS, NUMERIC, TUNING
from omnihinf.io import atomic_savefig, atomic_write_text

#: Columns of ``summary.csv`` after the point's keys.
SUMMARY = (
    "robots",
    "diverged",
    "divergence_rate",
    "rmse_pos_median",
    "rmse_pos_p90",
    "rmse_pos_max",
    "energy_median",
    "peak_torque_max",
    "saturation_time_mean",
)


def read_dataset(out: str | Path):
    """The study's rows as a pandas ``DataFrame`` (ordered by point, robot)."""
    import pandas as pd

    files = sorted((Path(out) / "dataset").glob("part-*.parquet"))
    if not files:
        return pd.DataFrame(columns=list(COLUMNS))
    df = pd.concat([pd.read_parquet(f) for f in files], ignore_index=True)
    return df.sort_values(["point", "robot_index"], kind="stable").reset_index(drop=True)


def summarise(df):
    """One row per point (module docstring); a pandas ``DataFrame``."""
    import pandas as pd

    rows = []
    for pt, g in df.groupby("point", sort=True):
        ok = g[g["diverged_at"] < 0]
        pos = ok["rmse_pos"].to_numpy(float)
        row = {"point": int(pt), **{k: g[k].iloc[0] for k in KEYS}}
        row.update(
            {
                "robots": len(g),
                "diverged": int((g["diverged_at"] >= 0).sum()),
                "divergence_rate": float((g["diverged_at"] >= 0).mean()),
                "rmse_pos_median": float(np.median(pos)) if pos.size else np.nan,
                "rmse_pos_p90": float(np.percentile(pos, 90)) if pos.size else np.nan,
                "rmse_pos_max": float(pos.max()) if pos.size else np.nan,
                "energy_median": float(ok["energy"].median()) if len(ok) else np.nan,
                "peak_torque_max": float(ok["peak_torque"].max()) if len(ok) else np.nan,
                "saturation_time_mean": float(ok["saturation_time"].mean()) if len(ok) else np.nan,
            }
        )
        rows.append(row)
    return pd.DataFrame(rows, columns=["point", *KEYS, *SUMMARY])


def swept(summary) -> list[str]:
    """The keys that take more than one value in the study."""
    return [k for k in KEYS if summary[k].nunique() > 1]


def worst_case(summary, by: list[str]):
    """The worst case per combination of ``by``.

    Per combination of ``by``: the largest divergence rate and p90 / max RMSE and median energy over
    the other keys (e.g. over the paths).
    """
    agg = {
        "divergence_rate": "max",
        "diverged": "sum",
        "robots": "sum",
        "rmse_pos_p90": "max",
        "rmse_pos_max": "max",
        "rmse_pos_median": "max",
        "energy_median": "max",
    }
    return summary.groupby(by, sort=True).agg(agg).reset_index()


def pareto_front(energy: np.ndarray, err: np.ndarray) -> np.ndarray:
    """Indices of the non-dominated points, ordered by energy.

    A point is dominated when another has both smaller energy and smaller error.
    """
    idx = [i for i in range(len(energy)) if np.isfinite(energy[i]) and np.isfinite(err[i])]
    front = [
        i
        for i in idx
        if not any(
            energy[j] <= energy[i]
            and err[j] <= err[i]
            and (energy[j] < energy[i] or err[j] < err[i])
            for j in idx
        )
    ]
    return np.array(sorted(front, key=lambda i: energy[i]), dtype=int)


def feasible_frontier(summary, x: str, y: str, tol: float = 1e-3) -> dict:
    """For each value of ``y``: the largest feasible ``x``.

    For each value of ``y``: the largest ``x`` at which every point (worst case over the other keys)
    has p90 position RMSE <= ``tol`` and no divergence, and every smaller ``x`` too; ``None`` where
    even the smallest fails.
    """
    wc = worst_case(summary, [x, y])
    out = {}
    for yv, g in wc.groupby(y, sort=True):
        g = g.sort_values(x)
        best: Any = None
        for _, r in g.iterrows():
            if r["diverged"] == 0 and r["rmse_pos_p90"] <= tol:
                best = r[x]
            else:
                break
        out[yv.item() if hasattr(yv, "item") else yv] = (
            best.item() if hasattr(best, "item") else best
        )
    return out


def _markdown(summary) -> str:
    cols = ["point", *swept(summary), *SUMMARY]
    lines = ["| " + " | ".join(cols) + " |", "|" + "---|" * len(cols)]
    for _, r in summary.iterrows():
        cells = []
        for c in cols:
            v = r[c]
            if isinstance(v, float | np.floating):
                cells.append(f"{v:.3g}")
            else:
                cells.append(str(v))
        lines.append("| " + " | ".join(cells) + " |")
    return "\n".join(lines) + "\n"


def pareto_figure(summary):
    """The accuracy-energy figure (module docstring); a matplotlib figure."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    tk = [k for k in TUNING if summary[k].nunique() > 1] or list(TUNING)
    wc = worst_case(summary, list(TUNING))
    e = wc["energy_median"].to_numpy(float)
    p = wc["rmse_pos_p90"].to_numpy(float)
    # energies are ~1e-5..1e-3: the power of ten goes into the label, ticks stay short
    top = float(np.nanmax(np.abs(e))) if np.isfinite(e).any() else 0.0
    power = int(np.floor(np.log10(top))) if top > 0 else 0
    fr = pareto_front(e, p)
    e = e / 10.0**power
    fig, ax = plt.subplots(figsize=(6, 4.5))
    ax.scatter(e, p, s=18, color="0.6", label="tunings")
    if fr.size:
        ax.plot(e[fr], p[fr], "-o", color="tab:blue", ms=4, label="Pareto front")
    d = np.ones(len(wc), dtype=bool)
    for k in TUNING:
        d &= wc[k].to_numpy(float) == DEFAULTS[k]
    if d.any():
        ax.scatter(e[d], p[d], s=120, marker="*", color="tab:red", zorder=5, label="default tuning")
    for i in fr:
        lab = ", ".join(f"{k}={wc[k].iloc[i]:g}" for k in tk)
        ax.annotate(lab, (e[i], p[i]), fontsize=6, xytext=(3, 3), textcoords="offset points")
    unit = "N^2 m^2 s" if power == 0 else f"1e{power} N^2 m^2 s"
    ax.set_xlabel(f"median control energy ({unit}), worst case over the other keys")
    ax.set_ylabel("p90 position RMSE (m)")
    ax.set_yscale("log")
    _readable_ticks(ax.xaxis)
    ax.grid(alpha=0.3)
    ax.legend(fontsize=8)
    fig.tight_layout()
    return fig


def _readable_ticks(axis, nbins: int = 5) -> None:
    """At most ``nbins`` ticks with plain labels of at most four significant digits."""
    from matplotlib.ticker import FormatStrFormatter, MaxNLocator

    axis.set_major_locator(MaxNLocator(nbins=nbins))
    axis.set_major_formatter(FormatStrFormatter("%.4g"))


def plot_pareto(summary, path: Path) -> Path:
    """Write :func:`pareto_figure` to ``path`` (PNG)."""
    import matplotlib.pyplot as plt

    fig = pareto_figure(summary)
    atomic_savefig(fig, path, dpi=120)
    plt.close(fig)
    return path


def plot_map(summary, x: str, y: str, path: Path, tol: float = 1e-3) -> Path:
    """Divergence rate and p90 position RMSE over ``x`` by ``y`` (worst case over the other keys).

    Cells meeting ``p90 <= tol`` with no divergence are outlined.
    """
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    wc = worst_case(summary, [x, y])
    xs = sorted(wc[x].unique())
    ys = sorted(wc[y].unique())
    D = np.full((len(ys), len(xs)), np.nan)
    P = np.full((len(ys), len(xs)), np.nan)
    for _, r in wc.iterrows():
        i, j = ys.index(r[y]), xs.index(r[x])
        D[i, j] = r["divergence_rate"]
        P[i, j] = r["rmse_pos_p90"]
    fig, axes = plt.subplots(1, 2, figsize=(10, 4))
    for ax, M, title, kw in (
        (axes[0], D, "divergence rate", {"vmin": 0, "vmax": 1}),
        (axes[1], np.log10(P), "log10 p90 position RMSE (m)", {}),
    ):
        im = ax.imshow(M, origin="lower", aspect="auto", cmap="viridis", **kw)
        fig.colorbar(im, ax=ax)
        ax.set_xticks(
            range(len(xs)), [f"{v:g}" if not isinstance(v, str) else v for v in xs], fontsize=7
        )
        ax.set_yticks(
            range(len(ys)), [f"{v:g}" if not isinstance(v, str) else v for v in ys], fontsize=7
        )
        ax.set_xlabel(x)
        ax.set_ylabel(y)
        ax.set_title(title, fontsize=9)
        for i in range(len(ys)):
            for j in range(len(xs)):
                if D[i, j] == 0 and P[i, j] <= tol:
                    ax.add_patch(
                        plt.Rectangle((j - 0.5, i - 0.5), 1, 1, fill=False, ec="white", lw=1.5)
                    )
    fig.suptitle(
        f"worst case over the other keys; outlined: p90 <= {tol:g} m and no divergence", fontsize=9
    )
    fig.tight_layout()
    atomic_savefig(fig, path, dpi=120)
    plt.close(fig)
    return path


def map_axes(summary) -> list[tuple[str, str]]:
    """Pairs of swept numeric keys to map (all pairs, at most three)."""
    keys = [k for k in swept(summary) if k in NUMERIC]
    return [(a, b) for i, a in enumerate(keys) for b in keys[i + 1 :]][:3]


def write_report(out: str | Path, plots: bool = True):
    """``summary.csv``, ``summary.md`` and the figures of the sweep in ``out``.

    Returns the summary.
    """
    out = Path(out)
    summary = summarise(read_dataset(out))
    atomic_write_text(out / "summary.csv", summary.to_csv(index=False))
    atomic_write_text(
        out / "summary.md", "# Sweep summary (one row per point)\n\n" + _markdown(summary)
    )
    if plots and len(summary):
        plot_pareto(summary, out / "fig_pareto.png")
        for x, y in map_axes(summary):
            plot_map(summary, x, y, out / f"fig_map_{x}_{y}.png")
    return summary
