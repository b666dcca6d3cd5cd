r"""Excitation references: what to drive a robot along to get an informative log.

The reference is a multisine in each of ``x``, ``y`` and ``theta``,

.. math::
    q(t) = w(t)\,A_q \sum_{k \in K_q} \frac{1}{k}\sin(2\pi k t / T + \phi_k),

with the harmonics ``k`` of ``1/T`` in the band ``[f_min, f_max]`` shared out in turn
between the three axes (so each axis is excited at frequencies of its own), seeded
random phases ``phi_k`` and ``1/k`` amplitudes (every harmonic moves the robot at the
same speed amplitude: a spread of speeds in both directions, which separates viscous
from Coulomb friction, and accelerations, which give ``M`` and ``J``). ``w(t)`` is a
raised-cosine taper over the first and last ``ramp`` seconds, so the reference starts
and ends at rest at the origin.

The amplitudes ``A_q`` fill the space limits (``|x|, |y| <= half_width``,
``|theta| <= heading``) and are then reduced until the torques the nominal model needs
(:func:`omnihinf.control.allocation.inverse_dynamics`) stay below
``torque_margin * u_max`` and the speed below ``vmax``, leaving the feedback
controller the rest of the torque range.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np

from omnihinf._validation import as_positive
from omnihinf.errors import ConfigError
from omnihinf.model.params import RobotParams


@dataclass
class Excitation:
    """A sampled excitation reference.

    Attributes
    ----------
    t : (K,) s.  pose : (K, 3) m, m, rad.
    peak_torque : float
        Largest nominal-model torque along it, N m (motor shaft).
    peak_speed : float
        Largest speed, m/s.
    """

    t: np.ndarray
    pose: np.ndarray
    peak_torque: float
    peak_speed: float
    u_max: float

    def to_csv(self, path: str | Path) -> Path:
        """Write ``t,x,y,theta`` (the reference CSV of ``--path``)."""
        from omnihinf.io import atomic_write_text

        rows = "\n".join(
            f"{t:.6f},{x:.9g},{y:.9g},{th:.9g}" for t, (x, y, th) in zip(self.t, self.pose)
        )
        atomic_write_text(path, "t,x,y,theta\n" + rows + "\n")
        return Path(path)


def excitation_reference(
    params: RobotParams | None = None,
    duration: float = 40.0,
    dt: float = 0.01,
    seed: int = 0,
    half_width: float = 1.0,
    heading: float = 1.5,
    vmax: float = 1.0,
    torque_margin: float = 0.5,
    f_min: float = 0.05,
    f_max: float = 0.8,
) -> Excitation:
    """The multisine reference of the module docstring.

    Parameters
    ----------
    params : RobotParams, optional
        Nominal robot (default the built-in one): torque limit and model inverse.
    duration, dt : float
        Length and sample period, s.
    seed : int
        Seed of the phases.
    half_width : float
        Space limit: ``|x|, |y| <= half_width``, m.
    heading : float
        ``|theta| <= heading``, rad.
    vmax : float
        Speed limit, m/s.
    torque_margin : float
        Fraction of ``u_max`` the nominal torques may use (0-1].
    f_min, f_max : float
        Frequency band, Hz.
    """
    from omnihinf.control.allocation import inverse_dynamics
    from omnihinf.model.equations import OmniModel

    p = params if params is not None else RobotParams()
    for name, v in (("duration", duration), ("dt", dt), ("half_width", half_width)):
        as_positive(v, name)
    for name, v in (("heading", heading), ("vmax", vmax), ("f_min", f_min)):
        as_positive(v, name)
    if not 0 < torque_margin <= 1:
        raise ConfigError(f"torque_margin: must be in (0, 1], got {torque_margin:g}")
    k = np.arange(max(1, int(np.ceil(f_min * duration))), int(np.floor(f_max * duration)) + 1)
    if k.size < 6:
        raise ConfigError(
            f"duration: {duration:g} s holds {k.size} harmonics of 1/duration in "
            f"[{f_min:g}, {f_max:g}] Hz; need 6 (lengthen it or widen the band)"
        )
    rng = np.random.default_rng(seed)
    t = np.arange(int(round(duration / dt)) + 1) * dt
    ramp = min(2.0, duration / 10)
    taper = np.ones_like(t)
    a, b = t < ramp, t > duration - ramp
    taper[a] = 0.5 * (1 - np.cos(np.pi * t[a] / ramp))
    taper[b] = 0.5 * (1 - np.cos(np.pi * (duration - t[b]) / ramp))
    shape = np.zeros((t.size, 3))
    for j in range(3):
        kj = k[j::3]
        ph = rng.uniform(0, 2 * np.pi, kj.size)
        shape[:, j] = taper * (np.sin(2 * np.pi * np.outer(t, kj) / duration + ph) / kj).sum(1)
        shape[:, j] /= np.max(np.abs(shape[:, j]))
    amp = np.array([half_width, half_width, heading])
    model = OmniModel(p)
    for _ in range(60):
        pose = shape * amp
        vel = np.gradient(pose, dt, axis=0)
        acc = np.gradient(vel, dt, axis=0)
        x = np.column_stack([pose[:, 0], vel[:, 0], pose[:, 1], vel[:, 1], pose[:, 2], vel[:, 2]])
        u = inverse_dynamics(model, x, acc)
        peak = float(np.max(np.abs(u)))
        speed = float(np.max(np.hypot(vel[:, 0], vel[:, 1])))
        f = min(torque_margin * p.u_max / peak, vmax / speed, 1.0)
        if f > 0.995:
            break
        amp = amp * max(0.9 * f, 0.5) if f < 0.9 else amp * f
    else:  # pragma: no cover - the scaling converges in a few steps
        raise ConfigError("excitation: could not meet the torque and speed limits")
    return Excitation(t, pose, peak, speed, p.u_max)
