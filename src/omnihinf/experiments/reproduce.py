"""``omnihinf reproduce``: the paper's Section 6 (Tables 1-3, Figures 3-12) on our paths.

Every case is a closed loop with **estimation-based control**: the controller acts on
the H-infinity Kalman filter's estimate built from noisy measurements of x, y and
heading (:data:`omnihinf.estimation.tuning.DEFAULT_NOISE`), as in the paper.

Cases
-----
``<path>`` (path1..path6)
    Table 1 (tracking RMSE of x1..x6) and Table 3's H-infinity KF column (estimation
    RMSE ``x_hat - x``); Figures 3-5 (xy tracking).
``<setpoint>`` (setpoint1..setpoint6)
    Figures 6-12: x1, x3, x5 real / estimated / reference and the four inputs.
``path3_bw<pct>`` (pct = 10..60)
    Table 2: the plant's ``Bw`` is ``(1 + pct/100)`` times nominal; the controller and
    the filter keep the nominal value. 0 % is the Table 1 ``path3`` case (the paper's
    0 % row equals its Table 1 path 3 row too). ``table3_bw`` compares the two filters'
    estimation RMSE on these runs (model mismatch).

Table 3's EKF column replays an :class:`~omnihinf.estimation.filters.ExtendedKalmanFilter`
(same model, discretisation, ``Q``, ``R`` and ``P0``) on the *same* measurements and
applied inputs logged in each path run: a paired comparison on identical data.

Each finished case is written to ``<out>/cases/<name>.json`` at once (atomically) and
a rerun skips the cases already on disk that were computed with the same settings,
package version and code (``reuse_key``, :mod:`omnihinf.provenance`; ``fresh=True``
recomputes all), so an interrupted run resumes where it stopped; ``settings.json``
records every setting (a rerun with other settings into the same directory is refused,
so tables never mix settings). Cases run in parallel
processes (``jobs``, default 2); results do not depend on ``jobs``.
"""

from __future__ import annotations

import json
import os
import time
from collections.abc import Callable
from concurrent.futures import as_completed
from dataclasses import replace
from pathlib import Path
from typing import cast

import numpy as np

from omnihinf.errors import ConfigError, FilterError
from omnihinf.estimation.filters import (
    DEFAULT_NOISE,
    DEFAULT_THETA,
    REDUCE_MARGIN,
    ExtendedKalmanFilter,
    default_filter_tuning,
)
from omnihinf.estimation.tuning import DEFAULT_ACCEL_FRACTION
from omnihinf.io import atomic_write_json, atomic_write_text
from omnihinf.model.equations import Form, OmniModel
from omnihinf.model.params import RobotParams
from omnihinf.provenance import code_stamp, result_key
from omnihinf.runtime.workers import WorkerPool
from omnihinf.sim.experiment import RunConfig, run
from omnihinf.sim.metrics import compute_metrics
from omnihinf.sim.references import PATHS, SETPOINTS

