"""The ``omnihinf`` command line (click + rich).

Contract (stable; scripts rely on it)::

    omnihinf simulate --path NAME|FILE.csv [--params FILE.toml] [--model rigid|paper]
                      [--plant rigid|paper|mujoco] [--duration S] [--dt S] [--seed N]
                      [--out DIR] [--plot] [--feedforward] [--controller-clip]
                      [--estimator none|hinf|ekf] [--noise POS_STD,HEADING_STD]
                      [--theta T] [--rho RHO] [--r-weight R] [--dropout P] [--outliers P]
                      [--nonfinite P] [--delay K] [--jitter S] [--fault wheelN-off@T]
                      [--fault-aware] [--limit-mode clip|heading] [--riccati-fail P]
                      [--every N] [--trajectory-format csv|parquet]
                      [--no-reference-check] [--reference-limits V,W,A,ALPHA] [--animate]
    omnihinf reproduce [--out DIR] [--seed N] [--plant rigid|mujoco] [--fresh] [--no-report]
    omnihinf report DIR [--out FILE.html]
    omnihinf animate TRAJECTORY.csv [--out run.gif|run.mp4] [--speed X] [--fps F] [--dpi D]

``--saturate``, ``--r`` and ``--saturation`` (the names before ``--controller-clip``,
``--r-weight`` and ``--limit-mode``) still work for one release, hidden, with a warning.

An error prints one line ``error: <message>`` on stderr and exits with code 2 (bad
input, :class:`~omnihinf.errors.ConfigError`), 3 (a simulation diverged or a numerical
step failed, :class:`~omnihinf.errors.SimulationError`) or 4 (a missing optional
dependency, :class:`~omnihinf.errors.DependencyNotInstalled`).
"""

from omnihinf.cli import embedded, run, studies, tools  # noqa: F401  (registers the commands)
from omnihinf.cli.app import main

__all__ = ["main"]
