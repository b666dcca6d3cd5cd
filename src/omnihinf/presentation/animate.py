r"""``omnihinf animate``: the robot seen from above, as a GIF or MP4.

Each frame shows the body, the four wheels at their mounting angles ``(i - 1) 90 deg``
in the body frame (wheel ``i`` at ``d (cos a_i, sin a_i)``, rolling along the tangent
``(-sin a_i, cos a_i)``: wheels 1 and 3 push along the body's lateral axis, 2 and 4
along its longitudinal axis, :mod:`omnihinf.model.equations`), an arrow per wheel along that
tangent proportional to its torque ``u_i`` (full length ``0.9 d`` = the run's peak
``|u|``), the heading, the whole reference path and the pose it asks for now, the trail
of the real positions, and the time with the current tracking error.

Written with matplotlib's animation writers: Pillow for ``.gif`` (always available with
matplotlib), ffmpeg for ``.mp4`` (needs the ``ffmpeg`` program on ``PATH``).
"""

from __future__ import annotations

import math
from pathlib import Path

import matplotlib
import numpy as np

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
from matplotlib import animation  # noqa: E402
from matplotlib.patches import FancyArrow, Patch, Polygon, Rectangle  # noqa: E402
from matplotlib.transforms import Affine2D  # noqa: E402

from omnihinf.errors import ConfigError  # noqa: E402
from omnihinf.model.angles import wrap  # noqa: E402

#: Mounting angle of wheel i (rad, body frame).
WHEEL_ANGLES = tuple(i * math.pi / 2 for i in range(4))
WHEEL_COLOURS = ("tab:blue", "tab:orange", "tab:green", "tab:red")
FORMATS = (".gif", ".mp4")


def check_output(out: str | Path) -> str:
    """The writer for ``out`` (``"pillow"`` or ``"ffmpeg"``).

    Raises :class:`ConfigError` when the suffix is not ``.gif`` / ``.mp4`` or ffmpeg is missing for
    ``.mp4``.
    """
    suffix = Path(out).suffix.lower()
    if suffix not in FORMATS:
        raise ConfigError(f"out: {out} must end in .gif or .mp4 (got {suffix or 'no suffix'!r})")
    if suffix == ".mp4":
        if not animation.writers.is_available("ffmpeg"):
            raise ConfigError(
                f"out: writing {out} needs ffmpeg on PATH, which was not found; "
                "install ffmpeg (e.g. apt-get install ffmpeg) or write a .gif"
            )
        return "ffmpeg"
    return "pillow"


def _frames(t: np.ndarray, speed: float, fps: float) -> np.ndarray:
    """Row indices of the frames: run time ``speed * n / fps`` s for frame ``n``."""
    times = np.arange(t[0], t[-1] + 1e-12, speed / fps)
    idx = np.searchsorted(t, times).clip(0, t.size - 1)
    if idx[-1] != t.size - 1:
        idx = np.append(idx, t.size - 1)
    return idx


def animate(
    run,
    out: str | Path = "run.gif",
    speed: float = 2.0,
    fps: float = 20.0,
    params=None,
    size_in: float = 5.0,
    dpi: int = 80,
    title: str = "",
) -> Path:
    r"""Write an animation of a run.

    Parameters
    ----------
    run : SimResult or path
        A run, or its ``trajectory.csv`` (:func:`omnihinf.sim.trajlog.read_trajectory`).
    out : path
        ``.gif`` (Pillow) or ``.mp4`` (ffmpeg).
    speed : float
        Playback speed, run seconds per video second (> 0).
    fps : float
        Frames per second of the video (> 0).
    params : RobotParams, optional
        Geometry (``d``, ``r``); default :class:`~omnihinf.model.params.RobotParams()`.
    size_in, dpi : float, int
        Figure side in inches and resolution: the frame is ``size_in * dpi`` pixels square.
    title : str
        Title above the plot (default: the reference's name).

    Returns
    -------
    Path
        The file written.
    """
    from omnihinf.model.params import RobotParams
    from omnihinf.sim.trajlog import read_trajectory

    if not (isinstance(speed, (int, float)) and math.isfinite(speed) and speed > 0):
        raise ConfigError(f"speed: must be a positive number, got {speed!r}")
    if not (isinstance(fps, (int, float)) and math.isfinite(fps) and fps > 0):
        raise ConfigError(f"fps: must be a positive number, got {fps!r}")
    writer = check_output(out)
    res = run if hasattr(run, "x_ref") else read_trajectory(run)
    p = params if params is not None else RobotParams()
    d, r = float(p.d), float(p.r)
    x, xr, u, t = res.x, res.x_ref, res.u, res.t
    idx = _frames(t, float(speed), float(fps))
    peak = float(np.abs(u).max()) or 1.0

    fig, ax = plt.subplots(figsize=(size_in, size_in))
    title = title or f"{res.info.get('reference', 'run')} (x{speed:g} speed)"
    trail, target = _axes(ax, x, xr, d, title)
    parts, local = _robot(ax, d, r)
    arrows: list = []
    label = _labels(ax, peak)
    fig.tight_layout()

    def draw(n):
        k = int(idx[n])
        px, py, th = x[k, 0], x[k, 2], x[k, 4]
        pose = Affine2D().rotate(th).translate(px, py)
        for pt, loc in zip(parts, local):
            pt.set_transform(loc + pose + ax.transData)
        for a_ in arrows:
            a_.remove()
        arrows[:] = _torque_arrows(ax, px, py, th, u[k], d, peak)
        trail.set_data(x[: k + 1, 0], x[: k + 1, 2])
        target.set_data([xr[k, 0]], [xr[k, 2]])
        e = math.hypot(px - xr[k, 0], py - xr[k, 2])
        eth = float(wrap(th - xr[k, 4]))
        label.set_text(
            f"t = {t[k]:6.2f} s\n|e_pos| = {e * 1e3:7.3f} mm\ne_theta = {eth * 1e3:7.3f} mrad"
        )
        return [*parts, *arrows, trail, target, label]

    anim = animation.FuncAnimation(fig, draw, frames=len(idx), blit=False)
    return _save(anim, fig, Path(out), writer, fps, dpi)


