"""``omnihinf sweep``: tuning and robustness sweeps written as a Parquet dataset.

Points (:class:`omnihinf.experiments.points.Point`) come from a **grid** (every combination of the
values given per key) or a seeded **Latin hypercube** (``scipy.stats.qmc.LatinHypercube``
over ranges ``lo:hi`` of numeric keys, ``samples`` points; ``delay`` rounded to whole
samples), times the grid of the other keys. Each point runs the same ``robots`` robots
(:mod:`omnihinf.experiments.points`), cut into chunks of ``chunk`` robots that run in this process,
on a local Dask cluster or on a Dask scheduler (:mod:`omnihinf.runtime.dist`).

Output folder::

    settings.json                 every setting (a rerun with others is refused)
    dataset/part-PPPPP-RRRRRRR.parquet   one file per chunk: one row per robot
    summary.csv, summary.md       one row per point (omnihinf.presentation.sweep_report)
    fig_pareto.png, fig_map_<x>_<y>.png

Each chunk's file is written atomically as soon as the chunk arrives (a temporary
``.part-*.tmp`` renamed into place; readers of the dataset ignore dot files); a rerun
skips the chunks on disk, so a killed sweep resumes where it stopped.
"""

from __future__ import annotations

import hashlib
import itertools
import json
import time
from collections.abc import Callable, Sequence
from pathlib import Path

import numpy as np

from omnihinf.errors import ConfigError
from omnihinf.experiments.points import (
    COLUMNS,
    DEFAULTS,
    KEYS,
    NUMERIC,
    Chunk,
    Point,
    chunks_of,
    run_chunk,
)
from omnihinf.experiments.sweep_summary import read_dataset, write_report
from omnihinf.io import atomic_output, atomic_write_json

__all__ = [
    "check_sweep",
    "make_points",
    "parse_grid",
    "parse_ranges",
    "part_name",
    "read_dataset",
    "run_sweep",
    "write_part",
]

#: Format version of ``settings.json`` / the dataset's columns.
FORMAT = 1


def _nearest(key: str) -> str:
    from omnihinf._suggest import nearest

    pre = [k for k in KEYS if key and k.startswith(key)]  # a prefix: rho -> rho_ratio
    near = pre[0] if pre else nearest(key, KEYS)
    return f"; did you mean {near!r}?" if near else ""


def _check_key(key: str, field: str) -> str:
    key = key.strip()
    if key not in KEYS:
        raise ConfigError(
            f"{field}: unknown sweep key {key!r}{_nearest(key)} (keys: {', '.join(KEYS)})"
        )
    return key


def _number(key: str, text: str, field: str) -> float:
    try:
        v = float(text)
    except ValueError:
        raise ConfigError(f"{field}: {key} value {text!r} is not a number") from None
    return v


def parse_grid(texts: Sequence[str], field: str = "grid") -> dict[str, list]:
    """``["KEY=v1,v2", ...]`` -> ``{key: [values]}`` (numbers for numeric keys)."""
    grid: dict[str, list] = {}
    for text in texts:
        key, sep, vals = str(text).partition("=")
        if not sep:
            raise ConfigError(f"{field}: expected KEY=v1,v2,... got {text!r}")
        key = _check_key(key, field)
        items = [v.strip() for v in vals.split(",") if v.strip()]
        if not items:
            raise ConfigError(
                f"{field}: {key} has an empty list of values; give at least "
                "one, e.g. {key}=1,2".replace("{key}", key)
            )
        if key in grid:
            raise ConfigError(f"{field}: {key} given twice; give its values once")
        grid[key] = [_number(key, v, field) for v in items] if key in NUMERIC else items
    return grid


