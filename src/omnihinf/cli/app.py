"""The ``omnihinf`` command group and the helpers every command shares."""

from __future__ import annotations

import functools
import re
import sys
from typing import TYPE_CHECKING, cast

import click
from rich.console import Console
from rich.progress import BarColumn, Progress, TextColumn, TimeElapsedColumn, TimeRemainingColumn
from rich.table import Table

from omnihinf.cli.options import (
    deprecated_alias,
)
from omnihinf.errors import OmniHinfError
from omnihinf.sim.experiment import RunConfig

if TYPE_CHECKING:
    from omnihinf.model.equations import Form

console = Console(stderr=False)
err_console = Console(stderr=True)


def _fail(message: str, code: int = 2) -> None:
    err_console.print(f"error: {message}", markup=False, highlight=False, soft_wrap=True)
    sys.exit(code)


def exit_code(exc: OmniHinfError) -> int:
    """The exit status of a typed error (bad input 2, simulation 3, missing extra 4)."""
    return int(getattr(exc, "exit_code", 2))


_FIELD = re.compile(r"^([A-Za-z_][\w.]*)((?: [a-z]+)*)$")


def _flag_of(command: click.Command, field: str) -> str | None:
    """The flag (or ARGUMENT) of ``command`` for a library field name, or ``None``."""
    params = {p.name: p for p in command.params}
    for name in (field, field.rsplit(".", 1)[-1]):
        for key in (name, name + "_file"):  # --params: params_file, --out: out_file
            p = params.get(key)
            if isinstance(p, click.Option):
                longs = [o for o in p.opts if o.startswith("--")]
                return longs[0] if longs else p.opts[0]
            if isinstance(p, click.Argument):
                return p.human_readable_name
    return None


def flag_message(message: str, command: click.Command | None = None) -> str:
    """A library message ``field: ...`` with the field spelled as the command's flag.

    The library names fields (``dt: ...``, ``faults.delay: ...``, ``dropout, delay:
    ...``); the command line names the flags of the command that runs (``--dt: ...``).
    A field the command has no flag for stays as it is.
    """
    if command is None:
        ctx = click.get_current_context(silent=True)
        command = ctx.command if ctx is not None else None
    head, sep, rest = message.partition(":")
    if command is None or not sep or head.startswith("-"):
        return message
    parts = re.split(r"(, |/)", head)
    changed = False
    for i in range(0, len(parts), 2):
        m = _FIELD.match(parts[i])
        if m is None:
            return message
        flag = _flag_of(command, m.group(1))
        if flag is not None:
            parts[i], changed = flag + m.group(2), True
    return "".join(parts) + sep + rest if changed else message


def friendly_errors(fn):
    """Decorator: typed errors as one line on stderr and an exit code.

    Turn omnihinf's typed errors (and click's parameter errors raised in a command) into one
    line ``error: <message>`` on stderr, the library's leading field spelled as the command's
    flag (:func:`flag_message`), and the error type's exit code (:func:`exit_code`: bad input
    2, simulation 3, missing extra 4; click's usage errors 2).
    """

    @functools.wraps(fn)
    def wrapper(*args, **kwargs):
        try:
            return fn(*args, **kwargs)
        except OmniHinfError as exc:
            _fail(flag_message(str(exc)), exit_code(exc))
        except click.UsageError as exc:
            _fail(_one_line(exc))

    return wrapper


def stoppable(fn):
    """Ctrl-C (``SIGINT``) and ``SIGTERM`` stop a study command promptly.

    Its worker processes are stopped, the results already written are kept, one line on stderr and
    exit status ``128 + signal number`` (:mod:`omnihinf.runtime.workers`).
    """

    @functools.wraps(fn)
    def wrapper(*args, **kwargs):
        from omnihinf.runtime.workers import exit_status, remove_partial, stop_signals

        try:
            with stop_signals():
                return fn(*args, **kwargs)
        except KeyboardInterrupt as exc:
            out = kwargs.get("out")
            if out:
                remove_partial(out)
            where = f" in {out}/" if out else ""
            err_console.print(
                f"interrupted: the results already finished are kept{where}; "
                "run the same command again to resume",
                markup=False,
                highlight=False,
                soft_wrap=True,
            )
            sys.exit(exit_status(exc))

    return wrapper


