r"""``omnihinf compare``: every controller on the same plant, references, limits, sensors.

Grid
----
controllers (:data:`omnihinf.control.CONTROLLERS`) x scenarios (:data:`SCENARIOS`)
x paths (default ``path1..path6``). Each case is one closed loop of
:func:`omnihinf.sim.simulate.simulate`; its metrics are written to
``<out>/cases/<controller>__<scenario>__<path>.json`` (atomically) as soon as it
finishes, and a rerun with the same settings skips the cases already there. The
tables are assembled from those files: ``comparison.csv``, ``comparison.md`` and
bar charts ``fig_rmse.png``, ``fig_timing.png``, ``fig_energy.png``.

Defaults and time budget (2 CPU cores)
--------------------------------------
* Control period ``dt = 2 ms`` (500 Hz) for every controller, ``duration = 6 s`` per
  case (the 3 s start-up ramp of the path and 3 s at full speed). NMPC with IPOPT
  costs about 10-20 ms per step on a loaded 2-core machine, so it is run in the
  ``nominal`` scenario only by default (``ipopt_scenarios``); ``nmpc-sqp`` solves the
  same optimal control problem and runs in every scenario. Every case measures the
  controller step time on every step (``perf_counter`` around ``controller.step``).
* The plant is :class:`~omnihinf.sim.plants.AnalyticPlant`: the rigid-body model with the
  exact ``sign`` Coulomb law, RK4 with 4 substeps per period (in the compiled core).

Scenarios (:data:`SCENARIOS`)
-----------------------------
``nominal``
    Plant = controller model (nominal parameters), torque limit ``u_max`` (0.15 N m,
    never reached: the paths need <= 0.0085 N m), full state feedback.
``bw+60``, ``mj+30``, ``mj-30``
    Plant only: ``Bw x 1.6``; ``M, J x 1.3``; ``M, J x 0.7``. Controllers keep the
    nominal model.
``noise``
    Measurements ``y = [x, y, theta] + v`` with ``std = 2 mm, 2 mrad`` (seeded) and
    the H-infinity Kalman filter of :mod:`omnihinf.estimation.filters` (default tuning for
    that noise) in the loop; every controller acts on the estimate.
``torque``
    Actuator limit ``0.0075 N m`` (:data:`TORQUE_LIMIT`): inside the range of peak
    model-inverse torques the paths need (0.0064-0.0078 N m over the first 6 s), so
    ``path2`` cannot be followed exactly and the others keep 4-17 % margin. NMPC is
    told the limit (its bound); the other laws are not, the plant clips and
    ``controller.applied`` reports the clipped torques (PID freezes its integral).

Fair tuning procedure (:func:`tune_baselines`)
----------------------------------------------
1. **Shared weights.** H-infinity, LQR and NMPC use the same ``Q`` and ``r`` of
   :func:`omnihinf.control.tuning.tune` (target bandwidth ``omega_c = min(60, 0.06/dt)`` rad/s,
   30 rad/s at 2 ms): H-infinity as the paper (``rho = 2 rho_min``), LQR with ``R = r
   I``, NMPC with stage cost ``h (e'Qe + r |u - u_ref|^2)``.
2. **Shared bandwidth.** Computed torque imposes ``e'' + 2 omega_c e' + omega_c^2 e =
   0``; no search.
3. **Seeded search** (``seed = 0``) for the two laws whose gains have no shared
   meaning, PID and SMC: ``n_search = 12`` log-uniform draws plus the default point,
   each run on :data:`TRAIN_PATH` (not one of the evaluation paths) for 6 s in the
   nominal scenario; the objective is ``rmse_pos + d rmse_heading`` (``d = 0.2 m``, the
   wheel lever arm, turns a heading error into a wheel-contact displacement), a draw
   whose commanded torque exceeds ``u_max`` is rejected. Every rate is capped at
   ``omega_c`` (PID poles ``omega <= omega_c``, SMC ``lambda, eta <= omega_c``) so no
   law is allowed a faster loop than the H-infinity tuning aims at. The chosen gains
   are written to ``<out>/tuning.json`` and reused on rerun.
"""

from __future__ import annotations

import json
import math
import time
from collections.abc import Callable, Sequence
from dataclasses import asdict
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np

from omnihinf.control import CONTROLLERS
from omnihinf.control.tuning import target_bandwidth
from omnihinf.errors import ConfigError, OmniHinfError
from omnihinf.experiments.compare_catalogue import (
    DEFAULT_DT,
    DEFAULT_DURATION,
    DEFAULT_PATHS,
    IPOPT_SCENARIOS,
    NOISE,
    SCENARIOS,
    TORQUE_LIMIT,
    TRACK_TOL,
    TRAIN_PATH,
    CompareSettings,
    Scenario,
)
from omnihinf.experiments.compare_tables import (
    CSV_COLUMNS,
    bar_charts,
    comparison_csv,
    comparison_markdown,
    write_outputs,
)
from omnihinf.io import atomic_write_json
from omnihinf.model.equations import OmniModel
from omnihinf.model.params import RobotParams
from omnihinf.sim.metrics import compute_metrics
from omnihinf.sim.plants import AnalyticPlant
from omnihinf.sim.references import Reference, get_reference

