"""Stored results of the long studies, and the page sections rendered from them.

Two files in ``tests/golden/`` hold results of studies that take minutes and are not
recomputed by the test suite (``tests/test_golden.py`` checks that the pages are
rendered from them):

``compare_full.json``
    Every case of a full ``omnihinf compare`` run (its metrics row, step times
    included), the settings, the searched PID/SMC gains, the commit and the machine.
    Written by ``python benchmarks/golden_docs.py --store-compare OUT`` from the run's
    ``--out`` folder. Sections ``compare-full-run``, ``compare-full-nominal``,
    ``compare-full-worst``, ``compare-full-timing`` and ``compare-full-reading`` of
    ``docs/compare.md``.
``montecarlo_path3.json``
    ``summary.json`` and ``settings.json`` of two ``omnihinf montecarlo --path path3``
    runs (``--spread 0.3`` and ``--spread 0``), the commit and the machine. Written by
    ``python benchmarks/golden_docs.py --store-montecarlo OUT_SPREAD OUT_NOMINAL``.
    Section ``montecarlo-path3`` of ``docs/speed.md``.

The RMSE, energy and torque figures are deterministic for the settings; the step and
wall times are measurements of the machine named in the file.
"""

from __future__ import annotations

import json
import math
from collections.abc import Callable
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
GOLDEN = ROOT / "tests" / "golden"


def _load(name: str) -> dict:
    return json.loads((GOLDEN / name).read_text())


# ------------------------------------------------------------ stored study results
def _git_commit() -> str:
    import subprocess

    def git(*a: str) -> str:
        return subprocess.run(
            ["git", *a], cwd=ROOT, capture_output=True, text=True, check=True
        ).stdout.strip()

    dirty = git("status", "--porcelain", "--untracked-files=no", "--", "src")
    return git("rev-parse", "--short", "HEAD") + (" (src/ with local changes)" if dirty else "")


def _machine() -> str:
    import os
    import platform

    cpu = platform.processor() or platform.machine()
    try:
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            if line.startswith("model name"):
                cpu = line.split(":", 1)[1].strip()
                break
    except OSError:
        pass
    return f"{os.cpu_count()} cores, {cpu}, Python {platform.python_version()}"


def store_compare(out: Path, note: str = "", commit: str = "") -> Path:
    """Write ``compare_full.json`` from the folder of an ``omnihinf compare`` run."""
    tuning = json.loads((out / "tuning.json").read_text())
    cases = {}
    for f in sorted((out / "cases").glob("*.json")):
        row = dict(json.loads(f.read_text())["row"])
        name = "/".join(row.pop(k) for k in ("controller", "scenario", "path"))
        cases[name] = row
    data = {
        "command": "omnihinf compare --out OUT",
        "commit": commit or _git_commit(),
        "machine": _machine(),
        "note": note,
        "settings": tuning["settings"],
        "tuned": {c: r["opts"] for c, r in tuning["result"].items()},
        "cases": cases,
    }
    dest = GOLDEN / "compare_full.json"
    dest.write_text(json.dumps(data, indent=1, sort_keys=True) + "\n")
    return dest


def store_montecarlo(spread_out: Path, nominal_out: Path, note: str = "", commit: str = "") -> Path:
    """Write ``montecarlo_path3.json`` from two ``omnihinf montecarlo`` output folders."""
    runs = {}
    for key, out in (("spread", spread_out), ("nominal", nominal_out)):
        runs[key] = json.loads((out / "summary.json").read_text())
        st = json.loads((out / "settings.json").read_text())
        if st["duration"] is None:  # the path's own length
            from omnihinf.sim.references import get_reference

            st["duration"] = float(get_reference(st["path"]).duration)
        runs[key]["settings"] = st
    data = {
        "commit": commit or _git_commit(),
        "machine": _machine(),
        "note": note,
        "runs": runs,
    }
    dest = GOLDEN / "montecarlo_path3.json"
    dest.write_text(json.dumps(data, indent=1, sort_keys=True) + "\n")
    return dest


def _full() -> tuple[dict, list[str], list[str], list[str]]:
    """The stored full comparison, with its controllers, scenarios and paths in run order."""
    c = _load("compare_full.json")
    split = [k.split("/") for k in c["cases"]]
    order = lambda i: list(dict.fromkeys(s[i] for s in split))  # noqa: E731
    from omnihinf.control import CONTROLLERS
    from omnihinf.experiments.compare_catalogue import SCENARIOS

    ctrls = [n for n in CONTROLLERS if n in order(0)]
    scens = [n for n in SCENARIOS if n in order(1)]
    return c, ctrls, scens, sorted(order(2))


