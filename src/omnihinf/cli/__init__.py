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

Bad input prints one line ``error: <message>`` on stderr and exits with code 2.
"""

from __future__ import annotations

import functools
import sys
from pathlib import Path

import click
from rich.console import Console
from rich.progress import BarColumn, Progress, TextColumn, TimeElapsedColumn, TimeRemainingColumn
from rich.table import Table

from omnihinf.cli.options import (
    check_reference_option,
    deprecated_alias,
    reference_options,
    start_warning,
    warn,
)
from omnihinf.cli.plan import plan_from_options, plan_options
from omnihinf.errors import OmniHinfError
from omnihinf.io import atomic_write_json
from omnihinf.model.params import RobotParams
from omnihinf.provenance import reuse_message
from omnihinf.sim.experiment import RunConfig, run
from omnihinf.sim.metrics import compute_metrics

console = Console(stderr=False)
err_console = Console(stderr=True)


def _fail(message: str) -> None:
    err_console.print(f"error: {message}", markup=False, highlight=False, soft_wrap=True)
    sys.exit(2)


def friendly_errors(fn):
    """Turn omnihinf's typed errors (and click's parameter errors raised in a command)
    into one line on stderr and exit code 2."""

    @functools.wraps(fn)
    def wrapper(*args, **kwargs):
        try:
            return fn(*args, **kwargs)
        except OmniHinfError as exc:
            _fail(str(exc))
        except click.UsageError as exc:
            _fail(_one_line(exc))

    return wrapper


def stoppable(fn):
    """Ctrl-C (``SIGINT``) and ``SIGTERM`` stop a study command promptly: its worker
    processes are stopped, the results already written are kept, one line on stderr and
    exit status ``128 + signal number`` (:mod:`omnihinf.studies.workers`)."""

    @functools.wraps(fn)
    def wrapper(*args, **kwargs):
        from omnihinf.studies.workers import exit_status, remove_partial, stop_signals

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
        exc.possibilities = [o for o in exc.possibilities if o in shown]
    msg = exc.format_message()  # keeps click's "Did you mean '--estimator'?"
    return " ".join(str(msg).split())


#: The command line of this invocation (recorded in ``metrics.json``).
INVOCATION: list[str] = []


class OneLineErrors(click.Group):
    """A group whose usage errors (bad option values found while parsing) print one
    line ``error: <message>`` and exit with code 2, like :func:`friendly_errors`."""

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
        check_rho(OmniModel(cfg.params, cfg.model), cfg.weights)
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


SEED_HELP = (
    "Seed of every random draw (sensor noise, faults, disturbances); the same seed "
    "gives the same numbers."
)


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


@main.command()
@click.option(
    "--path",
    "path",
    default=None,
    help="Built-in path (path1..6, setpoint1..6) "
    "or a CSV file with header t,x,y,theta (or give --waypoints).",
)
@click.option(
    "--waypoints",
    type=click.Path(dir_okay=False),
    default=None,
    help="Route CSV x,y[,theta]: plan a time-optimal reference through it "
    "(see 'omnihinf plan') and track it.",
)
@click.option(
    "--params",
    "params_file",
    type=click.Path(dir_okay=False),
    default=None,
    help="TOML file with robot parameters (keys M, J, r, d, I, Bv, ...).",
)
@click.option(
    "--model",
    type=click.Choice(["rigid", "paper"]),
    default="rigid",
    show_default=True,
    help="Controller's internal model form.",
)
@click.option(
    "--plant",
    type=click.Choice(["rigid", "paper", "mujoco"]),
    default="rigid",
    show_default=True,
    help="Plant model form, or the MuJoCo robot (needs the 'mujoco' extra).",
)
@click.option("--duration", type=float, default=None, help="Run length, s.")
@click.option("--dt", type=float, default=1e-3, show_default=True, help="Control period, s.")
@click.option("--seed", type=int, default=0, show_default=True, help=SEED_HELP)
@click.option(
    "--out",
    type=click.Path(file_okay=False),
    default=None,
    help="Write trajectory.csv and metrics.json here.",
)
@click.option(
    "--every",
    type=click.IntRange(min=1),
    default=1,
    show_default=True,
    help="Write every N-th step to the trajectory file (metrics use every step).",
)
@click.option(
    "--trajectory-format",
    type=click.Choice(["csv", "parquet"]),
    default="csv",
    show_default=True,
    help="trajectory.csv (9 significant digits) or trajectory.parquet (needs pyarrow).",
)
@click.option("--plot", is_flag=True, help="Write figures (into --out, or the current dir).")
@click.option(
    "--animate",
    "animate_run",
    is_flag=True,
    help="Write <path>.gif, the robot seen from above (into --out, or the current "
    "dir; see 'omnihinf animate' for MP4 and speed).",
)
@click.option(
    "--feedforward", is_flag=True, help="Add the model-inverse feed-forward (beyond the paper)."
)
@click.option(
    "--controller-clip",
    "saturate",
    is_flag=True,
    help="The controller clips its own torques at u_max (and linearises at the clipped input).",
)
@click.option(
    "--estimator",
    type=click.Choice(["none", "hinf", "ekf"]),
    default="none",
    show_default=True,
    help="Act on a filter's estimate from noisy x, y, theta "
    "(hinf: the paper's H-infinity Kalman filter; none: the true state).",
)
@click.option(
    "--noise",
    default=None,
    metavar="POS_STD,HEADING_STD",
    help="Measurement noise std in m and rad (default 0.002,0.002 with an estimator).",
)
@click.option(
    "--theta",
    type=float,
    default=None,
    help="H-infinity filter theta (default 0.002; must be feasible).",
)
@click.option(
    "--rho",
    type=float,
    default=None,
    help="Controller attenuation rho (> rho_min; default 2 rho_min).",
)
@click.option(
    "--r-weight",
    "r_weight",
    type=float,
    default=None,
    help="Controller input weight r of the cost (not the wheel radius).",
)
@reference_options
@plan_options
@fault_options
@deprecated_alias("--r", "--r-weight", "r_weight", type=float)
@deprecated_alias("--saturate", "--controller-clip", "saturate", is_flag=True, default=False)
@friendly_errors
def simulate(
    path,
    params_file,
    model,
    plant,
    duration,
    dt,
    seed,
    out,
    plot,
    feedforward,
    saturate,
    estimator="none",
    noise=None,
    theta=None,
    rho=None,
    r_weight=None,
    dropout=0.0,
    outliers=0.0,
    nonfinite=0.0,
    delay=0,
    jitter=0.0,
    wheel_faults=(),
    fault_aware=False,
    saturation="clip",
    riccati_fail=0.0,
    every=1,
    trajectory_format="csv",
    no_reference_check=False,
    reference_limits=None,
    animate_run=False,
    waypoints=None,
    vmax=1.0,
    amax=None,
    wmax=2.0,
    alphamax=None,
    torque_margin=0.8,
    heading=None,
) -> None:
    """Run one closed loop and report its metrics."""
    from omnihinf.control.tuning import controller_table, user_weights
    from omnihinf.errors import ConfigError

    params = RobotParams.from_toml(params_file) if params_file else RobotParams()
    if not dt > 0:
        raise ConfigError(f"--dt: must be > 0, got {dt:g}")
    table = controller_table(params_file) if params_file else {}
    weights = user_weights(
        params,
        dt,
        model,
        Q=table.get("Q"),
        r=r_weight if r_weight is not None else table.get("r"),
        rho=rho if rho is not None else table.get("rho"),
    )
    faults = faults_from_options(
        dropout,
        outliers,
        nonfinite,
        delay,
        jitter,
        wheel_faults,
        fault_aware,
        saturation,
        riccati_fail,
    )
    try:
        noise_v = _parse_noise(noise)
    except click.BadParameter as exc:
        raise ConfigError(f"--noise: {exc.message}") from None
    if (path is None) == (waypoints is None):
        raise ConfigError(
            "--path / --waypoints: give exactly one (a reference, or a route to plan)"
        )
    cfg = RunConfig(
        path=path if path is not None else str(waypoints),
        params=params,
        model=model,
        plant=plant,
        dt=dt,
        duration=duration,
        seed=seed,
        feedforward=feedforward,
        saturate=saturate,
        estimator=estimator,
        noise=noise_v,
        theta=theta,
        faults=faults,
        weights=weights,
    )
    from omnihinf.sim.references import get_reference

    planned = None
    if waypoints is not None:  # plan first (omnihinf.planning.plan), then track the plan
        planned = plan_from_options(
            waypoints, params, vmax, amax, wmax, alphamax, torque_margin, heading
        )
    ref = planned.reference if planned is not None else get_reference(path)
    dur = duration if duration is not None else ref.duration
    if dt >= dur:
        raise ConfigError(
            f"--dt: {dt:g} s is not shorter than the run ({dur:g} s); "
            "reduce --dt or lengthen --duration"
        )
    check_reference_option(ref, params, no_reference_check, reference_limits)
    _precheck(cfg)
    with make_progress() as prog:
        task = prog.add_task(f"simulate {ref.name}", total=int(round(dur / dt)))
        res = run(cfg, reference=ref, progress=lambda k, K: prog.update(task, completed=k, total=K))
    m = compute_metrics(res)
    if planned is not None:
        m["plan"] = {**planned.summary(), "peak_torque_run_ratio": m["peak_torque"] / res.u_max}
    start = start_warning(ref, res, res.u_max)
    if start:
        warn(start)
    traj = f"trajectory.{trajectory_format}"
    if out:
        from omnihinf.cli.options import run_record
        from omnihinf.sim.trajio import write_trajectory

        outp = Path(out)
        write_trajectory(res, outp / traj, every=every, fmt=trajectory_format)
        m.update(run_record(cfg, res, INVOCATION or None))
        m["trajectory_every"] = every
        atomic_write_json(outp / "metrics.json", m)
    if plot:
        from omnihinf.studies.plotting import plot_run

        plot_run(res, Path(out) if out else Path("."), stem=ref.name)
        if planned is not None:
            from omnihinf.planning.result import plot_plan

            plot_plan(planned, (Path(out) if out else Path(".")) / f"{ref.name}_plan.png")
    if animate_run:
        from omnihinf.studies.animate import animate as _animate

        gif = _animate(res, (Path(out) if out else Path(".")) / f"{ref.name}.gif")
        console.print(f"wrote {gif}", markup=False, highlight=False)
    console.print(metrics_table({ref.name: m}, "omnihinf simulate"))
    if out:
        console.print(f"wrote {Path(out) / traj} and metrics.json")


@main.command()
@click.option(
    "--waypoints",
    required=True,
    type=click.Path(dir_okay=False),
    help="Route CSV with header x,y[,theta] (m, m, rad).",
)
@click.option(
    "--params",
    "params_file",
    type=click.Path(dir_okay=False),
    default=None,
    help="TOML file with robot parameters (keys M, J, r, d, I, Bv, ...).",
)
@plan_options
@click.option(
    "--sample-dt",
    type=float,
    default=0.005,
    show_default=True,
    help="Sample period of the output CSV, s (every waypoint is sampled too).",
)
@click.option(
    "--out",
    required=True,
    type=click.Path(dir_okay=False),
    help="Output t,x,y,theta CSV (for --path); <out>.png and <out>.plan.json beside it.",
)
@click.option("--no-plot", is_flag=True, help="Skip the figure.")
@friendly_errors
def plan(
    waypoints,
    params_file,
    vmax,
    amax,
    wmax,
    alphamax,
    torque_margin,
    heading,
    sample_dt,
    out,
    no_plot,
) -> None:
    """Plan a time-optimal reference through a route under the motors' torque limits."""
    from omnihinf.cli.plan import write_plan

    params = RobotParams.from_toml(params_file) if params_file else RobotParams()
    pl = plan_from_options(waypoints, params, vmax, amax, wmax, alphamax, torque_margin, heading)
    s = write_plan(pl, out, sample_dt=sample_dt, figure=not no_plot)
    console.print(
        f"planned {s['waypoints']} waypoints, {s['path_length']:.3f} m in "
        f"{s['duration']:.3f} s; peak torque {s['peak_torque_ratio']:.3f} u_max; "
        f"a limit active {100 * s['active_fraction']:.0f}% of the time",
        markup=False,
        highlight=False,
    )
    console.print(
        f"wrote {out}" + ("" if no_plot else f" and {Path(out).with_suffix('.png')}"),
        markup=False,
        highlight=False,
    )


