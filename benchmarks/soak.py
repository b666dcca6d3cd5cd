"""One simulated hour of the exported core: ``python benchmarks/soak.py [--steps N]``.

Generates the default robot's C folder, compiles ``benchmarks/c/soak_main.c`` against it
(-O2) and runs 3.6e6 steps (1 ms) of estimation-based control with sensor noise on a
path that keeps turning: both Riccati and filter covariances must stay positive
definite, torques and state finite, the resident set size flat (no allocation).
A benchmark, not part of the test run (it takes about a minute).
"""

from __future__ import annotations

import argparse
import json
import shutil
import subprocess
import sys
import tempfile
import time
from pathlib import Path

from omnihinf.codegen import LIBRARY_SOURCES, generate

HERE = Path(__file__).parent
LIB_SRC = list(LIBRARY_SOURCES)


def soak(steps: int = 3_600_000, float32: bool = False) -> dict:
    cc = shutil.which("gcc") or shutil.which("cc")
    if cc is None:
        return {"reason": "no C compiler"}
    with tempfile.TemporaryDirectory() as tmp:
        d = Path(tmp)
        generate(d, float32=float32)
        shutil.copy(HERE / "c" / "soak_main.c", d / "soak_main.c")
        subprocess.run(
            [
                cc,
                "-std=c99",
                "-O2",
                "-Wall",
                "-Wextra",
                "-Werror",
                "-o",
                "soak",
                "soak_main.c",
                *LIB_SRC,
                "-lm",
            ],
            cwd=d,
            check=True,
        )
        t0 = time.perf_counter()
        r = subprocess.run([str(d / "soak"), str(steps)], capture_output=True, text=True)
        wall = time.perf_counter() - t0
    out = {k: float(v) for k, v in (line.split() for line in r.stdout.splitlines())}
    out.update(
        exit_code=r.returncode, wall_s=wall, float32=float32, realtime_factor=steps * 1e-3 / wall
    )
    return out


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(prog="benchmarks/soak.py")
    ap.add_argument("--steps", type=int, default=3_600_000)
    ap.add_argument("--float32", action="store_true")
    a = ap.parse_args(argv)
    doc = soak(a.steps, a.float32)
    print(json.dumps(doc, indent=2))
    return 0 if doc.get("exit_code") == 0 else 1


if __name__ == "__main__":
    sys.exit(main())