def engine_options(fn):
    """``--workers N`` / ``--scheduler ADDRESS``: where a study's chunks run."""
    fn = click.option(
        "--scheduler",
        default=None,
        metavar="ADDRESS",
        help="Run the chunks on this Dask scheduler (tcp://host:8786; needs the 'dist' extra).",
    )(fn)
    return click.option(
        "--workers",
        type=int,
        default=None,
        help="Run the chunks on a local Dask cluster of N worker processes "
        "(started and stopped here; needs the 'dist' extra). Default: in "
        "this process.",
    )(fn)


def _flags(
    exc,
    names=(
        "out",
        "scheduler",
        "workers",
        "robots",
        "chunk",
        "samples",
        "grid",
        "lhs",
        "dt",
        "duration",
        "estimator",
        "spread",
    ),
):
    """The library's field name at the start of a message, as the CLI flag."""
    from omnihinf.errors import ConfigError

    msg = str(exc)
    for n in names:
        if msg.startswith(f"{n}:") or msg.startswith(f"{n}, "):
            return ConfigError("--" + msg)
    return exc


def _one_line(exc: click.ClickException) -> str:
    """click's message of a usage error, on one line (``--opt: message``)."""
    if isinstance(exc, click.NoSuchOption) and exc.ctx is not None and exc.possibilities:
        shown = {
            o for p in exc.ctx.command.params if not getattr(p, "hidden", False) for o in p.opts
        }  # never suggest a hidden deprecated alias
        exc.possibilities = [o for o in exc.possibilities if o in shown]  # type: ignore[misc]  # click marks it Final; the message reads it later
    msg = exc.format_message()  # keeps click's "Did you mean '--estimator'?"
    return " ".join(str(msg).split())


#: The command line of this invocation (recorded in ``metrics.json``).
INVOCATION: list[str] = []


class OneLineErrors(click.Group):
    """A click group whose usage errors are one line and exit code 2.

    A group whose usage errors (bad option values found while parsing) print one line ``error:
    <message>`` and exit with code 2, like :func:`friendly_errors`.
    """

    def main(self, *args, **kwargs):  # noqa: D102 - click's entry point
        argv = args[0] if args else kwargs.get("args")
        INVOCATION[:] = ["omnihinf"] + list(sys.argv[1:] if argv is None else argv)
        if not kwargs.get("standalone_mode", True):
            return super().main(*args, **kwargs)
        kwargs["standalone_mode"] = False
        try:
            rv = super().main(*args, **kwargs)
        except click.UsageError as exc:
            _fail(_one_line(exc))
        except OmniHinfError as exc:  # raised while parsing (an option's callback)
            _fail(str(exc), exit_code(exc))
        except click.ClickException as exc:
            err_console.print(
                f"error: {_one_line(exc)}", markup=False, highlight=False, soft_wrap=True
            )
            sys.exit(exc.exit_code)
        except click.Abort:
            err_console.print("aborted", markup=False, highlight=False)
            sys.exit(1)
        sys.exit(rv if isinstance(rv, int) else 0)


def make_progress() -> Progress:
    """The progress bar of the study commands (description, bar, M of N, elapsed time)."""
    return Progress(
        TextColumn("[bold]{task.description}"),
        BarColumn(),
        TextColumn("{task.percentage:>3.0f}%"),
        TimeElapsedColumn(),
        TimeRemainingColumn(),
        console=err_console,
        transient=False,
    )


def metrics_table(rows: dict[str, dict], title: str) -> Table:
    """A rich table of per-case metrics (one row per case of ``rows``) titled ``title``."""
    tab = Table(title=title)
    for col in (
        "case",
        "RMSE x (m)",
        "RMSE y (m)",
        "RMSE theta (rad)",
        "energy (N^2 m^2 s)",
        "peak |u| (N m)",
        "step median (us)",
    ):
        tab.add_column(col, justify="right")
    for name, m in rows.items():
        tab.add_row(
            name,
            f"{m['rmse']['x1']:.2e}",
            f"{m['rmse']['x3']:.2e}",
            f"{m['rmse']['x5']:.2e}",
            f"{m['energy']:.3g}",
            f"{m['peak_torque']:.3g}",
            f"{m['step_time_us']['median']:.0f}",
        )
    return tab