@main.command()
@click.option("--out", type=click.Path(file_okay=False), default="results", show_default=True)
@click.option("--seed", type=int, default=0, show_default=True, help=SEED_HELP)
@click.option("--no-plots", is_flag=True, help="Skip the figures.")
@click.option(
    "--no-report",
    is_flag=True,
    help="Skip report.html (the interactive HTML report; needs the 'report' extra).",
)
@click.option(
    "--plant",
    type=click.Choice(["rigid", "mujoco"]),
    default="rigid",
    show_default=True,
    help="Plant of every case: the rigid model, or the MuJoCo "
    "robot (needs the 'mujoco' extra; controller and filter keep the model).",
)
@click.option("--fresh", is_flag=True, help="Recompute every case, even those already in --out.")
@click.option(
    "--jobs",
    type=click.IntRange(1, 64),
    default=None,
    help="Worker processes (default min(2, CPUs)).",
)
@click.option(
    "--duration",
    type=float,
    default=None,
    hidden=True,
    help="Shorten every case to this many seconds (tests).",
)
@fault_options
@stoppable
@friendly_errors
def reproduce(
    out,
    seed,
    no_plots,
    jobs=None,
    duration=None,
    plant="rigid",
    fresh=False,
    no_report=False,
    **fault_kw,
) -> None:
    """Reproduce the paper's Section 6 (Tables 1-3, Figures 3-12): estimation-based
    control on the six paths, six setpoint runs and the Bw robustness runs."""
    import time as _time

    from omnihinf.studies.reproduce import case_configs, write_tables
    from omnihinf.studies.reproduce import reproduce as _reproduce

    t0 = _time.perf_counter()
    with make_progress() as prog:
        overall = prog.add_task("reproduce (cases)", total=len(case_configs(seed)))

        def cb(name, k, K):
            prog.update(overall, completed=k, total=K, description=f"reproduce: {name}")

        def started(reused, total, workers):
            say = functools.partial(
                prog.console.print, markup=False, highlight=False, soft_wrap=True
            )
            if reused:
                say(reuse_message(reused, total, f"{out}/"))
            if reused < total:
                say(
                    f"running {total - reused} cases on {workers} worker"
                    f"{'s' if workers > 1 else ''} (plant: {plant}) ..."
                )

        summary = _reproduce(
            out,
            seed=seed,
            plots=not no_plots,
            progress=cb,
            jobs=jobs,
            duration=duration,
            faults=faults_from_options(**fault_kw),
            plant=plant,
            fresh=fresh,
            on_start=started,
        )
    console.print(
        metrics_table(
            {k: summary[k] for k in summary if "_bw" not in k},
            "omnihinf reproduce (estimation-based control, H-inf KF)",
        )
    )
    for check, v in write_tables(Path(out), summary).items():
        console.print(
            f"{'PASS' if v['pass'] else 'FAIL'}  {check}: {v['value']}",
            markup=False,
            highlight=False,
        )
    what = "tables" if no_plots else "tables and figures"
    console.print(f"{what} in {out}/ ({_time.perf_counter() - t0:.0f} s)")
    _report(out, no_report)


