"""The result of :func:`omnihinf.planning.plan.plan`: limits, the timed reference, the plan.

:class:`Plan` holds the timing on the planning grid and gives the profiles (speed,
accelerations, the model's inverse-dynamics torques) independently of toppra, the
``t,x,y,theta`` CSV (:class:`omnihinf.sim.references.CSVPath` reads it) and the JSON
summary that ``metrics.json`` records; :func:`plot_plan` draws the figure.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from omnihinf._validation import as_positive
from omnihinf.errors import ConfigError
from omnihinf.model.equations import OmniModel
from omnihinf.sim.references import Reference

ACCEL_ROWS = (1, 3, 5)


# ------------------------------------------------------------------ inverse dynamics
def _state(q, qd):
    q, qd = np.broadcast_arrays(np.asarray(q, float), np.asarray(qd, float))
    x = np.empty(q.shape[:-1] + (6,))
    x[..., 0::2], x[..., 1::2] = q, qd
    return x


def inverse_dynamics(model: OmniModel, q, qd, qdd) -> np.ndarray:
    r"""Minimum-norm motor torques ``u = G^+ (qdd - f_a)`` that give ``qdd`` at ``(q, qd)``.

    Parameters
    ----------
    model : OmniModel
        The robot (its ``f`` and ``g``; friction law and form included).
    q, qd, qdd : array_like, shape (..., 3)
        Pose (m, m, rad), velocity (m/s, rad/s) and acceleration (m/s^2, rad/s^2).

    Returns
    -------
    numpy.ndarray, shape (..., 4)
        Torques (N m) at the motor shafts; ``f(x) + g(x) u`` reproduces ``qdd`` on the
        acceleration rows.
    """
    x = _state(q, qd)
    rows = list(ACCEL_ROWS)
    need = np.asarray(qdd, float) - model.f(x)[..., rows]
    G = model.g(x)[..., rows, :]
    return np.einsum("...ij,...j->...i", np.linalg.pinv(G), need)


class PlannedReference(Reference):
    """The timed path ``q(s(t))``: ``s(t)`` piecewise quadratic on the planning grid."""

    def __init__(self, name, spline, s_grid, x_grid, t_grid) -> None:
        self.name, self.spline = name, spline
        self.s_grid, self.t_grid = s_grid, t_grid
        self.sd_grid = np.sqrt(np.maximum(x_grid, 0.0))
        self.sdd_grid = np.diff(x_grid) / (2.0 * np.diff(s_grid))
        self.duration = float(t_grid[-1])

    def path_state(self, t):
        """``(s, sdot, sddot)`` at times ``t`` (m, m/s, m/s^2 of path length)."""
        t = np.clip(np.asarray(t, float), 0.0, self.duration)
        i = np.clip(np.searchsorted(self.t_grid, t, side="right") - 1, 0, len(self.s_grid) - 2)
        tau = t - self.t_grid[i]
        sdd = self.sdd_grid[i]
        s = self.s_grid[i] + self.sd_grid[i] * tau + 0.5 * sdd * tau * tau
        s = np.clip(s, self.s_grid[i], self.s_grid[i + 1])
        sd = np.maximum(self.sd_grid[i] + sdd * tau, 0.0)
        end = t >= self.duration
        s = np.where(end, self.s_grid[-1], s)
        sd = np.where(end, 0.0, sd)
        return s, sd, sdd

    def pose(self, t):
        """Pose ``q(s(t))`` and its time derivatives along the planned path.

        By the chain rule, ``dq/dt = q'(s) sdot`` and
        ``d2q/dt2 = q'(s) sddot + q''(s) sdot^2``.

        Parameters
        ----------
        t : ndarray
            Times (s), clipped to ``[0, duration]``.

        Returns
        -------
        p, dp, ddp : ndarray, shape (len(t), 3)
            ``(x, y, theta)`` (m, rad) and their first and second derivatives (per s, per s^2).
        """
        s, sd, sdd = self.path_state(t)
        q, q1, q2 = self.spline(s), self.spline(s, 1), self.spline(s, 2)
        return q, q1 * sd[:, None], q1 * sdd[:, None] + q2 * (sd * sd)[:, None]


@dataclass(frozen=True)
class PlanLimits:
    """Limits of a plan (SI units; ``None``: no limit beyond the torques).

    Attributes
    ----------
    vmax : float
        Translational speed ``|(xdot, ydot)|``, m/s.
    wmax : float
        Yaw rate ``|thetadot|``, rad/s.
    amax : float or None
        Translational acceleration magnitude, m/s^2.
    alphamax : float or None
        Yaw acceleration, rad/s^2.
    torque_margin : float
        Fraction of ``u_max`` the plan may use (0 < m <= 1).
    """

    vmax: float = 1.0
    wmax: float = 2.0
    amax: float | None = None
    alphamax: float | None = None
    torque_margin: float = 0.8

    def __post_init__(self) -> None:
        for name in ("vmax", "wmax"):
            object.__setattr__(self, name, as_positive(getattr(self, name), name))
        for name in ("amax", "alphamax"):
            if getattr(self, name) is not None:
                object.__setattr__(self, name, as_positive(getattr(self, name), name))
        m = as_positive(self.torque_margin, "torque_margin")
        if m > 1.0:
            raise ConfigError(f"torque_margin: must be in (0, 1], got {m:g}")
        object.__setattr__(self, "torque_margin", m)


@dataclass
class Plan:
    """A planned, timed route (the result of :func:`plan`).

    Attributes
    ----------
    waypoints : (N, 3) ndarray
        The waypoints with the headings used (unwrapped), m, m, rad.
    s_waypoints, t_waypoints : (N,) ndarray
        Path length (m) and time (s) of each waypoint.
    reference : PlannedReference
        The timed reference (``sample(t) -> x_ref, dx_ref``), exact between samples.
    model : OmniModel
        The robot the timing is feasible for.
    limits : PlanLimits
    heading : str
    passes : list of float
        Duration after each toppra pass, s.
    """

    waypoints: np.ndarray
    s_waypoints: np.ndarray
    t_waypoints: np.ndarray
    reference: PlannedReference
    model: OmniModel
    limits: PlanLimits
    heading: str
    passes: list = field(default_factory=list)

    @property
    def duration(self) -> float:
        """Planned duration, s."""
        return self.reference.duration

    def sample_times(self, dt: float = 0.01) -> np.ndarray:
        """A uniform grid of step ``dt`` (s) plus every waypoint's time, sorted."""
        dt = as_positive(dt, "dt")
        T = self.duration
        t = np.linspace(0.0, T, max(2, int(math.ceil(T / dt)) + 1))
        near = np.min(np.abs(t[:, None] - self.t_waypoints[None, :]), axis=1) < 0.25 * dt
        return np.union1d(t[~near], self.t_waypoints)

    def torques(self, t) -> np.ndarray:
        """Motor torques (N m, ``(len(t), 4)``) of the model's inverse dynamics along the reference.

        :func:`inverse_dynamics`, not toppra's coefficients.
        """
        p, dp, ddp = self.reference.pose(np.atleast_1d(np.asarray(t, float)))
        return inverse_dynamics(self.model, p, dp, ddp)

    def profiles(self, dt: float = 0.005) -> dict:
        """Speed, yaw rate, accelerations and torques on a fine grid, with the limits."""
        t = self.sample_times(dt)
        p, dp, ddp = self.reference.pose(t)
        u = inverse_dynamics(self.model, p, dp, ddp)
        lim = self.limits
        ratios = {
            "torque": np.abs(u).max(axis=1) / (lim.torque_margin * self.model.params.u_max),
            "speed": np.hypot(dp[:, 0], dp[:, 1]) / lim.vmax,
            "yaw rate": np.abs(dp[:, 2]) / lim.wmax,
        }
        if lim.amax is not None:
            ratios["acceleration"] = np.hypot(ddp[:, 0], ddp[:, 1]) / lim.amax
        if lim.alphamax is not None:
            ratios["yaw acceleration"] = np.abs(ddp[:, 2]) / lim.alphamax
        return {"t": t, "q": p, "dq": dp, "ddq": ddp, "u": u, "ratios": ratios}

    def active_fraction(self, tol: float = 0.02, dt: float = 0.005) -> float:
        """Fraction of the duration during which some limit is within ``tol`` of its value.

        Measured on the inverse dynamics and derivatives of the reference.
        """
        pr = self.profiles(dt)
        top = np.max(np.stack(list(pr["ratios"].values())), axis=0)
        active = top >= 1.0 - tol
        t = pr["t"]
        w = np.diff(t)
        return float(np.sum(w * (active[:-1] | active[1:])) / t[-1])

    def summary(self) -> dict:
        """Duration, peak planned torque relative to ``u_max``, limits (JSON-ready)."""
        pr = self.profiles()
        lim = self.limits
        return {
            "duration": self.duration,
            "waypoints": int(len(self.waypoints)),
            "path_length": float(self.s_waypoints[-1]),
            "heading": self.heading,
            "peak_torque_ratio": float(np.abs(pr["u"]).max() / self.model.params.u_max),
            "active_fraction": self.active_fraction(),
            "limits": {
                "vmax": lim.vmax,
                "wmax": lim.wmax,
                "amax": lim.amax,
                "alphamax": lim.alphamax,
                "torque_margin": lim.torque_margin,
            },
            "passes": [float(p) for p in self.passes],
        }

    def to_csv(self, path: str | Path, dt: float = 0.005) -> Path:
        """Write ``t,x,y,theta`` (s, m, m, rad) samples as a CSV path.

        Write ``t,x,y,theta`` (s, m, m, rad) samples every ``dt`` plus at every waypoint, readable
        by :class:`omnihinf.sim.references.CSVPath` (``--path``). A plain CSV: the header is
        the first line (``pandas.read_csv``, ``numpy.genfromtxt(names=True)`` and polars read
        it with their defaults); what the plan is (waypoints, duration, limits) is in
        :meth:`summary` (``omnihinf plan`` writes it beside the CSV as ``<stem>.plan.json``).
        """
        from omnihinf.io import atomic_write_text

        t = self.sample_times(dt)
        p, _, _ = self.reference.pose(t)
        lines = ["t,x,y,theta"]
        lines += [
            f"{a!r},{b!r},{c!r},{d!r}"
            for a, b, c, d in zip(t.tolist(), p[:, 0].tolist(), p[:, 1].tolist(), p[:, 2].tolist())
        ]
        atomic_write_text(path, "\n".join(lines) + "\n")
        return Path(path)


