"""The benchmark harness runs and reports what benchmarks/README.md says (structure only:
speed is measured by ``omnihinf bench``, never asserted in tests)."""

from __future__ import annotations

import math

import pytest

from omnihinf import bench

pytestmark = pytest.mark.core


def _positive(stats) -> bool:
    return all(math.isfinite(stats[k]) and stats[k] > 0 for k in ("median", "p95", "p99"))


def test_filter_rows_interleaved_and_complete():
    f = bench.bench_filter()
    assert f["interleaved"] is True
    assert _positive(f["omnihinf"]) and _positive(f["omnihinf_api"])
    assert f["omnihinf"]["backend"].startswith("C core")
    assert f["omnihinf"]["n"] == f["omnihinf_api"]["n"]
    if f.get("filterpy") is not None:  # optional dependency
        assert _positive(f["filterpy"]) and f["filterpy"]["n"] == f["omnihinf"]["n"]
    else:
        assert "filterpy" in f["filterpy_reason"]


def test_closed_loop_and_batch_rows():
    cl = bench.bench_closed_loop(0.05)
    for key in ("with_filter", "no_filter"):
        row = cl[key]
        assert row["loop"] == "compiled" and row["runs"] == 3
        assert row["realtime_factor"] > 0 and row["python_loop"]["realtime_factor"] > 0
    b = bench.bench_batch(sizes=(1, 4), quick=True)
    assert set(b) == {"1", "4"}
    assert all(v["robot_steps_per_s"] > 0 and v["us_per_robot_step"] > 0 for v in b.values())


def test_anchors_report_the_slowdown():
    c = {"scipy": {"median": 950.0}}
    f = {"filterpy": {"median": 40.0}}
    a = bench._anchors(c, f)
    assert a["scipy_are_per_step"]["slowdown"] == pytest.approx(950.0 / 475.0)
    assert a["filterpy"]["slowdown"] == pytest.approx(2.0)
    assert bench._anchors({}, {})["filterpy"]["slowdown"] is None
