"""The latency options of ``simulate``, ``compare`` and ``sweep`` (:mod:`omnihinf.sim.latency`)."""

from __future__ import annotations

import click

#: Keyword names the options add to a command.
LATENCY_KEYS = (
    "measurement_delay",
    "actuator_lag",
    "actuator_delay",
    "assumed_actuator_lag",
    "assumed_actuator_delay",
    "mismatch",
    "no_delay_compensation",
)


def latency_options(fn):
    """Add ``--measurement-delay``, ``--actuator-lag``, ``--actuator-delay`` and friends."""
    opts = [
        click.option(
            "--measurement-delay",
            type=float,
            default=0.0,
            show_default=True,
            help="Plant: age of every measurement, s (any value; compensated unless "
            "--no-delay-compensation).",
        ),
        click.option(
            "--actuator-lag",
            type=float,
            default=0.0,
            show_default=True,
            help="Plant: time constant of the first-order drive lag, s.",
        ),
        click.option(
            "--actuator-delay",
            type=float,
            default=0.0,
            show_default=True,
            help="Plant: dead time from command to drive, s.",
        ),
        click.option(
            "--assumed-actuator-lag",
            type=float,
            default=None,
            help="Drive lag the compensation assumes, s (default: --actuator-lag).",
        ),
        click.option(
            "--assumed-actuator-delay",
            type=float,
            default=None,
            help="Dead time the compensation assumes, s (default: --actuator-delay).",
        ),
        click.option(
            "--lag-mismatch",
            "mismatch",
            is_flag=True,
            help="Allow an assumed lag the plant does not have (a study of a wrong assumption).",
        ),
        click.option(
            "--no-delay-compensation",
            is_flag=True,
            help="Run the plain law on the late plant: measurements taken as current, "
            "no prediction.",
        ),
    ]
    for opt in reversed(opts):
        fn = opt(fn)
    return fn


def pop_latency(kw: dict) -> dict:
    """Take the latency options out of a command's keywords."""
    return {k: kw.pop(k) for k in LATENCY_KEYS if k in kw}


def latency_from_options(vals: dict, faults):
    """``(latency, faults)`` from the options of :func:`pop_latency` and the faults.

    ``--jitter`` moves from the faults to the latency when a latency option is given, so
    that the run stays in the compiled loop. ``latency`` is ``None`` when nothing is set.
    """
    from dataclasses import replace

    from omnihinf.sim.latency import LatencyConfig

    vals = dict(vals)
    compensate = not vals.pop("no_delay_compensation", False)
    if not any(v for k, v in vals.items()):
        return None, faults
    jitter = 0.0
    if faults is not None and faults.jitter:
        jitter = faults.jitter
        faults = replace(faults, jitter=0.0)
        from omnihinf.sim.faults import FaultConfig

        if faults == FaultConfig():
            faults = None
    lat = LatencyConfig(jitter=jitter, compensate=compensate, **vals)
    return lat, faults
