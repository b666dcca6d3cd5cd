r"""Validation of a robot model on logs it was not fitted to.

Two measures, both by axis ``x, y, theta``:

* **open-loop prediction over windows**: each segment is cut into windows of
  ``window`` seconds; each window starts from the Savitzky-Golay estimate of the state
  at its first sample (:func:`~omnihinf.identification.shooting.velocity_estimate`,
  no fitting) and is integrated open loop with the logged torques; the RMS of measured
  minus predicted poses over all windows;
* **one-step prediction**: from the smoothed state at each sample, one sample period
  ahead; the RMS of the difference to the measured pose (at high sample rates it is
  dominated by the measurement noise, which sets its floor).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from omnihinf.identification.logs import PoseLog
from omnihinf.identification.shooting import Windows, params_row, rk4_numpy, velocity_estimate
from omnihinf.model.params import RobotParams


@dataclass
class Validation:
    """Prediction errors of one model on a set of segments.

    Attributes
    ----------
    open_loop_rms, open_loop_max : (3,) m, m, rad
        RMS and largest error of the windowed open-loop prediction.
    one_step_rms : (3,) m, m, rad
        RMS error of the one-sample-ahead prediction.
    t, measured, predicted, window_of : arrays
        The open-loop windows' sample times (s, from the first window's start),
        measured and predicted poses and the window of each sample (for figures).
    """

    open_loop_rms: np.ndarray
    open_loop_max: np.ndarray
    one_step_rms: np.ndarray
    window: float
    n_windows: int
    t: np.ndarray
    measured: np.ndarray
    predicted: np.ndarray
    window_of: np.ndarray | None = None

    def summary(self) -> dict:
        """JSON-ready numbers."""
        axes = ("x", "y", "theta")
        return {
            "window_s": self.window,
            "windows": self.n_windows,
            "open_loop_rms": dict(zip(axes, map(float, self.open_loop_rms), strict=True)),
            "open_loop_max": dict(zip(axes, map(float, self.open_loop_max), strict=True)),
            "one_step_rms": dict(zip(axes, map(float, self.one_step_rms), strict=True)),
        }


def validate(
    params: RobotParams,
    segments: list[PoseLog],
    form: str = "rigid",
    window: float = 2.0,
    eps: float = 0.0,
) -> Validation:
    """Open-loop window and one-step prediction errors of ``params`` on ``segments``."""
    rate = max(params.Cv / params.M, params.Cvn / params.M, params.Cw / params.J) / max(eps, 1e-3)
    win = Windows(segments, window, form, eps, rate)
    states = [_state(seg) for seg in segments]
    X0 = np.array([states[si][a] for si, a in win.origin])[None]
    pred = win.predict(params_row(params)[None], X0)[0]
    err = win.meas - pred
    t = np.concatenate([seg.t - segments[0].t[0] for seg in segments])
    return Validation(
        open_loop_rms=np.sqrt(np.mean(err * err, axis=0)),
        open_loop_max=np.max(np.abs(err), axis=0),
        one_step_rms=_one_step(params, segments, form, eps, rate),
        window=window,
        n_windows=win.nwin,
        t=t[: win.n_samples],
        measured=win.meas,
        predicted=pred,
        window_of=win.ws,
    )


def _smooth_pose(seg: PoseLog) -> np.ndarray:
    from scipy.signal import savgol_filter

    n = max(7, int(round(0.2 / seg.dt)) | 1)
    n = min(n, seg.n if seg.n % 2 else seg.n - 1)
    return savgol_filter(seg.pose, n, 3, axis=0)


def _state(seg: PoseLog) -> np.ndarray:
    """Smoothed states ``(K, 6)`` of a segment (logged velocities where present)."""
    vel = seg.vel if seg.vel is not None else velocity_estimate(seg)[0]
    pose = _smooth_pose(seg)
    return np.column_stack([pose[:, 0], vel[:, 0], pose[:, 1], vel[:, 1], pose[:, 2], vel[:, 2]])


def _one_step(
    params: RobotParams, segments: list[PoseLog], form: str, eps: float, rate: float
) -> np.ndarray:
    errs = []
    row = params_row(params)[None]
    for seg in segments:
        X = _state(seg)
        dt = seg.dt
        sub = max(1, int(np.ceil(max(dt / 1e-3, dt * rate / 2.0) - 1e-9)))
        Xn = rk4_numpy(X[:-1], seg.u[:-1], row, dt, sub, form, eps)
        errs.append(seg.pose[1:] - Xn[:, [0, 2, 4]])
    e = np.concatenate(errs)
    return np.sqrt(np.mean(e * e, axis=0))
