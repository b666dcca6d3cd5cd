"""The identification results of ``docs/identify.md``: run them, store them, render the page.

``python benchmarks/identify_docs.py --run`` identifies, from closed-loop logs along an
``omnihinf excite`` reference (40 s at 500 Hz, pose with 1 mm / 1 mrad noise, the
applied torques; only ``r, d, I, u_max`` given):

* the heavy and light presets and a robot drawn across the valid range, on the rigid
  analytic plant: the error of every parameter, the fit's time, and the tracking RMSE
  on ``path3`` of controllers built on the fitted, the true and the default robot, each
  driving the true robot;
* the MuJoCo robot (rollers, contacts) of the default parameters: the fitted analytic
  model against the MuJoCo robot's nominal parameters, validated open loop on a held-out
  ``path2`` log, and the tracking RMSE on the MuJoCo robot with the controller built on
  the nominal and on the fitted robot.

Each case is written to ``docs/identify_data/results.json`` as it finishes (a rerun
skips stored cases; ``--fresh`` recomputes). Without ``--run`` the script renders the
``<!-- fig:identify-* -->`` sections of ``docs/identify.md`` from the stored file;
``--check`` exits 1 when the page differs (``tests/identification/test_identify_docs.py``).
"""

from __future__ import annotations

import json
import platform
import re
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
DATA = ROOT / "docs" / "identify_data" / "results.json"
PAGE = ROOT / "docs" / "identify.md"
MARK = re.compile(r"<!-- fig:(identify-[a-z0-9-]+) -->\n(.*?)<!-- /fig:\1 -->", re.S)
KNOWN = ("r", "d", "I", "u_max")
FREE = ("M", "J", "Bv", "Bvn", "Bw", "Cv", "Cvn", "Cw")
DT, DURATION, NOISE = 2e-3, 40.0, 1e-3


def drawn_robot(seed: int):
    """A robot drawn log-uniformly between the light and the heavy preset (each field)."""
    from omnihinf.model.params import PRESETS, RobotParams

    rng = np.random.default_rng(seed)
    lo, hi = PRESETS["light"].as_dict(), PRESETS["heavy"].as_dict()
    return RobotParams(**{k: float(np.exp(rng.uniform(np.log(lo[k]), np.log(hi[k])))) for k in lo})


def closed_loop_log(true, path: str, plant: str = "rigid", seed: int = 0, ctrl=None):
    """Pose (+ noise) and applied torques of a closed-loop run on ``true``."""
    from omnihinf.identification import PoseLog, check_log
    from omnihinf.sim.experiment import RunConfig, run

    cfg = RunConfig(
        path=path, params=ctrl or true, plant_params=true, plant=plant, dt=DT, duration=DURATION
    )
    res = run(cfg)
    rng = np.random.default_rng(seed)
    pose = res.x[:, [0, 2, 4]] + rng.normal(0.0, NOISE, (res.t.size, 3))
    return check_log(PoseLog(res.t, pose, res.u, None, f"{plant}-{path}"))


def tracking_rmse(ctrl, true, plant: str = "rigid", path: str = "path3") -> float:
    """Position RMSE of a controller built on ``ctrl`` driving ``true``."""
    from omnihinf.sim.experiment import RunConfig, run
    from omnihinf.sim.metrics import compute_metrics

    res = run(RunConfig(path=path, params=ctrl, plant_params=true, plant=plant, dt=DT))
    return float(compute_metrics(res)["rmse_pos"])


def _fit_case(true, tmp: Path, plant: str = "rigid") -> tuple[dict, object]:
    from omnihinf.identification import excitation_reference, fit

    ex = tmp / f"excite-{plant}.csv"
    excitation_reference(true, duration=DURATION, seed=1).to_csv(ex)
    log = closed_loop_log(true, str(ex), plant)
    res = fit([log], {k: getattr(true, k) for k in KNOWN})
    out = {
        "true": true.as_dict(),
        "fitted": {k: res.value[k] for k in FREE},
        "stderr": {k: res.stderr[k] for k in FREE},
        "excited": {k: res.excited[k] for k in FREE},
        "rel_error": {k: res.value[k] / getattr(true, k) - 1.0 for k in FREE},
        "residual_rms": [float(s) for s in res.sigma],
        "seconds": res.seconds,
        "cpu_seconds": res.cpu_seconds,
        "samples": res.n_samples,
    }
    return out, res


def run_cases(fresh: bool = False) -> dict:
    """Compute the missing cases, storing each as it finishes."""
    from omnihinf.model.params import PRESETS, RobotParams

    data = {} if fresh or not DATA.is_file() else json.loads(DATA.read_text())
    data.setdefault("cases", {})
    data["machine"] = f"{platform.machine()}, {platform.python_version()}"
    try:
        data["commit"] = subprocess.run(
            ["git", "rev-parse", "--short", "HEAD"], cwd=ROOT, capture_output=True, text=True
        ).stdout.strip()
    except OSError:  # pragma: no cover - no git
        data["commit"] = ""
    robots = {"heavy": PRESETS["heavy"], "light": PRESETS["light"], "drawn": drawn_robot(11)}
    with tempfile.TemporaryDirectory() as tmpd:
        tmp = Path(tmpd)
        for name, true in robots.items():
            if name in data["cases"]:
                continue
            case, res = _fit_case(true, tmp)
            case["rmse"] = {
                "fitted": tracking_rmse(res.params, true),
                "true": tracking_rmse(true, true),
                "default": tracking_rmse(RobotParams().replace(**res.known), true),
            }
            data["cases"][name] = case
            _store(data)
            print(f"{name}: {case['seconds']:.1f} s, rmse {case['rmse']}", flush=True)
        if "mujoco" not in data["cases"]:
            data["cases"]["mujoco"] = _mujoco_case(tmp)
            _store(data)
    return data


