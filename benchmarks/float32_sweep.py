"""float32 export across the robot range: ``python benchmarks/float32_sweep.py [--robots N]``.

For the light and heavy presets (at 1, 5 and 20 ms) and ``N`` robots drawn across the
valid ranges (:func:`draw_robot`, seed 0, robot ``i`` from ``default_rng([0, i])``),
``omnihinf codegen`` writes a double and a ``--float32`` folder; each is compiled on the
host and closed, through ctypes, around the double build's RK4 plant on the six built-in
paths (20 s each), with the generated filter in the loop (measurements ``[x, y,
theta]`` of the plant, no noise). Recorded per robot and path: the error statuses of
the controller and the filter (any non-zero return counts), and the position RMSE
(``sqrt(rmse_x^2 + rmse_y^2)``) of both builds. A robot for which ``codegen --float32``
refuses at generation time is recorded with the reason.

Results go to ``benchmarks/runs/float32_sweep.json`` as each robot finishes; a rerun
skips the robots already there (``--fresh`` starts again).
"""

from __future__ import annotations

import argparse
import json
import math
import sys
import tempfile
from pathlib import Path

import numpy as np

from omnihinf.codegen import DOUBLE_COND_MAX, conditioning, generate, solve_scaling
from omnihinf.codegen.hostlib import HostLib, build_host
from omnihinf.control.hinf import check_rho
from omnihinf.control.tuning import tune, user_weights
from omnihinf.errors import ConfigError
from omnihinf.model.equations import OmniModel
from omnihinf.model.params import PRESETS, RobotParams
from omnihinf.sim.metrics import rmse
from omnihinf.sim.references import get_reference

ROOT = Path(__file__).resolve().parents[1]
OUT = ROOT / "benchmarks" / "runs" / "float32_sweep.json"
PATHS = ("path1", "path2", "path3", "path4", "path5", "path6")
DURATION = 20.0


def draw_robot(rng: np.random.Generator) -> tuple[RobotParams, float]:
    """One robot and control period drawn across the valid ranges.

    Log-uniform: mass ``M`` 1-100 kg, wheel-contact radius ``d`` 0.08-0.5 m, wheel
    radius ``r`` 0.02-0.1 m, gear ratio ``I`` 5-100, period ``dt`` 1-20 ms.
    Uniform: ``J = k M d^2`` with ``k`` 0.3-1.0 (a plate with the wheels at its rim);
    viscous ``Bv`` 0.05-0.5 N s/m per kg, ``Bvn = (1-1.3) Bv``, ``Bw = (0.5-1.5) Bv d^2``;
    Coulomb ``Cv = mu M g`` with ``mu`` 0.005-0.04, ``Cvn = (1-1.3) Cv``,
    ``Cw = (0.5-1.5) Cv d``; the motor limit ``u_max = a M r / (2 I)`` for a peak
    acceleration ``a`` of 1-6 m/s^2 on two wheels.
    """

    def logu(lo, hi):
        return float(math.exp(rng.uniform(math.log(lo), math.log(hi))))

    M, d, r, gear = logu(1, 100), logu(0.08, 0.5), logu(0.02, 0.1), logu(5, 100)
    dt = logu(1e-3, 20e-3)
    J = rng.uniform(0.3, 1.0) * M * d * d
    Bv = rng.uniform(0.05, 0.5) * M
    Cv = rng.uniform(0.005, 0.04) * M * 9.81
    p = RobotParams(
        M=M,
        J=float(J),
        r=r,
        d=d,
        I=gear,
        Bv=float(Bv),
        Bvn=float(Bv * rng.uniform(1.0, 1.3)),
        Bw=float(Bv * d * d * rng.uniform(0.5, 1.5)),
        Cv=float(Cv),
        Cvn=float(Cv * rng.uniform(1.0, 1.3)),
        Cw=float(Cv * d * rng.uniform(0.5, 1.5)),
        u_max=float(rng.uniform(1.0, 6.0) * M * r / (2.0 * gear)),
    )
    return p, float(round(dt, 6))


def robots(n: int, seed: int = 0) -> list[tuple[str, RobotParams, float]]:
    """The presets at 1, 5, 20 ms, then ``n`` drawn robots (``default_rng([seed, i])``)."""
    out = [
        (f"{k}@{dt * 1e3:g}ms", PRESETS[k], dt)
        for k in ("light", "heavy")
        for dt in (1e-3, 5e-3, 20e-3)
    ]
    for i in range(n):
        p, dt = draw_robot(np.random.default_rng([seed, i]))
        out.append((f"drawn{i}", p, dt))
    return out


def weights_rho(p: RobotParams, dt: float) -> tuple[float | None, str]:
    """``rho`` to generate with: the default (None), or ``2 rho_min`` of ``check_rho``.

    The tuned default is refused by :func:`check_rho` where the ``tanh`` linearisation's
    ``rho_min`` exceeds the tuning's (slow rates); the sweep then takes the value the
    refusal suggests, as a user would.
    """
    w = tune(p, dt, "rigid")
    try:
        check_rho(OmniModel(p, "rigid"), w)
        return None, "tuned"
    except ConfigError:
        rmin = check_rho(OmniModel(p, "rigid"), w.__class__(w.Q, w.r, 1e12))
        return 2.0 * rmin, "2 rho_min of check_rho"


