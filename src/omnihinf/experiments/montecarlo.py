"""``omnihinf montecarlo``: robust-control Monte-Carlo study on the batch simulator.

``N`` robots follow one path. The controller (and filter) keep the nominal model; each
plant draws its mass, yaw inertia and the six friction coefficients independently and
uniformly within ``±spread`` of the nominal values (the wheel geometry and motors are
taken as known). Robot ``i``'s draws come from its own generator,
``numpy.random.default_rng([seed, i])``, and so do its sensor-noise seed, so a robot's
numbers do not depend on ``N`` or on how the study is cut into chunks.

The robots run in chunks of :func:`omnihinf.sim.batch.simulate_batch` (``on_diverge=
"record"``: a diverged robot is recorded, not fatal). Each finished chunk is written
to ``<out>/chunks/chunk_<k>.csv`` at once (atomically); a rerun skips the chunks on disk,
so an interrupted study resumes. The chunks run in this process, on a local Dask cluster
or on a Dask scheduler (:mod:`omnihinf.runtime.dist`), with the same numbers. ``settings.json``
records the settings (a rerun with other settings into the same directory is refused);
``robots.csv`` (one row per robot:
the drawn parameters, RMSE of x1..x6, the step it diverged at or -1) and
``summary.json`` (percentiles) are written at the end.
"""

from __future__ import annotations

import csv
import functools
import io
import json
import math
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np

from omnihinf.errors import ConfigError
from omnihinf.io import atomic_write_json, atomic_write_text
from omnihinf.model.equations import OmniModel
from omnihinf.model.params import RobotParams
from omnihinf.provenance import code_stamp
from omnihinf.sim.randomize import VARIED, robot_draws

#: Percentiles of ``summary.json``.
PERCENTILES = (50, 90, 99, 100)


def check_inputs(
    robots: int, spread: float, chunk: int, duration: float | None, estimator: str
) -> None:
    """Raise :class:`ConfigError` naming the field for an impossible setting."""
    if not (isinstance(robots, (int, np.integer)) and robots >= 1):
        raise ConfigError(f"robots: need a whole number >= 1, got {robots!r}")
    if not (math.isfinite(spread) and 0.0 <= spread < 1.0):
        raise ConfigError(
            f"spread: need 0 <= spread < 1 (a fraction of the nominal value), got {spread!r}"
        )
    if not (isinstance(chunk, (int, np.integer)) and chunk >= 1):
        raise ConfigError(f"chunk: need a whole number >= 1, got {chunk!r}")
    if duration is not None and not (math.isfinite(duration) and duration > 0):
        raise ConfigError(f"duration: need a positive number of seconds, got {duration!r}")
    if estimator not in ("none", "hinf"):
        raise ConfigError(f"estimator: unknown {estimator!r}; use 'none' or 'hinf'")


def _chunk_rows(
    ref,
    nominal: RobotParams,
    lo: int,
    hi: int,
    seed: int,
    spread: float,
    dt: float,
    duration: float | None,
    estimator: str,
) -> list[list]:
    """Run robots ``lo..hi-1`` in one batch; their CSV rows."""
    from omnihinf.sim.batch import simulate_batch

    params, seeds = zip(*(robot_draws(nominal, spread, seed, i) for i in range(lo, hi)))
    plants = [OmniModel(p) for p in params]
    kw: dict[str, Any] = {}
    if estimator == "hinf":
        kw = {"estimator": "hinf", "sensor_seeds": list(seeds)}
    res = simulate_batch(
        ref,
        plants,
        OmniModel(nominal),
        dt=dt,
        duration=duration,
        store=False,
        on_diverge="record",
        **kw,
    )
    diverged_at = res.diverged_at
    assert diverged_at is not None  # on_diverge="record" sets it
    rows = []
    for j, i in enumerate(range(lo, hi)):
        p = params[j]
        rows.append(
            [i]
            + [repr(float(getattr(p, k))) for k in VARIED]
            + [repr(float(v)) for v in res.rmse[j]]
            + [int(diverged_at[j])]
        )
    return rows


