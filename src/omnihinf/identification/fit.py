r"""Fit the robot's mass, inertia and friction to logged poses and torques.

Two stages:

1. **Equation error** (the start): Savitzky-Golay velocities and accelerations of the
   poses turn the body-frame equations into linear regressions,

   .. math::
       \tfrac{I}{r}(u_4 - u_2) &= M a_v + B_v v + C_v\,\mathrm{sign}(v), \\
       \tfrac{I}{r}(u_1 - u_3) &= M a_{vn} + B_{vn} v_n + C_{vn}\,\mathrm{sign}(v_n), \\
       \tfrac{d I}{r}\textstyle\sum_i u_i &= J \dot\omega + B_w \omega + C_w\,\mathrm{sign}(\omega),

   solved by least squares (``M`` shared by the two translational axes). Quick, but
   biased by the differentiated noise.
2. **Output error with multiple shooting** (the fit): every log segment is cut into
   windows of ``window`` seconds (:class:`~omnihinf.identification.shooting.Windows`);
   the unknowns are the free parameters ``p`` and each window's initial state
   ``x0_w``; the residual is the weighted difference of measured and open-loop predicted
   poses,

   .. math::
       \min_{p,\,x0}\ \sum_w \sum_{k \in w}
       \Big(\tfrac{x_k - \hat x_k}{\sigma_x}\Big)^2 + \Big(\tfrac{y_k - \hat y_k}{\sigma_y}\Big)^2
       + \Big(\tfrac{\theta_k - \hat\theta_k}{\sigma_\theta}\Big)^2,

   solved by Levenberg-Marquardt with the windows' states eliminated block by block
   (:mod:`.lm`; the finite-difference Jacobian of every parameter and state is one
   batched integration). Measurement noise enters only the
   output, so the estimate is consistent (with white noise the output error is the
   prediction error method, also on closed-loop data). The noise levels ``sigma`` are
   re-estimated from the residuals and the fit repeated once.

Standard errors come from ``s^2 (J^T J)^{-1}`` at the optimum (marginal over the
initial states). A parameter whose relative standard error exceeds ``rel_tol`` is
reported as not excited by the logs: the fit keeps its nominal value and says so.
"""

from __future__ import annotations

import time
from dataclasses import dataclass, field

import numpy as np

from omnihinf.errors import ConfigError
from omnihinf.identification.logs import PoseLog
from omnihinf.identification.shooting import ROW_FIELDS, Windows, params_row, velocity_estimate
from omnihinf.model.params import RobotParams

#: Parameters the fit estimates unless known.
FIT_KEYS = ("M", "J", "Bv", "Bvn", "Bw", "Cv", "Cvn", "Cw")
#: Parameters the user must know (a ruler and a datasheet).
REQUIRED_KNOWN = ("r", "d", "I")


