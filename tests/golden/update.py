"""Regenerate (or check) the golden regression files in ``tests/golden/``.

``python tests/golden/update.py`` recomputes every group below and rewrites its file;
``python tests/golden/update.py --check`` recomputes and exits 1 on any difference
beyond the group's tolerance (nothing written); ``--only NAME [NAME ...]`` restricts
either to some groups. ``tests/test_golden.py`` imports :func:`compute` and
:func:`compare` from here, so the test and the files are made by the same code.

Groups (file, what, tolerance and why)
--------------------------------------
``reproduce`` (``reproduce.json``)
    ``omnihinf reproduce`` with its defaults (seed 0, ``dt = 1 ms``, full-length
    references, 18 cases): per case the tracking RMSE of x1..x6, the H-infinity KF's
    and the replayed EKF's estimation RMSE, energy, peak torque, largest position
    error. Every number is deterministic for the seed (seeded noise, fixed
    arithmetic); the compiled core and the NumPy path agree to about 1e-9 relative,
    so ``rtol = 1e-6``.
``acceptance`` (``acceptance.json``)
    The state-feedback runs of ``tests/experiments/test_acceptance.py``: the faithful law and the
    law with feed-forward on path1..path6, full length, no noise. Deterministic:
    ``rtol = 1e-6`` (the feed-forward RMSEs are only 1e-8..1e-6 m, but the NumPy path,
    ``OMNIHINF_NO_CORE=1``, gave the same digits on path3).
``compare`` (``compare_nominal.json``)
    A small ``omnihinf compare`` run (nominal scenario, the six controllers that need
    no extra, path1 and path3, 6 s, 4 search draws): per case the position and heading
    RMSE, largest position error, energy, peak torque, saturation time, ``tracks``,
    and the searched PID/SMC gains. Deterministic like ``reproduce``: ``rtol = 1e-6``.
    Step times are measurements of the machine, not results, and are not stored.
``mujoco`` (``mujoco_short.json``; needs the ``mujoco`` extra)
    The MuJoCo plant with the H-infinity KF in the loop, 0.5 s of each of path1..path6
    (the closed loop of ``docs/mujoco.md``, shortened). MuJoCo is deterministic on one
    build, but its contact solver may change between releases, so ``rtol = 1e-3``.
``mujoco_full`` (``mujoco_full.json``; needs ``mujoco``; only with ``--full``)
    The same, the full 20 s of each path: the table of ``docs/mujoco.md``. Several
    minutes on two cores, so it is regenerated on request and not recomputed by the
    test suite (the test checks that the page is rendered from the file).
"""

from __future__ import annotations

import argparse
import json
import math
import sys
import tempfile
from pathlib import Path

HERE = Path(__file__).resolve().parent

#: Relative tolerance per group (module docstring).
RTOL = {
    "reproduce": 1e-6,
    "acceptance": 1e-6,
    "acceptance_ff": 1e-6,
    "compare": 1e-6,
    "mujoco": 1e-3,
    "mujoco_full": 1e-3,
}
#: Absolute floor of the comparison, for values that are exactly 0 (saturation time).
ATOL = 1e-15

FILES = {
    "reproduce": "reproduce.json",
    "acceptance": "acceptance.json",
    "compare": "compare_nominal.json",
    "mujoco": "mujoco_short.json",
    "mujoco_full": "mujoco_full.json",
}

#: Settings of the small compare run.
COMPARE_CONTROLLERS = ("hinf", "hinf-ff", "lqr", "ctc", "smc", "pid")
COMPARE_PATHS = ("path1", "path3")
COMPARE_DURATION = 6.0
COMPARE_N_SEARCH = 4
#: Length of the short MuJoCo runs, s.
MUJOCO_SHORT = 0.5

_RUN_FIELDS = ("rmse_pos", "rmse_heading", "max_position_error", "energy", "peak_torque")


def _vec(d: dict) -> list[float]:
    return [float(d[f"x{i}"]) for i in range(1, 7)]