if TYPE_CHECKING:
    from omnihinf.protocols import Plant

__all__ = [
    "CSV_COLUMNS",
    "DEFAULT_DT",
    "DEFAULT_DURATION",
    "DEFAULT_PATHS",
    "IPOPT_SCENARIOS",
    "NOISE",
    "SCENARIOS",
    "TORQUE_LIMIT",
    "TRACK_TOL",
    "TRAIN_PATH",
    "CompareSettings",
    "Scenario",
    "bar_charts",
    "case_list",
    "case_metrics",
    "comparison_csv",
    "comparison_markdown",
    "controller_options",
    "run_compare",
    "search_space",
    "simulate_case",
    "tune_baselines",
    "write_outputs",
]


# --------------------------------------------------------------------------- one case
def controller_options(name: str, scenario: Scenario, reference: Reference, tuned: dict) -> dict:
    """Keyword options handed to ``CONTROLLERS[name](model, dt, **opts)``."""
    opts = dict(tuned.get(name, {}))
    if name.startswith("nmpc"):
        opts["reference"] = reference
        if scenario.torque_limit is not None:
            opts["u_bound"] = scenario.torque_limit
    return opts


def simulate_case(
    controller: str,
    scenario: Scenario,
    reference: Reference,
    settings: CompareSettings,
    tuned: dict | None = None,
    duration: float | None = None,
):
    """Build and run one case; returns ``(SimResult, controller object)``.

    Raises :class:`~omnihinf.errors.ConfigError` when the loop diverges.
    """
    from omnihinf.sim.sensors import Sensor
    from omnihinf.sim.simulate import simulate

    if controller not in CONTROLLERS:
        raise ConfigError(
            f"controllers: unknown controller {controller!r}; use {', '.join(CONTROLLERS)}"
        )
    params = RobotParams(**settings.params)
    model = OmniModel(params, "rigid")
    base = RobotParams(**settings.plant_params) if settings.plant_params else params
    plant_params = base.scaled(**dict(scenario.plant_scale)) if scenario.plant_scale else base
    plant: Plant
    if settings.plant == "mujoco":
        from omnihinf.mujoco.plant import MujocoPlant

        plant = MujocoPlant(plant_params)
    else:
        plant = AnalyticPlant(OmniModel(plant_params, "rigid", "sign"), substeps=4)
    opts = controller_options(controller, scenario, reference, tuned or {})
    if controller.startswith("hinf"):
        opts.setdefault("design", settings.design)
    elif controller == "ctc":  # the shared bandwidth of the design's tuning rule
        opts.setdefault("omega", target_bandwidth(settings.dt, design=settings.design))
    ctrl = CONTROLLERS[controller](model, settings.dt, **opts)
    sensor = estimator = None
    lat = settings.latency
    if lat is not None and lat.measurement_delay > 0 and not scenario.noise:
        from omnihinf.estimation.filters import make_estimator

        sensor = Sensor(0.0, 0.0, seed=settings.seed)  # late but exact measurements
        estimator = make_estimator("hinf", model, settings.dt, noise=NOISE)
    if scenario.noise:
        try:
            from omnihinf.estimation.filters import make_estimator
        except ImportError as exc:  # pragma: no cover - depends on the checkout
            raise ConfigError(f"noise scenario needs omnihinf.estimation.filters ({exc})") from None
        sensor = Sensor(NOISE[0], NOISE[1], seed=settings.seed)
        estimator = make_estimator("hinf", model, settings.dt, noise=NOISE)
    limit = scenario.torque_limit if scenario.torque_limit is not None else params.u_max
    res = simulate(
        reference,
        ctrl,
        plant,
        dt=settings.dt,
        duration=duration if duration is not None else settings.duration,
        sensor=sensor,
        estimator=estimator,
        actuator_limit=limit,
        seed=settings.seed,
        faults=settings.faults,
        latency=settings.latency,
    )
    return res, ctrl