@dataclass
class FitResult:
    """The fitted robot and what the fit knows about it.

    Attributes
    ----------
    params : RobotParams
        The fitted robot (not excited parameters at their nominal value).
    start : RobotParams
        The equation-error start.
    nominal : RobotParams
        The prior values (known keys and defaults) the fit started from.
    free : tuple of str
        Parameters that were fitted.
    known : dict
        Parameters fixed by the user.
    value, stderr : dict
        Fitted value and standard error of every free parameter.
    excited : dict
        Whether each free parameter is determined by the logs (relative standard error
        below ``rel_tol``).
    sigma : (3,) m, m, rad
        Residual RMS by axis ``x, y, theta``.
    residuals : (S, 3) m, m, rad
        Measured minus predicted poses at the optimum.
    seconds, cpu_seconds : float
        Wall-clock and CPU time of the fit, s.
    """

    params: RobotParams
    start: RobotParams
    nominal: RobotParams
    free: tuple[str, ...]
    known: dict[str, float]
    value: dict[str, float]
    stderr: dict[str, float]
    excited: dict[str, bool]
    sigma: np.ndarray
    form: str
    eps: float
    window: float
    n_samples: int
    n_windows: int
    n_segments: int
    nfev: int
    seconds: float
    cpu_seconds: float
    rel_tol: float
    sources: list[str] = field(default_factory=list)
    residuals: np.ndarray = field(default_factory=lambda: np.zeros((0, 3)))

    def summary(self) -> dict:
        """JSON-ready description (the sidecar file of ``omnihinf identify``)."""
        rows = {}
        for k in self.free:
            v, s = self.value[k], self.stderr[k]
            rows[k] = {
                "value": v,
                "stderr": s,
                "ci95": [v - 1.96 * s, v + 1.96 * s],
                "excited": self.excited[k],
                "used": getattr(self.params, k),
                "start": getattr(self.start, k),
                "nominal": getattr(self.nominal, k),
            }
        return {
            "method": "output error, multiple shooting (block Levenberg-Marquardt)",
            "form": self.form,
            "friction_law": "sign" if self.eps == 0 else f"tanh(v / {self.eps:g})",
            "window_s": self.window,
            "parameters": rows,
            "known": dict(self.known),
            "not_excited": [k for k in self.free if not self.excited[k]],
            "residual_rms": dict(zip(("x", "y", "theta"), map(float, self.sigma), strict=True)),
            "samples": self.n_samples,
            "windows": self.n_windows,
            "segments": self.n_segments,
            "function_evaluations": self.nfev,
            "seconds": self.seconds,
            "cpu_seconds": self.cpu_seconds,
            "rel_tol": self.rel_tol,
            "logs": list(self.sources),
            "robot": self.params.as_dict(),
        }

    def to_toml(self) -> str:
        """A complete robot TOML (``[robot]``, every key once); intervals as comments."""
        lines = [
            "# omnihinf identify: fitted robot (output error, multiple shooting)",
            f"# model form {self.form}; residual RMS x {self.sigma[0]:.3g} m, "
            f"y {self.sigma[1]:.3g} m, theta {self.sigma[2]:.3g} rad",
            "# standard errors and intervals: the .json file beside this one",
            "",
            "[robot]",
        ]
        for k, v in self.params.as_dict().items():
            note = ""
            if k in self.known:
                note = "  # known"
            elif k in self.free and not self.excited[k]:
                note = "  # not excited by the logs: nominal value kept"
            elif k in self.free:
                note = f"  # +- {1.96 * self.stderr[k]:.3g} (95 %)"
            else:
                note = "  # nominal"
            lines.append(f"{k} = {float(v)!r}{note}")
        return "\n".join(lines) + "\n"


def equation_error(
    segments: list[PoseLog], nominal: RobotParams, known: dict, form: str
) -> RobotParams:
    """The equation-error estimate (module docstring, stage 1); ``known`` keys stay fixed.

    Values it cannot determine (no usable rows, non-physical sign) keep ``nominal``.
    """
    p = nominal
    k = p.I / p.r
    rows_t, rhs_t, rows_w, rhs_w = [], [], [], []
    for seg in segments:
        vel, acc = velocity_estimate(seg)
        th = seg.pose[:, 2]
        c, s = np.cos(th), np.sin(th)
        ax, ay = acc[:, 0], acc[:, 1]
        if form == "paper":
            ax, ay = ax + vel[:, 1] * vel[:, 2], ay - vel[:, 0] * vel[:, 2]
        a_v, a_vn = c * ax + s * ay, -s * ax + c * ay
        v, vn, w = c * vel[:, 0] + s * vel[:, 1], -s * vel[:, 0] + c * vel[:, 1], vel[:, 2]
        u = seg.u
        for j, (a, vv, drive) in enumerate(
            ((a_v, v, k * (u[:, 3] - u[:, 1])), (a_vn, vn, k * (u[:, 0] - u[:, 2])))
        ):
            keep = np.abs(vv) > 0.01
            A = np.zeros((int(keep.sum()), 5))
            A[:, 0] = a[keep]
            A[:, 1 + 2 * j] = vv[keep]
            A[:, 2 + 2 * j] = np.sign(vv[keep])
            rows_t.append(A)
            rhs_t.append(drive[keep])
        keep = np.abs(w) > 0.02
        rows_w.append(np.column_stack([acc[keep, 2], w[keep], np.sign(w[keep])]))
        rhs_w.append(p.d * k * u[keep].sum(axis=1))
    out: dict[str, float] = {}
    for names, rows, rhs in (
        (("M", "Bv", "Cv", "Bvn", "Cvn"), rows_t, rhs_t),
        (("J", "Bw", "Cw"), rows_w, rhs_w),
    ):
        A, b = np.concatenate(rows), np.concatenate(rhs)
        if A.shape[0] < 3 * len(names):
            continue
        fixed = [i for i, n in enumerate(names) if n in known]
        b = b - A[:, fixed] @ np.array([known[names[i]] for i in fixed]) if fixed else b
        freei = [i for i in range(len(names)) if i not in fixed]
        if not freei:
            continue
        sol = np.linalg.lstsq(A[:, freei], b, rcond=None)[0]
        for i, val in zip(freei, sol, strict=True):
            if np.isfinite(val) and val > 0:
                out[names[i]] = float(val)
    return p.replace(**out)