#: Paper, Table 1 (RMSE of x1..x6 per path), as printed.
PAPER_TABLE1 = {
    "path1": [2.8e-3, 0.1e-3, 1.6e-3, 0.1e-3, 0.1e-3, 0.1e-3],
    "path2": [1.8e-3, 0.1e-3, 1.9e-3, 0.1e-3, 0.2e-3, 0.1e-3],
    "path3": [2.1e-3, 0.1e-3, 1.1e-3, 0.1e-3, 0.1e-3, 0.1e-3],
    "path4": [1.2e-3, 0.1e-3, 1.1e-3, 0.1e-3, 0.2e-3, 0.1e-3],
    "path5": [8.5e-3, 0.6e-3, 1.1e-3, 0.6e-3, 0.7e-3, 0.3e-3],
    "path6": [6.5e-3, 0.1e-3, 3.3e-3, 0.1e-3, 1.3e-3, 0.1e-3],
}
#: Paper, Table 2 (RMSE of x1..x6 against the change of Bw, %), as printed.
PAPER_TABLE2 = {
    "0%": [2.1e-3, 0.1e-3, 1.1e-3, 0.1e-3, 0.1e-3, 0.1e-3],
    "10%": [2.6e-3, 0.1e-3, 1.2e-3, 0.1e-3, 0.1e-3, 0.1e-3],
    "20%": [2.8e-3, 0.1e-3, 1.2e-3, 0.1e-3, 0.1e-3, 0.1e-3],
    "30%": [3.2e-3, 0.1e-3, 1.2e-3, 0.1e-3, 0.1e-3, 0.1e-3],
    "40%": [3.7e-3, 0.1e-3, 1.2e-3, 0.1e-3, 0.2e-3, 0.1e-3],
    "50%": [3.9e-3, 0.1e-3, 1.2e-3, 0.1e-3, 0.2e-3, 0.1e-3],
    "60%": [4.0e-3, 0.1e-3, 1.2e-3, 0.1e-3, 0.2e-3, 0.1e-3],
}
#: Paper, Table 3 (H-infinity KF estimation RMSE of x1..x6 per path), as printed
#: (path 2, x4 reads 0.1e-5 in the print; kept as printed).
PAPER_TABLE3 = {
    "path1": [2.6e-3, 0.1e-3, 1.6e-3, 0.1e-3, 0.1e-3, 0.1e-3],
    "path2": [1.8e-3, 0.1e-3, 1.9e-3, 0.1e-5, 0.2e-3, 0.1e-3],
    "path3": [2.1e-3, 0.1e-3, 1.2e-3, 0.1e-3, 0.1e-3, 0.1e-3],
    "path4": [1.7e-3, 0.1e-3, 1.0e-3, 0.1e-3, 0.1e-3, 0.1e-3],
    "path5": [3.3e-3, 0.3e-3, 2.5e-3, 0.1e-3, 0.4e-3, 0.1e-3],
    "path6": [6.4e-3, 0.1e-3, 3.3e-3, 0.4e-3, 1.4e-3, 0.1e-3],
}

#: Table 2 path and Bw changes (%).
TABLE2_PATH = "path3"
BW_CHANGES = (0, 10, 20, 30, 40, 50, 60)


#: Units of x1..x6 (table headers).
STATE_UNITS = ("m", "m/s", "m", "m/s", "rad", "rad/s")


def _fmt(v: float) -> str:
    return f"{v:.2e}"


def table_markdown(
    rows: dict[str, list[float]], paper: dict[str, list[float]] | None, key: str = "path"
) -> str:
    """Markdown table of RMSE x1..x6 (units in the header), with the paper's values beside ours."""
    head = [key] + [f"RMSE x{i} ({u})" for i, u in enumerate(STATE_UNITS, 1)]
    lines = ["| " + " | ".join(head) + " |", "|" + "---|" * len(head)]
    names = list(rows)
    for j, (name, vals) in enumerate(rows.items()):
        label = name if "(" in name else f"{name} (ours)"
        lines.append("| " + " | ".join([label] + [_fmt(v) for v in vals]) + " |")
        base = name.split(" ")[0]
        last = j + 1 == len(names) or names[j + 1].split(" ")[0] != base
        if paper and base in paper and last:
            lines.append(
                "| " + " | ".join([f"{base} (paper)"] + [_fmt(v) for v in paper[base]]) + " |"
            )
    return "\n".join(lines) + "\n"


def table_csv(
    rows: dict[str, list[float]], paper: dict[str, list[float]] | None, key: str = "path"
) -> str:
    """CSV with columns ``<key>,source,x1..x6``: a plain table, the header its first line.

    ``pandas.read_csv``, ``numpy.genfromtxt(f, delimiter=",", names=True)`` and polars read
    it with their defaults (numeric columns numeric); the units of x1..x6
    (:data:`STATE_UNITS`) are in the Markdown tables' headers and in ``settings.json``
    (``table_units``).
    """
    lines = [f"{key},source," + ",".join(f"x{i}" for i in range(1, 7))]
    for name, vals in rows.items():
        base, _, src = name.partition(" ")
        src = src.strip("()") or "ours"
        lines.append(f"{base},{src}," + ",".join(f"{v:.6e}" for v in vals))
        if paper and base in paper and (src in ("ours", "hinf")):
            lines.append(f"{base},paper," + ",".join(f"{v:.6e}" for v in paper[base]))
    return "\n".join(lines) + "\n"


