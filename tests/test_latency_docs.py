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


@pytest.mark.parametrize("design", ["continuous", "discrete"])
def test_stored_study_is_complete(design):
    d = json.loads(STORE.read_text())
    b = d if design == "continuous" else d[design]
    assert len(b["targets"]) == 3 * 6 * 2 * 3
    assert len(b["map"]) == 4 * 4 * 2 * 2
    assert b["commit"] and b["command"]
    assert len(b["compare"]["nominal"]["cases"]) == len(b["compare"]["latency"]["cases"]) == 30
    assert design in d["lag"] and len(d["lag"]["low_noise"]) == 4


def test_the_page_says_which_design_each_table_uses():
    text = (ROOT / "docs" / "latency.md").read_text()
    assert "<!-- fig:latency-discrete-targets -->" in text and "--design discrete" in text
    assert "not explained" not in text


@pytest.mark.parametrize(
    ("key", "ff", "compensate"),
    [("light/path2/ff/compensated", True, True), ("heavy/path4/fb/plain", False, False)],
)
def test_a_stored_discrete_run_is_what_the_code_computes(key, ff, compensate):
    from omnihinf.sim.latency import LatencyConfig

    mod = _module()
    md, lag, jit = mod.TARGET
    preset, path = key.split("/")[:2]
    lat = LatencyConfig(md, lag, 0.0, jit, compensate=compensate)
    got = mod.one(path, preset, 0.01, lat, ff, "discrete")
    stored = json.loads(STORE.read_text())["discrete"]["targets"][key]
    assert got["rmse_pos"] == pytest.approx(stored["rmse_pos"], rel=1e-9)


def test_a_stored_lag_split_is_what_the_code_computes():
    mod = _module()
    got = mod.lag_split("discrete", False)
    stored = json.loads(STORE.read_text())["lag"]["discrete"]["plain"]
    assert got == pytest.approx(stored, rel=1e-9)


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


@pytest.mark.core
def test_a_stored_sweep_cell_is_what_the_code_computes():
    import csv

    import numpy as np

    from omnihinf.experiments.points import Chunk, Point, run_chunk

    rows = list(csv.DictReader((ROOT / "benchmarks" / "runs" / "latency_sweep.csv").open()))
    (row,) = [
        r
        for r in rows
        if float(r["rate"]) == 100
        and float(r["measurement_delay"]) == 0.01
        and r["compensate"] == "1.0"
    ]
    p = Point(rate=100, measurement_delay=0.01, actuator_lag=0.005, spread=0.2)
    cols = run_chunk(Chunk(0, p, 0, int(row["robots"]), 0, p.dt(1e-3), None))
    assert float(np.median(cols["rmse_pos"])) == pytest.approx(
        float(row["rmse_pos_median"]), rel=1e-9
    )
