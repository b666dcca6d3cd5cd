"""The work of ``omnihinf identify``: read the logs, fit, validate, print and write."""

from __future__ import annotations

from pathlib import Path

from rich.table import Table

from omnihinf.cli.app import console
from omnihinf.cli.options import load_params, warn


def read_segments(paths, gear_ratio: float) -> list:
    """Gap-free segments of every log (a warning names the logs split at gaps)."""
    from omnihinf.errors import ConfigError
    from omnihinf.identification.logs import MIN_SEGMENT, read_log, split_gaps

    out = []
    for p in paths:
        log = read_log(p, gear_ratio)
        segs = split_gaps(log)
        if not segs:
            raise ConfigError(
                f"log: {Path(p).name} has no gap-free stretch of {MIN_SEGMENT} samples "
                f"({log.n} samples); log longer"
            )
        kept = sum(s.n for s in segs)
        if len(segs) != 1 or kept != log.n:
            warn(
                f"{Path(p).name}: split at time gaps into {len(segs)} segments "
                f"({log.n - kept} samples in segments too short to fit dropped)"
            )
        out.extend(segs)
    return out


def fit_logs(
    logs, known, params_file, form, validate_logs, windows, report_dir, out_file, eps=0.0
) -> None:
    """Fit, print the table, validate, write the TOML, its JSON and the report.

    ``windows`` is ``(shooting window, validation window)`` in s.
    """
    window, vwindow = windows
    from omnihinf.identification.fit import check_known, fit
    from omnihinf.identification.validate import validate
    from omnihinf.io import atomic_write_json, atomic_write_text

    check_known(known)
    nominal = load_params(params_file)
    segs = read_segments(logs, float(known["I"]))
    res = fit(segs, known, nominal, form=form, window=window, eps=eps)
    console.print(_table(res, logs))
    rms = ", ".join(f"{a} {v:.3g}" for a, v in zip(("x", "y", "theta"), res.sigma, strict=True))
    console.print(
        f"{res.n_samples} samples, {res.n_windows} windows of {window:g} s, "
        f"{res.n_segments} segments; residual RMS {rms} (m, m, rad); "
        f"{res.seconds:.1f} s ({res.cpu_seconds:.1f} s CPU)",
        markup=False,
        highlight=False,
    )
    missing = [k for k in res.free if not res.excited[k]]
    if missing:
        warn(
            f"the logs do not excite {', '.join(missing)} (relative standard error > "
            f"{100 * res.rel_tol:.0f} %): nominal values kept; log more of that motion"
        )
    validation = {}
    if validate_logs:
        vsegs = read_segments(validate_logs, float(known["I"]))
        validation = {
            "nominal": validate(res.nominal, vsegs, form, vwindow, res.eps),
            "fitted": validate(res.params, vsegs, form, vwindow, res.eps),
        }
        console.print(_validation_table(validation))
    summary = res.summary()
    if validation:
        summary["validation"] = {k: v.summary() for k, v in validation.items()}
    if out_file:
        atomic_write_text(out_file, res.to_toml())
        side = Path(out_file).with_suffix(".json")
        atomic_write_json(side, summary)
        console.print(f"wrote {out_file} and {side}", markup=False, highlight=False)
    if report_dir:
        from omnihinf.presentation.identify_report import write_report

        paths = write_report(report_dir, res, validation or None)
        console.print(f"wrote {len(paths)} files to {report_dir}/", markup=False, highlight=False)


def _table(res, logs) -> Table:
    names = ", ".join(Path(p).name for p in logs)
    tab = Table(title=f"omnihinf identify {names} ({res.form} form)")
    for col in ("parameter", "fitted", "95 % interval", "start", "nominal", "status"):
        tab.add_column(col, justify="right")
    for k in res.free:
        v, s = res.value[k], res.stderr[k]
        tab.add_row(
            k,
            f"{v:.5g}",
            f"+- {1.96 * s:.2g}",
            f"{getattr(res.start, k):.5g}",
            f"{getattr(res.nominal, k):.5g}",
            "fitted" if res.excited[k] else "NOT EXCITED (nominal kept)",
        )
    for k, v in res.known.items():
        tab.add_row(k, f"{v:.5g}", "", "", "", "known")
    return tab


def _validation_table(runs) -> Table:
    tab = Table(title="validation on held-out logs (RMS: x m, y m, theta rad)")
    for col in ("model", "open loop x", "y", "theta", "one step x", "y", "theta"):
        tab.add_column(col, justify="right")
    for name, v in runs.items():
        tab.add_row(
            name,
            *(f"{e:.3g}" for e in v.open_loop_rms),
            *(f"{e:.3g}" for e in v.one_step_rms),
        )
    return tab
