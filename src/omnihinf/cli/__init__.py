"""The ``omnihinf`` command line (click + rich).

Contract (stable; scripts rely on it)::

    omnihinf simulate --path NAME|FILE.csv [--params FILE.toml] [--model rigid|paper]
                      [--plant rigid|paper|mujoco] [--duration S] [--dt S] [--seed N]
                      [--out DIR] [--plot] [--feedforward] [--controller-clip]
                      [--estimator none|hinf|ekf] [--noise POS_STD,HEADING_STD]
                      [--theta T] [--rho RHO] [--r-weight R] [--dropout P] [--outliers P]
                      [--nonfinite P] [--delay K] [--jitter S] [--fault wheelN-off@T]
                      [--fault-aware] [--limit-mode clip|heading] [--riccati-fail P]
                      [--measurement-delay S] [--actuator-lag S] [--actuator-delay S]
                      [--assumed-actuator-lag S] [--assumed-actuator-delay S]
                      [--lag-mismatch] [--no-delay-compensation]
                      [--every N] [--trajectory-format csv|parquet]
                      [--no-reference-check] [--reference-limits V,W,A,ALPHA] [--animate]
                      [--bag] [--bag-epoch S]
    omnihinf reproduce [--out DIR] [--seed N] [--plant rigid|mujoco] [--fresh] [--no-report]
    omnihinf report DIR|BAG [--out FILE.html]
    omnihinf animate TRAJECTORY.csv|BAG [--out run.gif|run.mp4] [--speed X] [--fps F] [--dpi D]
    omnihinf ros export RUN_DIR [--out BAG] [--epoch S]
    omnihinf ros import BAG --out RUN_DIR [--odom-topic T] [--joint-topic T] [--joints A,B,C,D]
    omnihinf ros node (--path P | --waypoints R) [--params FILE.toml] [--dt S]
                      [--output effort|wheel-velocity|twist] [--duration S] [--out DIR]
                      [--odom-timeout S] [--use-twist] [--domain-id N] [--loopback]
    omnihinf ros robot [--params FILE.toml] [--plant rigid|mujoco]
                       [--input effort|wheel-velocity|twist] [--odom-latency S] [--rate HZ]

``--saturate``, ``--r`` and ``--saturation`` (the names before ``--controller-clip``,
``--r-weight`` and ``--limit-mode``) still work for one release, hidden, with a warning.

An error prints one line ``error: <message>`` on stderr and exits with code 2 (bad
input, :class:`~omnihinf.errors.ConfigError`), 3 (a simulation diverged or a numerical
step failed, :class:`~omnihinf.errors.SimulationError`) or 4 (a missing optional
dependency, :class:`~omnihinf.errors.DependencyNotInstalled`).
"""

import click

from omnihinf.cli import embedded, ros, run, studies, sweep, tools
from omnihinf.cli.app import main

#: Every command of the ``omnihinf`` group: name -> the click command (its module holds it).
COMMANDS: dict[str, click.Command] = {
    "simulate": run.simulate,
    "plan": run.plan,
    "reproduce": studies.reproduce,
    "compare": studies.compare,
    "montecarlo": sweep.montecarlo,
    "sweep": sweep.sweep,
    "report": tools.report,
    "animate": tools.animate,
    "codegen": tools.codegen,
    "bench": tools.bench,
    "identify": tools.identify,
    "excite": tools.excite,
    "certify": tools.certify,
    "pil": embedded.pil,
    "ros": ros.ros,
}

for _name, _command in COMMANDS.items():
    main.add_command(_command, _name)

__all__ = ["COMMANDS", "main"]