def _mujoco_case(tmp: Path) -> dict:
    from omnihinf.identification import validate
    from omnihinf.model.params import RobotParams

    nominal = RobotParams()
    case, res = _fit_case(nominal, tmp, plant="mujoco")
    held = closed_loop_log(nominal, "path2", "mujoco", seed=1)
    case["validation"] = {
        "nominal": validate(nominal, [held], window=2.0).summary(),
        "fitted": validate(res.params, [held], window=2.0).summary(),
    }
    case["rmse"] = {
        "fitted": tracking_rmse(res.params, nominal, "mujoco"),
        "nominal": tracking_rmse(nominal, nominal, "mujoco"),
    }
    return case


def _store(data: dict) -> None:
    DATA.parent.mkdir(parents=True, exist_ok=True)
    DATA.write_text(json.dumps(data, indent=1, sort_keys=True) + "\n")


# ------------------------------------------------------------------ rendering
def _pct(v: float) -> str:
    return f"{100 * v:+.2f} %"


def render_analytic(data: dict) -> str:
    """Parameter errors, fit time and tracking of the analytic robots."""
    head = "| robot | " + " | ".join(FREE) + " | fit time | RMSE fitted / true | default / true |"
    lines = [head, "|---" * (len(FREE) + 4) + "|"]
    for name in ("heavy", "light", "drawn"):
        c = data["cases"][name]
        r = c["rmse"]
        cells = [_pct(c["rel_error"][k]) for k in FREE]
        lines.append(
            f"| {name} | "
            + " | ".join(cells)
            + f" | {c['seconds']:.1f} s ({c['cpu_seconds']:.1f} s CPU) | "
            f"{r['fitted'] / r['true']:.3f} | "
            f"{r['default'] / r['true']:.2f} |"
        )
    return "\n".join(lines) + "\n"


def render_mujoco(data: dict) -> str:
    """The MuJoCo robot's fitted analytic model and its validation."""
    c = data["cases"]["mujoco"]
    lines = [
        "| parameter | MuJoCo robot's nominal | fitted | 95 % interval | fitted / nominal |",
        "|---|---|---|---|---|",
    ]
    for k in FREE:
        v, s, t = c["fitted"][k], c["stderr"][k], c["true"][k]
        flag = "" if c["excited"][k] else " (not excited)"
        lines.append(f"| {k} | {t:.4g} | {v:.4g}{flag} | +- {1.96 * s:.2g} | {v / t:.3f} |")
    v = c["validation"]
    lines += [
        "",
        "| model on held-out MuJoCo log (path2) | open loop RMS x, y, theta | one step RMS x, y, "
        "theta |",
        "|---|---|---|",
    ]
    for name in ("nominal", "fitted"):
        o, s = v[name]["open_loop_rms"], v[name]["one_step_rms"]
        lines.append(
            f"| {name} | {o['x']:.3g} m, {o['y']:.3g} m, {o['theta']:.3g} rad | "
            f"{s['x']:.3g} m, {s['y']:.3g} m, {s['theta']:.3g} rad |"
        )
    r = c["rmse"]
    lines += [
        "",
        f"Tracking `path3` on the MuJoCo robot: position RMSE {r['nominal']:.3g} m with the "
        f"controller built on the nominal robot, {r['fitted']:.3g} m built on the fitted one. "
        f"Residual RMS of the fit: {', '.join(f'{x:.3g}' for x in c['residual_rms'])} "
        f"(x m, y m, theta rad; the noise added is {NOISE:g}); fit time {c['seconds']:.1f} s "
        f"({c['cpu_seconds']:.1f} s CPU).",
    ]
    return "\n".join(lines) + "\n"


SECTIONS = {"identify-analytic": render_analytic, "identify-mujoco": render_mujoco}


def render_page(text: str, data: dict) -> str:
    """``text`` with every known ``fig:identify-*`` section re-rendered."""

    def sub(m: re.Match) -> str:
        fn = SECTIONS.get(m.group(1))
        body = fn(data) if fn else m.group(2)
        return f"<!-- fig:{m.group(1)} -->\n{body}<!-- /fig:{m.group(1)} -->"

    return MARK.sub(sub, text)


def main(argv: list[str]) -> int:
    """Command line (module docstring)."""
    if "--run" in argv:
        t0 = time.perf_counter()
        run_cases(fresh="--fresh" in argv)
        print(f"stored {DATA} in {time.perf_counter() - t0:.0f} s")
    data = json.loads(DATA.read_text())
    text = PAGE.read_text()
    new = render_page(text, data)
    if "--check" in argv:
        if new != text:
            print(f"{PAGE} is stale: run python benchmarks/identify_docs.py")
            return 1
        return 0
    if new != text:
        PAGE.write_text(new)
        print(f"wrote {PAGE}")
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
