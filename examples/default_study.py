"""The default robustness study of docs/studies.md: how much parameter spread and
measurement delay does the default controller (with the H-infinity KF in the loop) take
on paths 1-6 while keeping p90 position RMSE <= 1e-3 m and no divergence?

``python examples/default_study.py [--workers 2] [--work DIR]`` runs the two sweeps
(resumable, into ``DIR``, default ``study_runs/``) and stores their per-point summaries
in ``docs/studies_data/``; ``python examples/default_study.py --figures-only`` redraws
the docs figures (``docs/figures/studies_*.png``) and prints the answer from the stored
summaries alone.

Sweep ``spread`` (delay 0, the batch simulator): spread 0..0.6 x paths 1-6, 40 robots.
Sweep ``delay`` (the simulation loop, slower): delay 0, 2, 5, 10 samples x spread 0.2,
0.3 x paths 1-6, 4 robots each (the p90 of 4 robots is close to their worst).
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
DATA = ROOT / "docs" / "studies_data"
FIGS = ROOT / "docs" / "figures"
PATHS = "path1,path2,path3,path4,path5,path6"
TOL = 1e-3  # m, p90 position RMSE
STUDIES = {
    "spread": dict(grid=["spread=0,0.1,0.2,0.3,0.4,0.5,0.6", f"path={PATHS}"], robots=40, chunk=20),
    "delay": dict(grid=["delay=0,2,5,10", "spread=0.2,0.3", f"path={PATHS}"], robots=4, chunk=4),
}


def run(work: Path, workers: int | None) -> None:
    from omnihinf.experiments.sweep import make_points, parse_grid, run_sweep

    DATA.mkdir(parents=True, exist_ok=True)
    for name, s in STUDIES.items():
        pts = make_points(parse_grid(s["grid"]))
        out = work / name

        def progress(i, name=name):
            print(f"\r{name}: {i['chunks_done']}/{i['chunks_total']} chunks", end="", flush=True)

        summary = run_sweep(
            pts,
            out,
            robots=s["robots"],
            chunk=s["chunk"],
            seed=0,
            workers=workers,
            progress=progress,
        )
        print()
        (DATA / f"{name}.csv").write_text(summary.to_csv(index=False))
        settings = json.loads((out / "settings.json").read_text())
        settings.pop("points")
        (DATA / f"{name}_settings.json").write_text(json.dumps(settings, indent=2) + "\n")


def answer() -> dict:
    """The study's answer from the stored summaries (also checked by the tests)."""
    import pandas as pd

    from omnihinf.experiments.sweep_summary import feasible_frontier, worst_case

    sp = pd.read_csv(DATA / "spread.csv")
    de = pd.read_csv(DATA / "delay.csv")
    wc = worst_case(sp, ["spread"])
    largest_spread = feasible_frontier(sp, "spread", "delay", TOL)[0]
    largest_delay = feasible_frontier(de, "delay", "spread", TOL)
    return {
        "largest_spread_delay0": largest_spread,
        "largest_delay_by_spread": {float(k): v for k, v in largest_delay.items()},
        "p90_worst_path_by_spread": {
            float(r.spread): float(r.rmse_pos_p90) for r in wc.itertuples()
        },
        "diverged_by_spread": {float(r.spread): int(r.diverged) for r in wc.itertuples()},
    }


def figures() -> list[Path]:
    import pandas as pd

    from omnihinf.experiments.sweep_summary import plot_map

    FIGS.mkdir(parents=True, exist_ok=True)
    sp = pd.read_csv(DATA / "spread.csv")
    de = pd.read_csv(DATA / "delay.csv")
    out = [
        plot_map(sp, "spread", "path", FIGS / "studies_spread_path.png", TOL),
        plot_map(de, "delay", "spread", FIGS / "studies_delay_spread.png", TOL),
    ]
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from omnihinf.io import atomic_savefig

    fig, ax = plt.subplots(figsize=(6, 4))
    for path, g in sp.groupby("path"):
        ax.plot(g["spread"], g["rmse_pos_p90"], "-o", ms=3, label=path)
    ax.axhline(TOL, color="k", ls="--", lw=0.8, label="1e-3 m")
    ax.set_xlabel("parameter spread (fraction of nominal M, J, friction)")
    ax.set_ylabel("p90 position RMSE (m), 40 robots")
    ax.set_yscale("log")
    ax.grid(alpha=0.3)
    ax.legend(fontsize=7, ncol=2)
    fig.tight_layout()
    atomic_savefig(fig, FIGS / "studies_spread_p90.png", dpi=120)
    plt.close(fig)
    out.append(FIGS / "studies_spread_p90.png")
    return out


if __name__ == "__main__":
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--workers", type=int, default=None)
    ap.add_argument("--work", default="study_runs")
    ap.add_argument("--figures-only", action="store_true")
    a = ap.parse_args(sys.argv[1:])
    if not a.figures_only:
        run(Path(a.work), a.workers)
    for f in figures():
        print("wrote", f.relative_to(ROOT))
    print(json.dumps(answer(), indent=2))
