"""docs/studies.md states the default study's answer: it must follow from the stored
summaries (docs/studies_data/) by the same code that made it."""

from __future__ import annotations

import importlib.util
import re
from pathlib import Path

import pytest

pytestmark = pytest.mark.dist  # pandas comes with the 'dist' extra

ROOT = Path(__file__).resolve().parents[2]


def _study():
    spec = importlib.util.spec_from_file_location(
        "default_study", ROOT / "examples" / "default_study.py"
    )
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    return mod


def _stated(text: str, key: str) -> str:
    m = re.search(rf"<!-- {key} -->\s*\**([^*<\s]+)", text)
    assert m, f"docs/studies.md lost its {key} marker"
    return m.group(1)


def test_stored_summaries_are_complete():
    import pandas as pd

    sp = pd.read_csv(ROOT / "docs" / "studies_data" / "spread.csv")
    de = pd.read_csv(ROOT / "docs" / "studies_data" / "delay.csv")
    assert sorted(sp["path"].unique()) == [f"path{i}" for i in range(1, 7)]
    assert sorted(de["path"].unique()) == [f"path{i}" for i in range(1, 7)]
    assert (sp["robots"] == 40).all() and (de["robots"] == 4).all()
    assert len(sp) == 7 * 6 and len(de) == 4 * 2 * 6


def test_doc_states_the_answer_of_the_stored_results():
    ans = _study().answer()
    doc = (ROOT / "docs" / "studies.md").read_text()
    assert float(_stated(doc, "largest-spread")) == pytest.approx(ans["largest_spread_delay0"])
    for sp, d in ans["largest_delay_by_spread"].items():
        stated = _stated(doc, f"largest-delay-{sp:g}")
        assert (stated == "none") if d is None else int(stated) == d
    p90 = ans["p90_worst_path_by_spread"]
    stated = float(_stated(doc, "p90-at-largest-spread"))
    assert stated == pytest.approx(p90[ans["largest_spread_delay0"]], rel=5e-3)
