"""Figures of one run: xy plane, states with their errors, the four wheel torques.

Colours follow the paper: reference red, real blue, estimate green. Tracking errors of
a few tenths of a millimetre are invisible on a metre-scale plot, so every state plot
has an error panel beneath it (``x - x_ref`` and, with an estimator, ``x_hat - x``, in
mm or mrad), the xy plot marks the heading at intervals, and the torques get one small
panel per wheel with the limit ``u_max`` drawn (or its distance stated when it is far
off scale) and, for runs with noisy measurements, a light zero-phase low-pass beside
the raw signal.

Drawing cost: every figure has a fixed layout in inches (:func:`fixed_layout`, no
``tight_layout`` pass), and a long time series is drawn as its envelope at the
figure's pixel width (:func:`envelope_indices`: the minimum and maximum of every chunk
narrower than one pixel column, so the rendered line covers the same pixels); an xy
path keeps the samples that move at least half a pixel (:func:`path_indices`).
:func:`plot_run` draws each run on the figures of its previous call in the process
(:func:`clear_data`: axes and ticks kept; the same image as a new figure).
"""

from __future__ import annotations

from pathlib import Path

import matplotlib
import numpy as np

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402

from omnihinf.io import atomic_savefig  # noqa: E402
from omnihinf.model.angles import state_error  # noqa: E402

REF, REAL, EST = "tab:red", "tab:blue", "tab:green"
#: Cut-off of the low-pass drawn over the torques of noisy runs, Hz.
LOWPASS_HZ = 5.0
#: Resolution of the figure files, dots per inch.
DPI = 110
#: zlib level of the PNG files (3: about half the encoding time of the default 6 for
#: files a few per cent larger).
PNG_COMPRESS = 3
#: Number of heading arrows along the xy path.
N_ARROWS = 12
#: (label, unit, scale to the error unit) of x1..x6's errors.
ERROR_UNITS = (
    ("x", "mm", 1e3),
    ("xdot", "mm/s", 1e3),
    ("y", "mm", 1e3),
    ("ydot", "mm/s", 1e3),
    ("theta", "mrad", 1e3),
    ("thetadot", "mrad/s", 1e3),
)
STATE_LABELS = (
    "x1 = x (m)",
    "x2 = xdot (m/s)",
    "x3 = y (m)",
    "x4 = ydot (m/s)",
    "x5 = theta (rad)",
    "x6 = thetadot (rad/s)",
)


def has_estimate(res) -> bool:
    """Whether the run's controller acted on an estimate (not the true state)."""
    est = res.info.get("estimator", "none")
    return est not in ("none", None) and not np.array_equal(res.x_hat, res.x)


def is_noisy(res) -> bool:
    """Whether the run used noisy measurements (an estimator or a noise level)."""
    return has_estimate(res) or bool(res.info.get("noise_pos_std", 0))


def lowpass(t, u, cutoff_hz: float = LOWPASS_HZ) -> np.ndarray:
    r"""Zero-phase second-order Butterworth low-pass of the columns of ``u``.

    Parameters
    ----------
    t : (K,) s, uniform sampling.
    u : (K, m) signal.
    cutoff_hz : float
        -3 dB frequency, Hz (clipped to 0.4 of the Nyquist frequency).

    Returns
    -------
    (K, m) ndarray
        Filtered forward and backward (``scipy.signal.sosfiltfilt``): no lag; the input
        itself when there are too few samples to filter.
    """
    from scipy.signal import butter, sosfiltfilt

    u = np.asarray(u, dtype=float)
    if t.size < 16:
        return u.copy()
    fs = 1.0 / float(np.median(np.diff(t)))
    wn = min(cutoff_hz, 0.4 * fs / 2) / (fs / 2)
    sos = butter(2, wn, output="sos")
    return sosfiltfilt(sos, u, axis=0, padlen=min(3 * 6, t.size - 1))