def _pair(noise) -> tuple[float, float]:
    """The noise levels ``(position std, heading std)`` as a tuple (``RunConfig`` checks them)."""
    return cast("tuple[float, float]", tuple(noise))


def case_configs(
    seed: int = 0,
    dt: float = 1e-3,
    duration: float | None = None,
    noise: tuple[float, float] = DEFAULT_NOISE,
    params: RobotParams | None = None,
    faults=None,
    plant: str = "rigid",
) -> dict[str, RunConfig]:
    """Every case of the reproduction, by name (see the module docstring).

    ``faults`` (an :class:`omnihinf.sim.faults.FaultConfig`) is injected in every case; ``plant`` is
    ``"rigid"`` (the analytic model) or ``"mujoco"`` (the MuJoCo robot).
    """
    params = params if params is not None else RobotParams()
    base = RunConfig(
        params=params,
        dt=dt,
        duration=duration,
        seed=seed,
        estimator="hinf",
        noise=_pair(noise),
        faults=faults,
        plant=plant,
    )
    cases = {name: replace(base, path=name) for name in list(PATHS) + list(SETPOINTS)}
    for pct in BW_CHANGES[1:]:
        pp = params.replace(Bw=params.Bw * (1 + pct / 100))
        cases[f"{TABLE2_PATH}_bw{pct}"] = replace(base, path=TABLE2_PATH, plant_params=pp)
    return cases


def replay_ekf(res, cfg: RunConfig) -> np.ndarray:
    """Run the EKF on a run's logged measurements ``y_k`` and applied inputs ``u_k``.

    Same model, discretisation, ``Q``, ``R``, ``P0`` and call order as the closed loop
    (``update(y_k)``, then ``predict(u_k)``); returns its estimates, shape ``(K, 6)``.
    """
    model = OmniModel(cfg.params, cast("Form", cfg.model))
    Q, R = default_filter_tuning(cfg.params, cfg.dt, cfg.noise_levels)
    ekf = ExtendedKalmanFilter(model, cfg.dt, Q, R, prediction=cfg.filter_prediction)
    ekf.reset(res.x[0].copy())
    fb = ekf.core_filter()
    if fb is not None:  # the whole replay in the core, no Python per step but the call
        return _replay_core(fb, res.y, res.u)
    out = np.empty_like(res.x)
    for k in range(res.t.size):
        out[k] = ekf.update(res.y[k])
        ekf.predict(res.u[k])
    return out


def _replay_core(fb, Y: np.ndarray, U: np.ndarray) -> np.ndarray:
    """``update(y_k)``, ``predict(u_k)`` on the core's filter struct ``fb``; the posteriors.

    A non-finite ``y_k`` skips that update, as :meth:`ExtendedKalmanFilter.update` does.
    """
    from omnihinf import core as _c

    Y = np.ascontiguousarray(Y, dtype=float)
    U = np.ascontiguousarray(U, dtype=float)
    if not np.isfinite(U).all():
        raise ConfigError("u: the logged inputs are not finite")
    upd, pred = _c._core.filter_update, _c._core.filter_predict
    buf, x_post = fb.buf, fb.v["x_post"]
    out = np.empty((Y.shape[0], x_post.size))
    for k in range(Y.shape[0]):
        st = upd(buf, Y[k])
        if st < 0 and st != _c.ERR_NONFINITE:
            raise FilterError(f"EKF replay: update {k} failed ({_c.STATUS.get(st, st)})")
        out[k] = x_post
        pred(buf, U[k])
    return out


def _wants_figures(name: str, cfg: RunConfig) -> bool:
    """Whether a case has figures (the Bw robustness runs have none)."""
    return cfg.plant_params is None


def _figure_files(fig_dir: Path, name: str) -> list[Path]:
    return [fig_dir / f"{name}_{kind}.png" for kind in ("xy", "states", "inputs")]