def _case(c: dict, ctl: str, sc: str, p: str) -> dict | None:
    return c["cases"].get(f"{ctl}/{sc}/{p}")


def _compare_full_nominal() -> str:
    c, ctrls, _, paths = _full()
    lines = [
        "| controller | " + " | ".join(paths) + " | heading RMSE max (rad) | "
        "energy mean (N^2 m^2 s) | peak torque max (N m) | tracks all |",
        "|---|" + "---|" * (len(paths) + 4),
    ]
    for ctl in ctrls:
        rs = [_case(c, ctl, "nominal", p) for p in paths]
        ok = [r for r in rs if r is not None and r["status"] == "ok"]
        lines.append(
            f"| {ctl} | "
            + " | ".join(f"{r['rmse_pos']:.2e}" if r else "-" for r in rs)
            + f" | {max(r['rmse_heading'] for r in ok):.2e}"
            + f" | {sum(r['energy'] for r in ok) / len(ok):.2e}"
            + f" | {max(r['peak_torque'] for r in ok):.4f}"
            + f" | {'yes' if all(r and r['tracks'] for r in rs) else '**no**'} |"
        )
    return "\n".join(lines) + "\n"


def _worst(c: dict, ctl: str, sc: str, paths: list[str]) -> float | None:
    rs = [_case(c, ctl, sc, p) for p in paths]
    if any(r is None for r in rs):
        return None
    return max(r["rmse_pos"] for r in rs)


def _compare_full_worst() -> str:
    c, ctrls, scens, paths = _full()
    lines = ["| controller | " + " | ".join(scens) + " |", "|---|" + "---|" * len(scens)]
    for ctl in ctrls:
        cells = []
        for sc in scens:
            w = _worst(c, ctl, sc, paths)
            cells.append("not run" if w is None else f"{w:.2e}")
        lines.append(f"| {ctl} | " + " | ".join(cells) + " |")
    return "\n".join(lines) + "\n"


def _median(v: list[float]) -> float:
    import statistics

    return statistics.median(v)


def _step_times(c: dict, ctl: str) -> dict[str, float]:
    ok = [r for k, r in c["cases"].items() if k.startswith(ctl + "/") and r["status"] == "ok"]
    return {
        "median": _median([r["step_us_median"] for r in ok]),
        "p95": _median([r["step_us_p95"] for r in ok]),
        "max": max(r["step_us_max"] for r in ok),
        "first": _median([r["step_us_first"] for r in ok]),
    }


def _compare_full_timing() -> str:
    c, ctrls, _, _ = _full()
    lines = [
        "| controller | median | p95 | max | cold first step (median over cases) |",
        "|---|---|---|---|---|",
    ]
    for ctl in ctrls:
        t = _step_times(c, ctl)
        lines.append(
            f"| {ctl} | {t['median']:.0f} | {t['p95']:.0f} | {t['max']:.0f} | {t['first']:.0f} |"
        )
    return "\n".join(lines) + "\n"


def _compare_full_run() -> str:
    c, ctrls, scens, paths = _full()
    wall = sum(r["wall_s"] for r in c["cases"].values())
    ipopt = [r["wall_s"] for k, r in c["cases"].items() if k.startswith("nmpc-ipopt/")]
    s = c["settings"]
    return (
        f"Measured with `{c['command']}` (every other option at its default) on commit "
        f"{c['commit']} ({c['machine']}"
        + (f"; {c['note']}" if c["note"] else "")
        + f"): {len(c['cases'])} cases ({len(ctrls)} controllers x {len(scens)} scenarios x "
        f"{len(paths)} paths, `nmpc-ipopt` only in "
        + ", ".join(f"`{x}`" for x in s["ipopt_scenarios"])
        + "), "
        f"`dt` = {s['dt'] * 1e3:g} ms, {s['duration']:g} s per case, seed {s['seed']}, "
        f"{s['n_search']} search draws for PID and SMC, plant: {s['plant']}; the cases "
        f"took {wall / 60:.1f} min together (their own wall times, tuning not included), "
        f"an `nmpc-ipopt` case {_span(ipopt, '.0f')} s.\n"
    )


def _span(vals, spec: str = ".1e") -> str:
    lo, hi = f"{min(vals):{spec}}", f"{max(vals):{spec}}"
    return lo if lo == hi else f"{lo} to {hi}" if "e" in spec else f"{lo}-{hi}"


