"""``omnihinf simulate`` and ``omnihinf plan``."""

from __future__ import annotations

from pathlib import Path

import click

from omnihinf.cli.app import (
    INVOCATION,
    _parse_noise,
    _precheck,
    console,
    fault_options,
    faults_from_options,
    friendly_errors,
    make_progress,
    metrics_table,
)
from omnihinf.cli.latency_opts import latency_from_options, latency_options, pop_latency
from omnihinf.cli.options import (
    bag_options,
    check_reference_option,
    deprecated_alias,
    design_option,
    detuning_warning,
    dt_option,
    duration_option,
    estimator_option,
    file_weights,
    load_params,
    model_option,
    out_option,
    params_option,
    plant_option,
    plant_params_option,
    reference_options,
    seed_option,
    start_warning,
    warn,
)
from omnihinf.cli.plan import plan_from_options, plan_options
from omnihinf.io import atomic_write_json
from omnihinf.sim.experiment import RunConfig, run
from omnihinf.sim.metrics import compute_metrics


@click.command()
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
@params_option()
@plant_params_option()
@model_option()
@plant_option(
    ["rigid", "paper", "mujoco"],
    "Plant model form, or the MuJoCo robot (needs the 'mujoco' extra).",
)
@duration_option()
@dt_option()
@design_option()
@seed_option()
@out_option(help="Write trajectory.csv and metrics.json here.")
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
@estimator_option(
    ["none", "hinf", "ekf"],
    "none",
    "Act on a filter's estimate from noisy x, y, theta "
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
@bag_options
@latency_options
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
    plant_params_file=None,
    bag=False,
    bag_epoch=0.0,
    design="continuous",
    **fault_kw,
) -> None:
    """Run one closed loop and report its metrics."""
    from omnihinf.errors import ConfigError

    _check_bag(bag, out)
    params = load_params(params_file)
    if not dt > 0:
        raise ConfigError(f"--dt: must be > 0, got {dt:g}")
    weights = file_weights(params, params_file, dt, model, r=r_weight, rho=rho, design=design)
    lat_kw = pop_latency(fault_kw)
    latency, faults = latency_from_options(lat_kw, faults_from_options(**fault_kw))
    noise_v = _noise_or_fail(noise)
    if (path is None) == (waypoints is None):
        raise ConfigError(
            "--path / --waypoints: give exactly one (a reference, or a route to plan)"
        )
    cfg = RunConfig(
        path=path if path is not None else str(waypoints),
        params=params,
        plant_params=load_params(plant_params_file) if plant_params_file else None,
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
        design=design,
        latency=latency,
    )
    planned = None
    if waypoints is not None:  # plan first (omnihinf.planning.plan), then track the plan
        planned = plan_from_options(
            waypoints, params, vmax, amax, wmax, alphamax, torque_margin, heading
        )
    ref = planned.reference if planned is not None else _reference(path)
    dur = duration if duration is not None else ref.duration
    _check_run(cfg, ref, dur, no_reference_check, reference_limits)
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
        _write_run(res, cfg, m, Path(out), traj, every, trajectory_format)
        if bag:
            from omnihinf.ros.bag import write_bag

            write_bag(res, Path(out) / "bag", params, epoch=bag_epoch, every=every, overwrite=True)
    _figures(res, ref.name, planned, Path(out) if out else Path("."), plot, animate_run)
    console.print(metrics_table({ref.name: m}, "omnihinf simulate"))
    if out:
        console.print(f"wrote {Path(out) / traj} and metrics.json")


def _check_run(cfg: RunConfig, ref, dur: float, no_reference_check, reference_limits) -> None:
    """Refuse a period not shorter than the run; check the reference; warn of a detuning."""
    from omnihinf.errors import ConfigError

    if cfg.dt >= dur:
        raise ConfigError(
            f"--dt: {cfg.dt:g} s is not shorter than the run ({dur:g} s); "
            "reduce --dt or lengthen --duration"
        )
    check_reference_option(ref, cfg.params, no_reference_check, reference_limits)
    _precheck(cfg)
    detuned = detuning_warning(cfg.params, cfg.dt, cfg.design, cfg.weights)
    if detuned:
        warn(detuned)


def _check_bag(bag: bool, out) -> None:
    """``--bag`` needs ``--out`` and the 'ros' extra."""
    from omnihinf.errors import ConfigError, require

    if bag and not out:
        raise ConfigError("--bag: needs --out (the bag is written to OUT/bag)")
    if bag:
        require("rosbags", "ros", "simulate --bag")


def _noise_or_fail(noise):
    """``--noise POS_STD,HEADING_STD`` parsed (a bad value is a ConfigError naming it)."""
    from omnihinf.errors import ConfigError

    try:
        return _parse_noise(noise)
    except click.BadParameter as exc:
        raise ConfigError(f"--noise: {exc.message}") from None


def _reference(path: str):
    """The built-in or CSV reference ``path``."""
    from omnihinf.sim.references import get_reference

    return get_reference(path)


def _write_run(res, cfg, m: dict, outp: Path, traj: str, every: int, fmt: str) -> None:
    """``trajectory.<fmt>`` (every ``every``-th sample) and ``metrics.json`` in ``outp``."""
    from omnihinf.cli.options import run_record
    from omnihinf.sim.trajio import write_trajectory

    write_trajectory(res, outp / traj, every=every, fmt=fmt)
    m.update(run_record(cfg, res, INVOCATION or None))
    m["trajectory_every"] = every
    atomic_write_json(outp / "metrics.json", m)


def _figures(res, name: str, planned, where: Path, plot: bool, animate_run: bool) -> None:
    """``--plot`` (the run's figures, and the plan's) and ``--animate`` (a GIF) in ``where``."""
    if plot:
        from omnihinf.plotting import plot_run

        plot_run(res, where, stem=name)
        if planned is not None:
            from omnihinf.planning.result import plot_plan

            plot_plan(planned, where / f"{name}_plan.png")
    if animate_run:
        from omnihinf.presentation.animate import animate as _animate

        gif = _animate(res, where / f"{name}.gif")
        console.print(f"wrote {gif}", markup=False, highlight=False)


@click.command()
@click.option(
    "--waypoints",
    required=True,
    type=click.Path(dir_okay=False),
    help="Route CSV with header x,y[,theta] (m, m, rad).",
)
@params_option()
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

    params = load_params(params_file)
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
