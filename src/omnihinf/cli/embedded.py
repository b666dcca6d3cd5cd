"""``omnihinf pil``: the generated C code on an emulated Cortex-M, the plant on the host."""

from __future__ import annotations

import click

from omnihinf.cli.app import console, friendly_errors, main
from omnihinf.cli.options import load_params, params_option


@main.command()
@params_option("Robot TOML (default: the built-in robot).")
@click.option("--path", default="path1", show_default=True, help="Built-in path or CSV file.")
@click.option("--duration", type=float, default=2.0, show_default=True, help="Simulated s.")
@click.option(
    "--target",
    type=click.Choice(["cortex-m4f", "cortex-m7"]),
    required=True,
    help="cortex-m4f: QEMU mps2-an386, float32 build; cortex-m7: mps2-an500, double build.",
)
@click.option("--dt", type=float, default=1e-3, show_default=True, help="Control period, s.")
@click.option(
    "--precision",
    type=click.Choice(["auto", "float32", "double"]),
    default="auto",
    show_default=True,
    help="Build of the target (auto: float32 on the M4F, double on the M7).",
)
@click.option("--seed", type=int, default=0, show_default=True, help="Sensor noise seed.")
@click.option(
    "--out",
    type=click.Path(file_okay=False),
    required=True,
    help="Folder for trajectory.csv, metrics.json and the code that ran.",
)
@friendly_errors
def pil(params_file, path, duration, target, dt, precision, seed, out) -> None:
    """Run the generated controller and filter in QEMU, closing the loop on the host.

    Needs qemu-system-arm, gcc-arm-none-eabi and libnewlib-arm-none-eabi (Debian).
    """
    from omnihinf.codegen.pil import run_pil

    params = load_params(params_file)
    f32 = None if precision == "auto" else precision == "float32"
    m = run_pil(params, path, duration, target, out, dt=dt, float32=f32, seed=seed)
    ins = m["instructions_ctrl_step"]
    console.print(
        f"{m['target']} {m['precision']}: {m['steps']} steps, error steps "
        f"{sum(m['error_steps'].values())}, position RMSE {m['rmse_pos']:.4g} m "
        f"({m['rmse_pos_ratio_to_host_double']:.4f}x the host double run), controller step "
        f"{ins['warm_mean']:.0f} instructions (mean after the first), stack "
        f"{m['stack_api_bytes']} B, library flash {m['library_flash_linked_bytes']} B; "
        f"wrote {out}/metrics.json and trajectory.csv",
        markup=False,
        highlight=False,
    )
