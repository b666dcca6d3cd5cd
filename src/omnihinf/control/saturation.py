"""Heading-first torque saturation: keep the yaw torque, then the translation."""

from __future__ import annotations

import math

import numpy as np

#: Orthonormal basis of the wheel torques: longitudinal, lateral, yaw, internal.
_B_LON = np.array([0.0, -1.0, 0.0, 1.0]) / math.sqrt(2.0)
_B_LAT = np.array([1.0, 0.0, -1.0, 0.0]) / math.sqrt(2.0)
_B_YAW = np.full(4, 0.5)


def saturate_heading(u, limit: float) -> np.ndarray:
    """Bring ``|u_i| <= limit`` keeping the yaw torque first, then the translation.

    ``u`` is split into its yaw part ``a 1`` (``a = mean(u)``), its translational part
    ``t`` (wheels 1, 3 against each other: lateral; 2, 4: longitudinal) and its internal
    part ``n [1, -1, 1, -1]`` (wheels fighting each other: no force, no torque). The yaw
    part is kept (if it alone exceeds the limit, it is scaled to the limit and the rest
    dropped); the internal part is then chosen freely to make room, and the translation
    is scaled by the largest ``s`` in [0, 1] that fits, so the direction of the force is
    kept. A command that fits with some internal part is realised exactly (its body
    wrench unchanged), one within the limit is returned unchanged.
    """
    u = np.asarray(u, dtype=float)
    if np.all(np.abs(u) <= limit):
        return u.copy()
    a = float(u.mean())
    if abs(a) >= limit:
        return np.full(4, math.copysign(limit, a))
    null = np.array([1.0, -1.0, 1.0, -1.0])
    n0 = float(u @ null) / 4.0
    t = u - a - n0 * null

    # wheel i carries a + sign_i n + s t_i; the largest feasible s for a given n (plain
    # floats: the search below calls this some 200 times per saturated step)
    signs = (1.0, -1.0, 1.0, -1.0)
    tabs = [abs(float(ti)) for ti in t]

    def s_of(n: float) -> float:
        best = math.inf
        for sg, ta in zip(signs, tabs):
            v = abs(a + n * sg)
            if v > limit:
                return -1.0
            if ta > 0:
                best = min(best, (limit - v) / ta)
        return best

    w = limit - abs(a)  # |a +- n| <= limit on this interval, where s_of is concave
    lo, hi = -w, w  # golden-section search for the largest s
    g = 0.5 * (math.sqrt(5.0) - 1.0)
    for _ in range(60):
        m1, m2 = hi - g * (hi - lo), lo + g * (hi - lo)
        if s_of(m1) < s_of(m2):
            lo = m1
        else:
            hi = m2
    n_best = 0.5 * (lo + hi)
    s_best = s_of(n_best)
    if s_best >= 1.0:  # feasible exactly: the internal part closest to the commanded one
        n0 = min(max(n0, -w), w)
        lo, hi = n0, n_best
        if s_of(n0) < 1.0:
            for _ in range(60):
                mid = 0.5 * (lo + hi)
                if s_of(mid) >= 1.0:
                    hi = mid
                else:
                    lo = mid
        else:
            hi = n0
        return np.clip(a + hi * null + t, -limit, limit)
    return np.clip(a + n_best * null + max(s_best, 0.0) * t, -limit, limit)
