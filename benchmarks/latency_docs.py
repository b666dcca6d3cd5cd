"""The latency study behind ``docs/latency.md``: run it, store it, render the page from it.

``python benchmarks/latency_docs.py --store`` runs the study (minutes) and writes
``benchmarks/runs/latency.json`` (with the commit and the command);
``python benchmarks/latency_docs.py`` rewrites every section of ``docs/latency.md``
between ``<!-- fig:NAME -->`` and ``<!-- /fig:NAME -->`` from that file; ``--check``
exits 1 when the page differs (``tests/test_latency_docs.py``).

The study, all with the H-infinity KF in the loop (default sensor noise, seed 0) and the
default tuning of the design: the continuous-time law of the paper (the file's top
level) and, with ``--design discrete``, the sampled-data design (its ``"discrete"``
entry, rendered in the sections ``latency-discrete-*``):

* ``targets``: the six built-in paths on the default, heavy and light robots at 100 Hz,
  20 s: no latency; 10 ms measurement delay + 5 ms drive lag + 1 ms jitter with
  compensation; the same without compensation; each without and with feed-forward;
* ``map``: path3, default robot, rates 50/100/200/1000 Hz x measurement delays
  0/5/10/20 ms, each with a 5 ms drive lag (none at delay 0), compensated and not,
  without and with feed-forward;
* ``compare``: the ``omnihinf compare`` tables at 100 Hz with and without the latency
  (``--compare OUT_LATENCY OUT_NOMINAL``: two ``omnihinf compare --out`` folders).
"""

from __future__ import annotations

import argparse
import json
import re
import subprocess
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
STORE = ROOT / "benchmarks" / "runs" / "latency.json"
PAGE = ROOT / "docs" / "latency.md"
MARK = re.compile(r"<!-- fig:([a-z0-9-]+) -->\n(.*?)<!-- /fig:\1 -->", re.S)
PRESET_NAMES = ("default", "heavy", "light")
RATES = (50, 100, 200, 1000)
DELAYS_MS = (0, 5, 10, 20)
#: The latency of the targets: measurement delay, drive lag, jitter (s).
TARGET = (0.010, 0.005, 0.001)


def one(path, preset, dt, latency, feedforward, design="continuous") -> dict:
    """One run's position and heading RMSE (``RunConfig`` of the study)."""
    from omnihinf.model.params import PRESETS
    from omnihinf.sim.experiment import RunConfig, run
    from omnihinf.sim.metrics import compute_metrics

    cfg = RunConfig(
        path=path,
        params=PRESETS[preset],
        dt=dt,
        estimator="hinf",
        feedforward=feedforward,
        latency=latency,
        design=design,
    )
    m = compute_metrics(run(cfg))
    return {"rmse_pos": m["rmse_pos"], "rmse_heading": m["rmse_heading"]}


def study(design: str = "continuous") -> dict:
    """Every run of the study (module docstring) with the controller ``design``."""
    from omnihinf.sim.latency import LatencyConfig

    md, lag, jit = TARGET
    lats = {
        "none": None,
        "compensated": LatencyConfig(md, lag, 0.0, jit),
        "plain": LatencyConfig(md, lag, 0.0, jit, compensate=False),
    }
    targets = {}
    for preset in PRESET_NAMES:
        for k in range(1, 7):
            for ff in (False, True):
                for name, lat in lats.items():
                    key = f"{preset}/path{k}/{'ff' if ff else 'fb'}/{name}"
                    targets[key] = one(f"path{k}", preset, 0.01, lat, ff, design)
                    print(key, targets[key], flush=True)
    grid = {}
    for rate in RATES:
        for d in DELAYS_MS:
            for comp in (True, False):
                lat = LatencyConfig(d * 1e-3, 0.005, 0.0, 0.0, compensate=comp) if d > 0 else None
                for ff in (False, True):
                    key = f"{rate}/{d}/{'on' if comp else 'off'}/{'ff' if ff else 'fb'}"
                    grid[key] = one("path3", "default", 1.0 / rate, lat, ff, design)
                    print(key, grid[key], flush=True)
    return {"targets": targets, "map": grid}


