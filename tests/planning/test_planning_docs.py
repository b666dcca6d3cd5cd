"""docs/planning.md: its numbers match the stored results, and the plan still gives them."""

import json
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[2]
RES = ROOT / "docs" / "planning_data" / "results.json"
DOC = ROOT / "docs" / "planning.md"


@pytest.fixture(scope="module")
def stored():
    return json.loads(RES.read_text())


def test_doc_numbers_are_the_stored_results(stored):
    doc = DOC.read_text()
    p, ff, fb = stored["plan"], stored["runs"]["feedforward"], stored["runs"]["feedback_only"]
    expect = [
        f"| planned duration | {p['duration']:.3f} s |",
        f"| path length | {p['path_length']:.3f} m |",
        f"| peak planned torque | {p['peak_torque_ratio']:.3f} u_max |",
        f"| time with a limit active (within 2 %) | {100 * p['active_fraction']:.1f} % |",
        f"| tracked with feed-forward: position RMSE | {1e6 * ff['position_rmse']:.1f} um |",
        f"| tracked with feed-forward: peak applied torque | {ff['peak_torque_ratio']:.3f} u_max |",
        f"| feedback only (the paper's law): position RMSE | {1e6 * fb['position_rmse']:.0f} um |",
        f"| feedback only: peak applied torque | {fb['peak_torque_ratio']:.3f} u_max |",
        f"{p['passes'][0]:.3f} s, then {p['passes'][1]:.3f} s",
        f"ramps cost {p['passes'][1] - p['passes'][0]:.3f} s",
    ]
    for line in expect:
        assert line in " ".join(doc.split()), line
    assert ff["position_rmse"] <= 1e-3 and ff["peak_torque_ratio"] <= 1.0
    assert p["peak_torque_ratio"] <= 1.0 and p["active_fraction"] >= 0.8
    for fig in ("planning_route10.png", "planning_tracking.png"):
        assert (ROOT / "docs" / "figures" / fig).stat().st_size > 1000


@pytest.mark.plan
def test_plan_reproduces_the_stored_plan(stored):
    from omnihinf import plan

    pl = plan(ROOT / "examples" / "route10.csv")
    s = pl.summary()
    assert s["waypoints"] == 10
    assert s["duration"] == pytest.approx(stored["plan"]["duration"], rel=1e-6)
    assert s["peak_torque_ratio"] == pytest.approx(stored["plan"]["peak_torque_ratio"], rel=1e-4)
