"""Command-line side of route planning.

The options ``plan`` and ``simulate --waypoints`` share, and what ``omnihinf plan`` writes
(part of the CLI; the library does not import it).
"""

from __future__ import annotations

import functools
from pathlib import Path

import click

from omnihinf.errors import ConfigError

#: library field -> command-line flag, for the one-line messages
_FLAGS = {
    "waypoints": "--waypoints",
    "vmax": "--vmax",
    "wmax": "--wmax",
    "amax": "--amax",
    "alphamax": "--alphamax",
    "torque_margin": "--torque-margin",
    "heading": "--heading",
    "dt": "--sample-dt",
}


def plan_options(fn):
    """The limit and heading options of ``plan`` and ``simulate --waypoints``."""
    opts = [
        click.option(
            "--vmax",
            type=float,
            default=1.0,
            show_default=True,
            help="Translational speed limit, m/s.",
        ),
        click.option(
            "--amax",
            type=float,
            default=None,
            help="Translational acceleration limit, m/s^2 (default: torques only).",
        ),
        click.option(
            "--wmax", type=float, default=2.0, show_default=True, help="Yaw-rate limit, rad/s."
        ),
        click.option(
            "--alphamax",
            type=float,
            default=None,
            help="Yaw-acceleration limit, rad/s^2 (default: torques only).",
        ),
        click.option(
            "--torque-margin",
            "torque_margin",
            type=float,
            default=0.8,
            show_default=True,
            help="Fraction of u_max each motor may use in the "
            "plan (the rest is the controller's headroom).",
        ),
        click.option(
            "--heading",
            type=click.Choice(["tangent", "given", "fixed"]),
            default=None,
            help="Heading along the route: the path tangent, the "
            "route's theta column, or the first heading held (default: given with a "
            "theta column, else tangent).",
        ),
    ]
    for opt in reversed(opts):
        fn = opt(fn)
    return fn


def flag_message(exc: ConfigError) -> ConfigError:
    """The library's ``field: message`` with the field spelled as its flag."""
    msg = str(exc)
    field, sep, rest = msg.partition(":")
    if sep and field in _FLAGS:
        return ConfigError(f"{_FLAGS[field]}:{rest}")
    return exc


def with_flags(fn):
    """Re-raise the library's ConfigErrors with flag names."""

    @functools.wraps(fn)
    def wrapper(*args, **kwargs):
        try:
            return fn(*args, **kwargs)
        except ConfigError as exc:
            raise flag_message(exc) from None

    return wrapper


@with_flags
def plan_from_options(
    waypoints, params, vmax=1.0, amax=None, wmax=2.0, alphamax=None, torque_margin=0.8, heading=None
):
    """:func:`omnihinf.planning.plan.plan` of a route file and the CLI's options."""
    from omnihinf.planning.plan import plan

    return plan(
        Path(waypoints),
        params,
        vmax=vmax,
        wmax=wmax,
        amax=amax,
        alphamax=alphamax,
        torque_margin=torque_margin,
        heading=heading,
        name=Path(waypoints).stem,
    )


@with_flags
def write_plan(pl, out: str | Path, sample_dt: float = 0.005, figure: bool = True) -> dict:
    """Write the ``t,x,y,theta`` CSV, ``<stem>.plan.json`` and ``<stem>.png``.

    Returns the summary.
    """
    from omnihinf.io import atomic_write_json
    from omnihinf.planning.result import plot_plan

    out = Path(out)
    pl.to_csv(out, dt=sample_dt)
    summary = pl.summary()
    atomic_write_json(out.with_suffix(".plan.json"), summary)
    if figure:
        plot_plan(pl, out.with_suffix(".png"))
    return summary