def _run_record(m: dict) -> dict:
    rec = {"rmse": _vec(m["rmse"])}
    for k in ("estimation_rmse", "ekf_estimation_rmse"):
        if k in m:
            rec[k] = _vec(m[k])
    rec.update({k: float(m[k]) for k in _RUN_FIELDS if k in m})
    rec["saturation_time"] = float(m.get("saturation_time", 0.0))
    return rec


def compute_reproduce(only: list[str] | None = None, jobs: int = 2) -> dict:
    """``omnihinf reproduce`` with the defaults; ``only``: a subset of the cases."""
    from omnihinf.experiments.reproduce import reproduce

    with tempfile.TemporaryDirectory() as tmp:
        summary = reproduce(Path(tmp) / "r", plots=False, jobs=jobs, only=only)
    return {
        "command": "omnihinf reproduce --no-plots (seed 0, dt 1 ms, full-length references)",
        "cases": {n: _run_record(summary[n]) for n in sorted(summary)},
    }


def compute_acceptance(paths: list[str] | None = None) -> dict:
    """State feedback, no noise, default robot and tuning, full length (both laws)."""
    from omnihinf.sim.experiment import RunConfig, run
    from omnihinf.sim.metrics import compute_metrics
    from omnihinf.sim.references import PATHS

    out: dict = {
        "command": "run(RunConfig(path=P)) and run(RunConfig(path=P, feedforward=True))",
        "faithful": {},
        "feedforward": {},
    }
    for p in paths or list(PATHS):
        out["faithful"][p] = _run_record(compute_metrics(run(RunConfig(path=p))))
        m = compute_metrics(run(RunConfig(path=p, feedforward=True)))
        out["feedforward"][p] = _run_record(m)
    for d in (out["faithful"], out["feedforward"]):
        for rec in d.values():
            rec["peak_torque_cmd"] = rec.pop("peak_torque")
    return out


def compute_compare() -> dict:
    """The small compare run (module docstring)."""
    from omnihinf.experiments.compare import CompareSettings, run_compare

    settings = CompareSettings(duration=COMPARE_DURATION, n_search=COMPARE_N_SEARCH)
    with tempfile.TemporaryDirectory() as tmp:
        rows = run_compare(
            Path(tmp) / "c",
            list(COMPARE_CONTROLLERS),
            ["nominal"],
            list(COMPARE_PATHS),
            settings,
        )
        tuning = json.loads((Path(tmp) / "c" / "tuning.json").read_text())["result"]
    fields = (
        "rmse_pos",
        "rmse_heading",
        "max_pos_error",
        "energy",
        "peak_torque",
        "saturation_time",
    )
    cases = {}
    for r in rows:
        rec = {k: (None if r.get(k) is None else float(r[k])) for k in fields}
        rec["tracks"] = bool(r.get("tracks"))
        rec["status"] = r.get("status")
        cases[f"{r['controller']}/{r['path']}"] = rec
    return {
        "command": (
            f"run_compare(out, {list(COMPARE_CONTROLLERS)}, ['nominal'], "
            f"{list(COMPARE_PATHS)}, CompareSettings(duration={COMPARE_DURATION:g}, "
            f"n_search={COMPARE_N_SEARCH}))"
        ),
        "settings": {
            "dt": settings.dt,
            "duration": settings.duration,
            "seed": settings.seed,
            "n_search": settings.n_search,
            "plant": settings.plant,
        },
        "controllers": list(COMPARE_CONTROLLERS),
        "paths": list(COMPARE_PATHS),
        "cases": cases,
        "tuned": {c: v["opts"] for c, v in tuning.items()},
    }


def compute_mujoco(duration: float | None = MUJOCO_SHORT, paths: list[str] | None = None) -> dict:
    """MuJoCo plant, H-infinity KF in the loop (default noise, seed 0)."""
    from omnihinf.sim.experiment import RunConfig, run
    from omnihinf.sim.metrics import compute_metrics
    from omnihinf.sim.references import PATHS

    cases = {}
    for p in paths or list(PATHS):
        cfg = RunConfig(path=p, plant="mujoco", estimator="hinf", duration=duration)
        cases[p] = _run_record(compute_metrics(run(cfg)))
    dur = "the full 20 s" if duration is None else f"duration={duration:g}"
    return {
        "command": f"run(RunConfig(path=P, plant='mujoco', estimator='hinf', {dur}))",
        "cases": cases,
    }