def case_metrics(controller: str, scenario: Scenario, path: str, res, ctrl) -> dict:
    """One row of ``comparison.csv`` (plus extra detail) from a finished run."""
    m = compute_metrics(res)
    st = m["step_time_us"]
    row = {
        "controller": controller,
        "scenario": scenario.name,
        "path": path,
        "status": "ok",
        "rmse_pos": m["rmse_pos"],
        "rmse_heading": m["rmse_heading"],
        "max_pos_error": m["max_position_error"],
        "energy": m["energy"],
        "peak_torque": m["peak_torque"],
        "saturation_time": m["saturation_time"],
        "step_us_first": st["first"],
        "step_us_median": st["median"],
        "step_us_p95": st["p95"],
        "step_us_max": st["max"],
        "max_abs_heading": float(np.abs(res.x[:, 4]).max()),
        "estimator": m.get("estimator", "none"),
    }
    if "faults" in m:  # fault counts of an injected-fault run (omnihinf.sim.faults)
        row["faults"] = m["faults"]
    row["tracks"] = bool(row["rmse_pos"] <= TRACK_TOL)
    notes = []
    stats = getattr(ctrl, "stats", None)
    if stats is not None and hasattr(stats, "capped"):
        row["nmpc_failures"] = int(stats.failures)
        row["nmpc_capped"] = int(stats.capped)
        row["nmpc_iter_mean"] = stats.iterations / max(stats.steps, 1)
        if stats.failures:
            notes.append(f"{stats.failures} solver failures")
    elif stats is not None and hasattr(stats, "fallbacks"):
        row["riccati_fallbacks"] = int(stats.fallbacks)
        if stats.fallbacks:
            notes.append(f"{stats.fallbacks} Riccati fallbacks")
    if not row["tracks"]:
        notes.append(f"rmse_pos {row['rmse_pos']:.2e} > {TRACK_TOL:g} m")
        if row["saturation_time"] > 0:
            notes.append(f"saturated {row['saturation_time']:.2f} s")
        if controller.startswith("lqr"):
            notes.append(
                f"heading reached {row['max_abs_heading']:.2f} rad from the "
                "gain's operating point 0 (fixed gain mis-directs the force)"
            )
    row["note"] = "; ".join(notes)
    return row


# --------------------------------------------------------------------------- tuning
def _train_cost(controller: str, opts: dict, settings: CompareSettings) -> float:
    sc = SCENARIOS["nominal"]
    try:
        res, _ = simulate_case(controller, sc, TRAIN_PATH, settings, {controller: opts})
    except OmniHinfError:
        return math.inf
    m = compute_metrics(res)
    if m["peak_torque_cmd"] > RobotParams(**settings.params).u_max or not np.isfinite(
        m["rmse_pos"]
    ):
        return math.inf
    d = RobotParams(**settings.params).d
    return float(m["rmse_pos"] + d * m["rmse_heading"])


def search_space(controller: str, wc: float, rng: np.random.Generator) -> dict:
    """One log-uniform draw of the searched gains (rates capped at ``wc``, rad/s)."""

    def lu(lo, hi):
        return float(math.exp(rng.uniform(math.log(lo), math.log(hi))))

    if controller == "pid":
        return {"omega": lu(0.15 * wc, wc), "alpha_i": lu(0.1, 2.0), "alpha_d": lu(0.5, 2.0)}
    if controller == "smc":
        ks = lu(0.3, 3.0)
        return {
            "lam": lu(0.15 * wc, wc),
            "eta": lu(0.15 * wc, wc),
            "k": [0.5 * ks, 0.5 * ks, 2.0 * ks],
        }
    raise ConfigError(f"no search space for {controller!r}")


def tune_baselines(
    settings: CompareSettings,
    controllers: Sequence[str] = ("pid", "smc"),
    progress: Callable[[str], None] | None = None,
) -> dict:
    """Seeded random search of PID / SMC gains on :data:`TRAIN_PATH` (module docstring).

    Returns ``{controller: {"opts": best_options, "cost": J, "trials": [...]}}``.
    """
    wc = target_bandwidth(settings.dt, design=settings.design)
    out = {}
    for i, name in enumerate(controllers):
        rng = np.random.default_rng([settings.seed, i])
        cand = [{}] + [search_space(name, wc, rng) for _ in range(settings.n_search)]
        trials = []
        for opts in cand:
            J = _train_cost(name, opts, settings)
            trials.append({"opts": opts, "cost": J if np.isfinite(J) else None})
            if progress:
                progress(name)
        best = min(
            range(len(cand)),
            key=lambda k: trials[k]["cost"] if trials[k]["cost"] is not None else math.inf,
        )
        out[name] = {"opts": cand[best], "cost": trials[best]["cost"], "trials": trials}
    return out


# --------------------------------------------------------------------------- runner
def case_list(
    controllers: Sequence[str],
    scenarios: Sequence[str],
    paths: Sequence[str],
    settings: CompareSettings,
) -> list[tuple[str, str, str]]:
    """The ``(controller, scenario, path)`` cases to run, in order."""
    cases = []
    for sc in scenarios:
        for c in controllers:
            if c == "nmpc-ipopt" and sc not in settings.ipopt_scenarios:
                continue
            for p in paths:
                cases.append((c, sc, p))
    return cases