def _compare_cases(folder: Path) -> dict:
    """The nominal cases' position RMSE of an ``omnihinf compare --out`` folder."""
    rows = [json.loads(f.read_text())["row"] for f in sorted((folder / "cases").glob("*.json"))]
    return {
        "cases": {
            f"{r['controller']}/{r['path']}": r["rmse_pos"]
            for r in rows
            if r.get("scenario") == "nominal" and r.get("status") == "ok"
        },
        "failed": sorted(f"{r['controller']}/{r['path']}" for r in rows if r.get("status") != "ok"),
    }


def lag_split(design: str, compensate: bool | None) -> dict:
    """Path3, default robot, 100 Hz, feedback only: the error along and across the path.

    ``compensate``: ``None`` no latency, else the target latency with the compensation on
    or off (the plain law). ``lag_ms``: the mean along-track error over the mean
    reference speed (positive: behind the reference); ``cross_rms``: the RMS error
    normal to the reference velocity (m).
    """
    import numpy as np

    from omnihinf.sim.experiment import RunConfig, run
    from omnihinf.sim.latency import LatencyConfig
    from omnihinf.sim.metrics import compute_metrics

    md, lag, jit = TARGET
    lat = None if compensate is None else LatencyConfig(md, lag, 0.0, jit, compensate=compensate)
    res = run(RunConfig(path="path3", dt=0.01, estimator="hinf", latency=lat, design=design))
    e = res.x_ref[:, [0, 2]] - res.x[:, [0, 2]]
    v = res.x_ref[:, [1, 3]]
    speed = np.linalg.norm(v, axis=1)
    ok = speed > 1e-6
    tang = v[ok] / speed[ok, None]
    along = np.sum(e[ok] * tang, axis=1)
    cross = e[ok, 1] * tang[:, 0] - e[ok, 0] * tang[:, 1]
    return {
        "rmse_pos": compute_metrics(res)["rmse_pos"],
        "lag_ms": float(1e3 * along.mean() / speed[ok].mean()),
        "along_rms": float(np.sqrt(np.mean(along**2))),
        "cross_rms": float(np.sqrt(np.mean(cross**2))),
    }


LAG_CASES = {"none": None, "compensated": True, "plain": False}
#: The sensor noise of :func:`low_noise`: a tenth of the default (m, rad).
LOW_NOISE = (2e-4, 2e-4)


def low_noise(design: str, latency: bool) -> float:
    """Path3, default robot, 100 Hz, feed-forward, :data:`LOW_NOISE`: position RMSE (m)."""
    from omnihinf.sim.experiment import RunConfig, run
    from omnihinf.sim.latency import LatencyConfig
    from omnihinf.sim.metrics import compute_metrics

    md, lag, jit = TARGET
    cfg = RunConfig(
        path="path3",
        dt=0.01,
        estimator="hinf",
        feedforward=True,
        noise=LOW_NOISE,
        design=design,
        latency=LatencyConfig(md, lag, 0.0, jit) if latency else None,
    )
    return float(compute_metrics(run(cfg))["rmse_pos"])


def _noise(d: dict) -> str:
    g = (d.get("lag") or {}).get("low_noise")
    if not g:
        return "No stored runs yet (`--store-lag`).\n"
    return (
        f"With feed-forward on path3 and a tenth of the sensor noise ({LOW_NOISE[0]:g} m, "
        f"{LOW_NOISE[1]:g} rad), the position RMSE without / with the latency is "
        f"{g['discrete/none']:.2e} / {g['discrete/compensated']:.2e} m for the discrete "
        f"design and {g['continuous/none']:.2e} / {g['continuous/compensated']:.2e} m for "
        "the continuous law.\n"
    )


def store_lag() -> None:
    """Run :func:`lag_split` for both designs into :data:`STORE` (entry ``"lag"``)."""
    data = json.loads(STORE.read_text())
    data["lag"] = {
        design: {name: lag_split(design, c) for name, c in LAG_CASES.items()}
        for design in ("continuous", "discrete")
    }
    data["lag"]["command"] = "python benchmarks/latency_docs.py --store-lag"
    data["lag"]["low_noise"] = {
        f"{design}/{name}": low_noise(design, name == "compensated")
        for design in ("continuous", "discrete")
        for name in ("none", "compensated")
    }
    STORE.write_text(json.dumps(data, indent=1, sort_keys=True) + "\n")


