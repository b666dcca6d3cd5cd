"""Interactive (plotly) figures of :mod:`omnihinf.presentation.report`, one builder per output kind.

Every builder returns ``plotly.graph_objects.Figure`` objects with units in every axis
title. Time series are thinned to at most :data:`MAX_POINTS` samples per trace (every
``k``-th sample, ``k`` stated in the figure title) so a 20 s run at 1 kHz stays light.
"""

from __future__ import annotations

import math

import numpy as np

from omnihinf.model.angles import state_error
from omnihinf.plotting import (
    ERROR_UNITS,
    LOWPASS_HZ,
    arrow_indices,
    has_estimate,
    is_noisy,
    lowpass,
)

#: Most samples drawn per time-series trace.
MAX_POINTS = 4000
REF, REAL, EST = "#d62728", "#1f77b4", "#2ca02c"
WHEEL = ("#1f77b4", "#ff7f0e", "#2ca02c", "#d62728")
#: Units of the parameters a Monte-Carlo study draws.
PARAM_UNITS = {
    "M": "kg",
    "J": "kg m^2",
    "Bv": "N s/m",
    "Bvn": "N s/m",
    "Bw": "N m s/rad",
    "Cv": "N",
    "Cvn": "N",
    "Cw": "N m",
}
#: Units of x1..x6.
STATE_UNITS = ("m", "m/s", "m", "m/s", "rad", "rad/s")


def _f(a) -> np.ndarray:
    """float32 copy: half the bytes in the page, 7 significant digits."""
    return np.asarray(a, dtype=np.float32)


def _go():
    import plotly.graph_objects as go
    from plotly.subplots import make_subplots

    return go, make_subplots


def _layout(fig, title: str, height: int) -> None:
    fig.update_layout(
        title={"text": title, "x": 0.01},
        height=height,
        template="plotly_white",
        margin={"l": 70, "r": 20, "t": 60, "b": 100},
        hovermode="x unified",
        legend={"orientation": "h", "y": -75 / height, "yanchor": "top"},
    )


# ----------------------------------------------------------------------------- simulate
def time_series(res) -> object:
    """x, y, heading with their error panels and the four torques on one linked time axis.

    Rows: state, error (``x - x_ref`` and ``x_hat - x`` in mm / mrad), for x1, x3, x5;
    then the wheel torques (N m; low-passed over light raw traces for noisy runs).
    Every row shares the time axis: zooming one zooms all.
    """
    go, make_subplots = _go()
    K = res.t.size
    k = max(1, math.ceil(K / MAX_POINTS))
    t = _f(res.t[::k])
    est = has_estimate(res)
    e_trk = state_error(res.x, res.x_ref)
    e_est = state_error(res.x_hat, res.x)
    titles = []
    for i in (0, 2, 4):
        titles += [f"x{i + 1} = {ERROR_UNITS[i][0]}", f"error of x{i + 1}"]
    titles += [
        f"wheel {w + 1} torque"
        + (f" (raw light, low-pass {LOWPASS_HZ:g} Hz)" if is_noisy(res) else "")
        for w in range(4)
    ]
    fig = make_subplots(
        rows=10,
        cols=1,
        shared_xaxes=True,
        vertical_spacing=0.025,
        row_heights=[2, 1.2, 2, 1.2, 2, 1.2, 1, 1, 1, 1],
        subplot_titles=titles,
    )

    def add(row, y, name, group, line, **kw) -> None:
        """One line trace of ``y`` (every ``k``-th sample) in row ``row``."""
        fig.add_trace(
            go.Scatter(x=t, y=_f(y), name=name, legendgroup=group, line=line, **kw), row, 1
        )

    for j, i in enumerate((0, 2, 4)):
        r = 2 * j + 1
        first = j == 0
        add(
            r,
            res.x_ref[::k, i],
            "reference",
            "ref",
            {"color": REF, "width": 3},
            showlegend=first,
            opacity=0.6,
        )
        add(r, res.x[::k, i], "real", "real", {"color": REAL, "width": 1.5}, showlegend=first)
        if est:
            add(
                r,
                res.x_hat[::k, i],
                "estimate",
                "est",
                {"color": EST, "width": 1, "dash": "dash"},
                showlegend=first,
            )
        name, unit, sc = ERROR_UNITS[i]
        line = {"color": REAL, "width": 1}
        add(r + 1, e_trk[::k, i] * sc, "real - reference", "etrk", line, showlegend=first)
        if est:
            line = {"color": EST, "width": 1}
            add(r + 1, e_est[::k, i] * sc, "estimate - real", "eest", line, showlegend=first)
        fig.update_yaxes(title_text=f"{name} ({STATE_UNITS[i]})", row=r, col=1)
        fig.update_yaxes(title_text=f"error ({unit})", row=r + 1, col=1)
    peak, limit = _torque_rows(fig, add, res, k)
    fig.update_xaxes(title_text="t (s)", row=10, col=1)
    if np.isfinite(res.u_max) and not limit:
        fig.add_annotation(
            text=f"peak |u| {peak:.3g} N m = {100 * peak / res.u_max:.0f} % "
            f"of u_max ({res.u_max:g} N m)",
            xref="paper",
            yref="paper",
            x=1,
            y=0.0,
            xanchor="right",
            yanchor="bottom",
            showarrow=False,
            font={"size": 11},
        )
    thin = f" (every {k}th sample of {K})" if k > 1 else ""
    _layout(fig, f"{res.info.get('reference', 'run')}: states, errors and torques{thin}", 1900)
    return fig