def parse_ranges(texts: Sequence[str], field: str = "lhs") -> dict[str, tuple[float, float]]:
    """``["KEY=lo:hi", ...]`` -> ``{key: (lo, hi)}`` (numeric keys only)."""
    out: dict[str, tuple[float, float]] = {}
    for text in texts:
        key, sep, rng = str(text).partition("=")
        if not sep or ":" not in rng:
            raise ConfigError(f"{field}: expected KEY=lo:hi, got {text!r}")
        key = _check_key(key, field)
        if key not in NUMERIC:
            raise ConfigError(f"{field}: {key} takes names, not a range; put it in the grid")
        lo, hi = (_number(key, v, field) for v in rng.split(":", 1))
        if not hi > lo:
            raise ConfigError(f"{field}: {key} range {lo:g}:{hi:g} is empty; need lo < hi")
        out[key] = (lo, hi)
    return out


def make_points(
    grid: dict[str, list] | None = None,
    lhs: dict[str, tuple[float, float]] | None = None,
    samples: int = 0,
    seed: int = 0,
    base: dict | None = None,
) -> list[Point]:
    """The study's points: the Latin-hypercube samples (if any) times the grid.

    ``base`` gives the values of the keys neither swept nor sampled (default
    :data:`omnihinf.experiments.points.DEFAULTS`).
    """
    grid = dict(grid or {})
    lhs = dict(lhs or {})
    both = set(grid) & set(lhs)
    if both:
        raise ConfigError(
            f"grid, lhs: {', '.join(sorted(both))} both swept and sampled; give each key once"
        )
    base = {**DEFAULTS, **(base or {})}
    rows: list[dict] = [{}]
    if lhs:
        if isinstance(samples, bool) or not isinstance(samples, int) or samples < 1:
            raise ConfigError(
                f"samples: need a whole number >= 1 with a Latin hypercube, got {samples!r}"
            )
        from scipy.stats import qmc

        keys = list(lhs)
        u = qmc.LatinHypercube(d=len(keys), seed=np.random.default_rng([seed, 7])).random(samples)
        lo = np.array([lhs[k][0] for k in keys])
        hi = np.array([lhs[k][1] for k in keys])
        vals = qmc.scale(u, lo, hi)
        rows = [
            {k: (int(round(v)) if k == "delay" else float(v)) for k, v in zip(keys, r)}
            for r in vals
        ]
    gkeys = list(grid)
    points = []
    for combo in itertools.product(*(grid[k] for k in gkeys)):
        for r in rows:
            points.append(Point(**{**base, **dict(zip(gkeys, combo)), **r}))
    if not points:
        raise ConfigError("grid: no points to run; give values to sweep")
    return points


def _settings(
    points, robots, chunk, seed, dt, duration, estimator, design="continuous", plant_params=None
) -> dict:
    extra: dict = {}  # only when not the defaults: a study run before keeps its settings
    if design != "continuous":
        extra["design"] = design
    if plant_params is not None:
        extra["plant_params"] = plant_params.as_dict()
    return {
        **extra,
        "format": FORMAT,
        "robots": int(robots),
        "chunk": int(chunk),
        "seed": int(seed),
        "dt": float(dt),
        "duration": duration,
        "estimator": estimator,
        "points": [p.as_dict() for p in points],
        "columns": list(COLUMNS),
    }


def _check_inputs(robots, chunk, dt, duration, estimator, points) -> None:
    import math

    for name, v in (("robots", robots), ("chunk", chunk)):
        if isinstance(v, bool) or not isinstance(v, (int, np.integer)) or v < 1:
            raise ConfigError(f"{name}: need a whole number >= 1, got {v!r}")
    if not (isinstance(dt, (int, float)) and math.isfinite(dt) and dt > 0):
        raise ConfigError(f"dt: need a positive number of seconds, got {dt!r}")
    if duration is not None and not (math.isfinite(duration) and duration > dt):
        raise ConfigError(f"duration: need a number of seconds > dt, got {duration!r}")
    if estimator not in ("hinf", "none"):
        raise ConfigError(f"estimator: unknown {estimator!r}; use 'hinf' or 'none'")
    if estimator == "none" and any(
        p.delay
        or p.measurement_delay
        or p.noise != DEFAULTS["noise"]
        or p.theta != DEFAULTS["theta"]
        for p in points
    ):
        raise ConfigError(
            "estimator: noise, theta, delay and measurement_delay act on the measurements; "
            "use estimator 'hinf' to sweep them"
        )
    from omnihinf.sim.references import get_reference

    for path in sorted({p.path for p in points}):
        get_reference(path)
    for p in points:
        lat = p.latency()
        if lat is not None:
            lat.check(
                p.dt(dt), duration if duration is not None else get_reference(p.path).duration
            )
    for robot in sorted({p.robot for p in points if p.robot}):
        from omnihinf.model.params import RobotParams

        RobotParams.from_toml(robot)


