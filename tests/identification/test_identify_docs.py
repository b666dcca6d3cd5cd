"""docs/identify.md shows the stored identification results, and they meet the targets."""

import importlib.util
import json
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[2]
_spec = importlib.util.spec_from_file_location(
    "identify_docs", ROOT / "benchmarks" / "identify_docs.py"
)
assert _spec is not None and _spec.loader is not None
docs = importlib.util.module_from_spec(_spec)
_spec.loader.exec_module(docs)
DATA = json.loads(docs.DATA.read_text())


def test_page_matches_the_stored_results():
    text = docs.PAGE.read_text()
    assert docs.render_page(text, DATA) == text, "run python benchmarks/identify_docs.py"
    for name in docs.SECTIONS:
        assert f"<!-- fig:{name} -->" in text, name


@pytest.mark.parametrize("robot", ["heavy", "light", "drawn"])
def test_stored_analytic_results_meet_the_targets(robot):
    c = DATA["cases"][robot]
    err = c["rel_error"]
    for keys, tol in ((("M", "J"), 0.02), (("Bv", "Bvn", "Bw"), 0.10), (("Cv", "Cvn", "Cw"), 0.15)):
        for k in keys:
            assert abs(err[k]) <= tol, (k, err[k])
            assert c["excited"][k], k
    assert c["rmse"]["fitted"] <= 1.2 * c["rmse"]["true"]
    assert all(s < 1.2e-3 for s in c["residual_rms"])  # the fit reaches the noise level


def test_stored_mujoco_result_is_consistent():
    c = DATA["cases"]["mujoco"]
    v = c["validation"]
    for ax in ("x", "y", "theta"):
        assert v["fitted"]["open_loop_rms"][ax] > 0
    assert set(c["fitted"]) == set(docs.FREE)
