"""Cold start as a new user meets it: ``python benchmarks/cold_start.py [--json F]``.

Clones the committed repository into a temporary folder, makes a fresh venv, installs
the package as the README's quick start does (``pip install .``), then times the first
and second ``omnihinf simulate --path path1`` and the first ``omnihinf reproduce``.
``--numba-venv DIR`` also times the first ``simulate`` of a venv holding the previous
release (numba kernels), its on-disk kernel cache emptied first.
"""

from __future__ import annotations

import argparse
import json
import subprocess
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]


def _timed(cmd, **kw) -> float:
    t0 = time.perf_counter()
    subprocess.run(cmd, check=True, capture_output=True, **kw)
    return time.perf_counter() - t0


def cold_start(numba_venv: str | None = None) -> dict:
    with tempfile.TemporaryDirectory() as tmp:
        d = Path(tmp)
        subprocess.run(["git", "clone", "-q", str(ROOT), str(d / "repo")], check=True)
        subprocess.run([sys.executable, "-m", "venv", str(d / "venv")], check=True)
        py = d / "venv" / "bin" / "python"
        exe = d / "venv" / "bin" / "omnihinf"
        install = _timed([str(py), "-m", "pip", "install", "-q", "."], cwd=d / "repo")
        first = _timed([str(exe), "simulate", "--path", "path1"], cwd=d)
        second = _timed([str(exe), "simulate", "--path", "path1"], cwd=d)
        repro = _timed([str(exe), "reproduce", "--out", str(d / "results")], cwd=d)
        out = {
            "install": "pip install .",
            "install_s": install,
            "first_simulate_s": first,
            "second_simulate_s": second,
            "first_reproduce_s": repro,
            "command": "python benchmarks/cold_start.py",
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


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(prog="benchmarks/cold_start.py")
    ap.add_argument("--json", default=None)
    ap.add_argument("--numba-venv", default=None)
    a = ap.parse_args(argv)
    doc = cold_start(a.numba_venv)
    print(json.dumps(doc, indent=2))
    if a.json:
        Path(a.json).write_text(json.dumps(doc, indent=2) + "\n")
    return 0


if __name__ == "__main__":
    sys.exit(main())
