"""Top-view drawing of the robot for :class:`omnihinf.gym.OmniRobotEnv` (matplotlib).

The body is a square of half-side ``0.8 d`` (``d`` the wheel distance), the wheels are
drawn at their contact points: wheels 1 and 3 at ``(±d, 0)`` in the body frame, rolling
sideways, wheels 2 and 4 at ``(0, ±d)``, rolling along the body's axis. The path is the
full reference, the trail the robot's past positions, the red marker the reference pose.
"""

from __future__ import annotations

import numpy as np

#: Frame size in pixels (width, height) of ``rgb_array`` renders.
FRAME = (480, 480)
_NON_INTERACTIVE = {"agg", "pdf", "ps", "svg", "pgf", "cairo", "template"}


def _rot(th: float) -> np.ndarray:
    c, s = np.cos(th), np.sin(th)
    return np.array([[c, -s], [s, c]])


class TopView:
    """One figure, redrawn per frame; ``draw`` returns the RGB frame."""

    def __init__(self, human: bool = False, fps: int = 30) -> None:
        self.human, self.fps = human, fps
        if human:
            import matplotlib.pyplot as plt

            self._plt = plt
            self.fig = plt.figure(figsize=(FRAME[0] / 96, FRAME[1] / 96), dpi=96)
            self.interactive = plt.get_backend().lower() not in _NON_INTERACTIVE
        else:
            from matplotlib.backends.backend_agg import FigureCanvasAgg
            from matplotlib.figure import Figure

            self.fig = Figure(figsize=(FRAME[0] / 96, FRAME[1] / 96), dpi=96)
            FigureCanvasAgg(self.fig)
            self.interactive = False
        self.ax = self.fig.add_subplot(1, 1, 1)

    def draw(self, x, x_ref, ref_xy, trail, d: float, t: float):
        """Draw the path, the trail, the reference point and the robot at time ``t`` (s).

        Parameters
        ----------
        x, x_ref : ndarray, shape (6,)
            Robot state and reference state ``[x, dx, y, dy, theta, dtheta]`` (m, m/s, rad, rad/s).
        ref_xy : ndarray, shape (n, 2)
            The whole reference path (m).
        trail : ndarray, shape (k, 2)
            The robot's positions so far (m).
        d : float
            Distance of the wheels from the robot's centre (m), the scale of the drawing.
        t : float
            Simulation time shown in the title (s).

        Returns
        -------
        ndarray or None
            The RGB frame, ``(height, width, 3)`` uint8; ``None`` in ``human`` mode.
        """
        ax = self.ax
        ax.clear()
        ax.plot(ref_xy[:, 0], ref_xy[:, 1], color="0.7", lw=1, label="path")
        if len(trail) > 1:
            ax.plot(trail[:, 0], trail[:, 1], color="C0", lw=1, label="robot")
        R = _rot(float(x[4]))
        p = np.array([x[0], x[2]])
        h = 0.8 * d
        body = (R @ np.array([[h, h], [-h, h], [-h, -h], [h, -h], [h, h]]).T).T + p
        ax.fill(body[:, 0], body[:, 1], color="C0", alpha=0.35)
        ax.plot(body[:, 0], body[:, 1], color="C0", lw=1)
        wl, ww = 0.35 * d, 0.12 * d
        for centre, along in (
            ((d, 0), (0, 1)),
            ((0, d), (1, 0)),
            ((-d, 0), (0, 1)),
            ((0, -d), (1, 0)),
        ):
            c, a = np.array(centre, float), np.array(along, float)
            n = np.array([-a[1], a[0]])
            box = np.array(
                [
                    c + wl * a + ww * n,
                    c - wl * a + ww * n,
                    c - wl * a - ww * n,
                    c + wl * a - ww * n,
                    c + wl * a + ww * n,
                ]
            )
            wb = (R @ box.T).T + p
            ax.fill(wb[:, 0], wb[:, 1], color="0.15")
        nose = p + R @ np.array([1.2 * h, 0.0])
        ax.plot([p[0], nose[0]], [p[1], nose[1]], color="C0", lw=2)
        pr = np.array([x_ref[0], x_ref[2]])
        nr = pr + _rot(float(x_ref[4])) @ np.array([1.2 * h, 0.0])
        ax.plot([pr[0]], [pr[1]], "o", color="C3", ms=5, label="reference")
        ax.plot([pr[0], nr[0]], [pr[1], nr[1]], color="C3", lw=1.5)
        lo = np.minimum(ref_xy.min(axis=0), p) - 2 * d
        hi = np.maximum(ref_xy.max(axis=0), p) + 2 * d
        ax.set_xlim(lo[0], hi[0])
        ax.set_ylim(lo[1], hi[1])
        ax.set_aspect("equal", adjustable="datalim")
        ax.set_xlabel("x (m)")
        ax.set_ylabel("y (m)")
        ax.set_title(f"t = {t:.2f} s")
        ax.legend(loc="upper right", fontsize=7)
        self.fig.canvas.draw()
        frame = np.asarray(self.fig.canvas.buffer_rgba())[..., :3].copy()  # type: ignore[attr-defined]  # an Agg canvas
        if self.human:
            if self.interactive:
                self._plt.pause(1.0 / self.fps)
            return None
        return frame

    def close(self) -> None:
        """Close the figure's window (``human`` mode)."""
        if self.human:
            self._plt.close(self.fig)