def arrow_indices(x, n: int, lever: float = 0.2) -> np.ndarray:
    """``n`` samples evenly spaced along the path (``x``: ``(K, 6)`` states).

    The spacing measure is ``ds = |d(x, y)| + lever |d theta|`` (m): arc length plus the
    arc a wheel ``lever`` m from the centre sweeps, so turning on the spot counts too.
    """
    dx = np.diff(x[:, [0, 2]], axis=0)
    ds = np.hypot(dx[:, 0], dx[:, 1]) + lever * np.abs(np.diff(x[:, 4]))
    s = np.concatenate([[0.0], np.cumsum(ds)])
    if s[-1] <= 0:
        return np.linspace(0, x.shape[0] - 1, n).astype(int)
    return np.searchsorted(s, np.linspace(0.0, s[-1], n)).clip(0, x.shape[0] - 1)


def envelope_indices(y, n: int) -> np.ndarray:
    """Sample indices that draw ``y`` as its envelope over ``n`` chunks.

    The ``K`` samples are cut into ``n`` consecutive chunks of ``K // n`` (the rest in
    one more); the indices of each chunk's minimum and maximum, with the first and last
    sample, are returned in time order. With ``n`` at least the plotted width in pixels
    every chunk is narrower than a pixel column, so the line drawn through the kept
    samples covers the same pixels as the full line (spikes and noise bands included).
    All indices when ``K <= 2 n``.
    """
    y = np.asarray(y, dtype=float)
    K = y.size
    if K <= 2 * n:
        return np.arange(K)
    c = K // n
    body = y[: n * c].reshape(n, c)
    starts = np.arange(n) * c
    parts = [starts + body.argmin(axis=1), starts + body.argmax(axis=1), [0, K - 1]]
    if n * c < K:
        tail = y[n * c :]
        parts.append([n * c + int(tail.argmin()), n * c + int(tail.argmax())])
    return np.unique(np.concatenate(parts).astype(int))


def path_indices(xy, tol: float) -> np.ndarray:
    """Sample indices of a planar path ``xy`` (``(K, 2)``, m) that move by ``tol`` or more.

    A sample is kept when it falls in another cell of a ``tol`` grid than the sample
    before it (and the first and last always), so the dropped ones lie within ``tol``
    per axis of a kept one; ``tol`` half a pixel leaves the drawn path unchanged.
    """
    xy = np.asarray(xy, dtype=float)
    K = xy.shape[0]
    if K <= 2 or not tol > 0:
        return np.arange(K)
    cell = np.floor((xy - np.nanmin(xy, axis=0)) / tol)
    moved = np.any(cell[1:] != cell[:-1], axis=1)
    moved |= ~np.isfinite(xy[1:]).all(axis=1)
    keep = np.concatenate([[True], moved])
    keep[-1] = True
    return np.flatnonzero(keep)


def _pixels(fig) -> int:
    """The figure's width in pixels at :data:`DPI` (an upper bound on any axes' width)."""
    return int(np.ceil(fig.get_figwidth() * DPI))


def _plot_env(ax, t, y, n: int, **style):
    """``ax.plot(t, y)`` through the samples of :func:`envelope_indices` (``n`` chunks)."""
    i = envelope_indices(y, n)
    return ax.plot(t[i], y[i], **style)


def _plot_path(ax, x, tol: float, **style):
    """``(x1, x3)`` of the states ``x`` in the xy plane through :func:`path_indices`."""
    i = path_indices(x[:, [0, 2]], tol)
    return ax.plot(x[i, 0], x[i, 2], **style)


def fixed_layout(fig, left, right, bottom, top, hspace=0.0, wspace=0.0) -> None:
    """Place the figure's subplot grid with margins and gaps given in inches.

    ``left``, ``right``, ``bottom``, ``top``: space (in) between the figure's edges and
    the grid, for the tick labels, axis labels and titles; ``hspace`` / ``wspace``: gap
    (in) between rows / columns. A fixed layout replaces a ``tight_layout`` pass, which
    measures every text of the figure once more before it is drawn.
    """
    W, H = fig.get_size_inches()
    gs = fig.axes[0].get_subplotspec().get_gridspec()
    rows, cols = gs.get_geometry()
    ah = (H - top - bottom - (rows - 1) * hspace) / rows  # mean axes height, in
    aw = (W - left - right - (cols - 1) * wspace) / cols
    fig.subplots_adjust(
        left=left / W,
        right=1 - right / W,
        bottom=bottom / H,
        top=1 - top / H,
        hspace=hspace / ah,
        wspace=wspace / aw,
    )


