"""Options and records shared by the ``omnihinf`` commands (used by :mod:`omnihinf.cli`).

* :func:`deprecated_alias`: keep an old option name for one release, hidden, with a
  warning on stderr.
* :func:`reference_options` / :func:`check_reference_option`: the reference plausibility
  check of :mod:`omnihinf.sim.refcheck` with ``--no-reference-check`` and
  ``--reference-limits``.
* :func:`run_record`: what ``metrics.json`` records about a run beyond its metrics.
* :func:`start_warning`: the warning for a reference that does not start at rest.
* :func:`design_option`: ``--design`` of the H-infinity controller;
  :func:`detuning_warning`: the warning when the continuous design's tuning slows down.
* :func:`params_option`, :func:`model_option`, :func:`plant_option`, :func:`dt_option`,
  :func:`duration_option`, :func:`seed_option`, :func:`out_option`, :func:`out_file_option`,
  :func:`estimator_option`, :func:`no_report_option`: the options several commands
  share; :func:`load_params` and :func:`file_weights` read ``--params``.
"""

from __future__ import annotations

import functools
import shlex
import sys
from collections.abc import Callable, Sequence
from typing import TYPE_CHECKING, Any

import click

from omnihinf.errors import ConfigError

if TYPE_CHECKING:
    from omnihinf.control.tuning import HInfWeights
    from omnihinf.model.params import RobotParams

#: A decorator that adds an option to a command.
OptionDecorator = Callable[[Callable[..., Any]], Callable[..., Any]]

SEED_HELP = (
    "Seed of every random draw (sensor noise, faults, disturbances); the same seed "
    "gives the same numbers."
)
PARAMS_HELP = "TOML file with robot parameters (keys M, J, r, d, I, Bv, ...)."
NO_REPORT_HELP = "Skip report.html (the interactive HTML report; needs the 'report' extra)."


def params_option(help: str = PARAMS_HELP) -> OptionDecorator:
    """``--params`` (a robot TOML file, the parameter ``params_file``)."""
    return click.option(
        "--params", "params_file", type=click.Path(dir_okay=False), default=None, help=help
    )


def model_option() -> OptionDecorator:
    """``--model``: the controller's internal model form (``rigid`` or ``paper``)."""
    return click.option(
        "--model",
        type=click.Choice(["rigid", "paper"]),
        default="rigid",
        show_default=True,
        help="Controller's internal model form.",
    )


def plant_option(choices: Sequence[str], help: str) -> OptionDecorator:
    """``--plant`` with the given choices (default ``rigid``)."""
    return click.option(
        "--plant", type=click.Choice(list(choices)), default="rigid", show_default=True, help=help
    )


def dt_option(default: float = 1e-3) -> OptionDecorator:
    """``--dt``: the control period in s."""
    return click.option(
        "--dt", type=float, default=default, show_default=True, help="Control period, s."
    )


def duration_option(help: str = "Run length, s.") -> OptionDecorator:
    """``--duration`` in s (default ``None``: the reference's own duration)."""
    return click.option("--duration", type=float, default=None, help=help)


def seed_option(help: str | None = SEED_HELP) -> OptionDecorator:
    """``--seed`` (default 0)."""
    return click.option("--seed", type=int, default=0, show_default=True, help=help)


def out_option(
    default: str | None = None, help: str | None = None, required: bool = False
) -> OptionDecorator:
    """``--out``: the output folder (the default shown where there is one)."""
    return click.option(
        "--out",
        type=click.Path(file_okay=False),
        default=default,
        required=required,
        show_default=default is not None,
        help=help,
    )


def out_file_option(help: str) -> OptionDecorator:
    """``--out``: an output file (the parameter ``out_file``, default ``None``)."""
    return click.option(
        "--out", "out_file", type=click.Path(dir_okay=False), default=None, help=help
    )


def estimator_option(choices: Sequence[str], default: str, help: str) -> OptionDecorator:
    """``--estimator`` with the given choices."""
    return click.option(
        "--estimator",
        type=click.Choice(list(choices)),
        default=default,
        show_default=True,
        help=help,
    )


def no_report_option() -> OptionDecorator:
    """``--no-report``: skip the HTML report of a study."""
    return click.option("--no-report", is_flag=True, help=NO_REPORT_HELP)