def _lag(d: dict) -> str:
    g = d.get("lag")
    if not g:
        return "No stored split yet (`--store-lag`).\n"
    lines = [
        "| design | latency | position RMSE (m) | mean lag behind the reference (ms) "
        "| along-track RMS (m) | cross-track RMS (m) |",
        "|---|---|---|---|---|---|",
    ]
    for design in ("continuous", "discrete"):
        for name in LAG_CASES:
            r = g[design][name]
            lines.append(
                f"| {design} | {name} | {r['rmse_pos']:.2e} | {r['lag_ms']:+.1f} | "
                f"{r['along_rms']:.2e} | {r['cross_rms']:.2e} |"
            )
    return "\n".join(lines) + "\n"


def _block(data: dict, design: str) -> dict:
    """The stored results of ``design`` (the continuous law's at the top level)."""
    return data if design == "continuous" else data.setdefault(design, {})


def store(compare: list[str] | None, design: str = "continuous") -> None:
    """Run the study of ``design`` into :data:`STORE` (keeps a stored comparison unless given).

    The continuous law's results are the file's top level, the discrete design's its
    ``"discrete"`` entry; the other design's results are kept.
    """
    data = json.loads(STORE.read_text()) if STORE.exists() else {}
    old = _block(data, design)
    out = study(design)
    commit = subprocess.run(
        ["git", "rev-parse", "--short", "HEAD"], cwd=ROOT, capture_output=True, text=True
    ).stdout.strip()
    out["commit"] = commit
    out["command"] = "python benchmarks/latency_docs.py --store" + (
        "" if design == "continuous" else f" --design {design}"
    )
    out["compare"] = old.get("compare")
    if compare:
        out["compare"] = {
            "latency": _compare_cases(Path(compare[0])),
            "nominal": _compare_cases(Path(compare[1])),
        }
    old.update(out)
    STORE.write_text(json.dumps(data, indent=1, sort_keys=True) + "\n")


# ------------------------------------------------------------------ rendering
def _targets(d: dict) -> str:
    t = d["targets"]
    lines = [
        "| robot | path | no latency (m) | compensated (m) | ratio | plain law (m) "
        "| ff: no latency (m) | ff: compensated (m) | ff: plain law (m) |",
        "|---|---|---|---|---|---|---|---|---|",
    ]
    for preset in PRESET_NAMES:
        for k in range(1, 7):
            g = {
                n: t[f"{preset}/path{k}/{m}/{n}"]["rmse_pos"]
                for m in ("fb",)
                for n in ("none", "compensated", "plain")
            }
            f = {
                n: t[f"{preset}/path{k}/ff/{n}"]["rmse_pos"]
                for n in ("none", "compensated", "plain")
            }
            lines.append(
                f"| {preset} | path{k} | {g['none']:.2e} | {g['compensated']:.2e} | "
                f"{g['compensated'] / g['none']:.2f} | {g['plain']:.2e} | {f['none']:.2e} | "
                f"{f['compensated']:.2e} | {f['plain']:.2e} |"
            )
    return "\n".join(lines) + "\n"


def _summary(d: dict) -> str:
    t = d["targets"]
    ratios, ff_ratios, ff_comp, ff_plain = [], [], [], []
    for preset in PRESET_NAMES:
        for k in range(1, 7):
            b = f"{preset}/path{k}"
            ratios.append(t[f"{b}/fb/compensated"]["rmse_pos"] / t[f"{b}/fb/none"]["rmse_pos"])
            ff_ratios.append(t[f"{b}/ff/compensated"]["rmse_pos"] / t[f"{b}/ff/none"]["rmse_pos"])
            ff_comp.append(t[f"{b}/ff/compensated"]["rmse_pos"])
            ff_plain.append(t[f"{b}/ff/plain"]["rmse_pos"])
    return (
        f"On the 18 runs (6 paths x 3 robots) at 100 Hz with 10 ms measurement delay, 5 ms "
        f"drive lag and 1 ms jitter, the compensated loop's position RMSE is "
        f"{min(ratios):.2f}x to {max(ratios):.2f}x that of the same run without latency "
        f"(feedback only), and {min(ff_ratios):.2f}x to {max(ff_ratios):.2f}x with "
        f"feed-forward, whose worst position RMSE is {max(ff_comp):.2e} m ({_bar(ff_comp)}). The "
        f"plain law on the same plant reaches {min(ff_plain):.2e} to {max(ff_plain):.2e} m "
        "with feed-forward.\n"
    )