def clear_data(fig) -> None:
    """Remove every line, text, collection, patch and legend of ``fig``'s axes.

    The axes, their tick objects (the costly part of a new figure) and the layout stay;
    the data limits are reset so the next lines autoscale the axes as in a new figure.
    """
    for ax in fig.axes:
        for a in [*ax.lines, *ax.texts, *ax.collections, *ax.patches]:
            a.remove()
        if ax.legend_ is not None:
            ax.legend_.remove()
        ax.relim()
        ax.set_autoscale_on(True)


def _title(res, what: str, title: str) -> str:
    return title or f"{res.info.get('reference', '')}: {what}"


def _write_png(fig, path: str | Path) -> None:
    atomic_savefig(fig, path, dpi=DPI, pil_kwargs={"compress_level": PNG_COMPRESS})


def _save(fig, path: str | Path) -> None:
    try:
        _write_png(fig, path)
    finally:
        plt.close(fig)


def plot_xy(res, path: str | Path, title: str = "", show_estimate: bool = True) -> None:
    """Write :func:`xy_figure` to ``path``."""
    _save(xy_figure(res, title, show_estimate), path)


def plot_states(res, path: str | Path, title: str = "", states=(0, 2, 4)) -> None:
    """Write :func:`states_figure` to ``path``."""
    _save(states_figure(res, title, states), path)


def plot_inputs(res, path: str | Path, title: str = "") -> None:
    """Write :func:`inputs_figure` to ``path``."""
    _save(inputs_figure(res, title), path)


def xy_figure(res, title: str = "", show_estimate: bool = True, fig=None):
    """Tracking in the xy plane, heading arrows at intervals, start and end marked.

    The arrows (length 8 % of the path's extent) point along the robot's true heading
    ``x5`` at :data:`N_ARROWS` points evenly spaced along the path (:func:`arrow_indices`).
    Returns the matplotlib figure; ``fig``: a figure an earlier call made, drawn again
    with this run (:func:`clear_data`).
    """
    if fig is not None and len(fig.axes) == 1:
        clear_data(fig)
        ax = fig.axes[0]
    else:
        fig, ax = plt.subplots(figsize=(5.5, 5.5))
    ext = max(np.ptp(res.x[:, 0]), np.ptp(res.x[:, 2]), 0.05)
    tol = 0.5 * max(np.ptp(res.x_ref[:, 0]), np.ptp(res.x_ref[:, 2]), ext) / _pixels(fig)
    _plot_path(ax, res.x_ref, tol, color=REF, lw=2.5, alpha=0.6, label="reference")
    _plot_path(ax, res.x, tol, color=REAL, lw=1.2, label="real")
    if show_estimate and has_estimate(res):
        _plot_path(ax, res.x_hat, tol, color=EST, lw=0.8, ls="--", label="estimate")
    idx = arrow_indices(res.x, N_ARROWS)
    L = 0.08 * ext
    ax.quiver(
        res.x[idx, 0],
        res.x[idx, 2],
        L * np.cos(res.x[idx, 4]),
        L * np.sin(res.x[idx, 4]),
        angles="xy",
        scale_units="xy",
        scale=1,
        color="k",
        width=0.004,
        alpha=0.8,
        label="heading (real)",
        zorder=4,
    )
    ax.plot(*res.x[0, [0, 2]], "o", ms=9, mfc="white", mec="k", mew=1.5, label="start", zorder=5)
    ax.plot(*res.x[-1, [0, 2]], "s", ms=8, color="k", label="end", zorder=5)
    e = state_error(res.x, res.x_ref)
    pe = np.hypot(e[:, 0], e[:, 2])
    ax.text(
        0.02,
        0.02,
        f"position error: RMS {np.sqrt(np.mean(pe**2)) * 1e3:.3g} mm, max {pe.max() * 1e3:.3g} mm",
        transform=ax.transAxes,
        fontsize=8,
        bbox={"facecolor": "white", "alpha": 0.8, "edgecolor": "none"},
    )
    ax.set_xlabel("x (m)")
    ax.set_ylabel("y (m)")
    ax.set_aspect("equal", adjustable="datalim")
    ax.grid(alpha=0.3)
    ax.legend(loc="best", fontsize=7)
    ax.set_title(_title(res, "xy tracking", title), y=1.0)  # y: no auto-placement pass
    fixed_layout(fig, left=0.75, right=0.15, bottom=0.5, top=0.35)
    return fig


