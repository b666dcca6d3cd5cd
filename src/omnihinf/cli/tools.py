"""``omnihinf report``, ``animate``, ``codegen``, ``bench``, ``identify``, ``excite``, ``certify``.

The work of ``identify`` is in :mod:`omnihinf.cli.identify`.
"""

from __future__ import annotations

import sys
from pathlib import Path

import click

from omnihinf.cli.app import (
    _fail,
    console,
    friendly_errors,
    main,
)
from omnihinf.cli.options import (
    design_option,
    dt_option,
    duration_option,
    estimator_option,
    file_weights,
    load_params,
    model_option,
    out_file_option,
    out_option,
    params_option,
    plant_option,
    seed_option,
)
from omnihinf.model.params import RobotParams
from omnihinf.sim.experiment import RunConfig


@click.command()
@click.argument("folder", type=click.Path())
@out_file_option("HTML file to write (default FOLDER/report.html; for a bag BAG_report.html).")
@friendly_errors
def report(folder, out_file) -> None:
    """One self-contained HTML report of an output folder.

    One self-contained HTML report (opens with no network) of an output folder of simulate (--out),
    reproduce, compare, montecarlo or sweep, or of a ROS 2 bag (see 'omnihinf ros import').
    """
    from omnihinf.presentation.report import write_report
    from omnihinf.ros.bag import is_bag

    if is_bag(folder):  # a ROS 2 bag: read it into a run folder first (omnihinf ros import)
        import tempfile

        from omnihinf.ros.bag import import_bag

        bag = Path(folder).resolve()
        target = out_file or str(bag.with_name(bag.name + "_report.html"))
        with tempfile.TemporaryDirectory() as tmp:
            run_dir = Path(tmp) / bag.name
            import_bag(bag, run_dir)
            console.print(f"wrote {write_report(run_dir, target)}", markup=False, highlight=False)
        return
    console.print(f"wrote {write_report(folder, out_file)}", markup=False, highlight=False)


@click.command()
@click.argument("trajectory", type=click.Path())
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
@params_option("TOML with the robot's geometry (d, r), as for simulate.")
@friendly_errors
def animate(trajectory, out_file, speed, fps, dpi, params_file) -> None:
    """Animate a trajectory.csv (from simulate --out) or a ROS 2 bag.

    The robot from above with its wheels, torque arrows, heading, the reference and the trail.
    """
    from omnihinf.errors import ConfigError
    from omnihinf.presentation.animate import animate as _animate

    params = RobotParams.from_toml(params_file) if params_file else None
    from omnihinf.ros.bag import is_bag

    if is_bag(trajectory):  # a ROS 2 bag (omnihinf ros import)
        from omnihinf.ros.bag import read_bag

        trajectory = read_bag(trajectory, params=params)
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


@click.command()
@params_option("Robot TOML (default: the built-in robot).")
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
@design_option()
@click.option(
    "--prefix",
    default="omnihinf",
    show_default=True,
    help="Start of every C name of the library (several robots in one firmware).",
)
@friendly_errors
def codegen(
    params_file, dt, form, rho, r_weight, float32, out, design="continuous", prefix="omnihinf"
) -> None:
    """Write the C controller and filter for one robot (C99, Makefile, CMake, example)."""
    from omnihinf.codegen import generate

    params = load_params(params_file)
    files = generate(
        out,
        params,
        dt=dt,
        form=form,
        rho=rho,
        r=r_weight,
        float32=float32,
        design=design,
        prefix=prefix,
    )
    console.print(
        f"wrote {len(files)} files to {out}/ (build: make -C {out})", markup=False, highlight=False
    )


@click.command()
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

    from omnihinf.bench import THREAD_ENV

    # a fresh process, so single-threaded BLAS/OpenMP pools take effect before numpy loads
    env = {**os.environ, **THREAD_ENV}
    cmd = [sys.executable, "-m", "omnihinf.bench"] + (["--json", json_file] if json_file else [])
    cmd += ["--quick"] if quick else []
    rc = subprocess.call(cmd, env=env)
    if rc:
        _fail(f"bench: the benchmark process failed (exit code {rc})")
    if json_file:
        console.print(f"wrote {json_file}")


