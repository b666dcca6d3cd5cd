"""``omnihinf compare``: plant, case list, outputs, resume."""

import csv
import json

import numpy as np
from click.testing import CliRunner

from omnihinf import PATHS
from omnihinf.cli import main
from omnihinf.experiments import compare as cmp

REQUIRED = [
    "controller",
    "scenario",
    "path",
    "rmse_pos",
    "rmse_heading",
    "energy",
    "peak_torque",
    "step_us_median",
    "step_us_p95",
]


def test_training_path_is_not_an_evaluation_path():
    assert cmp.TRAIN_PATH.name not in PATHS
    t = np.linspace(0, 6, 50)
    for ref in PATHS.values():
        assert np.abs(ref.sample(t)[0] - cmp.TRAIN_PATH.sample(t)[0]).max() > 0.1


def test_case_list_ipopt_only_in_its_scenarios():
    s = cmp.CompareSettings()
    cases = cmp.case_list(["nmpc-ipopt", "pid"], ["nominal", "noise"], ["path1"], s)
    assert ("nmpc-ipopt", "nominal", "path1") in cases
    assert ("nmpc-ipopt", "noise", "path1") not in cases
    assert ("pid", "noise", "path1") in cases


def test_compare_writes_csv_and_resumes(tmp_path, monkeypatch):
    settings = cmp.CompareSettings(duration=0.2, n_search=1)
    rows = cmp.run_compare(tmp_path, ["pid", "ctc"], ["nominal", "torque"], ["path1"], settings)
    assert len(rows) == 4
    with open(tmp_path / "comparison.csv") as fh:
        reader = csv.DictReader(fh)
        assert set(REQUIRED) <= set(reader.fieldnames)
        got = list(reader)
    assert len(got) == 4
    assert all(float(r["rmse_pos"]) < 1e-2 for r in got)
    assert (tmp_path / "comparison.md").read_text().startswith("# Controller comparison")
    for f in ("fig_rmse.png", "fig_timing.png", "fig_energy.png", "tuning.json"):
        assert (tmp_path / f).exists()
    case = tmp_path / "cases" / "pid__nominal__path1.json"
    assert json.loads(case.read_text())["key"] == settings.key()

    # a rerun with the same settings recomputes nothing
    def boom(*a, **k):
        raise AssertionError("case recomputed")

    monkeypatch.setattr(cmp, "simulate_case", boom)
    rows2 = cmp.run_compare(tmp_path, ["pid", "ctc"], ["nominal", "torque"], ["path1"], settings)
    assert [r["rmse_pos"] for r in rows2] == [r["rmse_pos"] for r in rows]


def test_cli_compare_tiny_case(tmp_path):
    res = CliRunner().invoke(
        main,
        [
            "compare",
            "--paths",
            "path1",
            "--controllers",
            "lqr",
            "--scenarios",
            "nominal",
            "--duration",
            "0.1",
            "--out",
            str(tmp_path),
        ],
    )
    assert res.exit_code == 0, res.output
    assert (tmp_path / "comparison.csv").exists()


def test_cli_compare_bad_controller(tmp_path):
    res = CliRunner().invoke(main, ["compare", "--controllers", "nope", "--out", str(tmp_path)])
    assert res.exit_code == 2
    assert "unknown controller" in res.output


def test_cli_compare_with_wheel_fault_changes_the_case_key(tmp_path):
    """Faults are selectable in compare too; they enter the case key, so faulty and
    nominal results never mix in one output folder."""
    from omnihinf.experiments.compare import CompareSettings
    from omnihinf.sim.faults import FaultConfig, WheelFault

    plain = CompareSettings()
    faulty = CompareSettings(
        faults=FaultConfig(wheel_faults=(WheelFault(3, 0.05),), fault_aware=True)
    )
    assert plain.key() != faulty.key()
    res = CliRunner().invoke(
        main,
        [
            "compare",
            "--paths",
            "path1",
            "--controllers",
            "hinf",
            "--scenarios",
            "nominal",
            "--duration",
            "0.1",
            "--fault",
            "wheel3-off@0.05",
            "--fault-aware",
            "--out",
            str(tmp_path),
        ],
    )
    assert res.exit_code == 0, res.output
    import json

    (case,) = (tmp_path / "cases").glob("*.json")
    faults = json.loads(case.read_text())["row"]["faults"]
    assert faults and json.dumps(faults).count("wheel") >= 1
