"""The sweep's interactive page: its summary table and plotly figures.

The summary itself, ``summary.csv`` / ``summary.md`` and the static figures are
:mod:`omnihinf.experiments.sweep_summary` (a sweep writes them as it ends); their names
are re-exported here, where the HTML report (:mod:`omnihinf.presentation.report`) finds
everything about a sweep.
"""

from __future__ import annotations

import numpy as np

from omnihinf.experiments.points import TUNING
from omnihinf.experiments.sweep_summary import (
    SUMMARY,
    feasible_frontier,
    map_axes,
    pareto_figure,
    pareto_front,
    plot_map,
    plot_pareto,
    summarise,
    swept,
    worst_case,
    write_report,
)

__all__ = [
    "SUMMARY",
    "UNITS",
    "feasible_frontier",
    "interactive_figures",
    "map_axes",
    "pareto_figure",
    "pareto_front",
    "plot_map",
    "plot_pareto",
    "summarise",
    "summary_table",
    "swept",
    "worst_case",
    "write_report",
]


# ------------------------------------------------------------------ interactive page
#: Units of the summary's columns (the HTML report's headers).
UNITS = {
    "rmse_pos_median": "m",
    "rmse_pos_p90": "m",
    "rmse_pos_max": "m",
    "energy_median": "N^2 m^2 s",
    "peak_torque_max": "N m",
    "saturation_time_mean": "s",
    "noise": "m, rad",
    "delay": "steps",
    "theta": "-",
}


def summary_table(summary) -> tuple[list[str], list[list]]:
    """``(header, rows)`` of the summary: the point, the swept keys, :data:`SUMMARY`."""
    cols = ["point", *swept(summary), *SUMMARY]
    header = [f"{c} ({UNITS[c]})" if c in UNITS else c for c in cols]
    rows = []
    for _, r in summary.iterrows():
        rows.append([r[c].item() if hasattr(r[c], "item") else r[c] for c in cols])
    return header, rows


def interactive_figures(summary) -> list:
    """Plotly figures: the Pareto front (hover: the tuning) and each robustness map."""
    import plotly.graph_objects as go
    from plotly.subplots import make_subplots

    figs = []
    tk = [k for k in TUNING if summary[k].nunique() > 1] or list(TUNING)
    wc = worst_case(summary, list(TUNING))
    e = wc["energy_median"].to_numpy(float)
    p = wc["rmse_pos_p90"].to_numpy(float)
    labels = [", ".join(f"{k}={wc[k].iloc[i]:g}" for k in tk) for i in range(len(wc))]
    f = go.Figure()
    f.add_trace(go.Scatter(x=e, y=p, mode="markers", name="tunings", text=labels))
    fr = pareto_front(e, p)
    if fr.size:
        f.add_trace(
            go.Scatter(
                x=e[fr],
                y=p[fr],
                mode="lines+markers",
                name="Pareto front",
                text=[labels[i] for i in fr],
            )
        )
    f.update_traces(hovertemplate="%{text}<br>energy %{x:.3g}<br>p90 RMSE %{y:.3g} m")
    f.update_xaxes(
        title_text="median control energy (N^2 m^2 s), worst case over the other keys",
        exponentformat="power",
        nticks=6,
    )
    f.update_yaxes(title_text="p90 position RMSE (m)", type="log")
    f.update_layout(title="Accuracy-energy Pareto front", height=480, template="plotly_white")
    figs.append(f)
    for x, y in map_axes(summary):
        m = worst_case(summary, [x, y])
        xs, ys = sorted(m[x].unique()), sorted(m[y].unique())
        D = np.full((len(ys), len(xs)), np.nan)
        P = np.full((len(ys), len(xs)), np.nan)
        for _, r in m.iterrows():
            D[ys.index(r[y]), xs.index(r[x])] = r["divergence_rate"]
            P[ys.index(r[y]), xs.index(r[x])] = r["rmse_pos_p90"]
        h = make_subplots(1, 2, subplot_titles=("divergence rate", "p90 position RMSE (m)"))
        xl, yl = [f"{v:g}" for v in xs], [f"{v:g}" for v in ys]
        h.add_trace(go.Heatmap(z=D, x=xl, y=yl, zmin=0, zmax=1, colorbar={"x": 0.45}), 1, 1)
        h.add_trace(
            go.Heatmap(
                z=np.log10(P),
                x=xl,
                y=yl,
                text=[[f"{v:.3g} m" for v in row] for row in P],
                hovertemplate=f"{x}=%{{x}}<br>{y}=%{{y}}<br>p90 %{{text}}<extra></extra>",
                colorbar={"title": "log10"},
            ),
            1,
            2,
        )
        h.update_xaxes(title_text=x, type="category")
        h.update_yaxes(title_text=y, type="category")
        h.update_layout(
            title=f"Robustness map over {x} and {y} (worst case over the other keys)",
            height=420,
            template="plotly_white",
        )
        figs.append(h)
    return figs