@click.command()
@click.argument("log", nargs=-1, required=True, type=click.Path())
@click.option(
    "--known",
    "known_file",
    type=click.Path(dir_okay=False),
    default=None,
    help="TOML of what you know: at least r, d, I; any other key fixes that parameter.",
)
@params_option(
    "Nominal robot TOML: the fit's prior, kept for parameters the logs do not excite "
    "(default: the built-in robot)."
)
@click.option(
    "--form",
    type=click.Choice(["rigid", "paper"]),
    default="rigid",
    show_default=True,
    help="Model form fitted.",
)
@click.option(
    "--validate",
    "validate_logs",
    multiple=True,
    type=click.Path(),
    help="Held-out LOG for validation (repeatable): open-loop windows, one-step error.",
)
@click.option(
    "--window",
    type=click.FloatRange(min=0.05),
    default=1.0,
    show_default=True,
    help="Shooting window of the fit, s.",
)
@click.option(
    "--validate-window",
    type=click.FloatRange(min=0.05),
    default=2.0,
    show_default=True,
    help="Open-loop prediction window of --validate, s.",
)
@click.option(
    "--report",
    "report_dir",
    type=click.Path(file_okay=False),
    default=None,
    help="Write identify.json and figures (parameters, residuals, validation) here.",
)
@click.option(
    "--friction-eps",
    type=click.FloatRange(min=0.0),
    default=0.0,
    show_default=True,
    help="Coulomb law of the fitted model: 0 sign (the project's plants), > 0 tanh(v/eps), m/s.",
)
@click.option("--fit-inertia", is_flag=True, hidden=True, help="Old form (see --known).")
@click.option("--smooth", type=int, default=0, hidden=True, help="Old form, ignored.")
@out_file_option(
    "Fitted robot TOML (complete: loads with --params and codegen); "
    "standard errors in the .json beside it."
)
@friendly_errors
def identify(
    log,
    known_file,
    params_file,
    form,
    validate_logs,
    window,
    validate_window,
    report_dir,
    friction_eps,
    fit_inertia,
    smooth,
    out_file,
) -> None:
    """Fit M, J and friction to logged poses and motor torques (output error).

    Fit M, J, Bv, Bvn, Bw, Cv, Cvn, Cw to one or more LOGs (CSV t,x,y,theta,u1..u4, a
    trajectory.csv of simulate, or a ROS 2 bag folder) by output error with multiple
    shooting, started from an equation-error fit. Standard errors, residuals and
    parameters the logs do not excite are reported; see docs/identify.md.
    """
    from omnihinf.cli.identify import fit_logs
    from omnihinf.cli.options import warn

    known = _known(known_file, params_file, fit_inertia)
    if smooth:
        warn("identify --smooth is no longer used: the output-error fit needs no smoothing")
    fit_logs(
        log,
        known,
        params_file,
        form,
        validate_logs,
        (window, validate_window),
        report_dir,
        out_file,
        friction_eps,
    )


def _known(known_file, params_file, fit_inertia) -> dict:
    """The known parameters: ``--known``, or the old form's ``--params`` r, d, I (M, J)."""
    from omnihinf.cli.options import warn
    from omnihinf.errors import ConfigError
    from omnihinf.model.params import read_toml

    if known_file:
        data = read_toml(known_file)
        data = data.get("robot", data) if isinstance(data.get("robot"), dict) else data
        data = {k: v for k, v in data.items() if k != "controller"}
        for k, v in data.items():
            if isinstance(v, bool) or not isinstance(v, (int, float)):
                raise ConfigError(f"--known: {known_file}: key {k!r} must be a number, got {v!r}")
        if fit_inertia:
            warn("identify --fit-inertia is implied: M and J are fitted unless --known fixes them")
        return {k: float(v) for k, v in data.items()}
    p = RobotParams.from_toml(params_file) if params_file else RobotParams()
    keys = ("r", "d", "I", "u_max") + (() if fit_inertia else ("M", "J"))
    source = "--params" if params_file else "the built-in robot"
    warn(
        f"identify without --known: {', '.join(keys)} taken from {source} as known"
        + ("" if fit_inertia else " (add --fit-inertia to fit M and J)")
        + "; give them in --known instead"
    )
    return {k: getattr(p, k) for k in keys}


