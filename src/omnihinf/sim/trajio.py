"""Compact ``trajectory.csv`` (and optional Parquet) output of a run.

Format
------
Header ``t,x1..x6,xd1..xd6,xhat1..xhat6,u1..u4`` (:attr:`SimResult.HEADER`), one row
per logged control step. Every value is written with :data:`FLOAT_FORMAT` (``%.9g``:
9 significant digits, a relative rounding error of at most ``5e-9``): positions of a
few metres keep ~10 nm, torques of 1e-2 N m keep ~1e-10 N m. Metrics recomputed from
the file agree with the run's ``metrics.json`` to about ``1e-11`` relative for the energy
and ``3e-5`` relative for a tracking RMSE of 1e-4 m (it is a small difference of two
columns of metres: 10 nm of rounding in 100 um of error), i.e. to the 3 digits the
tables print. 17 significant digits (``repr``) would round-trip every bit and make the
file about 1.9x as large (20 s at 1 ms: 9.1 MB instead of 4.9 MB).

``every = N`` keeps rows ``0, N, 2N, ...`` (decimation for plotting or long runs; the
metrics are always computed from every step). Parquet (``.parquet``) needs ``pyarrow``
and stores float64 columns losslessly.
"""

from __future__ import annotations

import io
from pathlib import Path

import numpy as np

from omnihinf.errors import ConfigError, DependencyNotInstalled, require  # noqa: F401

#: ``printf`` format of every value in ``trajectory.csv``.
FLOAT_FORMAT = "%.9g"
#: Output formats of :func:`write_trajectory`.
FORMATS = ("csv", "parquet")


def _table(res, every: int) -> np.ndarray:
    every = int(every)
    if every < 1:
        raise ConfigError(f"every: must be a whole number >= 1, got {every}")
    return res.table()[::every]


def trajectory_csv(res, every: int = 1) -> str:
    """The text of ``trajectory.csv`` (module docstring) of a ``SimResult``."""
    buf = io.StringIO()
    np.savetxt(
        buf,
        _table(res, every),
        fmt=FLOAT_FORMAT,
        delimiter=",",
        header=",".join(res.HEADER),
        comments="",
    )
    return buf.getvalue()


def _format_of(path: Path, fmt: str | None) -> str:
    if fmt is None:
        fmt = "parquet" if path.suffix.lower() == ".parquet" else "csv"
    if fmt not in FORMATS:
        raise ConfigError(f"format: unknown trajectory format {fmt!r}; use csv or parquet")
    return fmt


def write_trajectory(res, path: str | Path, every: int = 1, fmt: str | None = None) -> Path:
    """Write a run's log atomically; returns the path written.

    Parameters
    ----------
    res : omnihinf.sim.simulate.SimResult
    path : path
        Target file.
    every : int
        Keep every ``every``-th row (1: all).
    fmt : {"csv", "parquet"}, optional
        Default: from the suffix (``.parquet``), else CSV.

    Raises
    ------
    DependencyNotInstalled
        Parquet without ``pyarrow``.
    """
    from omnihinf.io import atomic_output, atomic_write_text

    path = Path(path)
    fmt = _format_of(path, fmt)
    if fmt == "csv":
        atomic_write_text(path, trajectory_csv(res, every))
        return path
    pa = require("pyarrow", "dist", "Parquet output")
    pq = require("pyarrow.parquet", "dist", "Parquet output")
    tab = _table(res, every)
    table = pa.table({name: tab[:, j] for j, name in enumerate(res.HEADER)})
    with atomic_output(path) as tmp:
        pq.write_table(table, tmp)
    return path