@main.command()
@click.option(
    "--paths",
    "paths",
    default=None,
    help="Comma-separated paths (default path1..path6; CSV files allowed).",
)
@click.option(
    "--controllers",
    "controllers",
    default=None,
    help="Comma-separated controllers (default all: hinf, hinf-ff, lqr, ctc, smc, "
    "pid, nmpc-ipopt, nmpc-sqp).",
)
@click.option(
    "--scenarios",
    "scenarios",
    default=None,
    help="Comma-separated scenarios (default all: nominal, bw+60, mj+30, mj-30, noise, torque).",
)
@click.option("--out", type=click.Path(file_okay=False), default="comparison", show_default=True)
@click.option("--dt", type=float, default=2e-3, show_default=True, help="Control period, s.")
@click.option(
    "--duration", type=float, default=6.0, show_default=True, help="Run length per case, s."
)
@click.option(
    "--seed",
    type=int,
    default=0,
    show_default=True,
    help=SEED_HELP + " Also seeds the PID/SMC gain search.",
)
@click.option(
    "--ipopt-scenarios",
    default="nominal",
    show_default=True,
    help="Scenarios in which nmpc-ipopt runs ('all' for every one).",
)
@click.option(
    "--no-report",
    is_flag=True,
    help="Skip report.html (the interactive HTML report; needs the 'report' extra).",
)
@click.option(
    "--plant",
    type=click.Choice(["rigid", "mujoco"]),
    default="rigid",
    show_default=True,
    help="Plant of every case: the rigid model, or the MuJoCo robot (needs the 'mujoco' extra).",
)
@click.option(
    "--fresh",
    is_flag=True,
    help="Recompute the tuning and every case, even those already in --out.",
)
@reference_options
@fault_options
@stoppable
@friendly_errors
def compare(
    paths,
    controllers,
    scenarios,
    out,
    dt,
    duration,
    seed,
    ipopt_scenarios,
    plant="rigid",
    fresh=False,
    no_reference_check=False,
    reference_limits=None,
    no_report=False,
    **fault_kw,
) -> None:
    """Run every controller on the same plant, paths, limits and sensors."""
    from omnihinf.studies.compare import SCENARIOS, CompareSettings, run_compare

    def split(v):
        return [p.strip() for p in v.split(",") if p.strip()] if v else None

    if dt <= 0:
        raise click.BadParameter("must be > 0", param_hint="--dt")
    if duration <= dt:
        raise click.BadParameter("must be longer than --dt", param_hint="--duration")
    ipopt = tuple(SCENARIOS) if ipopt_scenarios == "all" else tuple(split(ipopt_scenarios) or ())
    settings = CompareSettings(
        dt=dt,
        duration=duration,
        seed=seed,
        ipopt_scenarios=ipopt,
        faults=faults_from_options(**fault_kw),
        plant=plant,
    )
    from omnihinf.sim.references import get_reference

    for p in split(paths) or ():
        check_reference_option(
            get_reference(p), RobotParams(**settings.params), no_reference_check, reference_limits
        )
    with make_progress() as prog:
        task = prog.add_task("tuning PID/SMC on the training path", total=None)

        def cb(label, done, total):
            prog.update(task, description=label, completed=done, total=total)

        def started(reused, total):
            say = functools.partial(
                prog.console.print, markup=False, highlight=False, soft_wrap=True
            )
            if reused:
                say(reuse_message(reused, total, f"{out}/"))
            if reused < total:
                say(f"running {total - reused} cases (plant: {plant}) ...")

        rows = run_compare(
            out,
            split(controllers),
            split(scenarios),
            split(paths),
            settings,
            progress=cb,
            fresh=fresh,
            on_start=started,
        )
    bad = [r for r in rows if not r.get("tracks")]
    console.print(Path(out, "comparison.md").read_text(), markup=False, highlight=False)
    console.print(
        f"{len(rows)} cases ({len(bad)} above 1e-2 m or failed); wrote "
        f"{Path(out) / 'comparison.csv'}, comparison.md and fig_*.png"
    )
    _report(out, no_report)


