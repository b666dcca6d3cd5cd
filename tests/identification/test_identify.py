"""Identification recovers the friction coefficients of analytic-model data (no MuJoCo)."""

import numpy as np
import pytest
from click.testing import CliRunner

from omnihinf.cli import main
from omnihinf.errors import ConfigError
from omnihinf.model.equations import OmniModel
from omnihinf.model.params import RobotParams
from omnihinf.mujoco.identify import excitation, identify, log_open_loop, read_log
from omnihinf.sim.plants import AnalyticPlant
from omnihinf.sim.simulate import SimResult

FRICTION = ("Bv", "Bvn", "Bw", "Cv", "Cvn", "Cw")
TRUE = RobotParams(Bv=1.1, Bvn=2.3, Bw=0.15, Cv=1.4, Cvn=3.0, Cw=0.25)


def _log(form="rigid", seed=3, duration=8.0):
    u = excitation(TRUE, duration=duration, seed=seed)
    return log_open_loop(AnalyticPlant(OmniModel(TRUE, form), substeps=2), u)


@pytest.mark.parametrize("form", ["rigid", "paper"])
def test_recovers_friction_within_5_percent(form):
    log = _log(form)
    fit = identify(log["t"], log["x"], log["u"], RobotParams(), form=form).fitted()
    for k in FRICTION:
        assert fit[k] == pytest.approx(getattr(TRUE, k), rel=0.05), k


def test_fit_inertia_and_noise_with_smoothing():
    log = _log(seed=5)
    fit = identify(log["t"], log["x"], log["u"], TRUE, fit_inertia=True).fitted()
    assert fit["M"] == pytest.approx(TRUE.M, rel=0.05)
    assert fit["J"] == pytest.approx(TRUE.J, rel=0.05)
    rng = np.random.default_rng(0)
    x = log["x"] + rng.normal(0.0, 2e-5, log["x"].shape)  # small sensor noise
    fit = identify(log["t"], x, log["u"], TRUE, smooth=101).fitted()
    for k in FRICTION:
        assert fit[k] == pytest.approx(getattr(TRUE, k), rel=0.1), k


def test_cli_identify_on_trajectory_csv(tmp_path):
    log = _log(duration=6.0)
    K = log["t"].size
    z = np.zeros((K, 6))
    res = SimResult(
        log["t"],
        log["x"],
        z,
        z,
        log["x"],
        log["u"],
        log["u"],
        np.zeros((K, 3)),
        np.zeros(K),
        log["x"][-1],
        1e-3,
        0.15,
    )
    csv = tmp_path / "trajectory.csv"
    res.to_csv(csv)
    assert read_log(csv)["x"].shape == (K, 6)
    toml = tmp_path / "robot.toml"
    toml.write_text("\n".join(f"{k} = {getattr(TRUE, k)}" for k in ("M", "J", "r", "d", "I")))
    out = tmp_path / "fit.toml"
    r = CliRunner().invoke(main, ["identify", str(csv), "--params", str(toml), "--out", str(out)])
    assert r.exit_code == 0, r.output
    assert "Bvn" in r.output
    back = RobotParams.from_toml(out)
    for k in FRICTION:
        assert getattr(back, k) == pytest.approx(getattr(TRUE, k), rel=0.05), k


def test_bad_logs_are_config_errors(tmp_path):
    bad = tmp_path / "bad.csv"
    bad.write_text("t,x1,x2\n0,0,0\n")
    with pytest.raises(ConfigError, match="lacks columns"):
        read_log(bad)
    r = CliRunner().invoke(main, ["identify", str(tmp_path / "missing.csv")])
    assert r.exit_code == 2
    t = np.arange(100) * 1e-3
    with pytest.raises(ConfigError, match="does not excite"):
        identify(t, np.zeros((100, 6)), np.zeros((100, 4)))
