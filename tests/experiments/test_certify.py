"""``omnihinf certify`` and the stored certificates behind docs/ecosystem.md."""

from __future__ import annotations

import json
import warnings
from pathlib import Path

import numpy as np
import pytest

pytest.importorskip("control")

from omnihinf.control.tuning import tune  # noqa: E402
from omnihinf.errors import ConfigError  # noqa: E402
from omnihinf.experiments.certify import certify, read_rows, report_lines, summarise, write  # noqa: E402
from omnihinf.model.params import RobotParams  # noqa: E402
from omnihinf.sim.experiment import RunConfig  # noqa: E402

pytestmark = pytest.mark.control
STORED = Path(__file__).resolve().parents[2] / "docs" / "ecosystem_data" / "certify"


def test_claim_holds_on_a_nominal_run_and_files_are_written(tmp_path):
    cert = certify(RunConfig(path="path2", duration=1.0), every=250)
    assert [r["step"] for r in cert.rows] == [0, 250, 500, 750, 999]
    for r in cert.rows:
        assert 0 < r["gamma"] <= r["rho"]
        assert r["margin"] > 0 and 0 < r["spectral_radius"] < 1
    assert cert.summary["holds"] and cert.summary["fails_at"] == []
    write(cert, tmp_path)
    assert (tmp_path / "certificate.png").stat().st_size > 0
    back = read_rows(tmp_path / "certificate.csv")
    assert back == cert.rows
    assert json.loads((tmp_path / "certificate.json").read_text())["holds"] is True


def test_sampled_data_failure_is_reported():
    # weights tuned for 1 ms (60 rad/s poles) run at 40 ms: the ZOH loop is unstable
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        cfg = RunConfig(path="setpoint4", duration=0.2, dt=0.04, weights=tune(RobotParams(), 1e-3))
        cert = certify(cfg, every=1)
    assert all(r["spectral_radius"] > 1 for r in cert.rows)
    assert not cert.summary["holds"]
    assert cert.summary["fails_at"] == [[0.0, cert.rows[-1]["t"]]]
    assert any("CLAIM FAILS" in line for line in report_lines(cert.summary))


def test_bad_input():
    with pytest.raises(ConfigError, match="every"):
        certify(RunConfig(duration=0.01), every=0)


@pytest.mark.skipif(not STORED.is_dir(), reason="stored certificates not generated")
@pytest.mark.parametrize("path", [f"path{i}" for i in range(1, 7)])
def test_stored_certificates_regression(path):
    """The stored rows (docs/ecosystem.md) are what the code computes now: recompute the
    first 1.5 s (a run's beginning does not depend on its length) and the summary."""
    rows = read_rows(STORED / path / "certificate.csv")
    stored = json.loads((STORED / path / "certificate.json").read_text())
    cfg = RunConfig(path=path)
    again = summarise(rows, cfg)
    for key in (
        "holds",
        "holds_plant",
        "fails_at",
        "fails_plant_at",
        "min_margin",
        "max_spectral_radius",
    ):
        assert again[key] == stored[key], key
    every = rows[1]["step"]
    fresh = certify(RunConfig(path=path, duration=1.5), every=every)
    for new, old in zip(fresh.rows[:-1], rows):
        assert new["step"] == old["step"]
        for key in ("gamma", "margin", "spectral_radius", "gamma_plant", "margin_plant"):
            np.testing.assert_allclose(new[key], old[key], rtol=1e-6, err_msg=key)


def test_cli_certify(tmp_path):
    from click.testing import CliRunner

    from omnihinf.cli import main

    runner = CliRunner()
    res = runner.invoke(
        main,
        [
            "certify",
            "--path",
            "path2",
            "--duration",
            "0.2",
            "--every",
            "100",
            "--out",
            str(tmp_path),
        ],
    )
    assert res.exit_code == 0, res.output
    assert "worst step" in res.output and "claim holds" in res.output
    assert (tmp_path / "certificate.csv").exists() and (tmp_path / "certificate.png").exists()
    bad = runner.invoke(
        main, ["certify", "--path", "path2", "--every", "0", "--out", str(tmp_path)]
    )
    assert bad.exit_code == 2