@main.command()
@click.option(
    "--path",
    "path",
    default="path3",
    show_default=True,
    help="Built-in path (path1..6, setpoint1..6) or a CSV file.",
)
@click.option(
    "--robots",
    type=int,
    default=1000,
    show_default=True,
    help="Number of robots (parameter samples).",
)
@click.option(
    "--spread",
    type=float,
    default=0.2,
    show_default=True,
    help="Uniform half-width of the M, J and friction draws, fraction of nominal.",
)
@click.option(
    "--seed",
    type=int,
    default=0,
    show_default=True,
    help="Seed of every draw: robot i's parameters and sensor noise come from "
    "default_rng([seed, i]).",
)
@click.option(
    "--estimator",
    type=click.Choice(["hinf", "none"]),
    default="hinf",
    show_default=True,
    help="Control on the H-inf KF estimate, or the true state.",
)
@click.option(
    "--chunk",
    type=int,
    default=250,
    show_default=True,
    help="Robots per batch and per resumable chunk file.",
)
@click.option(
    "--duration", type=float, default=None, help="Run length, s (default: the path's own duration)."
)
@click.option(
    "--params",
    "params_file",
    type=click.Path(dir_okay=False),
    default=None,
    help="TOML file with the nominal robot parameters.",
)
@click.option("--out", type=click.Path(file_okay=False), default="montecarlo", show_default=True)
@click.option(
    "--no-report",
    is_flag=True,
    help="Skip report.html (the interactive HTML report; needs the 'report' extra).",
)
@click.option("--fresh", is_flag=True, help="Recompute every chunk, even those already in --out.")
@reference_options
@engine_options
@stoppable
@friendly_errors
def montecarlo(
    path,
    robots,
    spread,
    seed,
    estimator,
    chunk,
    duration,
    params_file,
    out,
    fresh=False,
    no_reference_check=False,
    reference_limits=None,
    no_report=False,
    workers=None,
    scheduler=None,
) -> None:
    """Monte-Carlo robustness study on the batch simulator: nominal controller and
    filter, each plant with M, J and friction drawn within +-spread (resumable)."""
    from omnihinf.sim.references import get_reference
    from omnihinf.studies.montecarlo import check_inputs, monte_carlo

    check_inputs(robots, spread, chunk, duration, estimator)  # before the progress bar
    nominal = RobotParams.from_toml(params_file) if params_file else None
    check_reference_option(
        get_reference(path), nominal or RobotParams(), no_reference_check, reference_limits
    )
    with make_progress() as prog:
        task = prog.add_task("montecarlo (robots)", total=robots)

        def started(reused, total):
            say = functools.partial(
                prog.console.print, markup=False, highlight=False, soft_wrap=True
            )
            if reused:
                say(reuse_message(reused, total, f"{out}/", unit="robots"))
            if reused < total:
                say(f"running {total - reused} robots in chunks of {chunk} ...")
            clock[:] = [_time.perf_counter(), reused]

        import time as _time

        from omnihinf.studies.dist import dashboard_link

        steps = round((duration or get_reference(path).duration) / 1e-3)
        clock = [_time.perf_counter(), 0]

        def step(k, n):
            el = _time.perf_counter() - clock[0]
            rate = (k - clock[1]) * steps / el if el > 0 else 0.0
            prog.update(
                task,
                completed=k,
                total=n,
                description=f"montecarlo: {k}/{n} robots, {rate:,.0f} robot-steps/s",
            )

        def on_client(client):
            clock[0] = _time.perf_counter()  # the rate counts from the engine's start
            if client is not None:
                prog.console.print(
                    f"on Dask (dashboard {dashboard_link(client)})",
                    markup=False,
                    highlight=False,
                    soft_wrap=True,
                )

        s = monte_carlo(
            path,
            robots,
            spread,
            seed,
            out,
            chunk,
            duration=duration,
            estimator=estimator,
            nominal=nominal,
            progress=step,
            fresh=fresh,
            on_start=started,
            workers=workers,
            scheduler=scheduler,
            on_client=on_client,
        )
    pos, head = s["rmse_position_m"], s["rmse_heading_rad"]
    console.print(
        f"{s['robots']} robots, {s['diverged']} diverged; position RMSE "
        f"median {pos['p50']:.3g} m, p99 {pos['p99']:.3g} m, max "
        f"{pos['p100']:.3g} m; heading RMSE median {head['p50']:.3g} rad, "
        f"max {head['p100']:.3g} rad",
        markup=False,
        highlight=False,
    )
    console.print(f"robots.csv and summary.json in {out}/ ({s['wall_s_last_run']:.1f} s)")
    _report(out, no_report)