def _sim_case(name: str, cfg: RunConfig, case_file: str, keep: bool):
    """Simulate one case, write its JSON; return ``(metrics, run or None)``.

    The run itself comes back (``keep``) for its figures, drawn by :func:`_plot_case`
    as a task of its own so the cases' numbers all finish first.
    """
    from omnihinf.model.angles import state_error

    t0 = time.perf_counter()
    res = run(cfg)
    m = compute_metrics(res)
    if name in PATHS or name.startswith(f"{TABLE2_PATH}_bw"):
        xe = replay_ekf(res, cfg)
        e = state_error(xe, res.x)
        m["ekf_estimation_rmse"] = {
            f"x{i + 1}": float(v) for i, v in enumerate(np.sqrt(np.mean(e * e, axis=0)))
        }
    m["wall_s"] = time.perf_counter() - t0
    m["reuse_key"] = result_key(cfg)  # settings + version + code hash (provenance.py)
    atomic_write_json(case_file, m)
    return m, (res if keep and _wants_figures(name, cfg) else None)


def _plot_case(res, fig_dir: str, name: str) -> str:
    """Write one case's three figures (xy, states, inputs); returns ``name``."""
    from omnihinf.plotting import plot_run

    plot_run(res, fig_dir, stem=name)
    return name


def _rows(summary: dict, names, key: str = "rmse") -> dict[str, list[float]]:
    return {n: [summary[n][key][f"x{i}"] for i in range(1, 7)] for n in names}


def settings_dict(
    seed: int,
    dt: float,
    duration: float | None,
    noise: tuple[float, float],
    params: RobotParams,
    plant: str = "rigid",
) -> dict:
    """Every setting of a reproduction (written to ``settings.json``)."""
    Q, R = default_filter_tuning(params, dt, noise)
    return {
        "seed": seed,
        "dt": dt,
        "duration": duration,
        "duration_note": "None: each reference's own (20 s paths, 17.5 s setpoints)",
        "feedback": "estimation-based (H-infinity Kalman filter)",
        "measured": ["x1 (x, m)", "x3 (y, m)", "x5 (heading, rad)"],
        "noise_pos_std_m": noise[0],
        "noise_heading_std_rad": noise[1],
        "model": "rigid",
        "plant": plant,
        "plant_integrator": "rk4, 4 substeps" if plant != "mujoco" else "MuJoCo",
        "code": code_stamp(),
        "controller": "hinf (default tuning, omnihinf.control.tuning), no feed-forward, "
        "actuator limit u_max in the plant",
        "filter": {
            "theta": DEFAULT_THETA,
            "W": "auto (Kalman steady-state information)",
            "on_infeasible": "reduce",
            "reduce_margin": REDUCE_MARGIN,
            "prediction": "linear",
            "discretisation": "zoh",
            "P0": "Kalman steady state at rest",
            "Q": f"white acceleration, std = {DEFAULT_ACCEL_FRACTION} x peak acceleration",
            "Q_diag": [float(v) for v in np.diag(Q)],
            "R_diag": [float(v) for v in np.diag(R)],
        },
        "table2": {
            "path": TABLE2_PATH,
            "Bw_changes_pct": list(BW_CHANGES),
            "note": "plant Bw only; controller and filter keep the nominal Bw",
        },
        "table3_ekf": "EKF replayed on the same logged y and u (paired comparison)",
        "table_units": {f"x{i}": u for i, u in enumerate(STATE_UNITS, 1)},
        "params": {
            k: getattr(params, k)
            for k in ("M", "J", "r", "d", "I", "Bv", "Bvn", "Bw", "Cv", "Cvn", "Cw", "u_max")
        },
    }