def compute(group: str) -> dict:
    """Recompute one group (a key of :data:`FILES`)."""
    if group == "reproduce":
        return compute_reproduce()
    if group == "acceptance":
        return compute_acceptance()
    if group == "compare":
        return compute_compare()
    if group == "mujoco":
        return compute_mujoco()
    if group == "mujoco_full":
        return compute_mujoco(duration=None)
    raise KeyError(group)


def load(group: str) -> dict:
    """The stored golden data of ``group``."""
    return json.loads((HERE / FILES[group]).read_text())


def compare(got, want, rtol: float, where: str = "") -> list[str]:
    """Differences between ``got`` and ``want`` beyond ``rtol`` (one line each).

    Dicts must have the same keys, lists the same length; numbers must agree to
    ``|got - want| <= max(rtol |want|, ATOL)``; other values must be equal.
    """
    if isinstance(want, dict):
        if not isinstance(got, dict):
            return [f"{where}: expected a mapping, got {got!r}"]
        out = []
        for k in sorted(set(want) | set(got)):
            if k not in got:
                out.append(f"{where}/{k}: missing from the recomputed result")
            elif k not in want:
                out.append(f"{where}/{k}: not in the golden file")
            else:
                out += compare(got[k], want[k], rtol, f"{where}/{k}")
        return out
    if isinstance(want, list):
        if not isinstance(got, list) or len(got) != len(want):
            return [f"{where}: expected {len(want)} values, got {got!r}"]
        out = []
        for i, (g, w) in enumerate(zip(got, want)):
            out += compare(g, w, rtol, f"{where}[{i}]")
        return out
    if isinstance(want, float) and not isinstance(got, bool) and isinstance(got, int | float):
        if math.isfinite(want) and abs(got - want) <= max(rtol * abs(want), ATOL):
            return []
        rel = abs(got - want) / abs(want) if want else math.inf
        return [f"{where}: {got!r} != golden {want!r} (relative change {rel:.2e} > {rtol:g})"]
    return [] if got == want else [f"{where}: {got!r} != golden {want!r}"]


def check(group: str, got: dict) -> list[str]:
    """Differences of a recomputed ``group`` from its golden file."""
    want = load(group)
    if group == "acceptance":
        return compare(got["faithful"], want["faithful"], RTOL["acceptance"], "faithful") + compare(
            got["feedforward"], want["feedforward"], RTOL["acceptance_ff"], "feedforward"
        )
    return compare(
        {k: v for k, v in got.items() if k != "command"},
        {k: v for k, v in want.items() if k != "command"},
        RTOL[group],
    )


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--check", action="store_true", help="compare, write nothing")
    ap.add_argument("--full", action="store_true", help="include mujoco_full (minutes)")
    ap.add_argument("--only", nargs="+", choices=list(FILES), help="these groups only")
    a = ap.parse_args(argv)
    groups = a.only or [g for g in FILES if g != "mujoco_full" or a.full]
    bad = 0
    for g in groups:
        if g.startswith("mujoco"):
            try:
                import mujoco  # noqa: F401
            except ImportError:
                print(f"{g}: skipped (mujoco is not installed)")
                continue
        got = compute(g)
        if a.check:
            diffs = check(g, got)
            print(f"{g}: {'OK' if not diffs else f'{len(diffs)} differences'}")
            for d in diffs[:20]:
                print("  " + d)
            bad += bool(diffs)
        else:
            (HERE / FILES[g]).write_text(json.dumps(got, indent=1, sort_keys=True) + "\n")
            print(f"{g}: wrote {FILES[g]}")
    return 1 if bad else 0


if __name__ == "__main__":
    sys.exit(main())