def plant_params_option() -> OptionDecorator:
    """``--plant-params``: the plant's robot TOML (the parameter ``plant_params_file``)."""
    return click.option(
        "--plant-params",
        "plant_params_file",
        type=click.Path(dir_okay=False),
        default=None,
        help="Robot TOML of the plant (default: the --params robot): the controller and "
        "filter are built on --params, the plant on this one (model mismatch).",
    )


DESIGN_HELP = (
    "H-infinity controller design: 'discrete' solves the game sampled over --dt (exact "
    "zero-order hold, discrete-time Riccati equation); 'continuous' is the paper's "
    "continuous-time law held for one period."
)


def design_option(help: str = DESIGN_HELP) -> OptionDecorator:
    """``--design``: the H-infinity controller's design (``discrete`` or ``continuous``)."""
    from omnihinf.control.sampled import DEFAULT_DESIGN, DESIGNS

    return click.option(
        "--design",
        type=click.Choice(list(DESIGNS)),
        default=DEFAULT_DESIGN,
        show_default=True,
        help=help,
    )


def detuning_warning(params: RobotParams, dt: float, design: str, weights=None) -> str | None:
    """The warning for the continuous design's default tuning slowed down by ``dt``.

    ``None`` for the discrete design, user weights, or a ``dt`` at which the continuous
    rule keeps its full bandwidth.
    """
    from omnihinf.control.tuning import OMEGA_CAP, target_bandwidth

    if design != "continuous" or weights is not None:
        return None
    w = target_bandwidth(dt, design="continuous")
    if w >= OMEGA_CAP:
        return None
    full = target_bandwidth(dt, design="discrete")
    return (
        f"at --dt {dt:g} the continuous design's default tuning slows the loop to "
        f"omega_c = {w:.3g} rad/s (of {OMEGA_CAP:g}); --design discrete keeps "
        f"{full:.3g} rad/s"
    )


def load_params(params_file: str | None) -> RobotParams:
    """The robot of ``--params`` (the built-in robot without one)."""
    from omnihinf.model.params import RobotParams

    return RobotParams.from_toml(params_file) if params_file else RobotParams()


def file_weights(
    params: RobotParams,
    params_file: str | None,
    dt: float,
    model: str,
    r: float | None = None,
    rho: float | None = None,
    design: str | None = None,
) -> HInfWeights | None:
    """The controller weights of ``--params``' ``[controller]`` table, ``r`` and ``rho`` first.

    ``None`` where nothing is given (the tuned weights).
    """
    from omnihinf.control.tuning import controller_table, user_weights

    table = controller_table(params_file) if params_file else {}
    return user_weights(
        params,
        dt,
        model,
        Q=table.get("Q"),
        r=r if r is not None else table.get("r"),
        rho=rho if rho is not None else table.get("rho"),
        **({} if design is None else {"design": design}),
    )


def warn(message: str) -> None:
    """One line ``warning: <message>`` on stderr."""
    click.echo(f"warning: {message}", err=True)


def deprecated_alias(
    old: str, new: str, dest: str, *, is_flag: bool = False, type=None, default=None
):
    """Decorator: a hidden, deprecated alias ``old`` of the option ``new``.

    Decorator: a hidden option ``old`` that sets the command's parameter ``dest`` (the option
    ``new``) with a deprecation warning; giving both with different values is an error. Put it below
    the ``click.option`` of ``new`` and above the function.
    """
    alias = "_deprecated_" + old.lstrip("-").replace("-", "_")

    def deco(fn):
        @functools.wraps(fn)
        def wrapper(*args, **kwargs):
            value = kwargs.pop(alias, None)
            given = value if not is_flag else (value or None)
            if given is not None:
                warn(f"{old} is deprecated and will be removed in the next release; use {new}")
                current = kwargs.get(dest, default)
                if current not in (default, given):
                    raise click.UsageError(
                        f"{old}: a deprecated alias of {new}, given with a "
                        f"different value; give {new} only"
                    )
                kwargs[dest] = given
            return fn(*args, **kwargs)

        opt = click.option(
            old,
            alias,
            is_flag=is_flag,
            default=None if not is_flag else False,
            type=None if is_flag else type,
            hidden=True,
            help=f"Deprecated alias of {new}.",
        )
        return opt(wrapper)

    return deco


