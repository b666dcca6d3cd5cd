"""``omnihinf report``, ``animate``, ``codegen``, ``bench``, ``identify``, ``certify``."""

from __future__ import annotations

import sys
from pathlib import Path

import click
from rich.table import Table

from omnihinf.cli.app import (
    _fail,
    console,
    friendly_errors,
    main,
)
from omnihinf.cli.options import (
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


@main.command()
@click.argument("folder", type=click.Path(file_okay=False))
@out_file_option("HTML file to write (default FOLDER/report.html).")
@friendly_errors
def report(folder, out_file) -> None:
    """One self-contained HTML report of an output folder.

    One self-contained HTML report (opens with no network) of an output folder of simulate (--out),
    reproduce, compare, montecarlo or sweep.
    """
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
@params_option("TOML with the robot's geometry (d, r), as for simulate.")
@friendly_errors
def animate(trajectory, out_file, speed, fps, dpi, params_file) -> None:
    """Animate a trajectory.csv (from simulate --out).

    The robot from above with its wheels, torque arrows, heading, the reference and the trail.
    """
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
@friendly_errors
def codegen(params_file, dt, form, rho, r_weight, float32, out) -> None:
    """Write the C controller and filter for one robot (C99, Makefile, CMake, example)."""
    from omnihinf.core.codegen import generate

    params = load_params(params_file)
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
@params_option("TOML with the known r, d, I (and M, J unless --fit-inertia).")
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
@out_file_option("Write the fitted parameters as TOML (loads back with --params).")
@friendly_errors
def identify(log, params_file, form, fit_inertia, smooth, out_file) -> None:
    """Fit Bv, Bvn, Bw, Cv, Cvn, Cw by least squares to a trajectory.csv-style LOG."""
    from omnihinf.io import atomic_write_text
    from omnihinf.mujoco.identify import identify_log

    params = load_params(params_file)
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
    from omnihinf.studies.certify import certify as _certify
    from omnihinf.studies.certify import report_lines, write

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