def track(lib: HostLib, plant: HostLib, path: str, dt: float, duration: float = DURATION) -> dict:
    """One path closed through ``lib`` (filter + controller) around ``plant``'s RK4."""
    ref = get_reference(path)
    t = np.arange(int(round(duration / dt))) * dt
    xr, _ = ref.sample(t)
    x = np.asarray(ref.initial_state(), dtype=float)
    lib.reset(x)
    X = np.empty((t.size, 6))
    ctrl_err = filt_err = 0
    for k in range(t.size):
        X[k] = x
        filt_err += lib.update(x[[0, 2, 4]]) != 0
        st, u = lib.step(lib.state(), xr[k])
        ctrl_err += st != 0
        filt_err += lib.predict(u) != 0
        x = plant.plant_step(x, u, dt)
    e = rmse(X, xr)
    return {
        "ctrl_errors": int(ctrl_err),
        "filter_errors": int(filt_err),
        "rmse_pos": float(np.hypot(e[0], e[2])),
        "finite": bool(np.all(np.isfinite(X))),
    }


def run_robot(name: str, p: RobotParams, dt: float, tmp: Path) -> dict:
    """Both builds of one robot on every path."""
    rec: dict = {"name": name, "dt": dt, "params": p.as_dict()}
    rho, rec["rho_source"] = weights_rho(p, dt)
    m = OmniModel(p, "rigid")
    w = user_weights(p, dt, "rigid", rho=rho) or tune(p, dt, "rigid")
    rec["cond_unscaled"] = conditioning(m, w, np.ones(6))["worst"]
    rec["cond_scaled"] = conditioning(m, w, solve_scaling(m, w))["worst"]
    rec["double_scaled"] = rec["cond_unscaled"] > DOUBLE_COND_MAX
    libs = {}
    for f32 in (False, True):
        folder = tmp / f"{name}_{int(f32)}"
        try:
            generate(folder, p, dt=dt, rho=rho, float32=f32)
        except ConfigError as exc:
            rec["refused" if f32 else "refused_double"] = str(exc)
            return rec
        libs[f32] = build_host(folder)
    rec["paths"] = {}
    for path in PATHS:
        d = track(libs[False], libs[False], path, dt)
        f = track(libs[True], libs[False], path, dt)
        rec["paths"][path] = {"double": d, "float32": f, "ratio": f["rmse_pos"] / d["rmse_pos"]}
    return rec


def summary(recs: list[dict]) -> dict:
    """Counts over the stored robots."""
    ran = [r for r in recs if "paths" in r]
    cells = [c for r in ran for c in r["paths"].values()]
    return {
        "robots": len(recs),
        "refused_float32": [r["name"] for r in recs if "refused" in r],
        "refused_double": [r["name"] for r in recs if "refused_double" in r],
        "robots_run": len(ran),
        "path_runs": len(cells),
        "float32_runs_with_error_status": sum(
            c["float32"]["ctrl_errors"] + c["float32"]["filter_errors"] > 0 for c in cells
        ),
        "double_runs_with_error_status": sum(
            c["double"]["ctrl_errors"] + c["double"]["filter_errors"] > 0 for c in cells
        ),
        "worst_rmse_ratio": max((c["ratio"] for c in cells), default=None),
        "cond_scaled_max": max((r["cond_scaled"] for r in ran), default=None),
        "cond_unscaled_range": [
            min((r["cond_unscaled"] for r in ran), default=None),
            max((r["cond_unscaled"] for r in ran), default=None),
        ],
        "robots_double_scaled": sum(bool(r["double_scaled"]) for r in ran),
        "runs_over_2x": sum(c["ratio"] > 2.0 for c in cells),
        "dt_range_s": [min(r["dt"] for r in recs), max(r["dt"] for r in recs)] if recs else None,
        "mass_range_kg": [min(r["params"]["M"] for r in recs), max(r["params"]["M"] for r in recs)]
        if recs
        else None,
    }


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(prog="benchmarks/float32_sweep.py")
    ap.add_argument("--robots", type=int, default=50)
    ap.add_argument("--out", default=str(OUT))
    ap.add_argument("--fresh", action="store_true")
    a = ap.parse_args(argv)
    out = Path(a.out)
    doc = json.loads(out.read_text()) if out.exists() and not a.fresh else {}
    done = {r["name"]: r for r in doc.get("robots", [])}
    recs = []
    with tempfile.TemporaryDirectory() as tmp:
        for name, p, dt in robots(a.robots):
            rec = done.get(name) or run_robot(name, p, dt, Path(tmp))
            recs.append(rec)
            doc = {
                "command": f"python benchmarks/float32_sweep.py --robots {a.robots}",
                "paths": list(PATHS),
                "duration_s": DURATION,
                "robots": recs,
                "summary": summary(recs),
            }
            out.write_text(json.dumps(doc, indent=1) + "\n")
            worst = max((c["ratio"] for c in rec.get("paths", {}).values()), default=None)
            print(name, rec.get("refused", ""), worst, flush=True)
    print(json.dumps(doc["summary"], indent=1))
    return 0


if __name__ == "__main__":
    sys.exit(main())