def _torque_rows(fig, add, res, k: int) -> tuple[float, bool]:
    """Rows 7-10 of :func:`time_series`: each wheel's torque (raw and low-passed when noisy).

    ``add`` draws one trace; the actuator limit is drawn where it is within 3x the peak.
    Returns ``(peak |u|, limit drawn)``.
    """
    noisy = is_noisy(res)
    smooth = lowpass(res.t, res.u) if noisy else res.u
    peak = float(np.abs(res.u).max())
    limit = np.isfinite(res.u_max) and res.u_max <= 3 * peak
    for w in range(4):
        r = 7 + w
        if noisy:
            line = {"color": WHEEL[w], "width": 0.8}
            add(r, res.u[::k, w], f"u{w + 1} raw", f"u{w}", line, showlegend=False, opacity=0.3)
        name = f"u{w + 1}" + (" low-pass" if noisy else "")
        add(r, smooth[::k, w], name, f"u{w}", {"color": WHEEL[w], "width": 1.5})
        if limit:
            for s in (-1, 1):
                fig.add_hline(
                    y=s * res.u_max,
                    line={"dash": "dash", "color": "black", "width": 1},
                    row=r,
                    col=1,
                )
        fig.update_yaxes(title_text=f"u{w + 1} (N m)", row=r, col=1)
    return peak, bool(limit)


def xy_figure(res) -> object:
    """The path in the xy plane (equal axes) with heading ticks and start / end marked."""
    go, _ = _go()
    k = max(1, math.ceil(res.t.size / MAX_POINTS))
    fig = go.Figure()
    hover = "t = %{customdata:.3f} s<br>x = %{x:.5f} m<br>y = %{y:.5f} m"
    fig.add_trace(
        go.Scatter(
            x=_f(res.x_ref[::k, 0]),
            y=_f(res.x_ref[::k, 2]),
            name="reference",
            customdata=res.t[::k],
            hovertemplate=hover,
            opacity=0.6,
            line={"color": REF, "width": 4},
        )
    )
    fig.add_trace(
        go.Scatter(
            x=_f(res.x[::k, 0]),
            y=_f(res.x[::k, 2]),
            name="real",
            customdata=res.t[::k],
            hovertemplate=hover,
            line={"color": REAL, "width": 1.5},
        )
    )
    if has_estimate(res):
        fig.add_trace(
            go.Scatter(
                x=_f(res.x_hat[::k, 0]),
                y=_f(res.x_hat[::k, 2]),
                name="estimate",
                customdata=res.t[::k],
                hovertemplate=hover,
                line={"color": EST, "width": 1, "dash": "dash"},
            )
        )
    ext = max(np.ptp(res.x[:, 0]), np.ptp(res.x[:, 2]), 0.05)
    idx = arrow_indices(res.x, 16)
    L = 0.06 * ext
    hx, hy = [], []
    for i in idx:
        x0, y0, th = res.x[i, 0], res.x[i, 2], res.x[i, 4]
        hx += [x0, x0 + L * math.cos(th), None]
        hy += [y0, y0 + L * math.sin(th), None]
    fig.add_trace(
        go.Scatter(
            x=hx,
            y=hy,
            mode="lines",
            name="heading (real)",
            line={"color": "black", "width": 2},
            hoverinfo="skip",
        )
    )
    fig.add_trace(
        go.Scatter(
            x=[res.x[0, 0]],
            y=[res.x[0, 2]],
            mode="markers",
            name="start",
            marker={"symbol": "circle-open", "size": 12, "color": "black", "line": {"width": 2}},
        )
    )
    fig.add_trace(
        go.Scatter(
            x=[res.x[-1, 0]],
            y=[res.x[-1, 2]],
            mode="markers",
            name="end",
            marker={"symbol": "square", "size": 10, "color": "black"},
        )
    )
    fig.update_xaxes(title_text="x (m)")
    fig.update_yaxes(title_text="y (m)", scaleanchor="x", scaleratio=1)
    _layout(fig, "xy plane (zoom in to see the tracking error)", 600)
    fig.update_layout(hovermode="closest")
    return fig


