"""Golden regression: recompute the stored results of ``tests/golden/`` and compare.

What is recomputed here, and what is only read:

- ``reproduce.json``: all 18 cases of ``omnihinf reproduce`` (full length, two worker
  processes), then Tables 1-3 built by ``write_tables`` from the stored cases;
- ``acceptance.json``: recomputed by ``tests/experiments/test_acceptance.py`` (its runs, compared
  there, so they are not run twice);
- ``compare_nominal.json``: the small compare run, in full;
- ``mujoco_short.json``: 0.5 s MuJoCo runs of the six paths (``mujoco`` extra);
- ``mujoco_full.json``: read only (minutes to recompute: ``python tests/golden/update.py
  --full --only mujoco_full --check``); the pages are checked to be rendered from it.

The tolerance of each file is explained in ``tests/golden/update.py``.
"""

from __future__ import annotations

import csv
import importlib.util
import json
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]


def _load_module(name: str, path: Path):
    spec = importlib.util.spec_from_file_location(name, path)
    mod = importlib.util.module_from_spec(spec)
    sys.modules[name] = mod
    spec.loader.exec_module(mod)
    return mod


golden = _load_module("omnihinf_golden_update", ROOT / "tests" / "golden" / "update.py")
docs = _load_module("omnihinf_golden_docs", ROOT / "benchmarks" / "golden_docs.py")


def _assert_same(group: str, got: dict) -> None:
    diffs = golden.check(group, got)
    assert not diffs, f"{group}: {len(diffs)} values changed (first: {diffs[:5]}); " + (
        "if intended, run python tests/golden/update.py --only " + group
    )


@pytest.mark.slow
def test_reproduce_all_cases_match_golden():
    _assert_same("reproduce", golden.compute_reproduce(jobs=2))


def test_compare_nominal_matches_golden():
    _assert_same("compare", golden.compute_compare())


@pytest.mark.mujoco
@pytest.mark.slow
def test_mujoco_short_runs_match_golden():
    _assert_same("mujoco", golden.compute_mujoco())


@pytest.mark.parametrize("group", ["reproduce", "acceptance", "compare", "mujoco"])
def test_a_one_percent_change_of_any_stored_value_is_caught(group):
    """The check is sharp: every single stored number moved by 1 % (and by 2 x the
    tolerance) is reported; the file compared with itself is clean."""
    want = golden.load(group)
    assert golden.check(group, json.loads(json.dumps(want))) == []
    paths = []

    def walk(node, path):
        if isinstance(node, dict):
            for k, v in node.items():
                walk(v, path + [k])
        elif isinstance(node, list):
            for i, v in enumerate(node):
                walk(v, path + [i])
        elif isinstance(node, float) and node != 0.0:
            paths.append(path)

    walk({k: v for k, v in want.items() if k != "command"}, [])
    assert len(paths) >= 20
    tol = golden.RTOL["acceptance_ff" if group == "acceptance" else group]
    for factor in (1.01, 1.0 + 2.0 * tol):
        for path in paths:
            got = json.loads(json.dumps(want))
            node = got
            for k in path[:-1]:
                node = node[k]
            node[path[-1]] *= factor
            assert golden.check(group, got), (group, path, factor)


def _golden_summary() -> dict:
    """The stored reproduce cases in the shape ``write_tables`` reads."""
    summ = {}
    for name, rec in golden.load("reproduce")["cases"].items():
        d = {"plant": "rigid", "noise_pos_std": 2e-3}
        for k in ("rmse", "estimation_rmse", "ekf_estimation_rmse"):
            if k in rec:
                d[k] = {f"x{i}": v for i, v in enumerate(rec[k], 1)}
        summ[name] = d
    return summ


def _csv_rows(path: Path) -> dict[tuple[str, str], list[float]]:
    with open(path) as fh:
        rows = [r for r in list(csv.reader(fh))[1:] if r and r[0] != "unit"]  # header
    return {(r[0], r[1]): [float(v) for v in r[2:]] for r in rows}