def _reusable(f: Path, key: str) -> bool:
    """Whether case file ``f`` holds a result computed under ``key``."""
    try:
        return json.loads(f.read_text()).get("key") == key
    except (OSError, ValueError):
        return False


def _case_file(out: Path, c: str, sc: str, p: str) -> Path:
    safe = p.replace("/", "_").replace("\\", "_")
    return out / "cases" / f"{c}__{sc}__{safe}.json"


def run_compare(
    out: str | Path = "comparison",
    controllers: Sequence[str] | None = None,
    scenarios: Sequence[str] | None = None,
    paths: Sequence[str] | None = None,
    settings: CompareSettings | None = None,
    progress: Callable[[str, int, int], None] | None = None,
    fresh: bool = False,
    on_start: Callable[[int, int], None] | None = None,
) -> list[dict]:
    """Run (or resume) the comparison and write every output into ``out``.

    Parameters
    ----------
    out : path
        Output folder.
    controllers, scenarios, paths : sequences of str, optional
        Subsets (default: all controllers, all scenarios, ``path1..path6``). A path may
        be a CSV file with header ``t,x,y,theta``.
    settings : CompareSettings, optional
    progress : callable, optional
        ``progress(label, done, total)`` after the tuning and after every case.
    fresh : bool
        Recompute the tuning and every case, even those on disk (otherwise a case file
        is reused when its key, :meth:`CompareSettings.key`, matches).
    on_start : callable, optional
        ``on_start(reused, total)`` once, before the tuning and the cases run.

    Returns
    -------
    rows : list of dict
        One per case (the rows of ``comparison.csv``).
    """
    settings = settings or CompareSettings()
    controllers = list(controllers or CONTROLLERS)
    scenarios = list(scenarios or SCENARIOS)
    paths = list(paths or DEFAULT_PATHS)
    for c in controllers:
        if c not in CONTROLLERS:
            raise ConfigError(
                f"controllers: unknown controller {c!r}; use {', '.join(CONTROLLERS)}"
            )
    for s in scenarios:
        if s not in SCENARIOS:
            raise ConfigError(f"scenarios: unknown scenario {s!r}; use {', '.join(SCENARIOS)}")
    refs = {p: get_reference(p) for p in paths}
    out = Path(out)
    (out / "cases").mkdir(parents=True, exist_ok=True)
    key = settings.key()
    cases = case_list(controllers, scenarios, paths, settings)
    total = len(cases)
    if on_start:
        on_start(0 if fresh else sum(_reusable(_case_file(out, *c), key) for c in cases), total)

    searched = [c for c in ("pid", "smc") if c in controllers]
    tuning = _tuning(out / "tuning.json", settings, searched, key, fresh)
    tuned = {c: v["opts"] for c, v in tuning.items()}
    if progress:
        progress("tuning done", 0, total)

    rows = []
    for i, (c, sc, p) in enumerate(cases):
        row = _case_row(_case_file(out, c, sc, p), key, fresh, c, sc, p, refs[p], settings, tuned)
        rows.append(row)
        if progress:
            progress(f"{c} {sc} {p}", i + 1, total)
    write_outputs(out, rows, settings, tuned)
    return rows


def _tuning(tuned_file: Path, settings: CompareSettings, searched: Sequence[str], key, fresh: bool):
    """The PID/SMC gain search's result, from ``tuning.json`` when its key matches."""
    if tuned_file.exists() and not fresh:
        data = json.loads(tuned_file.read_text())
        if data.get("key") == key and all(c in data["result"] for c in searched):
            return data["result"]
    tuning = tune_baselines(settings, searched) if searched else {}
    atomic_write_json(
        tuned_file,
        {
            "key": key,
            "settings": asdict(settings),
            "train_path": TRAIN_PATH.description,
            "result": tuning,
        },
    )
    return tuning


def _case_row(f: Path, key, fresh: bool, c: str, sc: str, p: str, ref, settings, tuned) -> dict:
    """One case's row: from its file when its key matches, else simulated and written."""
    if f.exists() and not fresh:
        data = json.loads(f.read_text())
        if data.get("key") == key:
            return data["row"]
    scen = SCENARIOS[sc]
    t0 = time.perf_counter()
    try:
        res, ctrl = simulate_case(c, scen, ref, settings, tuned)
        row = case_metrics(c, scen, p, res, ctrl)
        row["wall_s"] = time.perf_counter() - t0
    except OmniHinfError as exc:
        row = {
            "controller": c,
            "scenario": sc,
            "path": p,
            "status": "failed",
            "tracks": False,
            "note": str(exc),
        }
    atomic_write_json(f, {"key": key, "row": row})
    return row