@main.command()
@click.option(
    "--grid",
    "grid",
    multiple=True,
    metavar="KEY=V1,V2,...",
    help="Swept values of a key (repeat for more keys; every combination runs). "
    "Keys: q_scale, r, rho_ratio, theta, spread, noise, delay, path, robot.",
)
@click.option(
    "--lhs",
    "lhs",
    multiple=True,
    metavar="KEY=LO:HI",
    help="Latin-hypercube range of a numeric key (repeat; with --samples).",
)
@click.option("--samples", type=int, default=0, help="Latin-hypercube points (seeded by --seed).")
@click.option(
    "--paths", default=None, help="Comma-separated paths swept (built-in or CSV; default path3)."
)
@click.option(
    "--robot-files",
    default=None,
    help="Comma-separated robot TOML files swept (nominal robots; default the built-in one).",
)
@click.option(
    "--robots",
    type=int,
    default=100,
    show_default=True,
    help="Robots per point (the same robots at every point).",
)
@click.option(
    "--spread",
    type=float,
    default=0.2,
    show_default=True,
    help="M, J and friction spread of the robots where not swept.",
)
@click.option(
    "--chunk",
    type=int,
    default=25,
    show_default=True,
    help="Robots per chunk (per task and per dataset file).",
)
@click.option("--seed", type=int, default=0, show_default=True)
@click.option("--dt", type=float, default=1e-3, show_default=True, help="Control period, s.")
@click.option(
    "--duration",
    type=float,
    default=None,
    help="Run length, s (default: each path's own duration).",
)
@click.option(
    "--estimator",
    type=click.Choice(["hinf", "none"]),
    default="hinf",
    show_default=True,
    help="Control on the H-inf KF estimate, or the true state.",
)
@click.option("--out", type=click.Path(file_okay=False), default="sweep", show_default=True)
@click.option("--no-plots", is_flag=True, help="Skip the figures.")
@engine_options
@stoppable
@friendly_errors
def sweep(
    grid,
    lhs,
    samples,
    paths,
    robot_files,
    robots,
    spread,
    chunk,
    seed,
    dt,
    duration,
    estimator,
    out,
    no_plots,
    workers=None,
    scheduler=None,
) -> None:
    """Tuning / robustness sweep (grid or Latin hypercube) into a Parquet dataset, with a
    summary table, the accuracy-energy Pareto front and robustness maps (resumable)."""
    from omnihinf.studies.dist import eta_s, probe_scheduler
    from omnihinf.studies.sweep import check_sweep, make_points, parse_grid, parse_ranges, run_sweep

    try:
        g = parse_grid(grid, "--grid")
        for key, text in (("path", paths), ("robot", robot_files)):
            if text is not None:
                if key in g:
                    raise click.BadParameter(
                        f"{key} is also in --grid; give it once", param_hint=f"--{key}s"
                    )
                g.update(
                    parse_grid([f"{key}={text}"], "--paths" if key == "path" else "--robot-files")
                )
        pts = make_points(g, parse_ranges(lhs, "--lhs"), samples, seed, {"spread": spread})
        check_sweep(pts, out, robots, chunk, seed, dt, duration, estimator, scheduler, workers)
        if scheduler is not None:
            probe_scheduler(scheduler)
    except Exception as exc:
        raise _flags(exc) from None
    with make_progress() as prog:
        task = prog.add_task("sweep (chunks)", total=None)
        say = functools.partial(prog.console.print, markup=False, highlight=False, soft_wrap=True)

        def cb(info):
            el, sd, st = info["elapsed_s"], info["robot_steps_done"], info["robot_steps_total"]
            rate = sd / el if el > 0 else 0.0
            eta = eta_s(sd, st, el)
            prog.update(
                task,
                completed=info["chunks_done"],
                total=info["chunks_total"],
                description=f"sweep: {info['chunks_done']}/{info['chunks_total']} "
                f"chunks, {rate:,.0f} robot-steps/s, ETA "
                f"{'-' if eta == float('inf') else f'{eta:.0f} s'}",
            )

        def on_client(client):
            from omnihinf.studies.dist import dashboard_link

            say(
                f"{len(pts)} points x {robots} robots on "
                + (
                    f"Dask (dashboard {dashboard_link(client)})"
                    if client is not None
                    else "this process"
                )
            )

        try:
            summary = run_sweep(
                pts,
                out,
                robots,
                chunk,
                seed,
                dt,
                duration,
                estimator,
                scheduler,
                workers,
                progress=cb,
                on_client=on_client,
                report=True,
            )
        except Exception as exc:
            raise _flags(exc) from None
    from omnihinf.studies.sweep_report import swept

    cols = [
        "point",
        *swept(summary),
        "divergence_rate",
        "rmse_pos_median",
        "rmse_pos_p90",
        "energy_median",
    ]
    tab = Table(title=f"omnihinf sweep ({len(summary)} points)")
    for c in cols:
        tab.add_column(c, justify="right")
    for _, r in summary.head(40).iterrows():
        tab.add_row(*[f"{r[c]:.3g}" if isinstance(r[c], float) else str(r[c]) for c in cols])
    console.print(tab)
    console.print(
        f"dataset/, summary.csv, summary.md and figures in {out}/", markup=False, highlight=False
    )