def _check_design(points, dt: float, design: str, plant_params) -> None:
    """The design's name and every point's weights (its ``rho_min`` at the point's period)."""
    from omnihinf.control.sampled import check_design
    from omnihinf.experiments.points import nominal_params, weights_for
    from omnihinf.model.params import RobotParams

    check_design(design)
    if plant_params is not None and not isinstance(plant_params, RobotParams):
        raise ConfigError(f"plant_params: expected RobotParams, got {type(plant_params).__name__}")
    if design == "continuous":
        return
    for key in sorted({(p.robot, p.dt(dt), p.q_scale, p.r) for p in points}, key=str):
        p = next(q for q in points if (q.robot, q.dt(dt), q.q_scale, q.r) == key)
        weights_for(p, nominal_params(p), p.dt(dt), design)


def part_name(c: Chunk) -> str:
    """The dataset file of chunk ``c``."""
    return f"part-{c.index:05d}-{c.lo:07d}.parquet"


def write_part(path: Path, cols: dict[str, list]) -> None:
    """Write one chunk's columns as a Parquet file, atomically."""
    import pyarrow as pa
    import pyarrow.parquet as pq

    table = pa.Table.from_pydict({c: cols[c] for c in COLUMNS})
    with atomic_output(path) as tmp:  # mode 0666 & ~umask, as a plain open() gives
        pq.write_table(table, tmp)


def _run_one(chunk: Chunk) -> dict[str, list]:
    return run_chunk(chunk)


def check_sweep(
    points: Sequence[Point],
    out: str | Path,
    robots: int,
    chunk: int,
    seed: int,
    dt: float,
    duration: float | None,
    estimator: str,
    scheduler: str | None = None,
    workers: int | None = None,
    design: str = "continuous",
    plant_params=None,
) -> dict:
    """Raise :class:`ConfigError` for a sweep that cannot run; returns the settings.

    Raise :class:`ConfigError` for a sweep that cannot run (bad settings, an ``out`` folder holding
    a sweep with other settings); returns the settings.
    """
    from omnihinf.runtime.dist import check_engine

    points = list(points)
    if not points:
        raise ConfigError("grid: no points to run; give values to sweep")
    _check_inputs(robots, chunk, dt, duration, estimator, points)
    _check_design(points, dt, design, plant_params)
    check_engine(scheduler, workers)
    settings = _settings(points, robots, chunk, seed, dt, duration, estimator, design, plant_params)
    sfile = Path(out) / "settings.json"
    if sfile.exists() and any((Path(out) / "dataset").glob("part-*.parquet")):
        old = json.loads(sfile.read_text())
        old.pop("last_run", None)
        if old != json.loads(json.dumps(settings)):
            raise ConfigError(
                f"out: {out} holds a sweep run with other settings ({sfile}); "
                f"use another folder or delete {Path(out) / 'dataset'}"
            )
    return settings


def _steps(points: Sequence[Point], dt: float, duration: float | None) -> dict[str, int]:
    """Control steps of one robot's run on each path of the study."""
    from omnihinf.sim.references import get_reference

    steps = {}
    for pt in {p.path for p in points}:
        d = get_reference(pt).duration if duration is None else duration
        steps[pt] = int(round(d / dt))
    return steps


def _progress_state(chunks: list[Chunk], todo: list[Chunk], steps: dict[str, int]) -> dict:
    """The progress counters before the first chunk runs (``run_sweep``'s ``progress``)."""
    return {
        "chunks_done": len(chunks) - len(todo),
        "chunks_total": len(chunks),
        "robot_steps_done": 0,
        "robot_steps_total": sum(steps[c.point.path] * c.robots for c in todo),
        "chunks_skipped": len(chunks) - len(todo),
        "elapsed_s": 0.0,
    }