def _bar(values: list) -> str:
    over = sum(v > 1e-3 for v in values)
    if not over:
        return "at or below 1e-3 m on every run"
    return f"above 1e-3 m on {over} of {len(values)} runs"


def _map(d: dict, ff: str) -> str:
    g = d["map"]
    head = "| rate | " + " | ".join(f"{ms} ms" for ms in DELAYS_MS) + " |"
    lines = [head, "|---|" + "---|" * len(DELAYS_MS)]
    for rate in RATES:
        cells = []
        for ms in DELAYS_MS:
            on = g[f"{rate}/{ms}/on/{ff}"]["rmse_pos"]
            off = g[f"{rate}/{ms}/off/{ff}"]["rmse_pos"]
            cells.append(f"{on:.1e}" if ms == 0 else f"{on:.1e} ({off:.1e})")
        lines.append(f"| {rate} Hz | " + " | ".join(cells) + " |")
    return "\n".join(lines) + "\n"


def _needs(d: dict) -> str:
    g = d["map"]
    ok = []
    for rate in RATES:
        good = [ms for ms in DELAYS_MS if g[f"{rate}/{ms}/on/ff"]["rmse_pos"] <= 1e-3]
        ok.append(f"{rate} Hz: up to {max(good)} ms" if good else f"{rate} Hz: none")
    return (
        "Largest measurement delay (with a 5 ms drive lag) at which the compensated loop "
        "with feed-forward keeps the position RMSE at or below 1e-3 m on path3, per rate "
        "(of the delays studied): " + "; ".join(ok) + ".\n"
    )


def _compare(d: dict) -> str:
    c = d.get("compare")
    if not c:
        return "No stored comparison yet (`--store --compare OUT_LATENCY OUT_NOMINAL`).\n"
    lat, nom = c["latency"]["cases"], c["nominal"]["cases"]
    ctrls = sorted({k.split("/")[0] for k in nom})
    paths = sorted({k.split("/")[1] for k in nom})
    lines = [
        "| controller | " + " | ".join(f"{p} nominal / latency (m)" for p in paths) + " |",
        "|---|" + "---|" * len(paths),
    ]
    for ctl in ctrls:
        cells = []
        for p in paths:
            a, b = nom.get(f"{ctl}/{p}"), lat.get(f"{ctl}/{p}")
            cells.append(f"{a:.2e} / {b:.2e}" if a is not None and b is not None else "failed")
        lines.append(f"| {ctl} | " + " | ".join(cells) + " |")
    return "\n".join(lines) + "\n"


def _verdict(d: dict) -> str:
    """Where the comparison's H-infinity laws stand against the baselines, per table."""
    c = d.get("compare")
    if not c:
        return "No stored comparison yet.\n"
    out = []
    for name in ("nominal", "latency"):
        cases = c[name]["cases"]
        paths = sorted({k.split("/")[1] for k in cases})
        fb, ff = [], []
        for p in paths:
            row = {k.split("/")[0]: v for k, v in cases.items() if k.endswith(f"/{p}")}
            base = [row[b] for b in ("pid", "smc") if b in row]
            if "hinf" in row and base and row["hinf"] <= min(base):
                fb.append(p)
            if "hinf-ff" in row and row["hinf-ff"] <= min(row.values()):
                ff.append(p)
        out.append(
            f"{'Without' if name == 'nominal' else 'With'} the latency: hinf (no "
            f"feed-forward) at least as accurate as PID and SMC on {len(fb)} of "
            f"{len(paths)} paths{_which(fb, paths)}; hinf-ff the most accurate controller "
            f"on {len(ff)} of {len(paths)}{_which(ff, paths)}."
        )
    return " ".join(out) + "\n"


def _which(good: list, paths: list) -> str:
    bad = [p for p in paths if p not in good]
    return f" (not on {', '.join(bad)})" if bad and good else ""


def _discrete(fn):
    """A renderer of the discrete design's stored results (the ``"discrete"`` entry)."""

    def render(d: dict) -> str:
        if "discrete" not in d:
            return "No stored results (`--store --design discrete`).\n"
        return fn(d["discrete"])

    return render