def reproduce(
    out: str | Path = "results",
    seed: int = 0,
    dt: float = 1e-3,
    duration: float | None = None,
    plots: bool = True,
    progress: Callable[[str, int, int], None] | None = None,
    jobs: int | None = None,
    noise: tuple[float, float] = DEFAULT_NOISE,
    only: list[str] | None = None,
    faults=None,
    plant: str = "rigid",
    fresh: bool = False,
    on_start: Callable[[int, int, int], None] | None = None,
) -> dict:
    """Run every case, write tables and figures into ``out``; return the summary.

    Parameters
    ----------
    out : path
        Output directory (``cases/``, ``figures/``, ``table1..3.{md,csv}``,
        ``settings.json``, ``summary.md``).
    seed : int
        Seed of every random draw (sensor noise); results are identical for a seed.
    dt : float
        Control and sampling period, s.
    duration : float or None
        Shorten every run (s; ``None``: the references' own durations).
    plots : bool
        Write the figures.
    progress : callable, optional
        ``progress(name, done, total)`` after each finished (or skipped) case and after
        each case's figures (``name`` then ends in ``" (figures)"``); ``total`` counts both.
    jobs : int, optional
        Worker processes (default ``min(2, cpu_count)``; 1 runs in this process).
    noise : (float, float)
        Measurement noise std (m, rad).
    only : list of str, optional
        Run only these case names (tests); tables need all cases.
    faults : omnihinf.sim.faults.FaultConfig, optional
        Faults injected in every case (recorded in ``settings.json``).
    plant : {"rigid", "mujoco"}
        The plant every case runs on (the controller and filter keep the rigid model).
    fresh : bool
        Recompute every case, even those on disk. Otherwise a case file is reused only
        when its ``reuse_key`` (settings, package version and code hash,
        :func:`omnihinf.provenance.result_key`) matches; stale cases are recomputed.
    on_start : callable, optional
        ``on_start(reused, total, jobs)`` once, before the first case runs (``total``:
        the number of cases).
    """
    out = Path(out)
    cases_dir = out / "cases"
    fig_dir = out / "figures"
    cases_dir.mkdir(parents=True, exist_ok=True)
    params = RobotParams()
    settings = settings_dict(seed, dt, duration, _pair(noise), params, plant)
    settings["faults"] = faults.as_dict() if faults is not None else None
    sfile = out / "settings.json"
    _check_settings(out, settings, fresh)
    atomic_write_json(sfile, settings)
    configs = case_configs(seed, dt, duration, _pair(noise), params, faults, plant)
    if only is not None:
        configs = {n: c for n, c in configs.items() if n in only}
    summary, todo = _plan_cases(configs, cases_dir, fig_dir, plots, fresh)
    figs = str(fig_dir) if plots else None
    n_figs = sum(1 for name, cfg, _, keep in todo if keep and _wants_figures(name, cfg))
    tick = _Ticker(progress, len(configs) + n_figs)  # every case, then every case's figures
    for name in summary:
        tick(name)
    jobs = jobs if jobs is not None else min(2, os.cpu_count() or 1)
    if on_start:
        on_start(len(summary), len(configs), max(1, min(jobs, len(todo))))
    t0 = time.perf_counter()
    _run_cases(todo, figs, jobs, summary, tick)
    wall = time.perf_counter() - t0
    if only is not None:
        return summary
    write_tables(out, summary)
    settings["last_run_wall_s"] = wall
    settings["cases_run_in_last_run"] = len(todo)
    atomic_write_json(sfile, settings)
    return summary


#: The settings a reproduction's cases depend on (a folder holding others is refused).
_CORE_SETTINGS = (
    "seed",
    "dt",
    "duration",
    "noise_pos_std_m",
    "noise_heading_std_rad",
    "filter",
    "params",
    "faults",
    "plant",
)


def _check_settings(out: Path, settings: dict, fresh: bool) -> None:
    """Refuse an ``out`` whose cases were run with other settings (unless ``fresh``)."""
    sfile, cases_dir = out / "settings.json", out / "cases"
    if not sfile.exists():
        return
    old = json.loads(sfile.read_text())
    old_core = {k: old.get(k) for k in _CORE_SETTINGS}
    old_core["plant"] = old_core["plant"] or "rigid"
    new_core = json.loads(json.dumps({k: settings[k] for k in old_core}))
    if old_core != new_core and any(cases_dir.glob("*.json")) and not fresh:
        raise ConfigError(
            f"out: {out} holds cases run with other settings "
            f"({sfile}); use another out folder or delete {cases_dir}"
        )