def check_known(known: dict) -> None:
    """Every key a robot parameter, ``r, d, I`` present; else a :class:`ConfigError`."""
    bad = [kk for kk in known if kk not in ROW_FIELDS and kk != "u_max"]
    if bad:
        raise ConfigError(
            f"known: {bad[0]!r} is not a robot parameter (valid: {', '.join(ROW_FIELDS)}, u_max)"
        )
    missing = [kk for kk in REQUIRED_KNOWN if kk not in known]
    if missing:
        raise ConfigError(
            f"known: {', '.join(missing)} missing; the fit needs the wheel radius r, the "
            "base dimension d and the gear ratio I"
        )


def fit(
    segments: list[PoseLog],
    known: dict[str, float],
    nominal: RobotParams | None = None,
    form: str = "rigid",
    window: float = 1.0,
    eps: float = 0.0,
    rel_tol: float = 0.25,
    max_nfev: int = 60,
) -> FitResult:
    """Identify the free parameters of :data:`FIT_KEYS` from gap-free log segments.

    Parameters
    ----------
    segments : list of PoseLog
        Checked, gap-free segments (:func:`omnihinf.identification.logs.split_gaps`).
    known : dict
        Parameters fixed by the user; must hold ``r, d, I``.
    nominal : RobotParams, optional
        Prior values of the unknowns (the start where equation error fails, and the
        value kept for a parameter the logs do not excite); default the built-in robot
        with ``known`` applied.
    form : {"rigid", "paper"}
        Model form fitted.
    window : float
        Shooting window, s.
    eps : float
        Coulomb friction law of the fitted model: 0 for ``sign`` (the project's plants),
        > 0 for ``tanh(v / eps)`` (m/s; :mod:`.shooting`).
    rel_tol : float
        Relative standard error above which a parameter counts as not excited.
    max_nfev : int
        Cap on the function evaluations of each solve.

    Returns
    -------
    FitResult
    """
    from omnihinf.model.equations import check_form

    check_form(form, "form")
    if not segments:
        raise ConfigError("log: no gap-free segment of at least 50 samples to fit")
    check_known(known)
    t0, c0 = time.perf_counter(), time.process_time()
    nominal = (nominal or RobotParams()).replace(**known)
    free = tuple(kk for kk in FIT_KEYS if kk not in known)
    start = equation_error(segments, nominal, known, form)
    rate = max(start.Cv / start.M, start.Cvn / start.M, start.Cw / start.J) / max(eps, 1e-3)
    win = Windows(segments, window, form, eps, rate)
    n_unknown = len(free) + 6 * win.nwin
    if 3 * win.n_samples < 2 * n_unknown:
        raise ConfigError(
            f"log: {win.n_samples} samples give {3 * win.n_samples} pose values for "
            f"{n_unknown} unknowns ({len(free)} parameters, {win.nwin} windows); log longer"
        )
    sol = _solve(win, start, free, np.full(3, 1e-3), max_nfev)
    sigma = _axis_rms(sol["res"], win.n_samples, sol["w"])
    sol = _solve(win, sol["params"], free, np.maximum(sigma, 1e-9), max_nfev, sol["x0"])
    sigma = _axis_rms(sol["res"], win.n_samples, sol["w"])
    value = sol["values"]
    stderr = dict(zip(free, map(float, sol["stderr"]), strict=True))
    excited = {
        kk: bool(np.isfinite(stderr[kk]) and 0 < value[kk] and stderr[kk] <= rel_tol * value[kk])
        for kk in free
    }
    used = {kk: (value[kk] if excited[kk] else getattr(nominal, kk)) for kk in free}
    return FitResult(
        params=nominal.replace(**used),
        start=start,
        nominal=nominal,
        free=free,
        known=dict(known),
        value=value,
        stderr=stderr,
        excited=excited,
        sigma=sigma,
        form=form,
        eps=eps,
        window=window,
        n_samples=win.n_samples,
        n_windows=win.nwin,
        n_segments=len(segments),
        nfev=sol["nfev"],
        seconds=time.perf_counter() - t0,
        cpu_seconds=time.process_time() - c0,
        rel_tol=rel_tol,
        sources=sorted({s.source for s in segments}),
        residuals=-sol["res"].reshape(win.n_samples, 3) / sol["w"],
    )