def _report(out, no_report: bool) -> None:
    """Write ``<out>/report.html`` unless ``--no-report``; say so (or why it was skipped)."""
    if no_report:
        return
    from omnihinf.studies.report import report_or_reason

    console.print(report_or_reason(out, hint="--no-report"), markup=False, highlight=False)


@main.command()
@click.argument("folder", type=click.Path(file_okay=False))
@click.option(
    "--out",
    "out_file",
    type=click.Path(dir_okay=False),
    default=None,
    help="HTML file to write (default FOLDER/report.html).",
)
@friendly_errors
def report(folder, out_file) -> None:
    """One self-contained HTML report (opens with no network) of an output folder of
    simulate (--out), reproduce, compare or montecarlo."""
    from omnihinf.studies.report import write_report

    console.print(f"wrote {write_report(folder, out_file)}", markup=False, highlight=False)


@main.command()
@click.argument("trajectory", type=click.Path(dir_okay=False))
@click.option(
    "--out",
    "out_file",
    type=click.Path(dir_okay=False),
    default="run.gif",
    show_default=True,
    help="run.gif (Pillow) or run.mp4 (needs ffmpeg).",
)
@click.option(
    "--speed",
    type=float,
    default=2.0,
    show_default=True,
    help="Playback speed: run seconds per video second.",
)
@click.option("--fps", type=float, default=20.0, show_default=True, help="Frames per second.")
@click.option(
    "--dpi",
    type=click.IntRange(20, 400),
    default=80,
    show_default=True,
    help="Resolution: the frame is 5 in x DPI pixels square.",
)
@click.option(
    "--params",
    "params_file",
    type=click.Path(dir_okay=False),
    default=None,
    help="TOML with the robot's geometry (d, r), as for simulate.",
)
@friendly_errors
def animate(trajectory, out_file, speed, fps, dpi, params_file) -> None:
    """Animate a trajectory.csv (from simulate --out): the robot from above with its
    wheels, torque arrows, heading, the reference and the trail."""
    from omnihinf.errors import ConfigError
    from omnihinf.studies.animate import animate as _animate

    params = RobotParams.from_toml(params_file) if params_file else None
    try:
        path = _animate(trajectory, out_file, speed=speed, fps=fps, params=params, dpi=dpi)
    except ConfigError as exc:  # name the flags, not the library's fields
        msg = str(exc)
        for field, flag in (
            ("out:", "--out:"),
            ("speed:", "--speed:"),
            ("fps:", "--fps:"),
            ("trajectory:", "TRAJECTORY:"),
        ):
            if msg.startswith(field):
                msg = flag + msg[len(field) :]
        raise ConfigError(msg) from None
    console.print(f"wrote {path}", markup=False, highlight=False)