def _plan_cases(configs: dict, cases_dir: Path, fig_dir: Path, plots: bool, fresh: bool):
    """``(summary, todo)``: the cases reused from disk and those to run.

    A case is reused when its file's ``reuse_key`` matches and its figures (if it has
    any and ``plots``) exist; ``todo`` holds ``(name, config, case file, keep run)``.
    """
    summary: dict[str, dict] = {}
    todo = []
    for name, cfg in configs.items():
        case_file = cases_dir / f"{name}.json"
        old = json.loads(case_file.read_text()) if case_file.exists() and not fresh else {}
        stale_figs = (
            plots
            and _wants_figures(name, cfg)
            and not all(f.exists() for f in _figure_files(fig_dir, name))
        )
        if old.get("reuse_key") == result_key(cfg) and not stale_figs:
            summary[name] = old
        else:
            todo.append((name, cfg, str(case_file), bool(plots)))
    return summary, todo


class _Ticker:
    """Counts finished steps and calls ``progress(name, done, total)`` after each."""

    def __init__(self, progress: Callable[[str, int, int], None] | None, total: int):
        self.progress, self.total, self.done = progress, total, 0

    def __call__(self, name: str) -> None:
        self.done += 1
        if self.progress:
            self.progress(name, self.done, self.total)


def _run_cases(todo: list, figs: str | None, jobs: int, summary: dict, tick: _Ticker) -> None:
    """Run the cases of ``todo`` into ``summary``, then draw their figures into ``figs``."""
    if jobs <= 1 or len(todo) <= 1:
        runs = []
        for item in todo:
            summary[item[0]], res = _sim_case(*item)
            runs.append((item[0], res))
            tick(item[0])
        for name, res in runs:
            if res is not None and figs is not None:
                _plot_case(res, figs, name)
                tick(f"{name} (figures)")
        return
    with WorkerPool(jobs) as pool:  # workers exit with this process
        # every simulation first (quick: the tables' numbers), then the figures
        # (most of the time), each a task of its own: both workers busy throughout
        futs = {pool.submit(_sim_case, *item): item[0] for item in todo}
        plots_f = []
        for fut in as_completed(futs):
            name = futs[fut]
            summary[name], res = fut.result()
            tick(name)
            if res is not None and figs is not None:
                plots_f.append(pool.submit(_plot_case, res, figs, name))
        for fut in as_completed(plots_f):
            tick(f"{fut.result()} (figures)")