# ----------------------------------------------------------------------------- reproduce
def rmse_bars(
    rows: dict[str, list[float]],
    paper: dict[str, list[float]],
    title: str,
    xlabel: str,
    states=(0, 2, 4),
) -> object:
    """Grouped bars (log scale) of ours against the paper for ``states`` per row key."""
    go, make_subplots = _go()
    fig = make_subplots(
        rows=1,
        cols=len(states),
        subplot_titles=[f"RMSE x{i + 1} ({STATE_UNITS[i]})" for i in states],
    )
    keys = list(rows)
    for c, i in enumerate(states, 1):
        fig.add_trace(
            go.Bar(
                x=keys,
                y=[rows[n][i] for n in keys],
                name="ours",
                marker_color=REAL,
                showlegend=c == 1,
                legendgroup="ours",
            ),
            1,
            c,
        )
        pk = [n for n in keys if n in paper]
        if pk:
            fig.add_trace(
                go.Bar(
                    x=pk,
                    y=[paper[n][i] for n in pk],
                    name="paper",
                    marker_color="#999999",
                    showlegend=c == 1,
                    legendgroup="paper",
                ),
                1,
                c,
            )
        fig.update_yaxes(type="log", title_text=f"RMSE ({STATE_UNITS[i]})", row=1, col=c)
        fig.update_xaxes(title_text=xlabel, row=1, col=c)
    _layout(fig, title, 420)
    fig.update_layout(barmode="group", hovermode="closest")
    return fig


def estimation_bars(hinf: dict, ekf: dict, paper: dict, title: str, states=(0, 2, 4)):
    """Estimation RMSE per path: H-infinity KF, EKF (replayed) and the paper's H-inf KF."""
    go, make_subplots = _go()
    fig = make_subplots(
        rows=1,
        cols=len(states),
        subplot_titles=[f"estimation RMSE x{i + 1} ({STATE_UNITS[i]})" for i in states],
    )
    keys = list(hinf)
    for c, i in enumerate(states, 1):
        for lab, data, col in (
            ("H-inf KF (ours)", hinf, REAL),
            ("EKF (ours, replayed)", ekf, "#ff7f0e"),
            ("H-inf KF (paper)", paper, "#999999"),
        ):
            ks = [n for n in keys if n in data]
            fig.add_trace(
                go.Bar(
                    x=ks,
                    y=[data[n][i] for n in ks],
                    name=lab,
                    marker_color=col,
                    showlegend=c == 1,
                    legendgroup=lab,
                ),
                1,
                c,
            )
        fig.update_yaxes(type="log", title_text=f"RMSE ({STATE_UNITS[i]})", row=1, col=c)
        fig.update_xaxes(title_text="path", row=1, col=c)
    _layout(fig, title, 420)
    fig.update_layout(barmode="group", hovermode="closest")
    return fig