def _require(cond: bool, what: str) -> None:
    """The prose states ``what``; stop when the stored data no longer supports it."""
    if not cond:
        raise ValueError(f"docs/compare.md states that {what}; the stored run does not")


def _compare_full_reading() -> str:  # noqa: PLR0915  (one paragraph per finding)
    from omnihinf.experiments.compare_catalogue import TRACK_TOL

    c, ctrls, scens, paths = _full()
    cs, st = c["cases"], c["settings"]
    get = lambda ctl, sc, p: cs[f"{ctl}/{sc}/{p}"]  # noqa: E731
    fails = {tuple(k.split("/")) for k, r in cs.items() if not r["tracks"]}
    f_ctl, f_path = {f[0] for f in fails}, {f[2] for f in fails}
    _require(
        f_ctl == {"lqr"} and len(f_path) == 1 and {f[1] for f in fails} == set(scens),
        "LQR fails one path in every scenario and nothing else fails",
    )
    (lp,) = f_path
    others = [x for x in ctrls if x != "lqr"]
    ok_paths = [p for p in paths if p != lp]
    worst_other = max(r["rmse_pos"] for k, r in cs.items() if not k.startswith("lqr/"))
    head_ok = math.ceil(10 * max(get("lqr", "nominal", p)["max_abs_heading"] for p in ok_paths))
    lqr_ok = [get("lqr", "nominal", p)["rmse_pos"] for p in ok_paths]
    hinf_ok = [get("hinf", "nominal", p)["rmse_pos"] for p in ok_paths]
    out = [
        f"- *Every baseline but LQR tracks every path in every scenario* (<= "
        f"{worst_other:.1e} m). LQR fails {lp} in every scenario "
        f"({get('lqr', 'nominal', lp)['rmse_pos']:.1f} m RMSE nominal): the robot spins "
        f"(heading {get('lqr', 'nominal', lp)['max_abs_heading']:.1f} rad within the "
        f"{st['duration']:g} s) and a gain computed at heading 0 pushes the wrong way "
        f"beyond 90 degrees. On the {len(ok_paths)} paths whose heading stays below "
        f"{head_ok / 10:.1f} rad, LQR is as accurate as the faithful H-inf law "
        f"({_span(lqr_ok)} vs {_span(hinf_ok)} m). This is the paper's criticism of local "
        "linearisation, confirmed, and it is the only failure we found."
    ]
    # nominal accuracy ratios, path by path
    ratio = {
        x: [get("hinf", "nominal", p)["rmse_pos"] / get(x, "nominal", p)["rmse_pos"] for p in paths]
        for x in others
        if x not in ("hinf", "hinf-ff")
    }
    _require(
        all(min(v) > 1 for v in ratio.values()),
        "the faithful H-inf law is the least accurate of the controllers that track",
    )
    order = sorted(ratio, key=lambda x: min(ratio[x]))
    lo, hi = min(min(v) for v in ratio.values()), max(max(v) for v in ratio.values())
    ff = [get("hinf-ff", "nominal", p)["rmse_pos"] for p in paths]
    ff_gain = [
        min(get(x, "nominal", p)["rmse_pos"] for x in ctrls if x != "hinf-ff") / f
        for p, f in zip(paths, ff, strict=True)
    ]
    _require(min(ff_gain) > 1, "hinf-ff is the most accurate controller on every path")
    out.append(
        "- *The faithful H-inf law is the least accurate of the controllers that track*: "
        "it has no feed-forward, so the torques a path needs must come from the tracking "
        f"error. {', '.join(order)} are {lo:.1f}-{hi:.0f}x more accurate in the nominal case ("
        + ", ".join(f"{x} {min(ratio[x]):.1f}-{max(ratio[x]):.1f}x" for x in order)
        + ", path by path). With the model-inverse feed-forward (`hinf-ff`) it is the most "
        f"accurate on every path, by a factor of {_span(ff_gain, '.0f')} over the next best "
        f"(<= {max(ff):.0e} m nominal)."
    )
    # sensitivity to M, J
    nom_w = {x: _worst(c, x, "nominal", paths) for x in others}
    mj = {
        x: [_worst(c, x, sc, paths) / nom_w[x] - 1 for sc in ("mj+30", "mj-30")]
        for x in others
        if _worst(c, x, "mj+30", paths) is not None
    }
    least = min(mj, key=lambda x: max(abs(v) for v in mj[x]))
    _require(least == "pid", "PID is the least sensitive to mass/inertia errors")
    pid_nom = [get("pid", "nominal", p)["rmse_pos"] for p in paths]
    e_pid = get("pid", "noise", paths[0])["energy"]
    e_rest = _median(
        [get(x, "noise", paths[0])["energy"] for x in others if x in mj and x != "pid"]
    )
    out.append(
        '- *PID is not "unacceptable" here*: with the pseudo-inverse allocation using the '
        f"measured heading, per-axis PID tracks all {len(paths)} paths at {_span(pid_nom)} m "
        "and is the least sensitive to mass/inertia errors (worst path "
        + " / ".join(f"{v:+.0%}" for v in mj["pid"])
        + f" with `M`, `J` x 1.3 / 0.7). Its cost shows under noise: {e_pid / e_rest:.1f}x "
        f"the median energy of the others on {paths[0]} ({e_pid:.1e} vs {e_rest:.1e} "
        "N^2 m^2 s), noise passed to the torques."
    )
    bw = max(abs(_worst(c, x, "bw+60", paths) / nom_w[x] - 1) for x in mj)
    mj_max = max(_worst(c, x, sc, paths) for x in mj for sc in ("mj+30", "mj-30"))
    rel = lambda x: max(mj[x], key=abs)  # noqa: E731
    out.append(
        f"- *Robustness*: +60 % `Bw` changes the worst-path RMSE by at most {bw:.1%} (yaw "
        "viscous torque is small at these rates). `M`, `J` +-30 % hurts the model-based laws "
        f"most in relative terms (`hinf-ff` {nom_w['hinf-ff']:.0e} -> "
        f"{max(_worst(c, 'hinf-ff', sc, paths) for sc in ('mj+30', 'mj-30')):.1e} m, "
        + ", ".join(f"{x} {rel(x):+.0%}" for x in ("ctc", "smc", "nmpc-sqp") if x in mj)
        + f"), the faithful H-inf law by {rel('hinf'):+.0%}; all stay at or below "
        f"{mj_max:.1e} m, far inside the {TRACK_TOL:g} m tolerance."
    )
    noise = [_worst(c, x, "noise", paths) for x in mj]
    out.append(
        "- *Noise with the H-inf KF in the loop* compresses the ranking: every controller "
        f"ends at {_span(noise)} m (worst path; LQR apart), the estimator sets the floor, "
        "and the feed-forward's advantage vanishes."
    )
    sat = {
        (x, p): get(x, "torque", p)["saturation_time"]
        for x in mj
        for p in paths
        if get(x, "torque", p)["saturation_time"] > 0
    }
    tp = max(paths, key=lambda p: sum(v for (_, q), v in sat.items() if q == p))
    brief = [v for (_, q), v in sat.items() if q != tp]
    brief_paths = sorted({q for _, q in sat if q != tp})
    nmpc = [x for x in mj if x.startswith("nmpc") and (x, tp) in sat]
    plain = [v for (x, q), v in sat.items() if q == tp and not x.startswith("nmpc")]
    cost = {x: get(x, "torque", tp)["rmse_pos"] / get(x, "nominal", tp)["rmse_pos"] for x in mj}
    by_cost = sorted(cost, key=cost.get, reverse=True)
    out.append(
        f"- *The torque scenario is mild as defined*: {tp} needs the limit longest and "
        f"saturates for {_span(plain, '.2f')} s ("
        + ", ".join(f"{sat[(x, tp)]:.2f} s for {x}" for x in nmpc)
        + ", which plans within the bound)"
        + (f"; {', '.join(brief_paths)} touch it for {_span(brief, '.2f')} s" if brief else "")
        + f". On {tp} the clipped feed-forward costs "
        f"`hinf-ff` most ({get('hinf-ff', 'nominal', tp)['rmse_pos']:.1e} -> "
        f"{get('hinf-ff', 'torque', tp)['rmse_pos']:.1e} m), then, as RMSE ratios to the "
        "nominal case, "
        + ", ".join(f"{x} x{cost[x]:.2f}" for x in by_cost if x != "hinf-ff")
        + ". A tighter limit would be a harder test; we have not run one."
    )
    e_all = [r["energy"] for k, r in cs.items() if "/nominal/" in k and r["tracks"]]
    spread = []
    for p in paths:
        e = [get(x, "nominal", p)["energy"] for x in ctrls if get(x, "nominal", p)["tracks"]]
        spread.append(max(e) / min(e) - 1)
    out.append(
        "- *Energy does not separate the controllers*: in the nominal scenario every case "
        f"that tracks uses {_span(e_all)} N^2 m^2 s, and on each path the controllers agree "
        f"within {_span([100 * v for v in spread], '.0f')} %; the path, not the law, sets "
        "the torque. We see no energy advantage for the optimal-control laws on these paths."
    )
    t = {x: _step_times(c, x) for x in ctrls}
    dt_us = st["dt"] * 1e6
    rel_dt = lambda v: "above" if v > dt_us else "below"  # noqa: E731
    py = [x for x in ("pid", "ctc", "smc") if x in t]
    out.append(
        f"- *Step time* (measured on the machine named above, beside other jobs): `hinf` "
        "runs in the compiled whole-loop kernel of `simulate` and its step is timed inside "
        f"the C loop ({t['hinf']['median']:.0f} us median, {t['hinf']['first']:.0f} us for "
        "the cold first step, the Riccati cold solve); every other controller is timed "
        "around its Python `step` call, so the two are not comparable. Through Python: "
        f"LQR {t['lqr']['median']:.0f} us median, `hinf-ff` {t['hinf-ff']['median']:.0f} us, "
        + "/".join(x.upper() for x in py)
        + f" {_span([t[x]['median'] for x in py], '.0f')} us; "
        + "; ".join(
            f"{x} {t[x]['median'] / 1e3:.1f} ms median ({rel_dt(t[x]['median'])} the "
            f"{dt_us / 1e3:g} ms period), {t[x]['p95'] / 1e3:.1f} ms p95 "
            f"({rel_dt(t[x]['p95'])})"
            for x in ("nmpc-sqp", "nmpc-ipopt")
        )
        + ". The max column ("
        + _span([t[x]["max"] / 1e3 for x in ctrls], ".0f")
        + " ms) holds single slow steps on a shared machine, far above every p95; we read "
        "them as preemption by the operating system, not as the controllers' work."
    )
    ip = [sc for sc in scens if f"nmpc-ipopt/{sc}/{paths[0]}" in cs]
    out.append(
        "- *Limits of this benchmark*: our robot parameters and paths, "
        f"{st['duration']:g} s per case (start-up ramp plus full speed), one seed "
        f"({st['seed']}), state feedback except in `noise`, NMPC given the path preview the "
        f"others do not use, IPOPT in {', '.join(f'`{s}`' for s in ip)} only."
    )
    return "\n".join(out) + "\n"


