"""Run metrics: RMSE per state (paper Table 1 layout), energy, torque, timing."""

from __future__ import annotations

import numpy as np

from omnihinf.model.angles import state_error


def rmse(x, x_ref) -> np.ndarray:
    """Root-mean-square error per state, heading error wrapped; shape ``(6,)``."""
    e = state_error(x, x_ref)
    return np.sqrt(np.mean(e * e, axis=0))


def timing_summary(step_time_s) -> dict:
    """Controller step time in microseconds.

    First (cold) step, then median/p95/p99/max of the remaining (warm) steps.
    """
    us = np.asarray(step_time_s, dtype=float) * 1e6
    warm = us[1:] if us.size > 1 else us
    return {
        "first": float(us[0]),
        "median": float(np.median(warm)),
        "p95": float(np.percentile(warm, 95)),
        "p99": float(np.percentile(warm, 99)),
        "max": float(warm.max()),
    }


def compute_metrics(res) -> dict:
    """Metrics of a :class:`~omnihinf.sim.simulate.SimResult` (the ``metrics.json`` body).

    ``energy`` is ``integral sum_i u_i^2 dt`` (N^2 m^2 s) of the applied torques;
    ``peak_torque`` the largest applied |u_i| and ``peak_torque_cmd`` the largest
    commanded one (N m); ``saturation_time`` the time (s) during which any commanded
    torque reached ``u_max``; ``estimation_rmse`` (``x_hat - x``) only when an estimator
    was in the loop.
    """
    r = rmse(res.x, res.x_ref)
    est = state_error(res.x_hat, res.x)
    sat = np.any(np.abs(res.u_cmd) >= res.u_max, axis=1)
    out = {
        "rmse": {f"x{i + 1}": float(v) for i, v in enumerate(r)},
        "rmse_pos": float(np.sqrt(r[0] ** 2 + r[2] ** 2)),
        "rmse_heading": float(r[4]),
        "estimation_rmse": {
            f"x{i + 1}": float(v) for i, v in enumerate(np.sqrt(np.mean(est * est, axis=0)))
        },
        "energy": float(np.sum(res.u**2) * res.dt),
        "peak_torque": float(np.abs(res.u).max()),
        "peak_torque_cmd": float(np.abs(res.u_cmd).max()),
        "u_max": res.u_max,
        "saturation_time": float(sat.sum() * res.dt),
        "step_time_us": timing_summary(res.step_time),
        "max_position_error": float(np.hypot(*(state_error(res.x, res.x_ref)[:, [0, 2]].T)).max()),
    }
    if res.info.get("estimator", "none") == "none":
        del out["estimation_rmse"]  # x_hat is x: the zeros would read as a perfect filter
    out.update({k: v for k, v in res.info.items()})
    return out
