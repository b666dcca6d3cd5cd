r"""Least-squares identification of the friction coefficients from logged runs.

Given a log of states ``x_k`` at ``t_k`` and the torques ``u_k`` held over
``[t_k, t_{k+1})`` (the ``trajectory.csv`` layout), the body-frame equations of the
rigid form are linear in the unknowns:

.. math::
    \tfrac{I}{r}(u_4 - u_2) &= M a_v + B_v v + C_v\,\mathrm{sign}(v), \\
    \tfrac{I}{r}(u_1 - u_3) &= M a_{vn} + B_{vn} v_n + C_{vn}\,\mathrm{sign}(v_n), \\
    \tfrac{d I}{r}(u_1 + u_2 + u_3 + u_4) &= J \dot\omega + B_w \omega + C_w\,\mathrm{sign}(\omega),

with ``[a_v, a_vn] = R(theta)^T [xddot, yddot]`` (for the ``paper`` form the world
accelerations are first corrected by its extra terms ``-x4 x6``, ``+x2 x6``). Each
interval gives one equation per axis: the acceleration is the exact mean over the
interval, ``(v_{k+1} - v_k) / dt_k``, and the regressors are taken at the interval's
midpoint (second-order accurate for zero-order-hold data). Intervals where a velocity
is below ``v_min`` or changes sign are left out of that axis (stiction makes the
Coulomb term ambiguous there). With ``fit_inertia`` the mass and inertia are fitted
too (the left-hand side above is then the regressand); otherwise ``M``, ``J`` are the
given nominal values and ``M a`` moves to the left.

For noisy logs of a real robot, ``smooth`` applies a Savitzky-Golay filter to the
velocities (window ``smooth`` samples, cubic) before differencing.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from omnihinf.errors import ConfigError
from omnihinf.model.params import RobotParams

AXES = (("v", "Bv", "Cv", "M"), ("vn", "Bvn", "Cvn", "M"), ("w", "Bw", "Cw", "J"))


@dataclass
class AxisFit:
    """Fit of one axis.

    Attributes
    ----------
    names : tuple of str
        Coefficient names, e.g. ``("Bv", "Cv")`` or ``("M", "Bv", "Cv")``.
    values : ndarray
        Fitted values (SI units of each name).
    stderr : ndarray
        Standard errors from the residual variance and ``(A'A)^-1``.
    residual_rms : float
        RMS of the equation residual, N (or N m for yaw).
    n : int
        Samples used.
    """

    names: tuple[str, ...]
    values: np.ndarray
    stderr: np.ndarray
    residual_rms: float
    n: int


@dataclass
class IdentificationResult:
    """Fitted parameters, per-axis details, and the parameter set with the fit applied."""

    params: RobotParams
    axes: dict[str, AxisFit] = field(default_factory=dict)

    def fitted(self) -> dict[str, float]:
        """Name -> fitted value over every axis."""
        out: dict[str, float] = {}
        for ax in self.axes.values():
            out.update({n: float(v) for n, v in zip(ax.names, ax.values, strict=True)})
        return out

    def to_toml(self, nominal: RobotParams | None = None) -> str:
        """TOML: ``[robot]`` with every paper key (fit applied), ``[fit]`` residuals.

        The file loads back with ``RobotParams.from_toml`` / ``--params``.
        """
        lines = [
            "# omnihinf identify: least-squares fit of the friction coefficients",
            "",
            "[robot]",
        ]
        for k, v in self.params.as_dict().items():
            lines.append(f"{k} = {v:.10g}")
        lines += ["", "[fit]"]
        for ax_name, ax in self.axes.items():
            for n, s in zip(ax.names, ax.stderr, strict=True):
                # M is fitted on two axes: each key once, named by its axis there
                key = n if n not in ("M", "J") else f"{n}_{ax_name}"
                lines.append(f"{key}_stderr = {s:.6g}")
                if nominal is not None:
                    lines.append(f"{key}_nominal = {getattr(nominal, n):.10g}")
            lines.append(f"residual_rms_{ax_name} = {ax.residual_rms:.6g}")
            lines.append(f"samples_{ax_name} = {ax.n}")
        return "\n".join(lines) + "\n"


def read_log(path: str | Path) -> dict[str, np.ndarray]:
    """Read a ``trajectory.csv``-style log: needs columns ``t, x1..x6, u1..u4``.

    Other columns (``xd*``, ``xhat*``) are ignored, extra columns allowed.
    """
    path = Path(path)
    try:
        with path.open() as fh:
            header = fh.readline().strip().split(",")
    except FileNotFoundError:
        raise ConfigError(f"identify: log file not found: {path}") from None
    need = ["t"] + [f"x{i}" for i in range(1, 7)] + [f"u{i}" for i in range(1, 5)]
    missing = [c for c in need if c not in header]
    if missing:
        raise ConfigError(
            f"identify: {path} lacks columns {', '.join(missing)}; expected the "
            "trajectory.csv header t,x1..x6,xd1..xd6,xhat1..xhat6,u1..u4"
        )
    try:
        data = np.loadtxt(path, delimiter=",", skiprows=1, ndmin=2)
    except ValueError as exc:
        raise ConfigError(f"identify: {path} has non-numeric rows ({exc})") from None
    if data.shape[0] < 10:
        raise ConfigError(f"identify: {path} has {data.shape[0]} rows; need at least 10")
    col = {c: header.index(c) for c in need}
    return {
        "t": data[:, col["t"]],
        "x": data[:, [col[f"x{i}"] for i in range(1, 7)]],
        "u": data[:, [col[f"u{i}"] for i in range(1, 5)]],
    }


def _lstsq(A: np.ndarray, b: np.ndarray) -> tuple[np.ndarray, np.ndarray, float]:
    sol, *_ = np.linalg.lstsq(A, b, rcond=None)
    res = b - A @ sol
    dof = max(1, A.shape[0] - A.shape[1])
    s2 = float(res @ res) / dof
    try:
        cov = s2 * np.linalg.inv(A.T @ A)
        se = np.sqrt(np.clip(np.diag(cov), 0.0, None))
    except np.linalg.LinAlgError:
        se = np.full(A.shape[1], np.nan)
    return sol, se, float(np.sqrt(np.mean(res * res)))


def identify(
    t,
    x,
    u,
    params: RobotParams | None = None,
    form: str = "rigid",
    fit_inertia: bool = False,
    v_min: float = 0.01,
    w_min: float = 0.02,
    smooth: int = 0,
) -> IdentificationResult:
    """Fit ``Bv, Bvn, Bw, Cv, Cvn, Cw`` (and with ``fit_inertia`` ``M``, ``J``).

    Parameters
    ----------
    t : (K,) s
        Sample times (need not be uniform).
    x : (K, 6)
        States ``[x, xdot, y, ydot, theta, thetadot]``.
    u : (K, 4) N m
        Motor torques applied from ``t_k`` to ``t_{k+1}``.
    params : RobotParams, optional
        Known geometry ``r, d, I`` and, unless fitted, ``M, J``; the result copies the
        rest from it.
    form : {"rigid", "paper"}
        Model form whose equations are fitted.
    fit_inertia : bool
        Fit ``M`` and ``J`` as well.
    v_min, w_min : float
        Smallest body speed (m/s) and yaw rate (rad/s) of an interval used for the
        corresponding axis.
    smooth : int
        Savitzky-Golay window (odd, samples) applied to the velocities; 0 = none.

    Returns
    -------
    IdentificationResult
    """
    from omnihinf.model.equations import check_form

    check_form(form, "form")
    p = params if params is not None else RobotParams()
    t = np.asarray(t, dtype=float)
    x = np.asarray(x, dtype=float).copy()
    u = np.asarray(u, dtype=float)
    if x.ndim != 2 or x.shape[1] != 6 or u.shape != (x.shape[0], 4) or t.shape != x.shape[:1]:
        raise ConfigError("identify: need t (K,), x (K, 6), u (K, 4) of one length K")
    if smooth:
        from scipy.signal import savgol_filter

        if smooth < 5 or smooth % 2 == 0:
            raise ConfigError(f"identify: smooth must be an odd window >= 5, got {smooth}")
        for j in (1, 3, 5):
            x[:, j] = savgol_filter(x[:, j], smooth, 3)
    dt = np.diff(t)
    if np.any(dt <= 0):
        raise ConfigError("identify: times must increase strictly")
    vel = x[:, [1, 3, 5]]
    acc = np.diff(vel, axis=0) / dt[:, None]  # mean over each interval
    mid = 0.5 * (x[1:] + x[:-1])
    uk = u[:-1]
    if form == "paper":  # xddot = ... - x4 x6, yddot = ... + x2 x6
        acc[:, 0] += mid[:, 3] * mid[:, 5]
        acc[:, 1] -= mid[:, 1] * mid[:, 5]
    th = mid[:, 4]
    c, s = np.cos(th), np.sin(th)
    a_v, a_vn = c * acc[:, 0] + s * acc[:, 1], -s * acc[:, 0] + c * acc[:, 1]
    v = c * mid[:, 1] + s * mid[:, 3]
    vn = -s * mid[:, 1] + c * mid[:, 3]
    w = mid[:, 5]

    # body velocities at both ends, to drop intervals with a sign change
    def body(xx):
        cc, ss = np.cos(xx[:, 4]), np.sin(xx[:, 4])
        return np.column_stack(
            [cc * xx[:, 1] + ss * xx[:, 3], -ss * xx[:, 1] + cc * xx[:, 3], xx[:, 5]]
        )

    b0, b1 = body(x[:-1]), body(x[1:])
    k = p.I / p.r
    drive = [k * (uk[:, 3] - uk[:, 1]), k * (uk[:, 0] - uk[:, 2]), p.d * k * uk.sum(axis=1)]
    accs, vels, mins = [a_v, a_vn, np.diff(x[:, 5]) / dt], [v, vn, w], [v_min, v_min, w_min]
    axes: dict[str, AxisFit] = {}
    fitted: dict[str, float] = {}
    for j, (ax, bname, cname, iname) in enumerate(AXES):
        vv = vels[j]
        keep = (np.abs(vv) >= mins[j]) & (np.sign(b0[:, j]) == np.sign(b1[:, j]))
        n = int(keep.sum())
        if n < 10:
            raise ConfigError(
                f"identify: only {n} usable samples on axis {ax!r} "
                f"(|{ax}| >= {mins[j]:g}); the log does not excite it"
            )
        inertia = p.M if iname == "M" else p.J
        if fit_inertia:
            A = np.column_stack([accs[j][keep], vv[keep], np.sign(vv[keep])])
            rhs = drive[j][keep]
            names: tuple[str, ...] = (iname, bname, cname)
        else:
            A = np.column_stack([vv[keep], np.sign(vv[keep])])
            rhs = drive[j][keep] - inertia * accs[j][keep]
            names = (bname, cname)
        sol, se, rms = _lstsq(A, rhs)
        axes[ax] = AxisFit(names, sol, se, rms, n)
        for nm, val in zip(names, sol, strict=True):
            if nm in ("M", "J") and nm in fitted:  # M appears on two axes: average
                fitted[nm] = 0.5 * (fitted[nm] + float(val))
            else:
                fitted[nm] = float(val)
    safe = {kk: (vv if kk in ("M", "J") else max(vv, 0.0)) for kk, vv in fitted.items()}
    return IdentificationResult(p.replace(**safe), axes)


def identify_log(path: str | Path, params: RobotParams | None = None, **kw) -> IdentificationResult:
    """:func:`identify` on a ``trajectory.csv``-style file."""
    log = read_log(path)
    return identify(log["t"], log["x"], log["u"], params, **kw)


def excitation(
    params: RobotParams | None = None,
    duration: float = 20.0,
    dt: float = 1e-3,
    seed: int = 0,
    level: float = 0.2,
) -> np.ndarray:
    """Seeded multi-sine motor torques ``(K, 4)`` that excite every axis in both signs.

    Body force along x and y and yaw torque are each a sum of five sines (random phases,
    periods 1.3-6.5 s), allocated to the wheels (``f4 - f2``, ``f1 - f3``, sum); the
    amplitude ``level`` is a fraction of ``u_max``.
    """
    p = params if params is not None else RobotParams()
    rng = np.random.default_rng(seed)
    t = np.arange(int(round(duration / dt))) * dt
    periods = np.array([6.5, 4.1, 2.9, 1.9, 1.3])
    w = np.zeros((t.size, 3))
    for j in range(3):
        ph = rng.uniform(0, 2 * np.pi, periods.size)
        sc = rng.uniform(0.8, 1.25, periods.size)
        w[:, j] = np.sin(2 * np.pi * np.outer(t, 1 / (periods * sc)) + ph).sum(axis=1) / 3.0
    a = level * p.u_max
    fx, fy, tz = a * w[:, 0], a * w[:, 1], 0.5 * a * w[:, 2]
    u = np.column_stack([fy / 2 + tz / 4, -fx / 2 + tz / 4, -fy / 2 + tz / 4, fx / 2 + tz / 4])
    return np.clip(u, -p.u_max, p.u_max)


def log_open_loop(plant, u: np.ndarray, dt: float = 1e-3, x0=None) -> dict[str, np.ndarray]:
    """Run torques ``u`` (K, 4) open loop on ``plant``; return ``t, x, u`` (K rows)."""
    K = u.shape[0]
    X = np.empty((K, 6))
    X[0] = plant.reset(np.zeros(6) if x0 is None else np.asarray(x0, float))
    for k in range(K - 1):
        X[k + 1] = plant.advance(u[k], dt)
    return {"t": np.arange(K) * dt, "x": X, "u": u}
