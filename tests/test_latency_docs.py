"""docs/latency.md states what benchmarks/runs/latency.json holds, as
benchmarks/latency_docs.py renders it, and the stored runs are what the code computes."""

import importlib.util
import json
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
SCRIPT = ROOT / "benchmarks" / "latency_docs.py"
STORE = ROOT / "benchmarks" / "runs" / "latency.json"


def _module():
    spec = importlib.util.spec_from_file_location("latency_docs", SCRIPT)
    assert spec is not None and spec.loader is not None
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    return mod


def test_latency_page_matches_stored_results():
    r = subprocess.run([sys.executable, str(SCRIPT), "--check"], capture_output=True, text=True)
    assert r.returncode == 0, r.stdout + r.stderr


def test_stored_study_is_complete():
    d = json.loads(STORE.read_text())
    assert len(d["targets"]) == 3 * 6 * 2 * 3
    assert len(d["map"]) == 4 * 4 * 2 * 2
    assert d["commit"] and d["command"]


@pytest.mark.parametrize(
    ("key", "ff", "compensate"),
    [("default/path3/fb/compensated", False, True), ("light/path5/fb/plain", False, False)],
)
def test_a_stored_run_is_what_the_code_computes(key, ff, compensate):
    from omnihinf.sim.latency import LatencyConfig

    mod = _module()
    md, lag, jit = mod.TARGET
    preset, path = key.split("/")[:2]
    got = mod.one(path, preset, 0.01, LatencyConfig(md, lag, 0.0, jit, compensate=compensate), ff)
    stored = json.loads(STORE.read_text())["targets"][key]
    assert got["rmse_pos"] == pytest.approx(stored["rmse_pos"], rel=1e-9)
    assert got["rmse_heading"] == pytest.approx(stored["rmse_heading"], rel=1e-9)
