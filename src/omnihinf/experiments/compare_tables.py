"""Tables and charts of :mod:`omnihinf.experiments.compare`, built from the case rows.

``comparison.csv`` (:func:`comparison_csv`), ``comparison.md``
(:func:`comparison_markdown`), the bar charts (:func:`bar_charts`) and
:func:`write_outputs`, which writes them all with ``settings.json``.
"""

from __future__ import annotations

import csv
import io
import json
from dataclasses import asdict
from pathlib import Path

import numpy as np

from omnihinf.experiments.compare_catalogue import (
    NOISE,
    SCENARIOS,
    TORQUE_LIMIT,
    TRACK_TOL,
    CompareSettings,
)
from omnihinf.io import atomic_savefig, atomic_write_json, atomic_write_text

CSV_COLUMNS = (
    "controller",
    "scenario",
    "path",
    "status",
    "tracks",
    "rmse_pos",
    "rmse_heading",
    "max_pos_error",
    "energy",
    "peak_torque",
    "saturation_time",
    "step_us_first",
    "step_us_median",
    "step_us_p95",
    "step_us_max",
    "note",
)


# --------------------------------------------------------------------------- outputs
def _fmt(v, spec=".2e") -> str:
    if v is None or (isinstance(v, float) and not np.isfinite(v)):
        return "-"
    return format(v, spec)


def comparison_csv(rows: list[dict]) -> str:
    """``comparison.csv`` text (columns :data:`CSV_COLUMNS`)."""
    buf = io.StringIO()
    w = csv.DictWriter(
        buf, fieldnames=list(CSV_COLUMNS), extrasaction="ignore", lineterminator="\n"
    )
    w.writeheader()
    for r in rows:
        w.writerow({k: ("" if r.get(k) is None else r.get(k)) for k in CSV_COLUMNS})
    return buf.getvalue()


def _by(rows, **match):
    return [r for r in rows if all(r.get(k) == v for k, v in match.items())]


def comparison_markdown(
    rows: list[dict], settings: CompareSettings, tuned: dict | None = None
) -> str:
    """``comparison.md``: nominal table per path, robustness table, timing, failures."""
    ctrls = list(dict.fromkeys(r["controller"] for r in rows))
    scens = list(dict.fromkeys(r["scenario"] for r in rows))
    paths = list(dict.fromkeys(r["path"] for r in rows))
    L = [
        f"# Controller comparison (dt = {settings.dt * 1e3:g} ms, {settings.duration:g} s "
        f"per case, seed {settings.seed}, plant: {settings.plant})",
        "",
    ]
    if "nominal" in scens:
        L += [
            "## Nominal: position RMSE per path (m)",
            "",
            "| controller | " + " | ".join(paths) + " | heading RMSE max (rad) | "
            "energy mean (N^2 m^2 s) | peak torque max (N m) | tracks all |",
            "|---|" + "---|" * (len(paths) + 4),
        ]
        for c in ctrls:
            rs = _by(rows, controller=c, scenario="nominal")
            if not rs:
                continue
            get = {r["path"]: r for r in rs}
            ok = [r for r in rs if r.get("status") == "ok"]
            cells = [_fmt(get[p].get("rmse_pos")) if p in get else "-" for p in paths]
            L.append(
                f"| {c} | "
                + " | ".join(cells)
                + " | "
                + _fmt(max((r["rmse_heading"] for r in ok), default=None))
                + " | "
                + _fmt(float(np.mean([r["energy"] for r in ok])) if ok else None)
                + " | "
                + _fmt(max((r["peak_torque"] for r in ok), default=None), ".4f")
                + " | "
                + ("yes" if all(r.get("tracks") for r in rs) else "**no**")
                + " |"
            )
        L.append("")
    L += [
        "## Worst-path position RMSE per scenario (m)",
        "",
        "| controller | " + " | ".join(scens) + " |",
        "|---|" + "---|" * len(scens),
    ]
    for c in ctrls:
        cells = []
        for s in scens:
            rs = _by(rows, controller=c, scenario=s)
            vals = [r.get("rmse_pos") for r in rs]
            if not rs:
                cells.append("not run")
            elif any(v is None for v in vals):
                cells.append("failed")
            else:
                cells.append(_fmt(max(vals)))
        L.append(f"| {c} | " + " | ".join(cells) + " |")
    L += [
        "",
        "## Controller step time (us), all cases of each controller, same run",
        "",
        "| controller | median | p95 | max | cold first step (median over cases) |",
        "|---|---|---|---|---|",
    ]
    for c in ctrls:
        ok = [r for r in _by(rows, controller=c) if r.get("status") == "ok"]
        if not ok:
            continue
        L.append(
            f"| {c} | {np.median([r['step_us_median'] for r in ok]):.0f} | "
            f"{np.median([r['step_us_p95'] for r in ok]):.0f} | "
            f"{max(r['step_us_max'] for r in ok):.0f} | "
            f"{np.median([r['step_us_first'] for r in ok]):.0f} |"
        )
    L += [
        "",
        "(median and p95: the median over cases of each case's median / p95; max: the "
        "largest single step of all cases.)",
        "",
    ]
    bad = [r for r in rows if not r.get("tracks")]
    L += ["## Cases above the tracking tolerance (1e-2 m) or failed", ""]
    if bad:
        L += ["| controller | scenario | path | rmse_pos (m) | reason |", "|---|---|---|---|---|"]
        for r in bad:
            L.append(
                f"| {r['controller']} | {r['scenario']} | {r['path']} | "
                f"{_fmt(r.get('rmse_pos'))} | {r.get('note', '')} |"
            )
    else:
        L.append("none")
    if tuned:
        L += ["", "## Tuned gains (seeded search on the training path)", ""]
        for c, o in tuned.items():
            L.append(f"- {c}: " + json.dumps(o, default=float))
    return "\n".join(L) + "\n"