def write_tables(out: Path, summary: dict) -> dict:
    """Tables 1-3 (Markdown and CSV) and ``summary.md`` from the case results.

    Every Markdown title names the plant the cases ran on.
    """
    pl = f" (plant: {plant_label(summary)})"
    t1 = _rows(summary, PATHS)
    atomic_write_text(
        out / "table1.md",
        "# Table 1: RMSE of x1..x6 (estimation-based "
        f"control, H-infinity KF){pl}\n\n" + table_markdown(t1, PAPER_TABLE1),
    )
    atomic_write_text(out / "table1.csv", table_csv(t1, PAPER_TABLE1))
    t2 = {}
    for pct in BW_CHANGES:
        name = TABLE2_PATH if pct == 0 else f"{TABLE2_PATH}_bw{pct}"
        t2[f"{pct}%"] = [summary[name]["rmse"][f"x{i}"] for i in range(1, 7)]
    atomic_write_text(
        out / "table2.md",
        f"# Table 2: RMSE of x1..x6 on {TABLE2_PATH} "
        f"against the change of Bw in the plant{pl}\n\n"
        + table_markdown(t2, PAPER_TABLE2, key="dBw"),
    )
    atomic_write_text(out / "table2.csv", table_csv(t2, PAPER_TABLE2, key="dBw"))
    t3: dict[str, list[float]] = {}
    for n in PATHS:
        t3[f"{n} (hinf)"] = [summary[n]["estimation_rmse"][f"x{i}"] for i in range(1, 7)]
        t3[f"{n} (ekf)"] = [summary[n]["ekf_estimation_rmse"][f"x{i}"] for i in range(1, 7)]
    atomic_write_text(
        out / "table3.md",
        "# Table 3: estimation RMSE of x1..x6 "
        f"(H-infinity KF in the loop; EKF replayed on the same data){pl}\n\n"
        + table_markdown(t3, PAPER_TABLE3),
    )
    atomic_write_text(out / "table3.csv", table_csv(t3, PAPER_TABLE3))
    tb: dict[str, list[float]] = {}
    for pct in BW_CHANGES:
        name = TABLE2_PATH if pct == 0 else f"{TABLE2_PATH}_bw{pct}"
        if "ekf_estimation_rmse" not in summary[name]:
            continue
        tb[f"{pct}% (hinf)"] = [summary[name]["estimation_rmse"][f"x{i}"] for i in range(1, 7)]
        tb[f"{pct}% (ekf)"] = [summary[name]["ekf_estimation_rmse"][f"x{i}"] for i in range(1, 7)]
    if tb:
        atomic_write_text(
            out / "table3_bw.md",
            f"# Estimation RMSE on {TABLE2_PATH} against "
            "the change of Bw in the plant (H-infinity KF in the loop; EKF "
            f"replayed on the same data){pl}\n\n" + table_markdown(tb, None, key="dBw"),
        )
        atomic_write_text(out / "table3_bw.csv", table_csv(tb, None, key="dBw"))
    sp = _rows(summary, SETPOINTS)
    atomic_write_text(
        out / "setpoints.md",
        f"# Setpoint runs: RMSE of x1..x6{pl}\n\n" + table_markdown(sp, None, key="setpoint"),
    )
    checks = acceptance(summary)
    lines = [f"# omnihinf reproduce: acceptance checks{pl}", ""]
    lines += [f"- {k}: {'PASS' if v['pass'] else 'FAIL'} ({v['value']})" for k, v in checks.items()]
    atomic_write_text(out / "summary.md", "\n".join(lines) + "\n")
    return checks


def plant_label(summary: dict) -> str:
    """The plant the cases ran on (``"rigid"``, ``"mujoco"``; from the case results)."""
    plants = sorted({str(m.get("plant", "rigid")) for m in summary.values()})
    return ", ".join(plants) or "rigid"


def acceptance(summary: dict) -> dict:
    """The reproduction's checks.

    Table 1 position/heading RMSE <= 2e-3, Table 3 H-inf KF position estimation RMSE below the
    measurement std, Table 2 60 % <= 2 x 0 %.
    """
    pos = max(max(summary[n]["rmse"]["x1"], summary[n]["rmse"]["x3"]) for n in PATHS)
    head = max(summary[n]["rmse"]["x5"] for n in PATHS)
    std = summary[next(iter(PATHS))].get("noise_pos_std", DEFAULT_NOISE[0])
    est = max(
        max(summary[n]["estimation_rmse"]["x1"], summary[n]["estimation_rmse"]["x3"]) for n in PATHS
    )
    r0 = summary[TABLE2_PATH]["rmse"]
    r60 = summary[f"{TABLE2_PATH}_bw60"]["rmse"]
    ratio = max(r60[k] / r0[k] for k in ("x1", "x3", "x5"))
    return {
        "table1 max position RMSE <= 2e-3 m": {"pass": pos <= 2e-3, "value": f"{pos:.3g} m"},
        "table1 max heading RMSE <= 2e-3 rad": {"pass": head <= 2e-3, "value": f"{head:.3g} rad"},
        "table3 max H-inf KF position estimation RMSE < noise std": {
            "pass": est < std,
            "value": f"{est:.3g} m vs {std:.3g} m",
        },
        "table2 RMSE(+60 % Bw) <= 2 x RMSE(0 %) (x1, x3, x5)": {
            "pass": ratio <= 2.0,
            "value": f"max ratio {ratio:.3g}",
        },
    }
