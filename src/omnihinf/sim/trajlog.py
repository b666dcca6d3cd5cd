"""Read a ``trajectory.csv`` (written by :meth:`omnihinf.sim.simulate.SimResult.to_csv`) back.

The file holds ``t, x1..x6, xd1..xd6, xhat1..xhat6, u1..u4`` (s; m, m/s, m, m/s, rad,
rad/s; N m). ``metrics.json`` beside it, when present, supplies the run's description
(reference, estimator, ``dt``, ``u_max``) for titles, low-pass filtering and limits.
"""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np

from omnihinf.errors import ConfigError
from omnihinf.sim.simulate import SimResult


def read_trajectory(path: str | Path, u_max: float | None = None) -> SimResult:
    """Load ``trajectory.csv`` as a :class:`~omnihinf.sim.simulate.SimResult`.

    Parameters
    ----------
    path : path
        The CSV file.
    u_max : float, optional
        Actuator limit, N m (default: ``metrics.json`` beside the file, else infinite).

    Returns
    -------
    SimResult
        ``u_cmd`` equals the applied ``u`` and ``y`` is NaN (neither is in the file);
        ``step_time`` is zero; ``info`` is ``metrics.json``'s content (or minimal).
    """
    p = Path(path)
    if not p.is_file():
        raise ConfigError(f"trajectory: file not found: {p}")
    with open(p) as fh:
        header = fh.readline().strip().split(",")
    if header != SimResult.HEADER:
        raise ConfigError(
            f"trajectory: {p} is not a trajectory.csv (header must be {','.join(SimResult.HEADER)})"
        )
    try:
        a = np.loadtxt(p, delimiter=",", skiprows=1, ndmin=2)
    except ValueError as exc:
        raise ConfigError(f"trajectory: {p} has a row that is not numbers ({exc})") from None
    if a.shape[0] < 2:
        raise ConfigError(f"trajectory: {p} needs at least two rows of samples")
    info: dict = {}
    mfile = p.with_name("metrics.json")
    if mfile.is_file():
        try:
            info = json.loads(mfile.read_text())
        except json.JSONDecodeError:
            info = {}
    t = a[:, 0]
    dt = float(info.get("dt", np.median(np.diff(t))))
    info.setdefault("reference", p.parent.name or "run")
    info.setdefault("estimator", "none" if np.allclose(a[:, 13:19], a[:, 1:7]) else "unknown")
    umax = float(u_max if u_max is not None else info.get("u_max", np.inf))
    u = a[:, 19:23]
    return SimResult(
        t=t,
        x=a[:, 1:7],
        x_ref=a[:, 7:13],
        dx_ref=np.full((t.size, 6), np.nan),
        x_hat=a[:, 13:19],
        u=u,
        u_cmd=u.copy(),
        y=np.full((t.size, 3), np.nan),
        step_time=np.zeros(t.size),
        x_final=a[-1, 1:7].copy(),
        dt=dt,
        u_max=umax,
        info=info,
    )