def _chunk_task(
    path: str,
    nominal: RobotParams,
    seed: int,
    spread: float,
    dt: float,
    duration: float | None,
    estimator: str,
    item: tuple,
) -> list[list]:
    """One chunk ``(k, lo, hi)`` wherever it runs (the reference loaded there)."""
    from omnihinf.sim.references import get_reference

    return _chunk_rows(
        get_reference(path), nominal, item[1], item[2], seed, spread, dt, duration, estimator
    )


HEADER = ["robot"] + list(VARIED) + [f"rmse_x{i}" for i in range(1, 7)] + ["diverged_at"]


def _csv_text(rows) -> str:
    buf = io.StringIO()
    w = csv.writer(buf, lineterminator="\n")
    w.writerow(HEADER)
    w.writerows(rows)
    return buf.getvalue()


def monte_carlo(
    path: str = "path3",
    robots: int = 1000,
    spread: float = 0.2,
    seed: int = 0,
    out: str | Path = "montecarlo",
    chunk: int = 250,
    dt: float = 1e-3,
    duration: float | None = None,
    estimator: str = "hinf",
    nominal: RobotParams | None = None,
    scheduler: str | None = None,
    workers: int | None = None,
    on_client: Callable[[object], None] | None = None,
    progress: Callable[[int, int], None] | None = None,
    fresh: bool = False,
    on_start: Callable[[int, int], None] | None = None,
) -> dict:
    """Run (or resume) the study; write ``robots.csv`` and ``summary.json``; return the summary.

    Parameters
    ----------
    path : str
        Built-in path name or CSV file (:func:`omnihinf.sim.references.get_reference`).
    robots : int
        Number of robots ``N``.
    spread : float
        Half-width of the uniform parameter draws, a fraction of nominal (0 <= spread < 1).
    seed : int
        Seed of every draw (parameters and sensor noise).
    out : path
        Output directory.
    chunk : int
        Robots per batch (and per chunk file); results do not depend on it.
    dt, duration : float
        Control period and run length, s (``None``: the path's own duration).
    estimator : {"hinf", "none"}
        Control on the H-infinity KF estimate from noisy x, y, heading (default noise),
        or on the true state.
    nominal : RobotParams, optional
        The nominal robot (default :class:`RobotParams()`).
    scheduler, workers : optional
        Run the chunks on a Dask scheduler (address) or on a local cluster of
        ``workers`` processes (:func:`omnihinf.runtime.dist.open_client`; default: here).
        The numbers do not depend on where or in which order chunks run.
    on_client : callable, optional
        ``on_client(client)`` once the engine is up (``None``: this process).
    progress : callable, optional
        ``progress(done_robots, robots)`` after each chunk.
    fresh : bool
        Recompute every chunk. Chunks on disk are also recomputed when they were
        computed by another package version or code (``settings.json`` ``code``,
        :func:`omnihinf.provenance.code_stamp`).
    on_start : callable, optional
        ``on_start(reused_robots, robots)`` once, before the first chunk runs.
    """
    from omnihinf.sim.references import get_reference

    check_inputs(robots, spread, chunk, duration, estimator)
    nominal = nominal if nominal is not None else RobotParams()
    get_reference(path)  # a bad path fails before any output
    out = Path(out)
    cdir = out / "chunks"
    cdir.mkdir(parents=True, exist_ok=True)
    settings = {
        **{"path": path, "robots": int(robots), "spread": float(spread), "seed": int(seed)},
        **{"chunk": int(chunk), "dt": float(dt), "duration": duration, "estimator": estimator},
        **{"varied": list(VARIED), "nominal": nominal.as_dict()},
    }
    _prepare(out, settings, fresh)
    if on_start:
        on_start(_reused_robots(cdir, robots, chunk), robots)
    t0 = time.perf_counter()
    from omnihinf.runtime.dist import check_engine, open_client, run_chunks

    check_engine(scheduler, workers)
    files = [cdir / f"chunk_{k:05d}.csv" for k in range(len(range(0, robots, chunk)))]
    todo = [
        (k, lo, min(robots, lo + chunk))
        for k, lo in enumerate(range(0, robots, chunk))
        if not files[k].exists()
    ]
    done = [robots - sum(hi - lo for _, lo, hi in todo)]

    def write(item, rows_k) -> None:
        atomic_write_text(files[item[0]], _csv_text(rows_k))
        done[0] += item[2] - item[1]
        if progress:
            progress(done[0], robots)

    if progress:
        progress(done[0], robots)
    task = functools.partial(_chunk_task, path, nominal, seed, spread, dt, duration, estimator)
    with open_client(scheduler, workers) as client:
        if on_client:
            on_client(client)
        run_chunks(task, todo, client, write)
    return _write_results(out, files, t0, sum(hi - lo for _, lo, hi in todo))


