"""omnihinf reproduce: cases on disk, resume, tables, settings (short runs)."""

import json

import numpy as np
import pytest

from omnihinf import ConfigError
from omnihinf.experiments.reproduce import (
    BW_CHANGES,
    PAPER_TABLE1,
    PAPER_TABLE3,
    TABLE2_PATH,
    case_configs,
    reproduce,
    write_tables,
)
from omnihinf.sim.references import PATHS, SETPOINTS


def test_case_list_covers_tables_and_figures():
    cfgs = case_configs(seed=3)
    assert set(PATHS) | set(SETPOINTS) <= set(cfgs)
    for pct in BW_CHANGES[1:]:
        c = cfgs[f"{TABLE2_PATH}_bw{pct}"]
        assert c.plant_params.Bw == pytest.approx(c.params.Bw * (1 + pct / 100))
        assert c.params.Bw == cfgs[TABLE2_PATH].params.Bw
    assert all(c.estimator == "hinf" and c.seed == 3 for c in cfgs.values())


def test_cases_written_resumed_and_deterministic(tmp_path):
    calls = []
    kw = dict(seed=1, duration=0.15, jobs=1, only=["path1", "setpoint2"])
    a = reproduce(tmp_path / "a", plots=True, progress=lambda n, k, K: calls.append(n), **kw)
    case = tmp_path / "a" / "cases" / "path1.json"
    assert case.exists() and (tmp_path / "a" / "cases" / "setpoint2.json").exists()
    assert "ekf_estimation_rmse" in a["path1"]
    assert (tmp_path / "a" / "figures" / "setpoint2_states.png").exists()
    settings = json.loads((tmp_path / "a" / "settings.json").read_text())
    assert settings["noise_pos_std_m"] > 0 and settings["filter"]["theta"] > 0
    mtime = case.stat().st_mtime_ns
    b = reproduce(tmp_path / "a", plots=False, **kw)  # skipped: read back from disk
    assert case.stat().st_mtime_ns == mtime
    assert b["path1"]["rmse"] == a["path1"]["rmse"]
    c = reproduce(tmp_path / "c", plots=False, **kw)  # fresh, same seed
    assert c["path1"]["rmse"] == a["path1"]["rmse"]
    assert c["path1"]["ekf_estimation_rmse"] == a["path1"]["ekf_estimation_rmse"]
    with pytest.raises(ConfigError, match="^out: "):
        reproduce(tmp_path / "a", plots=False, **{**kw, "seed": 2})


def _fake_summary():
    rng = np.random.default_rng(0)
    summ = {}
    names = list(PATHS) + list(SETPOINTS) + [f"{TABLE2_PATH}_bw{p}" for p in BW_CHANGES[1:]]
    for n in names:
        d = {
            k: {f"x{i}": float(v) for i, v in enumerate(rng.uniform(1e-4, 1e-3, 6), 1)}
            for k in ("rmse", "estimation_rmse", "ekf_estimation_rmse")
        }
        d["noise_pos_std"] = 2e-3
        summ[n] = d
    return summ


def test_tables_have_paper_values_beside_ours(tmp_path):
    checks = write_tables(tmp_path, _fake_summary())
    t1 = (tmp_path / "table1.md").read_text()
    assert "path5 (paper)" in t1 and f"{PAPER_TABLE1['path5'][0]:.2e}" in t1
    t3 = (tmp_path / "table3.csv").read_text().splitlines()
    assert t3[0] == "path,source,x1,x2,x3,x4,x5,x6"
    assert any(r.startswith("path6,ekf,") for r in t3)
    assert any(r.startswith("path6,paper,") and f"{PAPER_TABLE3['path6'][0]:.6e}" in r for r in t3)
    t2 = (tmp_path / "table2.csv").read_text()
    assert "60%,ours," in t2 and "60%,paper," in t2
    assert all(v["pass"] for v in checks.values())


def _passes(summ):
    """The acceptance checks on ``summ``: ``{name: passed}``."""
    from omnihinf.experiments.reproduce import acceptance

    return {k: v["pass"] for k, v in acceptance(summ).items()}