def reference_options(fn):
    """``--no-reference-check`` and ``--reference-limits`` (:mod:`omnihinf.sim.refcheck`)."""
    fn = click.option(
        "--reference-limits",
        "reference_limits",
        default=None,
        metavar="SPEED,YAW_RATE,ACCEL,YAW_ACCEL",
        help="Plausibility bounds of the reference in m/s, rad/s, m/s^2, "
        "rad/s^2 (empty fields keep the defaults: 5 m/s, 2 pi rad/s, 3x the "
        "robot's torque-limited accelerations).",
    )(fn)
    fn = click.option(
        "--no-reference-check",
        "no_reference_check",
        is_flag=True,
        help="Run references beyond the plausibility bounds too.",
    )(fn)
    return fn


def check_reference_option(ref, params, no_check: bool, limits: str | None) -> None:
    """Run :func:`omnihinf.sim.refcheck.check_reference` as the CLI options say.

    The error names the flags that override it.
    """
    from omnihinf.sim.refcheck import (
        ImplausibleRobotError,
        ReferenceBounds,
        ReferenceError,
        check_reference,
    )

    if no_check:
        return
    try:
        bounds = ReferenceBounds.parse(limits, params) if limits else None
    except ConfigError as exc:
        raise ConfigError(f"--reference-limits: {exc}") from None
    try:
        check_reference(ref, params, bounds)
    except ImplausibleRobotError as exc:
        raise ConfigError(f"--params: {exc}") from None
    except ReferenceError as exc:
        raise ConfigError(
            f"--path: {exc}; if it is meant, raise --reference-limits or add --no-reference-check"
        ) from None


def start_warning(ref, res, u_max: float) -> str | None:
    """The warning for a run that does not start at rest on the robot's pose.

    The warning for a run whose reference does not start at rest on the robot's pose, with the peak
    commanded torque of the first second against the rest of the run.
    """
    from omnihinf.sim.refcheck import START_WINDOW, start_cost, start_mismatch

    what = start_mismatch(ref)
    if what is None:
        return None
    p0, p1 = start_cost(res)
    rest = f", against {p1:.3g} N m afterwards" if p1 == p1 else ""
    return (
        f"the reference does not start at rest on the robot's pose ({what}); the start "
        f"cost a peak torque of {p0:.3g} N m ({100 * p0 / u_max:.0f} % of u_max) in the "
        f"first {START_WINDOW:g} s{rest}"
    )


def run_record(cfg, res, argv=None) -> dict:
    """What ``metrics.json`` records about the run besides its metrics.

    The robot (and plant) parameters, the tuning the controller used, the package version and code
    hash, and the command line.
    """
    from omnihinf.provenance import code_stamp

    info = res.info
    rec = {"robot": cfg.params.as_dict()}
    if cfg.plant_params is not None:
        rec["plant_robot"] = cfg.plant_params.as_dict()
    rec["tuning"] = {
        "Q": info.get("Q"),
        "r_weight": info.get("r_weight"),
        "rho": info.get("rho"),
        "rho_min": info.get("rho_min"),
        "omega_c": info.get("omega_c"),
    }
    stamp = code_stamp()
    rec["omnihinf_version"] = stamp["version"]
    rec["code_hash"] = stamp["code_hash"]
    args = list(sys.argv if argv is None else argv)
    rec["command_line"] = " ".join(shlex.quote(a) for a in ["omnihinf"] + args[1:])
    return rec


def bag_options(fn):
    """``--bag`` / ``--bag-epoch``: also write the run as a ROS 2 bag (``OUT/bag``)."""
    fn = click.option(
        "--bag-epoch",
        type=float,
        default=0.0,
        show_default=True,
        help="Stamp of the run's t = 0 in the bag, s (e.g. a Unix time).",
    )(fn)
    return click.option(
        "--bag",
        is_flag=True,
        help="Also write OUT/bag: a ROS 2 bag (MCAP) of the run (needs --out and the "
        "'ros' extra; see 'omnihinf ros').",
    )(fn)