def _parse_noise(text: str | None) -> tuple[float, float] | None:
    """``"POS_STD,HEADING_STD"`` (m, rad) -> tuple; ``None`` stays ``None``."""
    if text is None:
        return None
    parts = [p.strip() for p in str(text).split(",")]
    try:
        vals = tuple(float(p) for p in parts)
    except ValueError:
        vals = ()
    if len(vals) != 2 or not all(v >= 0 and v == v and v != float("inf") for v in vals):
        raise click.BadParameter(
            f"{text!r}: expected two numbers >= 0, POS_STD,HEADING_STD "
            "in m and rad, e.g. 0.002,0.002",
            param_hint="--noise",
        )
    return vals


def _precheck(cfg: RunConfig) -> None:
    """Raise the configuration's errors before any output (weights, filter, faults)."""
    from omnihinf.control.hinf import check_rho
    from omnihinf.model.equations import OmniModel
    from omnihinf.sim.experiment import build_estimator
    from omnihinf.sim.faults import check_faults

    if cfg.weights is not None:
        check_rho(OmniModel(cfg.params, cast("Form", cfg.model)), cfg.weights)
    _, est = build_estimator(cfg)
    if cfg.faults is not None:
        check_faults(cfg.faults, cfg.dt, est is not None)


def fault_options(fn):
    """The fault options shared by ``simulate``, ``reproduce`` and ``compare``."""
    opts = [
        click.option(
            "--dropout",
            type=float,
            default=0.0,
            show_default=True,
            help="Fault: fraction of measurements missing (predict-only steps).",
        ),
        click.option(
            "--outliers",
            type=float,
            default=0.0,
            show_default=True,
            help="Fault: fraction of measurements with a gross error (gated).",
        ),
        click.option(
            "--nonfinite",
            type=float,
            default=0.0,
            show_default=True,
            help="Fault: fraction of measurements with a NaN/inf component.",
        ),
        click.option(
            "--delay",
            type=int,
            default=0,
            show_default=True,
            help="Fault: measurement delay, samples.",
        ),
        click.option(
            "--jitter",
            type=float,
            default=0.0,
            show_default=True,
            help="Fault: sampling-instant jitter half-width, s (< dt/2).",
        ),
        click.option(
            "--fault",
            "wheel_faults",
            multiple=True,
            metavar="wheelN-off@T",
            help="Fault: wheel N delivers no torque from T s on.",
        ),
        click.option(
            "--fault-aware",
            is_flag=True,
            help="Tell the controller about the failed wheel (re-allocates to three).",
        ),
        click.option(
            "--limit-mode",
            "saturation",
            type=click.Choice(["clip", "heading"]),
            default="clip",
            show_default=True,
            help="How the actuator limit acts: "
            "clip each wheel, or scale the translation first to keep heading "
            "control.",
        ),
        click.option(
            "--riccati-fail",
            type=float,
            default=0.0,
            show_default=True,
            help="Fault: fraction of steps whose Riccati solve fails (last good gain).",
        ),
    ]
    fn = deprecated_alias(
        "--saturation",
        "--limit-mode",
        "saturation",
        type=click.Choice(["clip", "heading"]),
        default="clip",
    )(fn)
    for opt in reversed(opts):
        fn = opt(fn)
    return fn


def faults_from_options(
    dropout=0.0,
    outliers=0.0,
    nonfinite=0.0,
    delay=0,
    jitter=0.0,
    wheel_faults=(),
    fault_aware=False,
    saturation="clip",
    riccati_fail=0.0,
):
    """A :class:`~omnihinf.sim.faults.FaultConfig` from the CLI options (``None``: no fault)."""
    from omnihinf.sim.faults import FaultConfig

    faults = FaultConfig(
        dropout=dropout,
        outliers=outliers,
        nonfinite=nonfinite,
        delay=delay,
        jitter=jitter,
        wheel_faults=tuple(wheel_faults),
        fault_aware=fault_aware,
        saturation=saturation,
        riccati_fail=riccati_fail,
    )
    return None if faults == FaultConfig() else faults


@click.group(cls=OneLineErrors)
@click.version_option(package_name="omnihinf")
def main() -> None:
    """Nonlinear H-infinity control of four-wheel omnidirectional robots."""
