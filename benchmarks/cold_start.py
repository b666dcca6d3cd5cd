"""Cold start as a new user meets it: ``python benchmarks/cold_start.py [--json F]``.

Clones the committed repository into a temporary folder, makes a fresh venv, installs
the package as the README's quick start does (``pip install .``), then times the first
and second ``omnihinf simulate --path path1`` and the first ``omnihinf reproduce``.
``--numba-venv DIR`` also times the first ``simulate`` of a venv holding the previous
release (numba kernels), its on-disk kernel cache emptied first.

Every run records the machine it ran on (``machine``: CPUs, processor, Python, the load
average before and after), since the figures are wall times of that machine.

``--check STORED`` (CI, ``.ci/run``) compares this run with a stored one and exits 1,
with a banner on stderr, when the first ``omnihinf reproduce`` or the first ``omnihinf
simulate`` took more than :data:`SLOWDOWN` times the stored figure (a wide margin: the CI
machine is not the one the figure was measured on, but a main job that got several times
slower shows). Re-measure the stored figure with ``python benchmarks/cold_start.py --json
benchmarks/runs/cold_start.json``.
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import resource
import subprocess
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
#: A figure more than this many times its stored value fails ``--check``.
SLOWDOWN = 2.0
#: The figures ``--check`` compares.
CHECKED = ("first_reproduce_s", "first_simulate_s")


def machine() -> dict:
    """What the timings depend on: CPUs, processor, Python and the load average now."""
    load = os.getloadavg() if hasattr(os, "getloadavg") else (float("nan"),) * 3
    return {
        "cpus": os.cpu_count(),
        "processor": platform.processor() or platform.machine(),
        "python": platform.python_version(),
        "system": platform.system(),
        "load_average_1_5_15_min": [round(v, 2) for v in load],
    }


def _timed(cmd, cpu: dict | None = None, key: str = "", **kw) -> float:
    """Wall seconds of ``cmd``; its CPU seconds (user + system, with its children) go
    into ``cpu[key]`` (far less sensitive to the machine's load than the wall time)."""
    r0 = resource.getrusage(resource.RUSAGE_CHILDREN)
    t0 = time.perf_counter()
    subprocess.run(cmd, check=True, capture_output=True, **kw)
    wall = time.perf_counter() - t0
    if cpu is not None:
        r1 = resource.getrusage(resource.RUSAGE_CHILDREN)
        cpu[key] = (r1.ru_utime - r0.ru_utime) + (r1.ru_stime - r0.ru_stime)
    return wall


def cold_start(numba_venv: str | None = None) -> dict:
    before = machine()
    with tempfile.TemporaryDirectory() as tmp:
        d = Path(tmp)
        subprocess.run(["git", "clone", "-q", str(ROOT), str(d / "repo")], check=True)
        subprocess.run([sys.executable, "-m", "venv", str(d / "venv")], check=True)
        py = d / "venv" / "bin" / "python"
        exe = d / "venv" / "bin" / "omnihinf"
        install = _timed([str(py), "-m", "pip", "install", "-q", "."], cwd=d / "repo")
        cpu: dict = {}
        first = _timed(
            [str(exe), "simulate", "--path", "path1"], cpu, "first_simulate_cpu_s", cwd=d
        )
        second = _timed([str(exe), "simulate", "--path", "path1"], cwd=d)
        repro = _timed(
            [str(exe), "reproduce", "--out", str(d / "results")],
            cpu,
            "first_reproduce_cpu_s",
            cwd=d,
        )
        out = {
            "install": "pip install .",
            "install_s": install,
            "first_simulate_s": first,
            "second_simulate_s": second,
            "first_reproduce_s": repro,
            **cpu,
            "command": "python benchmarks/cold_start.py",
            "machine": before,
            "load_average_after": machine()["load_average_1_5_15_min"],
        }
    if numba_venv:
        v = Path(numba_venv)
        for f in v.glob("lib/python*/site-packages/omnihinf/__pycache__/*.nb[ic]"):
            f.unlink()
        with tempfile.TemporaryDirectory() as tmp:
            out["numba_first_simulate_s"] = _timed(
                [str(v / "bin" / "omnihinf"), "simulate", "--path", "path1"], cwd=tmp
            )
            out["numba_second_simulate_s"] = _timed(
                [str(v / "bin" / "omnihinf"), "simulate", "--path", "path1"], cwd=tmp
            )
    return out


def check(doc: dict, stored: dict, factor: float = SLOWDOWN) -> list[str]:
    """The figures of ``doc`` more than ``factor`` times their value in ``stored``."""
    bad = []
    for key in CHECKED:
        if key in stored and key in doc and doc[key] > factor * stored[key]:
            bad.append(
                f"{key}: {doc[key]:.1f} s is more than {factor:g}x the stored {stored[key]:.1f} s"
            )
    return bad


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(prog="benchmarks/cold_start.py")
    ap.add_argument("--json", default=None, help="write the run to this file")
    ap.add_argument("--numba-venv", default=None)
    ap.add_argument(
        "--check",
        default=None,
        metavar="STORED",
        help=f"exit 1 when a first run is more than {SLOWDOWN:g}x slower than STORED's",
    )
    a = ap.parse_args(argv)
    doc = cold_start(a.numba_venv)
    print(json.dumps(doc, indent=2))
    if a.json:
        Path(a.json).write_text(json.dumps(doc, indent=2) + "\n")
    if a.check:
        bad = check(doc, json.loads(Path(a.check).read_text()))
        if bad:
            bar = "=" * 72
            print(
                f"{bar}\nCOLD START REGRESSION (benchmarks/cold_start.py --check {a.check}):\n"
                + "\n".join(f"  {b}" for b in bad)
                + f"\n  machine: {doc['machine']}\n{bar}",
                file=sys.stderr,
            )
            return 1
        print(f"cold start within {SLOWDOWN:g}x of {a.check}", file=sys.stderr)
    return 0


if __name__ == "__main__":
    sys.exit(main())