@main.command()
@click.option(
    "--params",
    "params_file",
    type=click.Path(dir_okay=False),
    default=None,
    help="Robot TOML (default: the built-in robot).",
)
@click.option("--dt", type=float, required=True, help="Control period baked in, s.")
@click.option(
    "--form",
    type=click.Choice(["rigid", "paper"]),
    default="rigid",
    show_default=True,
    help="Model form of the controller and filter.",
)
@click.option("--rho", type=float, default=None, help="Attenuation level (default: tuned).")
@click.option(
    "--r-weight",
    "--r",
    "r_weight",
    type=float,
    default=None,
    help="Controller input weight r (default: tuned).",
)
@click.option("--float32", is_flag=True, help="Single precision (microcontroller FPUs).")
@click.option(
    "--out",
    type=click.Path(file_okay=False),
    required=True,
    help="Folder to write the C sources into.",
)
@friendly_errors
def codegen(params_file, dt, form, rho, r_weight, float32, out) -> None:
    """Write the C controller and filter for one robot (C99, Makefile, CMake, example)."""
    from omnihinf.core.codegen import generate

    params = RobotParams.from_toml(params_file) if params_file else RobotParams()
    files = generate(out, params, dt=dt, form=form, rho=rho, r=r_weight, float32=float32)
    console.print(
        f"wrote {len(files)} files to {out}/ (build: make -C {out})", markup=False, highlight=False
    )


@main.command()
@click.option(
    "--json",
    "json_file",
    type=click.Path(dir_okay=False),
    default=None,
    help="Write the results as JSON (keys in benchmarks/README.md).",
)
@click.option("--quick", is_flag=True, help="Fewer reference steps and a smaller batch budget.")
@friendly_errors
def bench(json_file, quick) -> None:
    """Benchmark the controller, filter, closed loop and batch (ratios to references)."""
    import os
    import subprocess

    from omnihinf.studies.bench import THREAD_ENV

    # a fresh process, so single-threaded BLAS/OpenMP pools take effect before numpy loads
    env = {**os.environ, **THREAD_ENV}
    cmd = [sys.executable, "-m", "omnihinf.studies.bench"] + (
        ["--json", json_file] if json_file else []
    )
    cmd += ["--quick"] if quick else []
    rc = subprocess.call(cmd, env=env)
    if rc:
        _fail(f"bench: the benchmark process failed (exit code {rc})")
    if json_file:
        console.print(f"wrote {json_file}")


