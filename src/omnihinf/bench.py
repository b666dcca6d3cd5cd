"""Benchmarks behind ``omnihinf bench``.

Every figure is a ratio to a reference measured in the same process (see ``benchmarks/README.md``).

Run ``python -m omnihinf.bench [--json FILE] [--quick]``; ``omnihinf bench`` starts it
in a subprocess with single-threaded BLAS/OpenMP pools (``OPENBLAS_NUM_THREADS=1``,
``OMP_NUM_THREADS=1``, ``MKL_NUM_THREADS=1``) so one small BLAS call never waits for a
thread pool; the C core calls no BLAS at all.
"""

from __future__ import annotations

import json
import os
import sys
import time
from typing import Any

THREAD_ENV = {"OPENBLAS_NUM_THREADS": "1", "OMP_NUM_THREADS": "1", "MKL_NUM_THREADS": "1"}


def _pct(ts_s) -> dict:
    import numpy as np

    us = np.asarray(ts_s) * 1e6
    return {
        "median": float(np.median(us)),
        "p95": float(np.percentile(us, 95)),
        "p99": float(np.percentile(us, 99)),
        "n": int(us.size),
    }


def _states(seconds: float = 2.0):
    """A closed-loop state sequence (path1, fast backends) to replay through controllers."""
    from omnihinf.sim.experiment import RunConfig, run

    res = run(RunConfig(path="path1", duration=seconds))
    return res.x, res.x_ref, res.u


def _time_controller(ctrl, X, Xr, n: int) -> list[float]:
    perf = time.perf_counter
    ctrl.reset()
    ts = []
    for k in range(n):
        t0 = perf()
        ctrl.step(k * 1e-3, X[k], Xr[k])
        ts.append(perf() - t0)
    return ts[1:]  # the first step is the cold solve


def bench_controller(quick: bool = False) -> dict:
    """Controller step (linearise + Riccati + gain) on a recorded closed-loop sequence."""
    from omnihinf.control.hinf import HInfController
    from omnihinf.model.equations import OmniModel

    X, Xr, _ = _states(2.0)
    n_fast = 2000
    n_ref = 150 if quick else 400
    out: dict = {}
    m = OmniModel()
    fast = HInfController(m)
    _time_controller(fast, X, Xr, 50)  # warm the caches
    out["fast"] = _pct(_time_controller(fast, X, Xr, n_fast))
    out["fast"]["backend"] = fast.backend
    out["numpy_newton"] = _pct(_time_controller(HInfController(m, backend="numpy"), X, Xr, n_ref))
    out["scipy"] = _pct(_time_controller(HInfController(m, method="scipy"), X, Xr, n_ref))
    try:
        import slycot  # noqa: F401

        out["slycot"] = _pct(_time_controller(HInfController(m, method="slycot"), X, Xr, n_ref))
    except ImportError:
        out["slycot"] = None
        out["slycot_reason"] = "slycot not installed (pip install 'omnihinf[control]')"
    return out


def bench_filter() -> dict:
    """H-infinity KF predict+update vs filterpy's HInfinityFilter (6 states, 3 outputs).

    The three filters (our kernel call, our public API, filterpy) advance together,
    one period of each in turn, every period timed on its own: a change of machine
    speed during the run then hits all three alike and the ratios stay honest.
    """
    import numpy as np

    from omnihinf.model.equations import OmniModel

    out: dict = {}
    X, _, U = _states(1.0)
    try:
        from omnihinf.estimation.filters import make_estimator
    except ImportError as exc:
        return {"omnihinf": None, "reason": f"omnihinf.estimation.filters unavailable: {exc}"}
    f = make_estimator("hinf", OmniModel(), 1e-3)
    f.reset(X[0])
    rng = np.random.default_rng(0)
    Y = np.ascontiguousarray(X[:, [0, 2, 4]] + 1e-3 * rng.standard_normal((len(X), 3)))
    U = np.ascontiguousarray(U)
    steps = {"omnihinf_api": lambda k: (f.update(Y[k]), f.predict(U[k]))}
    kern = _filter_kernel(f, Y, U)
    if kern is not None:
        steps["omnihinf"] = kern
    hf = _filterpy_filter(X, U)
    if hf is not None:
        Uc, Yc = U.reshape(-1, 4, 1).copy(), Y.reshape(-1, 3, 1).copy()
        steps["filterpy"] = lambda k: (hf.predict(Uc[k]), hf.update(Yc[k]))
    else:
        out["filterpy"] = None
        out["filterpy_reason"] = "filterpy not installed (pip install 'omnihinf[filterpy]')"
    perf = time.perf_counter
    ts: dict = {name: [] for name in steps}
    for k in range(len(X)):
        for name, step in steps.items():
            t0 = perf()
            step(k)
            ts[name].append(perf() - t0)
    for name, t in ts.items():
        out[name] = _pct(t[20:])
    core = _filter_in_c(f, Y, U)
    if core is not None:
        out["omnihinf_c"] = core
    out["omnihinf_api"]["backend"] = getattr(f, "backend", "?")
    if "omnihinf" in out:
        out["omnihinf"]["backend"] = "C core (oh_filter_update + oh_filter_predict)"
    else:
        out["omnihinf"] = out["omnihinf_api"]
    out["interleaved"] = True
    return out