def _record_run(sfile: Path, settings: dict, chunks_run: int, state: dict) -> None:
    """``settings.json`` with the last run's chunks, robot steps and wall time."""
    settings["last_run"] = {
        "chunks_run": chunks_run,
        "robot_steps": state["robot_steps_done"],
        "wall_s": state["elapsed_s"],
    }
    atomic_write_json(sfile, {**settings})


def run_sweep(
    points: Sequence[Point],
    out: str | Path = "sweep",
    robots: int = 100,
    chunk: int = 25,
    seed: int = 0,
    dt: float = 1e-3,
    duration: float | None = None,
    estimator: str = "hinf",
    scheduler: str | None = None,
    workers: int | None = None,
    progress: Callable[[dict], None] | None = None,
    on_client: Callable[[object], None] | None = None,
    report: bool = True,
    design: str = "continuous",
    plant_params=None,
):
    """Run (or resume) a sweep into ``out``; returns the per-point summary (pandas).

    Parameters
    ----------
    points : sequence of Point
        The study's points (:func:`make_points`).
    out : path
        Output folder (module docstring).
    robots, chunk : int
        Robots per point, robots per chunk (results do not depend on ``chunk``).
    seed : int
        Seed of every robot's draws (:func:`omnihinf.sim.randomize.robot_draws`).
    dt, duration : float
        Control period and run length, s (``None``: each path's own duration).
    estimator : {"hinf", "none"}
        The H-infinity KF on noisy measurements in the loop, or the true state.
    scheduler, workers
        Where the chunks run (:func:`omnihinf.runtime.dist.open_client`; default here).
    progress : callable, optional
        ``progress(info)`` after each chunk; ``info`` has ``chunks_done``,
        ``chunks_total``, ``robot_steps_done``, ``robot_steps_total``, ``elapsed_s``.
    on_client : callable, optional
        ``on_client(client)`` once the engine is up (``None`` in this process).
    report : bool
        Write ``summary.csv``, ``summary.md`` and the figures at the end.
    design : {"continuous", "discrete"}
        The H-infinity controller's design (:mod:`omnihinf.control.sampled`): its
        default tuning and ``rho_min`` at each point's period.
    plant_params : RobotParams, optional
        The robot the plants are drawn around (``spread``), the controller and filter
        keeping each point's nominal robot (default: the nominal robot itself).
    """
    from omnihinf.runtime.dist import open_client, run_chunks

    points = list(points)
    settings = check_sweep(
        points,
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
    out = Path(out)
    ddir = out / "dataset"
    sfile = out / "settings.json"
    ddir.mkdir(parents=True, exist_ok=True)
    atomic_write_json(sfile, settings)
    from omnihinf.runtime.workers import remove_partial

    remove_partial(ddir)  # left by a killed run
    chunks = chunks_of(points, robots, chunk, seed, dt, duration, estimator, design, plant_params)
    steps = _steps(points, dt, duration)
    todo = [c for c in chunks if not (ddir / part_name(c)).exists()]
    state = _progress_state(chunks, todo, steps)
    tag = hashlib.sha256(json.dumps(settings, sort_keys=True).encode()).hexdigest()[:10]
    t0 = time.perf_counter()

    def done(c: Chunk, cols) -> None:
        write_part(ddir / part_name(c), cols)
        state["chunks_done"] += 1
        state["robot_steps_done"] += steps[c.point.path] * c.robots
        state["elapsed_s"] = time.perf_counter() - t0
        if progress:
            progress(dict(state))

    if progress:
        progress(dict(state))
    with open_client(scheduler, workers) as client:
        if on_client:
            on_client(client)
        run_chunks(
            _run_one, todo, client, done, keys=[f"omnihinf-{tag}-{c.index}-{c.lo}" for c in todo]
        )
    state["elapsed_s"] = time.perf_counter() - t0
    _record_run(sfile, settings, len(todo), state)
    if not report:
        return None
    return write_report(out)
