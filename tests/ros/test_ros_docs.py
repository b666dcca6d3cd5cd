"""docs/ros2.md's measured figures come from the stored results, and the deterministic
ones are what the code gives now (re-measure: python benchmarks/ros_docs.py --run)."""

import importlib.util
import json
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[2]
STORE = ROOT / "docs" / "ros2_data" / "closed_loop.json"


def _script():
    spec = importlib.util.spec_from_file_location("ros_docs", ROOT / "benchmarks" / "ros_docs.py")
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    return mod


def test_page_matches_the_stored_results():
    assert _script().main(["--check"]) == 0


def test_stored_results_have_every_figure():
    res = json.loads(STORE.read_text())
    for mode in ("effort", "wheel-velocity", "twist"):
        for kind in ("simulated", "dds"):
            s = res[kind][mode]
            assert s["tracking"]["duration"] > 19.0, (kind, mode)
            assert s["tracking"]["rmse_position"] > 0
        age = res["dds"][mode]["odom_age_s"]
        assert 0.01 <= age["p50"] <= age["p99"]
        for kind in ("stalls", "odom_stalls"):  # the simulated clock with starvation
            s = res["simulated"][f"{mode}_{kind}"]
            assert s["tracking"]["duration"] > 19.0 and s["missed_periods"] >= 0, (kind, mode)
        # the machine stalls cost no timeout; the robot's odometry stalls one each
        assert res["simulated"][f"{mode}_stalls"]["timeouts"] == 0
        assert res["simulated"][f"{mode}_odom_stalls"]["timeouts"] == len(
            res["simulated"]["odom_stalls"]
        )
    for mode in ("effort", "wheel-velocity", "twist"):  # the loop at SCHED_FIFO too
        s = res["dds_rt"][mode]
        assert s["tracking"]["duration"] > 19.0 and s["rt_priority"] == 50, mode
    assert res["machine"]["normal"]["wakeups"] > 0
    assert len(res["zero_delay_s"]) == 3 and len(res["zero_delay_rt_s"]) == 3


@pytest.mark.slow
def test_simulated_clock_figure_is_reproduced():
    """The deterministic effort row: the same code gives the same RMSE."""
    from omnihinf.ros.loop import simulated_loop
    from omnihinf.sim.references import get_reference

    stored = json.loads(STORE.read_text())["simulated"]["effort"]["tracking"]
    node, _, _ = simulated_loop(get_reference("path1"), "effort", duration=20.0)
    now = node.summary()["tracking"]
    assert now["rmse_position"] == pytest.approx(stored["rmse_position"], rel=1e-6)
    assert now["rmse_theta"] == pytest.approx(stored["rmse_theta"], rel=1e-6)
