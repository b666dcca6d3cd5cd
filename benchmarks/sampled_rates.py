"""Tracking at 1 kHz, 100 Hz and 50 Hz, both designs: ``python benchmarks/sampled_rates.py``.

Every built-in path (path1..path6) on the default, light and heavy robots
(:data:`omnihinf.model.params.PRESETS`), the H-infinity controller without feed-forward
acting on the H-infinity KF's estimate (default sensor noise, seed 0, no latency), the
reference's full length, at ``dt`` = 1, 10 and 20 ms, for ``design="continuous"`` (the
paper's law held for one period) and ``design="discrete"`` (the sampled game of
:mod:`omnihinf.control.sampled`). Per case: the position and heading RMSE, the peak
torque, ``omega_c`` and ``rho`` of the default tuning, the controller fallbacks.

Writes ``benchmarks/runs/sampled_rates.json`` (``--json F`` elsewhere; ``--paths``,
``--presets``, ``--dts`` restrict it). ``--render`` only rewrites the table of
``docs/sampled.md`` (between the ``sampled-figures`` markers) from the stored file;
``--check`` exits 1 when the page differs from it. ``tests/control/test_sampled.py`` recomputes
one case against the file, checks the ratios of the targets on every stored case and
runs ``--check``.
"""

from __future__ import annotations

import argparse
import json
import sys
import warnings
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
OUT = ROOT / "benchmarks" / "runs" / "sampled_rates.json"
DOC = ROOT / "docs" / "sampled.md"
BEGIN, END = "<!-- sampled-figures:begin -->", "<!-- sampled-figures:end -->"
PATHS = tuple(f"path{i}" for i in range(1, 7))
PRESET_NAMES = ("default", "light", "heavy")
DTS = (1e-3, 1e-2, 2e-2)
DESIGNS = ("continuous", "discrete")
KEYS = ("rmse_pos", "rmse_heading", "peak_torque", "omega_c", "rho", "controller_fallbacks")


def case(path: str, preset: str, dt: float, design: str, duration: float | None = None) -> dict:
    """The metrics of one run (module docstring), ``KEYS`` only."""
    from omnihinf.model.params import PRESETS
    from omnihinf.sim.experiment import RunConfig, run
    from omnihinf.sim.metrics import compute_metrics

    cfg = RunConfig(
        path=path,
        params=PRESETS[preset],
        dt=dt,
        duration=duration,
        estimator="hinf",
        design=design,
    )
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")  # the continuous design's detuning warning
        m = compute_metrics(run(cfg))
    return {k: float(m[k]) for k in KEYS}


def key(path: str, preset: str, dt: float, design: str) -> str:
    """The JSON key of a case."""
    return f"{path}/{preset}/{dt:g}/{design}"


def table(cases: dict) -> str:
    """The Markdown table of the stored cases: position RMSE and the ratio to 1 kHz."""
    lines = [
        "| path | robot | 1 kHz continuous (m) | 1 kHz discrete | 100 Hz continuous "
        "| 100 Hz discrete | 50 Hz continuous | 50 Hz discrete |",
        "|---|---|---|---|---|---|---|---|",
    ]
    for path in PATHS:
        for preset in PRESET_NAMES:
            base = cases[key(path, preset, 1e-3, "continuous")]["rmse_pos"]
            row = [path, preset, f"{base:.2e}"]
            for dt in DTS:
                for design in DESIGNS:
                    if dt == 1e-3 and design == "continuous":
                        continue
                    v = cases[key(path, preset, dt, design)]["rmse_pos"]
                    row.append(f"{v:.2e} ({v / base:.2f}x)")
            lines.append("| " + " | ".join(row) + " |")
    lines.append("")
    for dt, rate in ((1e-2, "100 Hz"), (2e-2, "50 Hz")):
        parts = []
        for design in DESIGNS:
            r = [
                cases[key(p, q, dt, design)]["rmse_pos"]
                / cases[key(p, q, 1e-3, "continuous")]["rmse_pos"]
                for p in PATHS
                for q in PRESET_NAMES
            ]
            parts.append(f"{design} {min(r):.2f}-{max(r):.2f}x")
        lines.append(f"- {rate}, ratio to the 1 kHz continuous run: " + ", ".join(parts) + ".")
    return "\n".join(lines) + "\n"


def render(json_file: Path = OUT) -> str:
    """``docs/sampled.md`` with its table rebuilt from ``json_file``."""
    text = DOC.read_text()
    head, rest = text.split(BEGIN, 1)
    _, tail = rest.split(END, 1)
    cases = json.loads(json_file.read_text())["cases"]
    return head + BEGIN + "\n" + table(cases) + END + tail


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--json", type=Path, default=OUT)
    ap.add_argument("--paths", nargs="*", default=list(PATHS))
    ap.add_argument("--presets", nargs="*", default=list(PRESET_NAMES))
    ap.add_argument("--dts", nargs="*", type=float, default=list(DTS))
    ap.add_argument("--render", action="store_true")
    ap.add_argument("--check", action="store_true")
    a = ap.parse_args(argv)
    if a.check:
        ok = render(a.json) == DOC.read_text()
        print("docs/sampled.md is up to date" if ok else "docs/sampled.md is stale")
        return 0 if ok else 1
    if a.render:
        DOC.write_text(render(a.json))
        return 0
    data = json.loads(a.json.read_text()) if a.json.exists() else {}
    cases = data.setdefault("cases", {})
    for path in a.paths:
        for preset in a.presets:
            for dt in a.dts:
                for design in DESIGNS:
                    k = key(path, preset, dt, design)
                    cases[k] = case(path, preset, dt, design)
                    print(k, f"{cases[k]['rmse_pos']:.3e}", flush=True)
                    data["command"] = "python benchmarks/sampled_rates.py"
                    a.json.write_text(json.dumps(data, indent=1, sort_keys=True) + "\n")
    DOC.write_text(render(a.json))
    return 0


if __name__ == "__main__":
    sys.exit(main())