def bw_lines(ours: dict, paper: dict, title: str, states=(0, 2, 4)):
    """Table 2: RMSE against the change of the plant's Bw (%), ours and the paper's."""
    go, _ = _go()
    fig = go.Figure()
    keys = list(ours)
    xs = [float(k.rstrip("%")) for k in keys]
    for j, i in enumerate(states):
        col = WHEEL[j]
        fig.add_trace(
            go.Scatter(
                x=xs,
                y=[ours[k][i] for k in keys],
                mode="lines+markers",
                name=f"x{i + 1} ours ({STATE_UNITS[i]})",
                line={"color": col},
            )
        )
        pk = [k for k in keys if k in paper]
        fig.add_trace(
            go.Scatter(
                x=[float(k.rstrip("%")) for k in pk],
                y=[paper[k][i] for k in pk],
                mode="lines+markers",
                name=f"x{i + 1} paper ({STATE_UNITS[i]})",
                line={"color": col, "dash": "dot"},
            )
        )
    fig.update_xaxes(title_text="change of the plant's Bw (%)")
    fig.update_yaxes(type="log", title_text="RMSE (m or rad)")
    _layout(fig, title, 420)
    fig.update_layout(hovermode="closest")
    return fig


# ----------------------------------------------------------------------------- compare
def compare_figures(rows: list[dict]) -> list:
    """Worst-path RMSE per scenario, nominal RMSE heat map, step times, nominal energy."""
    go, _ = _go()

    def num(r, k):
        try:
            v = float(r.get(k, ""))
        except (TypeError, ValueError):
            return None
        return v if math.isfinite(v) else None

    ctrls = list(dict.fromkeys(r["controller"] for r in rows))
    scens = list(dict.fromkeys(r["scenario"] for r in rows))
    paths = list(dict.fromkeys(r["path"] for r in rows))
    figs = []
    f = go.Figure()
    for s in scens:
        ys = []
        for c in ctrls:
            v = [num(r, "rmse_pos") for r in rows if r["controller"] == c and r["scenario"] == s]
            ys.append(max(v) if v and all(e is not None for e in v) else None)
        f.add_trace(go.Bar(x=ctrls, y=ys, name=s))
    f.add_hline(
        y=1e-2, line={"dash": "dash", "color": "black"}, annotation_text="tracking tolerance 1e-2 m"
    )
    f.update_yaxes(type="log", title_text="worst-path position RMSE (m)")
    f.update_xaxes(title_text="controller")
    _layout(f, "Worst-path position RMSE per scenario", 450)
    f.update_layout(barmode="group", hovermode="closest")
    figs.append(f)

    nominal = [r for r in rows if r["scenario"] == "nominal"]
    if nominal:
        z: list[list[float | None]] = [[None] * len(paths) for _ in ctrls]
        for r in nominal:
            v = num(r, "rmse_pos")
            if v is not None and v > 0:
                z[ctrls.index(r["controller"])][paths.index(r["path"])] = math.log10(v)
        text = [[("-" if v is None else f"{10**v:.2e}") for v in row] for row in z]
        h = go.Figure(
            go.Heatmap(
                z=z,
                x=paths,
                y=ctrls,
                text=text,
                texttemplate="%{text}",
                colorscale="Viridis",
                colorbar={"title": {"text": "log10 RMSE (m)"}},
                hovertemplate="%{y} on %{x}: %{text} m<extra></extra>",
            )
        )
        h.update_xaxes(title_text="path")
        h.update_yaxes(title_text="controller")
        _layout(
            h, "Nominal scenario: position RMSE (m) per controller and path", 120 + 40 * len(ctrls)
        )
        h.update_layout(hovermode="closest")
        figs.append(h)

    t = go.Figure()
    for key, lab in (
        ("step_us_median", "median"),
        ("step_us_p95", "p95"),
        ("step_us_first", "cold first step"),
    ):
        ys = []
        for c in ctrls:
            v = [num(r, key) for r in rows if r["controller"] == c]
            v = [e for e in v if e is not None]
            ys.append(float(np.median(v)) if v else None)
        t.add_trace(go.Bar(x=ctrls, y=ys, name=lab))
    t.update_yaxes(type="log", title_text="controller step time (us)")
    t.update_xaxes(title_text="controller")
    _layout(t, "Controller step time (median over cases)", 420)
    t.update_layout(barmode="group", hovermode="closest")
    figs.append(t)

    e = go.Figure()
    for s in scens:
        ys = []
        for c in ctrls:
            v = [num(r, "energy") for r in rows if r["controller"] == c and r["scenario"] == s]
            v = [x for x in v if x is not None]
            ys.append(float(np.mean(v)) if v else None)
        e.add_trace(go.Bar(x=ctrls, y=ys, name=s))
    e.update_yaxes(title_text="control energy, mean over paths (N^2 m^2 s)")
    e.update_xaxes(title_text="controller")
    _layout(e, "Control energy per scenario", 420)
    e.update_layout(barmode="group", hovermode="closest")
    figs.append(e)
    return figs


