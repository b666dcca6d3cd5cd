"""``omnihinf reproduce``: the paper's Section 6 on our six paths.

Each finished case is written to ``<out>/cases/<name>.json`` at once (atomically), and
a rerun skips the cases already on disk, so an interrupted run resumes where it
stopped. The tables are then assembled from those files.
"""

from __future__ import annotations

import json
from collections.abc import Callable
from pathlib import Path

import numpy as np

from .experiments import RunConfig, run
from .io import atomic_write_json, atomic_write_text
from .metrics import compute_metrics
from .plotting import plot_run
from .trajectories import PATHS, SETPOINTS

#: Paper, Table 1 (RMSE of x1..x6 per path), as printed.
PAPER_TABLE1 = {
    "path1": [2.8e-3, 0.1e-3, 1.6e-3, 0.1e-3, 0.1e-3, 0.1e-3],
    "path2": [1.8e-3, 0.1e-3, 1.9e-3, 0.1e-3, 0.2e-3, 0.1e-3],
    "path3": [2.1e-3, 0.1e-3, 1.1e-3, 0.1e-3, 0.1e-3, 0.1e-3],
    "path4": [1.2e-3, 0.1e-3, 1.1e-3, 0.1e-3, 0.2e-3, 0.1e-3],
    "path5": [8.5e-3, 0.6e-3, 1.1e-3, 0.6e-3, 0.7e-3, 0.3e-3],
    "path6": [6.5e-3, 0.1e-3, 3.3e-3, 0.1e-3, 1.3e-3, 0.1e-3],
}


def _fmt(v: float) -> str:
    return f"{v:.2e}"


def table_markdown(rows: dict[str, list[float]], paper: dict[str, list[float]] | None,
                   key: str = "path") -> str:
    """Markdown table of RMSE x1..x6, with the paper's values beside ours."""
    head = [key] + [f"RMSE x{i}" for i in range(1, 7)]
    lines = ["| " + " | ".join(head) + " |", "|" + "---|" * len(head)]
    for name, vals in rows.items():
        lines.append("| " + " | ".join([f"{name} (ours)"] + [_fmt(v) for v in vals]) + " |")
        if paper and name in paper:
            lines.append("| " + " | ".join([f"{name} (paper)"] + [_fmt(v) for v in paper[name]])
                         + " |")
    return "\n".join(lines) + "\n"


def table_csv(rows: dict[str, list[float]], paper: dict[str, list[float]] | None,
              key: str = "path") -> str:
    """CSV with columns ``<key>,source,x1..x6``."""
    lines = [f"{key},source," + ",".join(f"x{i}" for i in range(1, 7))]
    for name, vals in rows.items():
        lines.append(f"{name},ours," + ",".join(f"{v:.6e}" for v in vals))
        if paper and name in paper:
            lines.append(f"{name},paper," + ",".join(f"{v:.6e}" for v in paper[name]))
    return "\n".join(lines) + "\n"


def reproduce(out: str | Path = "results", seed: int = 0, dt: float = 1e-3,
              duration: float | None = None, plots: bool = True,
              progress: Callable[[str, int, int], None] | None = None) -> dict:
    """Run every case, write tables and figures into ``out``; return the summary."""
    out = Path(out)
    cases_dir = out / "cases"
    fig_dir = out / "figures"
    cases_dir.mkdir(parents=True, exist_ok=True)
    names = list(PATHS) + list(SETPOINTS)
    summary: dict[str, dict] = {}
    for name in names:
        case_file = cases_dir / f"{name}.json"
        if case_file.exists():
            summary[name] = json.loads(case_file.read_text())
            if progress:
                progress(name, 1, 1)
            continue
        cfg = RunConfig(path=name, dt=dt, duration=duration, seed=seed)
        res = run(cfg, progress=(lambda k, K, n=name: progress(n, k, K)) if progress else None)
        m = compute_metrics(res)
        if plots:
            plot_run(res, fig_dir, stem=name)
        atomic_write_json(case_file, m)
        summary[name] = m
    rows = {n: [summary[n]["rmse"][f"x{i}"] for i in range(1, 7)] for n in PATHS}
    atomic_write_text(out / "table1.md", "# Table 1: RMSE of x1..x6 (state feedback)\n\n"
                      + table_markdown(rows, PAPER_TABLE1))
    atomic_write_text(out / "table1.csv", table_csv(rows, PAPER_TABLE1))
    sp = {n: [summary[n]["rmse"][f"x{i}"] for i in range(1, 7)] for n in SETPOINTS}
    atomic_write_text(out / "setpoints.md", "# Setpoint runs: RMSE of x1..x6\n\n"
                      + table_markdown(sp, None, key="setpoint"))
    settings = {"seed": seed, "dt": dt, "duration": duration, "feedback": "state",
                "model": "rigid", "plant": "rigid",
                "max_rmse_pos": float(max(np.hypot(r[0], r[2]) for r in rows.values()))}
    atomic_write_json(out / "settings.json", settings)
    return summary