def _save_chart(plt, fig, ax, path: Path) -> Path:
    """Grid, layout, write at 120 dpi, close; returns ``path``."""
    ax.grid(alpha=0.3, axis="y")
    fig.tight_layout()
    atomic_savefig(fig, path, dpi=120)
    plt.close(fig)
    return path


def bar_charts(out: Path, rows: list[dict]) -> list[Path]:
    """Grouped bar charts: worst-path RMSE per scenario, step times, nominal energy."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    ctrls = list(dict.fromkeys(r["controller"] for r in rows))
    scens = list(dict.fromkeys(r["scenario"] for r in rows))
    files = []
    x = np.arange(len(ctrls))
    fig, ax = plt.subplots(figsize=(10, 4))
    wdt = 0.8 / max(len(scens), 1)
    for j, s in enumerate(scens):
        vals = []
        for c in ctrls:
            v = [r.get("rmse_pos") for r in _by(rows, controller=c, scenario=s)]
            vals.append(max(v) if v and all(e is not None for e in v) else np.nan)
        ax.bar(x + (j - (len(scens) - 1) / 2) * wdt, vals, wdt, label=s)
    ax.axhline(TRACK_TOL, color="k", ls="--", lw=0.8, label="1e-2 m")
    ax.set_yscale("log")
    ax.set_xticks(x, ctrls)
    ax.set_ylabel("worst-path position RMSE (m)")
    ax.legend(fontsize=7, ncol=4)
    files.append(_save_chart(plt, fig, ax, out / "fig_rmse.png"))

    fig, ax = plt.subplots(figsize=(8, 4))
    for j, (key, lab) in enumerate(
        (("step_us_median", "median"), ("step_us_p95", "p95"), ("step_us_first", "cold first"))
    ):
        vals = []
        for c in ctrls:
            ok = [r[key] for r in _by(rows, controller=c) if r.get("status") == "ok"]
            vals.append(float(np.median(ok)) if ok else np.nan)
        ax.bar(x + (j - 1) * 0.27, vals, 0.27, label=lab)
    ax.set_yscale("log")
    ax.set_xticks(x, ctrls)
    ax.set_ylabel("controller step time (us)")
    ax.legend(fontsize=8)
    files.append(_save_chart(plt, fig, ax, out / "fig_timing.png"))

    fig, ax = plt.subplots(figsize=(8, 4))
    vals = []
    for c in ctrls:
        ok = [
            r["energy"]
            for r in _by(rows, controller=c, scenario="nominal")
            if r.get("status") == "ok"
        ]
        vals.append(float(np.mean(ok)) if ok else np.nan)
    ax.bar(x, vals, 0.6)
    ax.set_xticks(x, ctrls)
    ax.set_ylabel("control energy, nominal mean (N^2 m^2 s)")
    files.append(_save_chart(plt, fig, ax, out / "fig_energy.png"))
    return files


def write_outputs(
    out: Path,
    rows: list[dict],
    settings: CompareSettings,
    tuned: dict | None = None,
    plots: bool = True,
) -> None:
    """Write ``comparison.csv``, ``comparison.md``, ``settings.json`` and the charts."""
    out = Path(out)
    atomic_write_text(out / "comparison.csv", comparison_csv(rows))
    atomic_write_text(out / "comparison.md", comparison_markdown(rows, settings, tuned))
    atomic_write_json(
        out / "settings.json",
        {
            **asdict(settings),
            "key": settings.key(),
            "track_tol": TRACK_TOL,
            "torque_limit": TORQUE_LIMIT,
            "noise": NOISE,
            "scenarios": {k: v.description for k, v in SCENARIOS.items()},
        },
    )
    if plots and rows:
        bar_charts(out, rows)