SWEEP = ROOT / "benchmarks" / "runs" / "latency_sweep.csv"
#: The command that wrote :data:`SWEEP` (``summary.csv`` of its output folder).
SWEEP_COMMAND = (
    "omnihinf sweep --grid rate=50,100,200,1000 --grid measurement_delay=0,0.005,0.01,0.02 "
    "--grid compensate=1,0 --actuator-lag 0.005 --robots 8 --chunk 8 --spread 0.2 "
    "--paths path3 --out OUT --no-plots"
)


def _sweep(_d: dict) -> str:
    import csv

    rows = list(csv.DictReader(SWEEP.open()))
    cell = {
        (float(r["rate"]), float(r["measurement_delay"]), float(r["compensate"])): r for r in rows
    }
    lines = [
        f"`{SWEEP_COMMAND}` (stored: `benchmarks/runs/latency_sweep.csv`). p90 of the "
        "robots' position RMSE (m), compensated (plain law); divergences counted where any.",
        "",
        "| rate | " + " | ".join(f"{ms} ms" for ms in DELAYS_MS) + " |",
        "|---|" + "---|" * len(DELAYS_MS),
    ]
    for rate in RATES:
        cells = []
        for ms in DELAYS_MS:
            on, off = cell[(float(rate), ms * 1e-3, 1.0)], cell[(float(rate), ms * 1e-3, 0.0)]
            text = f"{float(on['rmse_pos_p90']):.1e} ({float(off['rmse_pos_p90']):.1e})"
            div = int(on["diverged"]) + int(off["diverged"])
            if div:
                text += f", {on['diverged']} ({off['diverged']}) diverged"
            cells.append(text)
        lines.append(f"| {rate} Hz | " + " | ".join(cells) + " |")
    return "\n".join(lines) + "\n"


SECTIONS = {
    "latency-sweep": _sweep,
    "latency-targets": _targets,
    "latency-summary": _summary,
    "latency-map-fb": lambda d: _map(d, "fb"),
    "latency-map-ff": lambda d: _map(d, "ff"),
    "latency-needs": _needs,
    "latency-compare": _compare,
    "latency-verdict": _verdict,
    "latency-lag": _lag,
    "latency-noise": _noise,
    "latency-discrete-summary": _discrete(_summary),
    "latency-discrete-targets": _discrete(_targets),
    "latency-discrete-map-fb": _discrete(lambda d: _map(d, "fb")),
    "latency-discrete-map-ff": _discrete(lambda d: _map(d, "ff")),
    "latency-discrete-needs": _discrete(_needs),
    "latency-discrete-compare": _discrete(_compare),
    "latency-discrete-verdict": _discrete(_verdict),
}


def render(text: str, data: dict) -> str:
    """``text`` with every known section replaced by what :data:`SECTIONS` renders."""

    def sub(m: re.Match) -> str:
        name = m.group(1)
        if name not in SECTIONS:
            return m.group(0)
        return f"<!-- fig:{name} -->\n{SECTIONS[name](data)}<!-- /fig:{name} -->"

    return MARK.sub(sub, text)


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--store", action="store_true", help="run the study and store it")
    ap.add_argument("--compare", nargs=2, metavar=("OUT_LATENCY", "OUT_NOMINAL"))
    ap.add_argument("--check", action="store_true", help="exit 1 if the page differs")
    ap.add_argument(
        "--design",
        choices=("continuous", "discrete"),
        default="continuous",
        help="controller design whose runs --store / --compare write",
    )
    ap.add_argument("--store-lag", action="store_true", help="store the along/cross split")
    a = ap.parse_args()
    if a.store_lag:
        store_lag()
    if a.store:
        store(a.compare, a.design)
    elif a.compare:
        data = json.loads(STORE.read_text())
        _block(data, a.design)["compare"] = {
            "latency": _compare_cases(Path(a.compare[0])),
            "nominal": _compare_cases(Path(a.compare[1])),
        }
        STORE.write_text(json.dumps(data, indent=1, sort_keys=True) + "\n")
    data = json.loads(STORE.read_text())
    text = PAGE.read_text()
    new = render(text, data)
    if a.check:
        if new != text:
            print(
                f"{PAGE.relative_to(ROOT)} differs from {STORE.relative_to(ROOT)}; run "
                "python benchmarks/latency_docs.py"
            )
            return 1
        return 0
    PAGE.write_text(new)
    return 0


if __name__ == "__main__":
    sys.exit(main())