def _axis_rms(res: np.ndarray, S: int, w: np.ndarray) -> np.ndarray:
    r = res.reshape(S, 3) / w
    return np.sqrt(np.mean(r * r, axis=0))


def _stderr(cov_p: np.ndarray, res: np.ndarray, n: int, scale: np.ndarray) -> np.ndarray:
    """Standard errors in physical units from the parameters' block of ``(J'J)^-1``."""
    s2 = float(res @ res) / max(1, res.size - n)
    return np.sqrt(np.clip(np.diag(cov_p) * s2, 0.0, None)) * scale


def solve_states(win: Windows, params: RobotParams, sigma=(1e-3, 1e-3, 1e-3)) -> dict:
    """Fit only the windows' initial states, parameters fixed (validation)."""
    return _solve(win, params, (), np.asarray(sigma, dtype=float), 200)


def _solve(
    win: Windows,
    p0: RobotParams,
    free: tuple[str, ...],
    sigma: np.ndarray,
    max_nfev: int,
    x0=None,
) -> dict:
    """One weighted least-squares solve over ``free`` and the windows' initial states."""
    from omnihinf.identification.lm import block_lm

    base = params_row(p0)
    idx = [ROW_FIELDS.index(kk) for kk in free]
    scale = np.array([max(base[i], 1e-6) for i in idx])
    npar, S, nwin = len(free), win.n_samples, win.nwin
    w = 1.0 / np.asarray(sigma, dtype=float)
    X0 = (win.x0 if x0 is None else x0).copy()
    z0 = np.concatenate([base[idx] / scale, X0.ravel()])
    step = 1e-6

    def rows(z, extra=()):
        r = np.tile(base, (1 + len(extra), 1))
        r[:, idx] = z[:npar] * scale
        for b, j in enumerate(extra, start=1):
            r[b, idx[j]] += step * scale[j]
        return r

    def fun(z):
        pred = win.predict(rows(z), z[npar:].reshape(1, nwin, 6))[0]
        return ((pred - win.meas) * w).ravel()

    def jac(z):
        # forward differences: every parameter, and state j of all windows at once
        X = np.repeat(z[npar:].reshape(1, nwin, 6), 1 + npar + 6, axis=0)
        R = rows(z, range(npar))
        R = np.vstack([R, np.tile(R[0], (6, 1))])
        for j in range(6):
            X[1 + npar + j, :, j] += step
        pred = win.predict(R, X)
        D = ((pred[1:] - pred[0]) * w).reshape(npar + 6, 3 * S) / step
        return D[:npar], D[npar:]

    starts = 3 * np.searchsorted(win.ws, np.arange(nwin))
    sol = block_lm(fun, jac, z0, npar, starts, max_iter=max_nfev)
    pr = rows(sol.z)[0]
    values = {kk: float(pr[i]) for kk, i in zip(free, idx, strict=True)}
    floor = {"M": 1e-3 * p0.M, "J": 1e-3 * p0.J}
    params = p0.replace(**{kk: max(v, floor.get(kk, 0.0)) for kk, v in values.items()})
    return {
        "params": params,
        "values": values,
        "x0": sol.z[npar:].reshape(nwin, 6),
        "res": sol.r,
        "stderr": _stderr(sol.cov_p, sol.r, z0.size, scale) if npar else np.zeros(0),
        "w": w,
        "nfev": int(sol.nfev),
    }
