"""docs/core.md states the figures of the stored runs in benchmarks/runs/, as
benchmarks/core_docs.py renders them (no figure typed by hand)."""

import json
import subprocess
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
RESULTS = ROOT / "benchmarks" / "runs"


def test_core_page_matches_stored_results():
    r = subprocess.run(
        [sys.executable, str(ROOT / "benchmarks" / "core_docs.py"), "--check"],
        capture_output=True,
        text=True,
    )
    assert r.returncode == 0, r.stdout + r.stderr


def test_stored_runs_are_complete():
    bench = json.loads((RESULTS / "bench.json").read_text())
    for key in (
        "controller_step_us",
        "controller_step_in_loop_us",
        "filter_in_c_us",
        "realtime_factor",
        "batch_robot_steps_per_s",
    ):
        assert bench[key] is not None, key
    emb = json.loads((RESULTS / "embedded.json").read_text())
    assert emb["callgrind"]["controller_step_instructions_per_call"] > 0
    soak = json.loads((RESULTS / "soak.json").read_text())
    assert soak["exit_code"] == 0 and soak["steps"] == 3.6e6
    assert soak["not_posdef"] == 0 and soak["nonfinite"] == 0
