"""Angle helpers: every difference of angles in omnihinf goes through :func:`wrap`."""

from __future__ import annotations

import numpy as np


def wrap(a):
    """Wrap angles to the half-open interval (-pi, pi] (rad)."""
    a = np.asarray(a, dtype=float)
    w = np.mod(a + np.pi, 2.0 * np.pi) - np.pi
    # mod maps +pi to -pi; the interval is (-pi, pi]
    return np.where(w <= -np.pi, w + 2.0 * np.pi, w)


def state_error(x, x_ref):
    """Tracking error ``e = x - x_ref`` with the heading component (x5) wrapped."""
    e = np.asarray(x, dtype=float) - np.asarray(x_ref, dtype=float)
    e[..., 4] = wrap(e[..., 4])
    return e
