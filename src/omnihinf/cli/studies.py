"""``omnihinf reproduce`` and ``compare``: the paper's Section 6 and the controller comparison."""

from __future__ import annotations

import functools
from pathlib import Path

import click

from omnihinf.cli.app import (
    console,
    fault_options,
    faults_from_options,
    friendly_errors,
    make_progress,
    metrics_table,
    stoppable,
)
from omnihinf.cli.latency_opts import latency_from_options, latency_options, pop_latency
from omnihinf.cli.options import (
    SEED_HELP,
    check_reference_option,
    design_option,
    load_params,
    no_report_option,
    out_option,
    params_option,
    plant_option,
    plant_params_option,
    reference_options,
    seed_option,
)
from omnihinf.model.params import RobotParams
from omnihinf.provenance import reuse_message


@click.command()
@out_option("results")
@seed_option()
@click.option("--no-plots", is_flag=True, help="Skip the figures.")
@no_report_option()
@plant_option(
    ["rigid", "mujoco"],
    "Plant of every case: the rigid model, or the MuJoCo "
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
    help="Shorten every case to this many seconds (a quick look; tables then differ "
    "from the paper's). Default: each reference's own length.",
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
    """Reproduce the paper's Section 6 (Tables 1-3, Figures 3-12).

    Estimation-based control on the six paths, six setpoint runs and the Bw robustness runs.
    """
    import time as _time

    from omnihinf.experiments.reproduce import case_configs, write_tables
    from omnihinf.experiments.reproduce import reproduce as _reproduce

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


@click.command()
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
@out_option("comparison")
@click.option("--dt", type=float, default=2e-3, show_default=True, help="Control period, s.")
@click.option(
    "--duration", type=float, default=6.0, show_default=True, help="Run length per case, s."
)
@seed_option(SEED_HELP + " Also seeds the PID/SMC gain search.")
@click.option(
    "--ipopt-scenarios",
    default="nominal",
    show_default=True,
    help="Scenarios in which nmpc-ipopt runs ('all' for every one).",
)
@no_report_option()
@plant_option(
    ["rigid", "mujoco"],
    "Plant of every case: the rigid model, or the MuJoCo robot (needs the 'mujoco' extra).",
)
@params_option("Robot TOML of the controllers (default: the built-in robot).")
@plant_params_option()
@click.option(
    "--fresh",
    is_flag=True,
    help="Recompute the tuning and every case, even those already in --out.",
)
@reference_options
@fault_options
@design_option()
@latency_options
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
    params_file=None,
    plant_params_file=None,
    design="continuous",
    **fault_kw,
) -> None:
    """Run every controller on the same plant, paths, limits and sensors."""
    from omnihinf.experiments.compare import SCENARIOS, CompareSettings, run_compare

    def split(v):
        return [p.strip() for p in v.split(",") if p.strip()] if v else None

    if dt <= 0:
        raise click.BadParameter("must be > 0", param_hint="--dt")
    if duration <= dt:
        raise click.BadParameter("must be longer than --dt", param_hint="--duration")
    ipopt = tuple(SCENARIOS) if ipopt_scenarios == "all" else tuple(split(ipopt_scenarios) or ())
    lat_kw = pop_latency(fault_kw)
    latency, faults = latency_from_options(lat_kw, faults_from_options(**fault_kw))
    if latency is not None:
        latency.check(dt, duration)
    settings = CompareSettings(
        dt=dt,
        duration=duration,
        seed=seed,
        ipopt_scenarios=ipopt,
        faults=faults,
        plant=plant,
        params=load_params(params_file).as_dict(),
        plant_params=load_params(plant_params_file).as_dict() if plant_params_file else None,
        design=design,
        latency=latency,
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


def _report(out, no_report: bool) -> None:
    """Write ``<out>/report.html`` unless ``--no-report``; say so (or why it was skipped)."""
    if no_report:
        return
    from omnihinf.presentation.report import report_or_reason

    console.print(report_or_reason(out, hint="--no-report"), markup=False, highlight=False)