def _error_line(ax, t, e, what: str, unit: str, n: int, **style) -> None:
    """Plot the error ``e`` against ``t`` (envelope over ``n`` chunks), its RMS in the label."""
    _plot_env(ax, t, e, n, label=f"{what} (RMS {np.sqrt(np.mean(e**2)):.3g} {unit})", **style)


def states_figure(res, title: str = "", states=(0, 2, 4), fig=None):
    """States (real / estimated / reference) against time, each with an error panel.

    Under each state the tracking error ``x_i - x_ref,i`` (heading wrapped) and, with an
    estimator, the estimation error ``x_hat,i - x_i`` are drawn in mm, mm/s, mrad or
    mrad/s on a linear scale, with their RMS in the legend. ``fig``: a figure an earlier
    call made with as many states, drawn again with this run (:func:`clear_data`).
    """
    n = len(states)
    if fig is not None and len(fig.axes) == 2 * n:
        clear_data(fig)
        axes = fig.axes
    else:
        fig, axes = plt.subplots(
            2 * n,
            1,
            figsize=(7.5, 2.6 * n + 0.6),
            sharex=True,
            gridspec_kw={"height_ratios": [2, 1.2] * n},
        )
    est = has_estimate(res)
    e_trk = state_error(res.x, res.x_ref)
    e_est = state_error(res.x_hat, res.x)
    px, t = _pixels(fig), res.t
    for j, i in enumerate(states):
        ax, ae = axes[2 * j], axes[2 * j + 1]
        _plot_env(ax, t, res.x_ref[:, i], px, color=REF, lw=2.5, alpha=0.6, label="reference")
        _plot_env(ax, t, res.x[:, i], px, color=REAL, lw=1.2, label="real")
        if est:
            _plot_env(ax, t, res.x_hat[:, i], px, color=EST, lw=0.8, ls="--", label="estimate")
        ax.set_ylabel(STATE_LABELS[i], fontsize=8)
        ax.grid(alpha=0.3)
        name, unit, k = ERROR_UNITS[i]
        _error_line(ae, t, e_trk[:, i] * k, "real - ref", unit, px, color=REAL, lw=0.9)
        if est:
            _error_line(
                ae, t, e_est[:, i] * k, "estimate - real", unit, px, color=EST, lw=0.7, alpha=0.8
            )
        ae.axhline(0.0, color="k", lw=0.6)
        ae.set_ylabel(f"error {name} ({unit})", fontsize=8)
        ae.grid(alpha=0.3)
        ae.legend(loc="upper left", fontsize=6.5, ncol=2)
    axes[0].legend(loc="best", fontsize=7)
    axes[-1].set_xlabel("t (s)")
    axes[0].set_title(_title(res, "states and errors", title), y=1.0)
    fixed_layout(fig, left=0.85, right=0.15, bottom=0.5, top=0.35, hspace=0.18)
    return fig