def _filterpy_filter(X, U):
    """filterpy's HInfinityFilter on the model linearised at the first state, or None."""
    import numpy as np

    try:
        from filterpy.hinfinity import HInfinityFilter
    except ImportError:
        return None
    import warnings

    from omnihinf.model.equations import OmniModel
    from omnihinf.model.linearisation import linearise
    from omnihinf.sim.sensors import C

    A, B = linearise(OmniModel(), X[0], U[0])
    with warnings.catch_warnings():  # its author marks it incorrect; timed only
        warnings.filterwarnings("ignore", "This code is likely incorrect", DeprecationWarning)
        hf = HInfinityFilter(dim_x=6, dim_z=3, dim_u=4, gamma=0.01)
    hf.F = np.eye(6) + 1e-3 * A
    hf.B = 1e-3 * B
    hf.H = C.copy()
    hf.P = np.eye(6) * 1e-3
    hf.R = np.eye(3) * 1e-6
    hf.Q = np.eye(6) * 1e-8
    hf.x = X[0].reshape(6, 1).copy()
    return hf


def _filter_kernel(f, Y, U):
    """``step(k)``: one period of the core's filter, or ``None``.

    ``step(k)``: one period of the core's filter (``oh_filter_update`` with ``Y[k]``,
    ``oh_filter_predict`` with ``U[k]``, two direct binding calls) started from filter ``f``'s
    state, or None without the core / for a filter it does not run.
    """
    from omnihinf import core as _c

    fb = f.core_filter() if hasattr(f, "core_filter") else None
    if fb is None:
        return None
    buf = fb.buf.copy()
    upd, pred = _c._core.filter_update, _c._core.filter_predict

    def step(k):
        upd(buf, Y[k])
        pred(buf, U[k])

    return step


def _filter_in_c(f, Y, U):
    """Update + predict timed inside C, from filter ``f``'s state.

    Update + predict timed inside C (``oh_time_filter``: the monotonic clock read around each period
    in C, no Python call), from filter ``f``'s state; three passes over the sequence, the median
    pass.
    """
    import numpy as np

    from omnihinf import core as _c

    fb = f.core_filter() if hasattr(f, "core_filter") else None
    if fb is None:
        return None
    runs = []
    for _ in range(3):
        T = np.zeros(len(Y))
        _c._core.time_filter(fb.buf.copy(), Y, U, T)
        runs.append(_pct(T[20:]))
    runs.sort(key=lambda r: r["median"])
    return dict(runs[1], backend="C core, timed in C (oh_time_filter)")


def bench_core_step(seconds: float = 20.0, repeats: int = 5) -> dict:
    """The C controller step timed inside the compiled loop over a whole run.

    The C controller step (linearise + CARE + gain) inside the compiled loop over a whole run
    (path1, state feedback, 1 ms): the monotonic clock read around each ``oh_ctrl_step`` call in C,
    so no Python overhead is included.

    The run is repeated ``repeats`` times (the same deterministic sequence); besides the
    first run's percentiles and maximum, ``max_of_step_min`` is the maximum over the
    steps of each step's fastest repetition: the step's own worst case, without the
    operating system's preemptions, which hit different steps in every repetition
    (``steps_over_5x_median`` counts those in the first run).
    """
    import numpy as np

    from omnihinf import core as _c
    from omnihinf.sim.experiment import RunConfig, run

    if not _c.HAVE_CORE:
        return {"reason": "the C core is not built"}
    runs = []
    for _ in range(max(1, repeats)):
        res = run(RunConfig(path="path1", duration=seconds))
        runs.append(np.asarray(res.step_time[1:]))  # the first step is the cold solve
    ts = runs[0]
    out = _pct(ts)
    out["max"] = float(ts.max() * 1e6)
    out["cold_step_us"] = float(res.step_time[0] * 1e6)
    out["p99_over_median"] = out["p99"] / out["median"]
    out["max_over_median"] = out["max"] / out["median"]
    out["steps_over_5x_median"] = int((ts * 1e6 > 5 * out["median"]).sum())
    out["steps"] = int(ts.size)
    best = np.min(np.stack(runs), axis=0) * 1e6
    out["repeats"] = len(runs)
    out["max_of_step_min"] = float(best.max())
    out["max_of_step_min_over_median"] = float(best.max() / np.median(best))
    out["loop"] = res.info.get("loop")
    return out