@click.command()
@params_option("Nominal robot TOML: torque limit and model (default: the built-in robot).")
@click.option("--duration", type=float, default=40.0, show_default=True, help="Length, s.")
@click.option("--dt", type=float, default=0.01, show_default=True, help="Sample period, s.")
@click.option(
    "--half-width",
    type=float,
    default=1.0,
    show_default=True,
    help="Space limit: |x|, |y| stay below it, m (the robot starts at the centre).",
)
@click.option(
    "--heading", type=float, default=1.5, show_default=True, help="Heading limit |theta|, rad."
)
@click.option("--vmax", type=float, default=1.0, show_default=True, help="Speed limit, m/s.")
@click.option(
    "--torque-margin",
    type=float,
    default=0.5,
    show_default=True,
    help="Fraction of u_max the nominal torques may use (the rest is the controller's).",
)
@seed_option(help="Seed of the multisine phases.")
@click.option(
    "--out",
    "out_file",
    type=click.Path(dir_okay=False),
    required=True,
    help="Reference CSV t,x,y,theta to write (track it and log poses and torques).",
)
@friendly_errors
def excite(
    params_file, duration, dt, half_width, heading, vmax, torque_margin, seed, out_file
) -> None:
    """Write an excitation reference for identification (multisine in x, y, theta).

    Track it with your controller (or 'omnihinf simulate --path OUT'), log t, x, y, theta
    and the motor torques u1..u4, then run 'omnihinf identify'.
    """
    from omnihinf.identification.excite import excitation_reference

    params = load_params(params_file)
    ex = excitation_reference(
        params,
        duration=duration,
        dt=dt,
        seed=seed,
        half_width=half_width,
        heading=heading,
        vmax=vmax,
        torque_margin=torque_margin,
    )
    ex.to_csv(out_file)
    console.print(
        f"wrote {out_file}: {duration:g} s, peak speed {ex.peak_speed:.3g} m/s, nominal peak "
        f"torque {100 * ex.peak_torque / params.u_max:.0f} % of u_max; track it and log "
        "t,x,y,theta,u1..u4 for 'omnihinf identify'",
        markup=False,
        highlight=False,
    )


@click.command()
@click.option(
    "--path",
    "path",
    required=True,
    help="Built-in path (path1..6, setpoint1..6) or a CSV file with header t,x,y,theta.",
)
@params_option("TOML file with robot parameters (and an optional [controller] table).")
@click.option(
    "--every",
    type=int,
    default=100,
    show_default=True,
    help="Check every N-th control step (the last one always).",
)
@out_option(help="Write certificate.csv, certificate.json and certificate.png here.", required=True)
@model_option()
@plant_option(["rigid", "paper"], "Plant model form.")
@estimator_option(["none", "hinf", "ekf"], "none", "Act on a filter's estimate (see simulate).")
@duration_option()
@dt_option()
@seed_option(help=None)
@friendly_errors
def certify(path, params_file, every, out, model, plant, estimator, duration, dt, seed) -> None:
    """Check the H-infinity claim at sampled steps of a run.

    Check the H-infinity claim (gain from L d to Q^(1/2) e below rho, stability margin, sampled-data
    spectral radius) at sampled steps of a run; CSV, JSON and a figure.
    """
    from omnihinf.errors import ConfigError
    from omnihinf.experiments.certify import certify as _certify
    from omnihinf.experiments.certify import report_lines, write

    if not dt > 0:
        raise ConfigError(f"--dt: must be > 0, got {dt:g}")
    if every < 1:
        raise ConfigError(f"--every: need a whole number of steps >= 1, got {every}")
    params = load_params(params_file)
    weights = file_weights(params, params_file, dt, model)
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