@main.command()
@click.argument("log", type=click.Path(dir_okay=False))
@click.option(
    "--params",
    "params_file",
    type=click.Path(dir_okay=False),
    default=None,
    help="TOML with the known r, d, I (and M, J unless --fit-inertia).",
)
@click.option(
    "--form",
    type=click.Choice(["rigid", "paper"]),
    default="rigid",
    show_default=True,
    help="Model form whose equations are fitted.",
)
@click.option("--fit-inertia", is_flag=True, help="Fit M and J as well.")
@click.option(
    "--smooth",
    type=int,
    default=0,
    show_default=True,
    help="Savitzky-Golay window on the velocities (odd, samples; 0: none).",
)
@click.option(
    "--out",
    "out_file",
    type=click.Path(dir_okay=False),
    default=None,
    help="Write the fitted parameters as TOML (loads back with --params).",
)
@friendly_errors
def identify(log, params_file, form, fit_inertia, smooth, out_file) -> None:
    """Fit Bv, Bvn, Bw, Cv, Cvn, Cw by least squares to a trajectory.csv-style LOG."""
    from omnihinf.io import atomic_write_text
    from omnihinf.mujoco.identify import identify_log

    params = RobotParams.from_toml(params_file) if params_file else RobotParams()
    fit = identify_log(log, params, form=form, fit_inertia=fit_inertia, smooth=smooth)
    tab = Table(title=f"omnihinf identify {Path(log).name} ({form} form)")
    for col in ("coefficient", "fitted", "std err", "nominal", "axis", "residual RMS", "samples"):
        tab.add_column(col, justify="right")
    for ax_name, ax in fit.axes.items():
        for n, v, s in zip(ax.names, ax.values, ax.stderr, strict=True):
            tab.add_row(
                n,
                f"{v:.5g}",
                f"{s:.2g}",
                f"{getattr(params, n):.5g}",
                ax_name,
                f"{ax.residual_rms:.3g}",
                str(ax.n),
            )
    console.print(tab)
    if out_file:
        atomic_write_text(out_file, fit.to_toml(params))
        console.print(f"wrote {out_file}")


@main.command()
@click.option(
    "--path",
    "path",
    required=True,
    help="Built-in path (path1..6, setpoint1..6) or a CSV file with header t,x,y,theta.",
)
@click.option(
    "--params",
    "params_file",
    type=click.Path(dir_okay=False),
    default=None,
    help="TOML file with robot parameters (and an optional [controller] table).",
)
@click.option(
    "--every",
    type=int,
    default=100,
    show_default=True,
    help="Check every N-th control step (the last one always).",
)
@click.option(
    "--out",
    type=click.Path(file_okay=False),
    required=True,
    help="Write certificate.csv, certificate.json and certificate.png here.",
)
@click.option(
    "--model",
    type=click.Choice(["rigid", "paper"]),
    default="rigid",
    show_default=True,
    help="Controller's internal model form.",
)
@click.option(
    "--plant",
    type=click.Choice(["rigid", "paper"]),
    default="rigid",
    show_default=True,
    help="Plant model form.",
)
@click.option(
    "--estimator",
    type=click.Choice(["none", "hinf", "ekf"]),
    default="none",
    show_default=True,
    help="Act on a filter's estimate (see simulate).",
)
@click.option("--duration", type=float, default=None, help="Run length, s.")
@click.option("--dt", type=float, default=1e-3, show_default=True, help="Control period, s.")
@click.option("--seed", type=int, default=0, show_default=True)
@friendly_errors
def certify(path, params_file, every, out, model, plant, estimator, duration, dt, seed) -> None:
    """Check the H-infinity claim (gain from L d to Q^(1/2) e below rho, stability margin,
    sampled-data spectral radius) at sampled steps of a run; CSV, JSON and a figure."""
    from omnihinf.control.tuning import controller_table, user_weights
    from omnihinf.errors import ConfigError
    from omnihinf.studies.certify import certify as _certify
    from omnihinf.studies.certify import report_lines, write

    if not dt > 0:
        raise ConfigError(f"--dt: must be > 0, got {dt:g}")
    if every < 1:
        raise ConfigError(f"--every: need a whole number of steps >= 1, got {every}")
    params = RobotParams.from_toml(params_file) if params_file else RobotParams()
    table = controller_table(params_file) if params_file else {}
    weights = user_weights(
        params, dt, model, Q=table.get("Q"), r=table.get("r"), rho=table.get("rho")
    )
    cfg = RunConfig(
        path=path,
        params=params,
        model=model,
        plant=plant,
        dt=dt,
        duration=duration,
        seed=seed,
        estimator=estimator,
        weights=weights,
    )
    cert = _certify(cfg, every=every)
    write(cert, out)
    for line in report_lines(cert.summary):
        console.print(line, markup=False, highlight=False, soft_wrap=True)
    console.print(
        f"wrote {Path(out) / 'certificate.csv'}, certificate.json and certificate.png",
        markup=False,
        highlight=False,
    )


if __name__ == "__main__":  # pragma: no cover
    main()