def bench_closed_loop(seconds: float = 2.0) -> dict:
    """One closed loop: RK4 plant + controller + H-infinity KF, 1 ms steps."""
    from omnihinf.control.hinf import HInfController
    from omnihinf.model.equations import OmniModel
    from omnihinf.sim.plants import AnalyticPlant
    from omnihinf.sim.references import get_reference
    from omnihinf.sim.sensors import Sensor
    from omnihinf.sim.simulate import simulate

    ref = get_reference("path1")
    est = None
    try:
        from omnihinf.estimation.filters import make_estimator

        est = make_estimator("hinf", OmniModel(), 1e-3)
    except ImportError:
        pass
    out: dict[str, Any] = {}
    for name, e in (("with_filter", est), ("no_filter", None)):
        if name == "with_filter" and e is None:
            out[name] = None
            continue
        ctrl, plant = HInfController(OmniModel()), AnalyticPlant(OmniModel())
        sensor = Sensor(1e-3, 2e-3, seed=0) if e is not None else None
        simulate(ref, ctrl, plant, duration=0.05, sensor=sensor, estimator=e)  # warm
        rows = {}
        for loop, reps in (("python", 1), ("auto", 3)):
            runs = []
            for _ in range(reps):  # the median run of the compiled loop (3 runs)
                t0, c0 = time.perf_counter(), time.process_time()
                r = simulate(
                    ref, ctrl, plant, duration=seconds, sensor=sensor, estimator=e, loop=loop
                )
                runs.append((time.perf_counter() - t0, time.process_time() - c0, r))
            runs.sort(key=lambda w: w[0])
            wall, cpu, r = runs[len(runs) // 2]
            rows[r.info["loop"]] = {
                "sim_s": seconds,
                "wall_s": wall,
                "cpu_s": cpu,
                "runs": len(runs),
                "realtime_factor": seconds / wall,
                "realtime_factor_cpu": seconds / cpu if cpu > 0 else None,
                "step_time_us": _pct(r.step_time[1:]),
            }
        best = rows.get("compiled", rows["python"])
        out[name] = dict(
            best, loop="compiled" if "compiled" in rows else "python", python_loop=rows["python"]
        )
    return out


def bench_batch(
    sizes=(1, 10, 100, 1000, 10000), quick: bool = False, estimator: str | None = None
) -> dict:
    """Batch throughput against the number of robots.

    Plant + controller, or with ``estimator="hinf"`` also sensor and H-infinity KF;
    ``robot_steps_per_cpu_s`` divides by the process CPU time (all threads), which a
    loaded machine does not inflate.
    """
    from omnihinf import core as _c

    if not _c.HAVE_CORE:
        return {"reason": "the C core is not built"}
    from omnihinf.model.equations import OmniModel
    from omnihinf.sim.batch import simulate_batch
    from omnihinf.sim.references import get_reference

    ref = get_reference("path1")
    for n in (1, 8):  # warm the serial and the threaded path
        simulate_batch(ref, OmniModel(), n=n, duration=0.01, store=False, estimator=estimator)
    budget = 2e5 if quick else 1e6
    rows = {}
    for n in sizes:
        steps = int(max(20, min(3000, budget / n)))
        c0 = time.process_time()
        r = simulate_batch(
            ref, OmniModel(), n=n, duration=steps * 1e-3, store=False, estimator=estimator
        )
        cpu = time.process_time() - c0 - r.info["setup_s"]
        rows[str(n)] = {
            "steps": steps,
            "wall_s": r.wall_s,
            "setup_s": r.info["setup_s"],
            "robot_steps_per_s": r.robot_steps_per_s,
            "robot_steps_per_cpu_s": n * steps / cpu if cpu > 0 else None,
            "us_per_robot_step": 1e6 / r.robot_steps_per_s,
            "threads": r.info["threads"],
            "parallel": r.info["parallel"],
        }
    return rows


def _vs_filterpy(f: dict, impl: str, step_key: str, speedup_key: str) -> dict:
    """A filter implementation's step times (us) and its speed-up over filterpy (or ``None``)."""
    have = f.get(impl)
    return {
        step_key: {k: f[impl][k] for k in ("median", "p95", "p99")} if have else None,
        speedup_key: (
            f["filterpy"]["median"] / f[impl]["median"] if have and f.get("filterpy") else None
        ),
    }


def run_all(quick: bool = False) -> dict:
    """Every benchmark; returns the JSON document of ``omnihinf bench``."""
    import numpy as np

    t0 = time.perf_counter()
    c = bench_controller(quick)
    cs = bench_core_step(5.0 if quick else 20.0)
    f = bench_filter()
    cl = bench_closed_loop(1.0 if quick else 2.0)
    b = bench_batch(quick=quick)
    bf = bench_batch(quick=True, estimator="hinf")
    fast_med = c["fast"]["median"]
    doc: dict = {
        "controller_step_us": {k: c["fast"][k] for k in ("median", "p95", "p99")},
        "controller_backend": c["fast"]["backend"],
        "controller_speedup_vs_scipy": c["scipy"]["median"] / fast_med,
        "controller_speedup_vs_slycot": (c["slycot"]["median"] / fast_med if c["slycot"] else None),
        "controller_p99_over_median": c["fast"]["p99"] / fast_med,
        # the C step inside the compiled loop over a 20 s run (clock read in C)
        "controller_step_in_loop_us": (
            {k: cs[k] for k in ("median", "p95", "p99", "max")} if "reason" not in cs else None
        ),
        "controller_step_in_loop_p99_over_median": cs.get("p99_over_median"),
        "controller_step_in_loop_max_over_median": cs.get("max_over_median"),
        "controller_step_in_loop_max_of_step_min_over_median": cs.get(
            "max_of_step_min_over_median"
        ),
        **_vs_filterpy(f, "omnihinf", "filter_step_us", "filter_speedup_vs_filterpy"),
        **_vs_filterpy(f, "omnihinf_c", "filter_in_c_us", "filter_in_c_speedup_vs_filterpy"),
        **_vs_filterpy(f, "omnihinf_api", "filter_api_step_us", "filter_api_speedup_vs_filterpy"),
        "realtime_factor": (cl["with_filter"] or cl["no_filter"])["realtime_factor"],
        "realtime_factor_cpu": (cl["with_filter"] or cl["no_filter"])["realtime_factor_cpu"],
        "realtime_factor_no_filter": cl["no_filter"]["realtime_factor"],
        "realtime_factor_python_loop": (cl["with_filter"] or cl["no_filter"])["python_loop"][
            "realtime_factor"
        ],
        "batch_robot_steps_per_s": (
            max(v["robot_steps_per_s"] for v in b.values()) if "reason" not in b else None
        ),
        "batch_robot_steps_per_cpu_s": (
            max(v["robot_steps_per_cpu_s"] or 0 for v in b.values()) if "reason" not in b else None
        ),
        "batch_with_filter_robot_steps_per_s": (
            max(v["robot_steps_per_s"] for v in bf.values()) if "reason" not in bf else None
        ),
        "details": {
            "controller": c,
            "core_step": cs,
            "filter": f,
            "closed_loop": cl,
            "batch": b,
            "batch_with_filter": bf,
        },
        "environment": {
            "python": sys.version.split()[0],
            "numpy": np.__version__,
            "cpus": os.cpu_count(),
            "threads_env": {k: os.environ.get(k) for k in THREAD_ENV},
        },
        "total_s": None,
    }
    doc["reference_anchors"] = _anchors(c, f)
    if f.get("reason"):
        doc["filter_reason"] = f["reason"]
    if "reason" in b:
        doc["batch_reason"] = b["reason"]
    doc["total_s"] = time.perf_counter() - t0
    return doc


#: Fixed reference timings of a 2-core machine of this kind (us): scipy's CARE per
#: step 450-500, filterpy's HInfinityFilter predict+update about 20.
ANCHORS_US = {"scipy_are_per_step": 475.0, "filterpy": 20.0}


def _anchors(c: dict, f: dict) -> dict:
    """The references as measured in this run against :data:`ANCHORS_US`.

    A ``slowdown`` above 1 says this machine ran slower than the anchor machine during the run
    (shared machines vary), which scales every absolute time in the table.
    """
    out = {}
    for key, meas in (
        ("scipy_are_per_step", (c.get("scipy") or {}).get("median")),
        ("filterpy", (f.get("filterpy") or {}).get("median")),
    ):
        out[key] = {
            "measured_us": meas,
            "anchor_us": ANCHORS_US[key],
            "slowdown": meas / ANCHORS_US[key] if meas else None,
        }
    return out


def table_rows(doc: dict) -> list[tuple[str, str, str, str, str]]:
    """``(benchmark, median, p95, p99, ratio)`` rows of the printed table."""
    d = doc["details"]
    c = d["controller"]

    def fmt(s):
        return ("-", "-", "-") if not s else tuple(f"{s[k]:.1f}" for k in ("median", "p95", "p99"))

    rows = [("controller step, called from Python (us)", *fmt(c["fast"]), "1")]
    if doc.get("controller_step_in_loop_us"):
        s = doc["controller_step_in_loop_us"]
        rows.append(
            (
                "C controller step in the loop, 20 s run (us)",
                *fmt(s),
                f"max {s['max']:.1f} = {s['max'] / s['median']:.1f}x median",
            )
        )
    for key, label in (
        ("numpy_newton", "numpy Newton reference"),
        ("scipy", "scipy ARE per step"),
        ("slycot", "slycot sb02md per step"),
    ):
        s = c.get(key)
        ratio = f"{s['median'] / c['fast']['median']:.1f}x slower" if s else "n/a"
        rows.append((f"controller step, {label} (us)", *fmt(s), ratio))
    f = d["filter"]
    fc = f.get("omnihinf_c")
    fp = f.get("filterpy")
    if fc:
        rows.append(
            (
                "H-inf KF update+predict, timed in C (us)",
                *fmt(fc),
                f"filterpy {fp['median'] / fc['median']:.1f}x slower" if fp else "",
            )
        )
    rows.append(("H-inf KF update+predict, core calls (us)", *fmt(f.get("omnihinf")), "1"))
    for key, label in (
        ("omnihinf_api", "H-inf KF update()+predict() API (us)"),
        ("filterpy", "filterpy HInfinityFilter (us)"),
    ):
        s = f.get(key)
        ok = s and f.get("omnihinf")
        ratio = f"{s['median'] / f['omnihinf']['median']:.1f}x slower" if ok else "n/a"
        rows.append((label, *fmt(s), ratio))
    for k, v in d["closed_loop"].items():
        if v:
            py = v["python_loop"]
            rows.append(
                (
                    f"closed loop {k.replace('_', ' ')}, {v['loop']} (x real time)",
                    f"{v['realtime_factor']:.0f}",
                    "",
                    "",
                    f"cpu {v['realtime_factor_cpu']:.0f}x; python loop "
                    f"{py['realtime_factor']:.0f}x",
                )
            )
    for key, v in doc.get("reference_anchors", {}).items():
        if v["measured_us"]:
            rows.append(
                (
                    f"anchor: {key.replace('_', ' ')} (us)",
                    f"{v['measured_us']:.1f}",
                    "",
                    "",
                    f"{v['slowdown']:.2f}x the anchor's {v['anchor_us']:.0f} us",
                )
            )
    for key, label in (("batch", "batch"), ("batch_with_filter", "batch + KF")):
        for n, v in d.get(key, {}).items():
            if n != "reason":
                rows.append(
                    (
                        f"{label} N={n} (us per robot-step)",
                        f"{v['us_per_robot_step']:.2f}",
                        "",
                        "",
                        f"{v['robot_steps_per_s']:.3g}/s wall, "
                        f"{v['robot_steps_per_cpu_s']:.3g}/cpu-s",
                    )
                )
    return rows


def main(argv: list[str] | None = None) -> int:
    """``python -m omnihinf.bench [--json FILE] [--quick]``."""
    import argparse

    ap = argparse.ArgumentParser(prog="omnihinf bench")
    ap.add_argument("--json", default=None)
    ap.add_argument("--quick", action="store_true")
    a = ap.parse_args(argv)
    doc = run_all(quick=a.quick)
    from rich.console import Console
    from rich.table import Table

    t = Table(title="omnihinf bench (ratios measured in this run)")
    for col in ("benchmark", "median", "p95", "p99", "ratio"):
        t.add_column(col, justify="left" if col == "benchmark" else "right")
    for row in table_rows(doc):
        t.add_row(*row)
    Console().print(t)
    if a.json:
        from omnihinf.io import atomic_write_text

        atomic_write_text(a.json, json.dumps(doc, indent=2) + "\n")
    return 0


if __name__ == "__main__":
    for _k, _v in THREAD_ENV.items():  # only effective before numpy is imported
        os.environ.setdefault(_k, _v)
    sys.exit(main())
