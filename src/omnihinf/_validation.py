"""One shared validator for arrays and scalars at the public boundary.

All public functions route user-supplied arrays through :func:`as_array` and scalars
through :func:`as_positive` / :func:`as_finite`, so every message has the same shape:
``<field>: <what is wrong>; <how to fix it>``.
"""

from __future__ import annotations

import math
from collections.abc import Sequence

import numpy as np

from omnihinf.errors import ConfigError


def as_array(value, name: str, shape: Sequence[int | None] | None = None) -> np.ndarray:
    """Return ``value`` as a finite float64 array of the given shape.

    Parameters
    ----------
    value : array_like
        The user's input.
    name : str
        Field name used in the error message.
    shape : sequence of int or None, optional
        Expected shape; ``None`` entries match any length.

    Raises
    ------
    ConfigError
        If the value is not numeric, has the wrong shape, or holds NaN/inf.
    """
    try:
        arr = np.asarray(value, dtype=float)
    except (TypeError, ValueError) as exc:
        raise ConfigError(f"{name}: not a numeric array ({exc}); pass numbers only") from None
    if shape is not None:
        ok = arr.ndim == len(shape) and all(s is None or s == n for s, n in zip(shape, arr.shape))
        if not ok:
            want = "(" + ", ".join("any" if s is None else str(s) for s in shape) + ")"
            raise ConfigError(f"{name}: expected shape {want}, got {arr.shape}")
    if not np.all(np.isfinite(arr)):
        bad = np.argwhere(~np.isfinite(arr))[0]
        raise ConfigError(
            f"{name}: contains NaN or infinity at index {tuple(int(i) for i in bad)}; "
            "pass finite values"
        )
    return arr


def as_finite(value, name: str) -> float:
    """Return ``value`` as a finite float or raise :class:`ConfigError`."""
    try:
        v = float(value)
    except (TypeError, ValueError):
        raise ConfigError(f"{name}: expected a number, got {value!r}") from None
    if not math.isfinite(v):
        raise ConfigError(f"{name}: must be finite, got {v}")
    return v


def as_positive(value, name: str, allow_zero: bool = False) -> float:
    """Return ``value`` as a finite float that is > 0 (or >= 0 with ``allow_zero``)."""
    v = as_finite(value, name)
    if v < 0 or (v == 0 and not allow_zero):
        need = ">= 0" if allow_zero else "> 0"
        raise ConfigError(f"{name}: must be {need}, got {v}")
    return v


def check_psd(Q: np.ndarray, name: str, strict: bool = False) -> np.ndarray:
    """Check that a square matrix is symmetric positive semi-definite (or definite)."""
    Q = as_array(Q, name)
    if Q.ndim != 2 or Q.shape[0] != Q.shape[1]:
        raise ConfigError(f"{name}: must be a square matrix, got shape {Q.shape}")
    scale = max(1.0, float(np.max(np.abs(Q))))
    if not np.allclose(Q, Q.T, atol=1e-12 * scale, rtol=0):
        raise ConfigError(f"{name}: must be symmetric; use (Q + Q.T) / 2")
    lam = np.linalg.eigvalsh(Q)
    tol = 1e-12 * scale
    if strict and lam.min() <= tol:
        raise ConfigError(f"{name}: must be positive definite, smallest eigenvalue {lam.min():.3g}")
    if lam.min() < -tol:
        raise ConfigError(
            f"{name}: must be positive semi-definite, smallest eigenvalue {lam.min():.3g}"
        )
    return Q