@pytest.mark.parametrize(
    "check, case, key, state, value",
    [
        ("table1 max position RMSE", "path5", "rmse", "x1", 2.01e-3),
        ("table1 max position RMSE", "path2", "rmse", "x3", 5e-3),
        ("table1 max heading RMSE", "path6", "rmse", "x5", 2.01e-3),
        ("table3 max H-inf KF position estimation RMSE", "path4", "estimation_rmse", "x1", 2e-3),
        ("table3 max H-inf KF position estimation RMSE", "path1", "estimation_rmse", "x3", 1e-2),
        ("table2 RMSE(+60 % Bw)", f"{TABLE2_PATH}_bw60", "rmse", "x5", None),
    ],
)
def test_acceptance_reports_fail_for_each_check(tmp_path, check, case, key, state, value):
    """Each check fails on data that violate it (and only that check); the boundary of
    each check is where its message says; ``summary.md`` reads FAIL."""
    summ = _fake_summary()
    assert all(_passes(summ).values())
    if value is None:  # Table 2: the +60 % run more than twice the 0 % run
        value = 2.001 * summ[TABLE2_PATH][key][state]
    summ[case][key][state] = value
    got = _passes(summ)
    failed = [k for k, ok in got.items() if not ok]
    assert len(failed) == 1 and failed[0].startswith(check), got
    write_tables(tmp_path, summ)
    text = (tmp_path / "summary.md").read_text()
    assert f"- {failed[0]}: FAIL" in text and text.count("FAIL") == 1


def test_acceptance_boundaries():
    """<= 2e-3 passes at exactly 2e-3; the estimation RMSE must be strictly below the
    noise std; a +60 % ratio of exactly 2 passes."""
    summ = _fake_summary()
    summ["path1"]["rmse"]["x1"] = 2e-3
    summ["path1"]["rmse"]["x5"] = 2e-3
    summ[f"{TABLE2_PATH}_bw60"]["rmse"]["x3"] = 2.0 * summ[TABLE2_PATH]["rmse"]["x3"]
    assert all(_passes(summ).values())
    summ["path3"]["estimation_rmse"]["x1"] = summ["path3"]["noise_pos_std"]
    got = _passes(summ)
    assert [k for k, ok in got.items() if not ok] == [
        "table3 max H-inf KF position estimation RMSE < noise std"
    ]


def test_acceptance_uses_the_runs_noise_std():
    """The estimation check compares with the noise the cases ran with, not a constant."""
    summ = _fake_summary()
    for d in summ.values():
        d["noise_pos_std"] = 5e-4  # below the fake estimation RMSE (1e-4..1e-3)
    assert not _passes(summ)["table3 max H-inf KF position estimation RMSE < noise std"]


def test_progress_counts_cases_then_figures_and_missing_figures_are_redrawn(tmp_path, monkeypatch):
    """Every case's numbers are reported before any figure (the bar moves from the
    start); ``total`` counts both; a reused case whose figures are gone is run again.
    (The figures themselves are drawn by the test above; here a stand-in writes them.)"""
    from omnihinf.experiments import reproduce as rp

    drawn = []

    def fake_plot(res, fig_dir, name):
        drawn.append(name)
        for f in rp._figure_files(rp.Path(fig_dir), name):
            f.parent.mkdir(parents=True, exist_ok=True)
            f.write_bytes(b"png")
        return name

    monkeypatch.setattr(rp, "_plot_case", fake_plot)
    calls = []
    kw = dict(seed=1, duration=0.05, jobs=1, only=["path1", "path3_bw10"])
    reproduce(tmp_path, plots=True, progress=lambda n, k, K: calls.append((n, k, K)), **kw)
    assert [n for n, _, _ in calls] == ["path1", "path3_bw10", "path1 (figures)"]  # no Bw figures
    assert [k for _, k, _ in calls] == [1, 2, 3] and {K for _, _, K in calls} == {3}
    (tmp_path / "figures" / "path1_inputs.png").unlink()
    mtime = (tmp_path / "cases" / "path3_bw10.json").stat().st_mtime_ns
    calls.clear()
    reproduce(tmp_path, plots=True, progress=lambda n, k, K: calls.append((n, k, K)), **kw)
    assert (tmp_path / "figures" / "path1_inputs.png").exists()
    assert (tmp_path / "cases" / "path3_bw10.json").stat().st_mtime_ns == mtime  # reused
    assert [n for n, _, _ in calls] == ["path3_bw10", "path1", "path1 (figures)"]
    assert drawn == ["path1", "path1"]
