"""``omnihinf montecarlo`` and ``sweep``: many robots, in chunks, here or on Dask."""

from __future__ import annotations

import functools

import click
from rich.table import Table

from omnihinf.cli.app import (
    _flags,
    console,
    engine_options,
    friendly_errors,
    make_progress,
    stoppable,
)
from omnihinf.cli.latency_opts import latency_options
from omnihinf.cli.options import (
    check_reference_option,
    design_option,
    dt_option,
    duration_option,
    estimator_option,
    load_params,
    no_report_option,
    out_option,
    params_option,
    plant_params_option,
    reference_options,
    seed_option,
)
from omnihinf.cli.studies import _report
from omnihinf.errors import DependencyNotInstalled
from omnihinf.model.params import RobotParams
from omnihinf.provenance import reuse_message


@click.command()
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
@seed_option(
    "Seed of every draw: robot i's parameters and sensor noise come from default_rng([seed, i])."
)
@estimator_option(["hinf", "none"], "hinf", "Control on the H-inf KF estimate, or the true state.")
@click.option(
    "--chunk",
    type=int,
    default=250,
    show_default=True,
    help="Robots per batch and per resumable chunk file.",
)
@duration_option("Run length, s (default: the path's own duration).")
@params_option("TOML file with the nominal robot parameters.")
@out_option("montecarlo")
@no_report_option()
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
    """Monte-Carlo robustness study on the batch simulator.

    Nominal controller and filter, each plant with M, J and friction drawn within +-spread
    (resumable).
    """
    from omnihinf.experiments.montecarlo import check_inputs, monte_carlo
    from omnihinf.sim.references import get_reference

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

        from omnihinf.runtime.dist import dashboard_link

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


@click.command()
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
@seed_option(help=None)
@dt_option()
@duration_option("Run length, s (default: each path's own duration).")
@estimator_option(["hinf", "none"], "hinf", "Control on the H-inf KF estimate, or the true state.")
@out_option("sweep")
@click.option("--no-plots", is_flag=True, help="Skip the figures.")
@engine_options
@latency_options
@design_option()
@plant_params_option()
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
    design="continuous",
    plant_params_file=None,
    **latency_kw,
) -> None:
    """Tuning / robustness sweep (grid or Latin hypercube) into a Parquet dataset.

    With a summary table, the accuracy-energy Pareto front and robustness maps (resumable).
    """
    from omnihinf.experiments.sweep import (
        check_sweep,
        run_sweep,
    )
    from omnihinf.runtime.dist import probe_scheduler

    pts, plant_params = _sweep_points(
        grid, lhs, samples, paths, robot_files, spread, seed, latency_kw, plant_params_file
    )
    try:
        check_sweep(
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
            design,
            plant_params,
        )
        if scheduler is not None:
            probe_scheduler(scheduler)
    except DependencyNotInstalled:
        raise  # a missing extra keeps its type (exit 4)
    except Exception as exc:
        raise _flags(exc) from None
    with make_progress() as prog:
        task = prog.add_task("sweep (chunks)", total=None)
        cb, on_client = _sweep_callbacks(prog, task, len(pts), robots)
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
                design=design,
                plant_params=plant_params,
            )
        except DependencyNotInstalled:
            raise
        except Exception as exc:
            raise _flags(exc) from None
    _print_summary(summary, out)


def _sweep_latency(kw: dict) -> dict:
    """The sweep's point defaults from its latency options (assumed values not offered)."""
    from omnihinf.errors import ConfigError

    if kw.get("assumed_actuator_lag") is not None or kw.get("assumed_actuator_delay") is not None:
        raise ConfigError(
            "assumed_actuator_lag: not offered by the sweep (it assumes the plant's); "
            "use omnihinf simulate for a wrong assumption"
        )
    out = {
        k: float(kw.get(k) or 0.0) for k in ("measurement_delay", "actuator_lag", "actuator_delay")
    }
    out["compensate"] = 0.0 if kw.get("no_delay_compensation") else 1.0
    return out


def _sweep_points(grid, lhs, samples, paths, robot_files, spread, seed, latency_kw, plant_file):
    """The sweep's points from ``--grid``/``--paths``/``--robot-files``/``--lhs``, its plant robot.

    A bad value is a ConfigError naming the flag.
    """
    from omnihinf.experiments.sweep import make_points, parse_grid, parse_ranges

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
        base = {"spread": spread, **_sweep_latency(latency_kw)}
        pts = make_points(g, parse_ranges(lhs, "--lhs"), samples, seed, base)
        plant_params = load_params(plant_file) if plant_file else None
    except DependencyNotInstalled:
        raise  # a missing extra keeps its type (exit 4)
    except Exception as exc:
        raise _flags(exc) from None
    return pts, plant_params


def _print_summary(summary, out) -> None:
    """The first 40 points' summary as a table, and where the files are."""
    from omnihinf.experiments.sweep_summary import swept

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


def _sweep_callbacks(prog, task, n_points: int, robots: int):
    """``(progress, on_client)`` of ``run_sweep``: the bar's rate and ETA, the engine line."""
    from omnihinf.runtime.dist import eta_s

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
        from omnihinf.runtime.dist import dashboard_link

        say(
            f"{n_points} points x {robots} robots on "
            + (
                f"Dask (dashboard {dashboard_link(client)})"
                if client is not None
                else "this process"
            )
        )

    return cb, on_client