def inputs_figure(res, title: str = "", fig=None):
    """The four wheel torques, one small panel each, with the limit ``u_max``.

    ``+-u_max`` is drawn as dashed lines when it lies within three times the plotted
    range; otherwise the panel states the peak as a fraction of ``u_max``. For noisy runs
    (:func:`is_noisy`) the raw torque is drawn light and :func:`lowpass` over it.
    ``fig``: a figure an earlier call made, drawn again with this run (:func:`clear_data`).
    """
    if fig is not None and len(fig.axes) == 4:
        clear_data(fig)
        axes = np.array(fig.axes).reshape(2, 2)
    else:
        fig, axes = plt.subplots(2, 2, figsize=(8, 4.8), sharex=True, sharey=True)
    noisy = is_noisy(res)
    smooth = lowpass(res.t, res.u) if noisy else None
    umax = float(res.u_max)
    peak = float(np.abs(res.u).max()) or 1e-12
    show_limit = np.isfinite(umax) and umax <= 3 * peak
    px, t = _pixels(fig), res.t
    for i, ax in enumerate(axes.flat):
        col = f"C{i}"
        if noisy:
            _plot_env(ax, t, res.u[:, i], px, color=col, lw=0.5, alpha=0.3, label="raw")
            assert smooth is not None  # computed above for a noisy run
            lab = f"low-pass {LOWPASS_HZ:g} Hz"
            _plot_env(ax, t, smooth[:, i], px, color=col, lw=1.4, label=lab)
        else:
            _plot_env(ax, t, res.u[:, i], px, color=col, lw=1.1)
        if show_limit:
            for s in (-1, 1):
                ax.axhline(s * umax, color="k", ls="--", lw=0.8, label="+-u_max" if s > 0 else None)
        elif np.isfinite(umax):
            pk = float(np.abs(res.u[:, i]).max())
            ax.text(
                0.98,
                0.04,
                f"peak {pk:.3g} N m = {100 * pk / umax:.0f} % of u_max ({umax:g} N m)",
                transform=ax.transAxes,
                ha="right",
                fontsize=7,
                bbox={"facecolor": "white", "alpha": 0.8, "edgecolor": "none"},
            )
        ax.axhline(0.0, color="k", lw=0.4)
        ax.set_title(f"wheel {i + 1}", fontsize=9, y=1.0)
        ax.grid(alpha=0.3)
        if noisy or show_limit:
            ax.legend(loc="upper right", fontsize=6.5)
    for ax in axes[:, 0]:
        ax.set_ylabel("torque u (N m)", fontsize=8)
    for ax in axes[1]:
        ax.set_xlabel("t (s)")
    fig.suptitle(_title(res, "wheel torques", title), fontsize=10, y=1 - 0.08 / 4.8)
    fixed_layout(fig, left=0.75, right=0.15, bottom=0.5, top=0.55, hspace=0.35, wspace=0.3)
    return fig


#: The three figures of the last :func:`plot_run` in this process, drawn
#: again for the next run (their axes and ticks reused: a third of a figure's cost).
_KEPT: dict[str, object] = {}


def _save_kept(kind: str, fig, path: Path) -> None:
    """Write ``fig`` to ``path``, then keep it (out of pyplot's figure list) for reuse."""
    _KEPT.pop(kind, None)
    try:
        _write_png(fig, path)
    finally:
        plt.close(fig)
    _KEPT[kind] = fig


def plot_run(res, out_dir: str | Path, stem: str = "") -> list[Path]:
    """All three figures of one run into ``out_dir``; returns the files written.

    The figures are drawn on those of the previous call in this
    process when there is one (:func:`clear_data`; the same images as new figures).
    """
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    stem = stem or res.info.get("reference", "run")
    files = [out / f"{stem}_xy.png", out / f"{stem}_states.png", out / f"{stem}_inputs.png"]
    _save_kept("xy", xy_figure(res, fig=_KEPT.pop("xy", None)), files[0])
    _save_kept("states", states_figure(res, fig=_KEPT.pop("states", None)), files[1])
    _save_kept("inputs", inputs_figure(res, fig=_KEPT.pop("inputs", None)), files[2])
    return files