def _write_results(out: Path, files: list[Path], t0: float, ran: int) -> dict:
    """``robots.csv`` from the chunk files and ``summary.json``; returns the summary."""
    rows: list[list] = []
    for f in files:
        with open(f, newline="") as fh:
            rows.extend(list(csv.reader(fh))[1:])
    atomic_write_text(out / "robots.csv", _csv_text(rows))
    summary = summarise(rows)
    summary["wall_s_last_run"] = time.perf_counter() - t0
    summary["robots_run_in_last_run"] = ran
    atomic_write_json(out / "summary.json", summary)
    return summary


def _prepare(out: Path, settings: dict, fresh: bool) -> None:
    """Check ``out`` against ``settings``, drop stale chunks, write ``settings.json``.

    A folder holding chunks of other settings is refused (unless ``fresh``); chunks
    computed by other code (:func:`omnihinf.provenance.code_stamp`) or with ``fresh``
    are deleted.
    """
    cdir, sfile = out / "chunks", out / "settings.json"
    if sfile.exists() and any(cdir.glob("chunk_*.csv")):
        old = json.loads(sfile.read_text())
        old_code = old.pop("code", None)
        if old != json.loads(json.dumps(settings)) and not fresh:
            raise ConfigError(
                f"out: {out} holds a study run with other settings "
                f"({sfile}); use another out folder or delete {cdir}"
            )
        if fresh or old_code != code_stamp():  # stale: computed by other code
            for f in cdir.glob("chunk_*.csv"):
                f.unlink()
    settings["code"] = code_stamp()
    atomic_write_json(sfile, settings)


def _reused_robots(cdir: Path, robots: int, chunk: int) -> int:
    """The robots whose chunk file is already in ``cdir``."""
    return sum(
        min(robots, lo + chunk) - lo
        for k, lo in enumerate(range(0, robots, chunk))
        if (cdir / f"chunk_{k:05d}.csv").exists()
    )


def summarise(rows: list[list]) -> dict:
    """Percentiles of the position and heading RMSE over the robots.

    Percentiles of the position RMSE (``hypot`` of x1, x3) and heading RMSE (x5) over the robots
    that did not diverge, and the number that did.
    """
    a = np.array([[float(v) for v in r[1 + len(VARIED) : 1 + len(VARIED) + 6]] for r in rows])
    div = np.array([int(r[-1]) for r in rows]) >= 0
    ok = a[~div] if a.size else a
    pos = np.hypot(ok[:, 0], ok[:, 2]) if ok.size else np.array([])
    head = ok[:, 4] if ok.size else np.array([])

    def pct(v):
        return {f"p{q}": (float(np.percentile(v, q)) if v.size else None) for q in PERCENTILES}

    return {
        "robots": len(rows),
        "diverged": int(div.sum()),
        "rmse_position_m": pct(pos),
        "rmse_heading_rad": pct(head),
    }