def test_tables_1_to_3_are_built_from_the_cases(tmp_path):
    """``write_tables`` puts each stored case in its row (Table 2's Bw steps, Table 3's
    two filters) and the acceptance checks pass on the stored full run."""
    from omnihinf.experiments.reproduce import BW_CHANGES, TABLE2_PATH, write_tables

    cases = golden.load("reproduce")["cases"]
    checks = write_tables(tmp_path, _golden_summary())
    assert all(v["pass"] for v in checks.values()), checks
    t1, t2, t3 = (_csv_rows(tmp_path / f"table{i}.csv") for i in (1, 2, 3))
    approx = lambda v: pytest.approx(v, rel=1e-6)  # noqa: E731  (CSV keeps 7 digits)
    for p in (f"path{k}" for k in range(1, 7)):
        assert t1[(p, "ours")] == approx(cases[p]["rmse"])
        assert t3[(p, "hinf")] == approx(cases[p]["estimation_rmse"])
        assert t3[(p, "ekf")] == approx(cases[p]["ekf_estimation_rmse"])
    for pct in BW_CHANGES:
        name = TABLE2_PATH if pct == 0 else f"{TABLE2_PATH}_bw{pct}"
        assert t2[(f"{pct}%", "ours")] == approx(cases[name]["rmse"])


def test_pages_are_rendered_from_the_golden_files():
    """Every marked section of README.md and docs/*.md equals what
    ``benchmarks/golden_docs.py`` renders from the stored files."""
    stale = docs.stale_sections()
    assert not stale, f"run python benchmarks/golden_docs.py (stale: {stale})"
    names = {name for _, name in docs.marked_sections()}
    assert set(docs.SECTIONS) <= names, f"sections on no page: {set(docs.SECTIONS) - names}"


def test_full_compare_run_agrees_with_the_recomputed_small_run():
    """The stored full comparison (``compare_full.json``, read only) holds, for the laws
    with no searched gains, the same nominal results as the small run that
    ``test_compare_nominal_matches_golden`` recomputes (same settings but the search)."""
    full = docs.studies._load("compare_full.json")["cases"]
    small = golden.load("compare")["cases"]
    searched = {"pid", "smc"}  # the small run searches with fewer draws
    shared = [k for k in small if k.split("/")[0] not in searched]
    assert len(shared) >= 8
    for k in shared:
        ctl, path = k.split("/")
        got = full[f"{ctl}/nominal/{path}"]
        for field in ("rmse_pos", "rmse_heading", "energy", "peak_torque"):
            assert got[field] == pytest.approx(small[k][field], rel=golden.RTOL["compare"]), (
                k,
                field,
            )


@pytest.mark.parametrize(
    ("stored", "section", "case"),
    [
        ("compare_full.json", "compare-full-nominal", "ctc/nominal/path2"),
        ("compare_full.json", "compare-full-worst", "smc/mj+30/path1"),
        ("compare_full.json", "compare-full-reading", "pid/noise/path1"),
        ("montecarlo_path3.json", "montecarlo-path3", None),
    ],
)
def test_the_study_sections_follow_their_stored_file(monkeypatch, stored, section, case):
    """A stored number moved by 10 % changes the rendered section, so a page that
    still shows the old figure is reported stale."""
    real = docs.studies._load
    before = docs.SECTIONS[section]()

    def moved(name):
        data = json.loads(json.dumps(real(name)))
        if name == stored:
            if case is None:
                data["runs"]["spread"]["rmse_position_m"]["p50"] *= 1.1
            else:
                for field in ("rmse_pos", "energy"):
                    data["cases"][case][field] *= 1.1
        return data

    monkeypatch.setattr(docs.studies, "_load", moved)
    assert docs.SECTIONS[section]() != before
    assert any(s.endswith(f":{section}") for s in docs.stale_sections())


def test_the_comparison_prose_refuses_data_that_contradict_it(monkeypatch):
    """The findings of docs/compare.md are conditions on the stored run: a case that
    stops tracking, or a law that overtakes the feed-forward, stops the rendering."""
    real = docs.studies._load

    def patched(change):
        def load(name):
            data = json.loads(json.dumps(real(name)))
            if name == "compare_full.json":
                change(data["cases"])
            return data

        return load

    def lose_track(cases):
        cases["ctc/noise/path4"]["tracks"] = False

    def beat_ff(cases):
        cases["pid/nominal/path1"]["rmse_pos"] = 1e-9

    for change in (lose_track, beat_ff):
        monkeypatch.setattr(docs.studies, "_load", patched(change))
        with pytest.raises(ValueError, match="docs/compare.md states"):
            docs.SECTIONS["compare-full-reading"]()