def _montecarlo_path3() -> str:
    m = _load("montecarlo_path3.json")
    sp, nom = m["runs"]["spread"], m["runs"]["nominal"]
    ss = sp["settings"]
    steps = sp["robots"] * round(ss["duration"] / ss["dt"])
    pos, head = sp["rmse_position_m"], sp["rmse_heading_rad"]
    npos, nhead = nom["rmse_position_m"], nom["rmse_heading_rad"]
    div = "none diverged" if sp["diverged"] == 0 else f"{sp['diverged']} diverged"
    return (
        f"Measured on commit {m['commit']} ({m['machine']}"
        + (f"; {m['note']}" if m["note"] else "")
        + f"): `omnihinf montecarlo --path {ss['path']} --robots {sp['robots']} --spread "
        f"{ss['spread']:g}` ({ss['duration']:g} s runs at `dt` = {ss['dt'] * 1e3:g} ms, "
        f"estimator {ss['estimator']}, seed {ss['seed']}): {div}; position RMSE (`hypot` "
        f"of the x and y RMSEs) median {pos['p50']:.1e} m, p99 {pos['p99']:.1e} m, max "
        f"{pos['p100']:.1e} m; heading RMSE median {head['p50']:.1e} rad, max "
        f"{head['p100']:.1e} rad; {steps:.1e} robot-steps in {sp['wall_s_last_run']:.0f} s. "
        f"With `--spread 0` (nominal plants, {nom['robots']} noise seeds) the medians are "
        f"{npos['p50']:.1e} m and {nhead['p50']:.1e} rad "
        f"({nom['diverged']} diverged, {nom['wall_s_last_run']:.0f} s): the parameter spread "
        f"raises the median position RMSE {pos['p50'] / npos['p50']:.1f}x and the median "
        f"heading RMSE {head['p50'] / nhead['p50']:.2f}x.\n"
    )


#: Section name -> renderer.
SECTIONS: dict[str, Callable[[], str]] = {
    "compare-full-run": _compare_full_run,
    "compare-full-nominal": _compare_full_nominal,
    "compare-full-worst": _compare_full_worst,
    "compare-full-timing": _compare_full_timing,
    "compare-full-reading": _compare_full_reading,
    "montecarlo-path3": _montecarlo_path3,
}