def _axes(ax, x: np.ndarray, xr: np.ndarray, d: float, title: str):
    """Square limits around the run and the reference, labels, the reference's path.

    Returns the (empty) trail and reference-now lines the frames fill.
    """
    pts = np.vstack([x[:, [0, 2]], xr[:, [0, 2]]])
    lo, hi = pts.min(axis=0) - 1.4 * d, pts.max(axis=0) + 1.4 * d
    c, half = (lo + hi) / 2, max(hi - lo) / 2
    ax.set_xlim(c[0] - half, c[0] + half)
    ax.set_ylim(c[1] - half, c[1] + half)
    ax.set_aspect("equal")
    ax.grid(alpha=0.3)
    ax.set_xlabel("x (m)")
    ax.set_ylabel("y (m)")
    ax.set_title(title, fontsize=10)
    ax.plot(xr[:, 0], xr[:, 2], color="tab:red", lw=1.0, ls="--", alpha=0.6, label="reference")
    (trail,) = ax.plot([], [], color="tab:blue", lw=1.5, label="trail (real)", zorder=3)
    (target,) = ax.plot([], [], "x", color="tab:red", ms=8, mew=2, label="reference now", zorder=6)
    return trail, target


def _robot(ax, d: float, r: float) -> tuple[list[Patch], list[Affine2D]]:
    """The robot in its body frame (chassis, four wheels 2r long, heading arrow).

    Returns the patches and each one's body-frame transform; a frame moves them all by one
    pose transform.
    """
    s = 0.8 * d
    parts: list[Patch] = [
        Polygon(
            [[-s, -s], [s, -s], [s, s], [-s, s]],
            closed=True,
            fc="lightgray",
            ec="k",
            lw=1.0,
            alpha=0.55,
        )
    ]
    local = [Affine2D()]
    for a in WHEEL_ANGLES:  # a wheel: 2r long along its rolling direction
        parts.append(Rectangle((-r, -0.35 * r), 2 * r, 0.7 * r, fc="0.25", ec="k", lw=0.5))
        local.append(Affine2D().rotate(a + math.pi / 2).translate(d * math.cos(a), d * math.sin(a)))
    parts.append(
        FancyArrow(
            0,
            0,
            1.25 * d,
            0,
            width=0.06 * d,
            head_width=0.25 * d,
            head_length=0.25 * d,
            length_includes_head=True,
            color="k",
        )
    )
    local.append(Affine2D())
    for pt in parts:
        ax.add_patch(pt)
    return parts, local


def _labels(ax, peak: float):
    """The time/error box (returned, filled per frame), the torque scale note, the legend."""
    label = ax.text(
        0.02,
        0.98,
        "",
        transform=ax.transAxes,
        va="top",
        fontsize=8,
        family="monospace",
        bbox={"facecolor": "white", "alpha": 0.85, "edgecolor": "none"},
    )
    ax.text(
        0.98,
        0.02,
        f"torque arrows: full length = {peak:.3g} N m",
        fontsize=7,
        transform=ax.transAxes,
        ha="right",
    )
    ax.legend(loc="upper right", fontsize=7)
    return label


def _torque_arrows(ax, px: float, py: float, th: float, u_k, d: float, peak: float) -> list:
    """One arrow per wheel along its rolling direction, length ``0.9 d u_i / peak`` (m)."""
    arrows = []
    for i, a in enumerate(WHEEL_ANGLES):
        L = 0.9 * d * u_k[i] / peak
        if abs(L) < 1e-6 * d:
            continue
        cx, cy = d * math.cos(a), d * math.sin(a)
        tx, ty = -math.sin(a), math.cos(a)
        wx, wy = (
            px + cx * math.cos(th) - cy * math.sin(th),
            py + cx * math.sin(th) + cy * math.cos(th),
        )
        dx = L * (tx * math.cos(th) - ty * math.sin(th))
        dy = L * (tx * math.sin(th) + ty * math.cos(th))
        arrows.append(
            ax.add_patch(
                FancyArrow(
                    wx,
                    wy,
                    dx,
                    dy,
                    width=0.04 * d,
                    head_width=0.14 * d,
                    head_length=min(0.14 * d, abs(L)),
                    length_includes_head=True,
                    color=WHEEL_COLOURS[i],
                    zorder=5,
                )
            )
        )
    return arrows


def _save(anim, fig, outp: Path, writer: str, fps: float, dpi: int) -> Path:
    """Write the animation to ``outp`` through a temporary file; close the figure."""
    outp.parent.mkdir(parents=True, exist_ok=True)
    tmp = outp.with_name(f".{outp.stem}.tmp{outp.suffix}")
    try:
        w = (
            animation.PillowWriter(fps=fps)  # type: ignore[arg-type]  # a float fps works; the stubs say int
            if writer == "pillow"
            else animation.FFMpegWriter(fps=fps, bitrate=1200)  # type: ignore[arg-type]  # as above
        )
        anim.save(tmp, writer=w, dpi=dpi)
        tmp.replace(outp)
    finally:
        plt.close(fig)
        if tmp.exists():
            tmp.unlink()
    return outp