def plot_plan(pl: Plan, path: str | Path, title: str = "") -> Path:
    """Figure of a plan.

    The path with its waypoints, the speed and yaw rate against their limits, the four motor torques
    against ``torque_margin u_max`` and ``u_max``, and the ratio of each limit used (a ratio of 1:
    the limit is active).
    """
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from omnihinf.io import atomic_savefig

    pr = pl.profiles()
    t, q, dq, u = pr["t"], pr["q"], pr["dq"], pr["u"]
    lim, umax = pl.limits, pl.model.params.u_max
    fig = plt.figure(figsize=(10, 7))
    ax = fig.add_subplot(2, 2, 1)
    ax.plot(q[:, 0], q[:, 1], color="tab:red", lw=2)
    ax.plot(pl.waypoints[:, 0], pl.waypoints[:, 1], "ko", ms=4, label="waypoints")
    step = max(1, len(t) // 25)
    ax.quiver(
        q[::step, 0],
        q[::step, 1],
        np.cos(q[::step, 2]),
        np.sin(q[::step, 2]),
        angles="xy",
        scale=25,
        width=0.004,
        color="tab:gray",
        label="heading",
    )
    ax.set_aspect("equal", adjustable="datalim")
    ax.set_xlabel("x (m)")
    ax.set_ylabel("y (m)")
    ax.legend(fontsize=8, loc="best")
    ax.set_title(title or f"plan: {pl.duration:.3g} s")
    ax = fig.add_subplot(2, 2, 2)
    ax.plot(t, np.hypot(dq[:, 0], dq[:, 1]), label="speed (m/s)")
    ax.plot(t, np.abs(dq[:, 2]), label="|yaw rate| (rad/s)")
    ax.axhline(lim.vmax, color="tab:blue", ls="--", lw=0.8)
    ax.axhline(lim.wmax, color="tab:orange", ls="--", lw=0.8)
    ax.set_xlabel("t (s)")
    ax.legend(fontsize=8, loc="best")
    ax.set_title("speed and yaw rate (dashed: limits)")
    ax = fig.add_subplot(2, 2, 3)
    for i in range(4):
        ax.plot(t, u[:, i], lw=1, label=f"u{i + 1}")
    for sgn in (1, -1):
        ax.axhline(sgn * lim.torque_margin * umax, color="k", ls="--", lw=0.8)
        ax.axhline(sgn * umax, color="tab:red", ls=":", lw=0.8)
    ax.set_xlabel("t (s)")
    ax.set_ylabel("N m")
    ax.legend(fontsize=8, loc="best", ncol=4)
    ax.set_title("motor torques (dashed: margin x u_max, dotted: u_max)")
    ax = fig.add_subplot(2, 2, 4)
    for name, r in pr["ratios"].items():
        ax.plot(t, r, lw=1, label=name)
    ax.axhline(1.0, color="k", ls="--", lw=0.8)
    ax.set_ylim(0, 1.1)
    ax.set_xlabel("t (s)")
    ax.legend(fontsize=8, loc="best")
    ax.set_title(f"limit use (active {100 * pl.active_fraction():.0f}% of the time)")
    fig.tight_layout()
    atomic_savefig(fig, path, dpi=110)
    plt.close(fig)
    return Path(path)