# ----------------------------------------------------------------------------- montecarlo
def montecarlo_figures(
    params: dict[str, np.ndarray],
    pos: np.ndarray,
    head: np.ndarray,
    diverged: np.ndarray,
    nominal: dict,
) -> list:
    """Histograms and empirical CDFs of the RMSE, scatter against each drawn parameter.

    ``pos`` and ``head`` are the position RMSE (m) and heading RMSE (rad) per robot; the
    diverged robots are left out of the histograms and CDFs and drawn red in the scatter.
    """
    go, make_subplots = _go()
    ok = ~diverged
    figs = []
    hist = make_subplots(rows=1, cols=2, subplot_titles=["position RMSE", "heading RMSE"])
    hist.add_trace(go.Histogram(x=pos[ok] * 1e3, name="position", marker_color=REAL), 1, 1)
    hist.add_trace(go.Histogram(x=head[ok] * 1e3, name="heading", marker_color="#ff7f0e"), 1, 2)
    hist.update_xaxes(title_text="position RMSE (mm)", row=1, col=1)
    hist.update_xaxes(title_text="heading RMSE (mrad)", row=1, col=2)
    hist.update_yaxes(title_text="robots (count)")
    _layout(
        hist, f"RMSE over {int(ok.sum())} robots ({int(diverged.sum())} diverged, not shown)", 400
    )
    hist.update_layout(hovermode="closest", showlegend=False)
    figs.append(hist)

    cdf = make_subplots(rows=1, cols=2, subplot_titles=["position RMSE", "heading RMSE"])
    for c, (v, lab) in enumerate(
        ((pos[ok] * 1e3, "position RMSE (mm)"), (head[ok] * 1e3, "heading RMSE (mrad)")), 1
    ):
        s = np.sort(v)
        p = np.arange(1, s.size + 1) / max(s.size, 1)
        cdf.add_trace(go.Scatter(x=s, y=p, mode="lines", line={"shape": "hv"}, name=lab), 1, c)
        cdf.update_xaxes(title_text=lab, row=1, col=c)
    cdf.update_yaxes(title_text="fraction of robots (-)", range=[0, 1.02])
    _layout(cdf, "Empirical CDF of the RMSE", 400)
    cdf.update_layout(hovermode="closest", showlegend=False)
    figs.append(cdf)

    names = list(params)
    ncol = 4
    nrow = math.ceil(len(names) / ncol)
    sc = make_subplots(
        rows=nrow, cols=ncol, subplot_titles=names, shared_yaxes=True, vertical_spacing=0.18
    )
    for j, n in enumerate(names):
        r, c = divmod(j, ncol)
        unit = PARAM_UNITS.get(n, "")
        for mask, col, lab in ((ok, REAL, "robot"), (diverged, "#d62728", "diverged")):
            if not mask.any():
                continue
            yv = np.where(np.isfinite(pos[mask]), pos[mask] * 1e3, None)
            sc.add_trace(
                go.Scatter(
                    x=params[n][mask],
                    y=yv,
                    mode="markers",
                    name=lab,
                    marker={"color": col, "size": 5, "opacity": 0.7},
                    showlegend=j == 0 and lab == "diverged",
                    hovertemplate=f"{n} = %{{x:.4g}} {unit}<br>position RMSE"
                    " = %{y:.4g} mm<extra></extra>",
                ),
                r + 1,
                c + 1,
            )
        if n in nominal:
            sc.add_vline(x=nominal[n], line={"dash": "dot", "color": "gray"}, row=r + 1, col=c + 1)
        sc.update_xaxes(title_text=f"{n} ({unit})", row=r + 1, col=c + 1)
    for r in range(nrow):
        sc.update_yaxes(title_text="position RMSE (mm)", row=r + 1, col=1)
    _layout(sc, "Position RMSE against each drawn parameter (dotted: nominal)", 320 * nrow + 80)
    sc.update_layout(hovermode="closest")
    figs.append(sc)
    return figs
