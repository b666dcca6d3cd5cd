"""Bad input at every public boundary: one line ``error: ...``, exit code 2, no traceback
Each case names the field and the fix."""

from __future__ import annotations

import numpy as np
import pytest
from click.testing import CliRunner

from omnihinf import RobotParams
from omnihinf.cli import main
from omnihinf.control import HInfController
from omnihinf.control.tuning import HInfWeights, tune, user_weights
from omnihinf.errors import ConfigError
from omnihinf.estimation.filters import HInfKalmanFilter
from omnihinf.model.equations import OmniModel
from omnihinf.sim.faults import FaultConfig, WheelFault


@pytest.fixture
def runner():
    return CliRunner()


def one_line_error(runner, args, match):
    r = runner.invoke(main, args)
    assert r.exit_code == 2, r.output
    assert "Traceback" not in r.output
    lines = [ln for ln in r.output.splitlines() if ln.strip()]
    assert len(lines) == 1, r.output
    assert lines[0].startswith("error: "), r.output
    assert match in lines[0], r.output
    return lines[0]


def sim(*args):
    return ["simulate", "--path", "path1", "--duration", "0.05", *args]


def toml(tmp_path, text, name="robot.toml"):
    f = tmp_path / name
    f.write_text(text)
    return str(f)


# ------------------------------------------------------------------ parameters (TOML)
@pytest.mark.parametrize(
    "value, match",
    [
        ("0", "params.M: must be > 0"),
        ("-1.5", "params.M: must be > 0"),
        ("nan", "params.M: must be finite"),
        ("inf", "params.M: must be finite"),
        ("-inf", "params.M: must be finite"),
    ],
)
def test_toml_bad_mass(runner, tmp_path, value, match):
    one_line_error(runner, sim("--params", toml(tmp_path, f"M = {value}\n")), match)


def test_toml_negative_friction(runner, tmp_path):
    one_line_error(
        runner, sim("--params", toml(tmp_path, "Bw = -0.1\n")), "params.Bw: must be >= 0"
    )


def test_toml_unknown_key_suggests_nearest(runner, tmp_path):
    line = one_line_error(
        runner, sim("--params", toml(tmp_path, "[robot]\nu_mx = 0.2\n")), "unknown parameter 'u_mx'"
    )
    assert "did you mean 'u_max'" in line


def test_toml_non_numeric(runner, tmp_path):
    one_line_error(runner, sim("--params", toml(tmp_path, 'M = "ten"\n')), "'M' must be a number")


def test_toml_invalid_syntax(runner, tmp_path):
    one_line_error(runner, sim("--params", toml(tmp_path, "M = = 3\n")), "not valid TOML")


def test_toml_missing_file(runner):
    one_line_error(runner, sim("--params", "no_such.toml"), "file not found")


# ------------------------------------------------------------------ controller weights
def test_controller_table_unknown_key(runner, tmp_path):
    line = one_line_error(
        runner, sim("--params", toml(tmp_path, "[controller]\nrh = 3\n")), "unknown key 'rh'"
    )
    assert "did you mean 'rho'" in line


def test_Q_not_symmetric(runner, tmp_path):
    rows = [[1.0 if i == j else 0.0 for j in range(6)] for i in range(6)]
    rows[0][1] = 0.5
    text = "[controller]\nQ = " + str(rows) + "\n"
    one_line_error(runner, sim("--params", toml(tmp_path, text)), "Q: must be symmetric")


def test_Q_not_psd(runner, tmp_path):
    Q = np.eye(6)
    Q[0, 1] = Q[1, 0] = 2.0  # eigenvalue -1
    text = "[controller]\nQ = " + str(Q.tolist()) + "\n"
    one_line_error(
        runner, sim("--params", toml(tmp_path, text)), "Q: must be positive semi-definite"
    )


def test_Q_negative_diagonal(runner, tmp_path):
    f = toml(tmp_path, "[controller]\nQ = [1, 1, -1, 1, 1, 1]\n")
    one_line_error(runner, sim("--params", f), "Q: diagonal entries must be >= 0")


def test_Q_wrong_shape(runner, tmp_path):
    one_line_error(
        runner,
        sim("--params", toml(tmp_path, "[controller]\nQ = [1, 1, 1]\n")),
        "Q: expected 6 diagonal values or a 6x6 matrix",
    )


@pytest.mark.parametrize("value", ["0", "-1"])
def test_r_not_positive(runner, tmp_path, value):
    one_line_error(runner, sim("--r-weight", value), "r: must be > 0")
    one_line_error(
        runner, sim("--params", toml(tmp_path, f"[controller]\nr = {value}\n")), "r: must be > 0"
    )


@pytest.mark.parametrize("value", ["0", "-2"])
def test_rho_not_positive(runner, value):
    one_line_error(runner, sim("--rho", value), "rho: must be > 0")


def test_rho_below_minimum_cli(runner, tmp_path):
    rmin = tune(RobotParams(), 1e-3).rho_min
    line = one_line_error(runner, sim("--rho", "0.5"), "rho_min = ")
    assert "below the feasible minimum" in line
    shown = float(line.split("rho_min = ")[1].split()[0])
    assert rmin * (1 - 1e-5) <= shown <= 1.1 * rmin
    one_line_error(runner, sim("--params", toml(tmp_path, "[controller]\nrho = 1.0\n")), "rho_min")


@pytest.mark.filterwarnings("ignore::omnihinf.control.tuning.TuningWarning")
def test_rho_below_minimum_api():
    w = tune(RobotParams(), 1e-3)
    with pytest.raises(ConfigError, match=r"rho: .*rho_min = 1\.2"):
        HInfController(OmniModel(), 1e-3, weights=HInfWeights(w.Q, w.r, 0.9 * w.rho_min))
    # just above the minimum is accepted
    HInfController(OmniModel(), 1e-3, weights=HInfWeights(w.Q, w.r, 2.0 * w.rho_min))


def test_weights_api_errors():
    w = tune(RobotParams(), 1e-3)
    Q = w.Q.copy()
    Q[0, 2] = 1.0
    with pytest.raises(ConfigError, match="Q: must be symmetric"):
        HInfWeights(Q, 1.0, 3.0)
    with pytest.raises(ConfigError, match="r: must be > 0"):
        HInfWeights(w.Q, 0.0, 3.0)
    with pytest.raises(ConfigError, match="rho: must be finite"):
        HInfWeights(w.Q, 1.0, float("nan"))
    with pytest.raises(ConfigError, match="Q: contains NaN"):
        user_weights(RobotParams(), 1e-3, Q=[1, 1, float("nan"), 1, 1, 1])
    with pytest.raises(ConfigError, match="params.J: must be > 0"):
        RobotParams(J=0.0)


# ------------------------------------------------------------------ filter
def test_infeasible_theta_cli(runner):
    line = one_line_error(
        runner, sim("--estimator", "hinf", "--theta", "5"), "--theta: 5 is infeasible"
    )
    assert "theta_max" in line


def test_negative_theta_cli(runner):
    one_line_error(runner, sim("--estimator", "hinf", "--theta", "-0.1"), "--theta: must be >= 0")


def test_infeasible_theta_api_raise_mode():
    from omnihinf.errors import FilterError

    f = HInfKalmanFilter(OmniModel(), 1e-3, theta=5.0, on_infeasible="raise", backend="numpy")
    with pytest.raises(FilterError, match="largest feasible theta"):
        f.update(np.zeros(3))


@pytest.mark.parametrize("noise", ["1,x", "0.1", "-1,0.1", "nan,0.1", "1,2,3"])
def test_noise_malformed(runner, noise):
    one_line_error(runner, sim("--estimator", "hinf", "--noise", noise), "--noise")


def test_noise_without_estimator(runner):
    one_line_error(runner, sim("--noise", "0.001,0.001"), "needs an estimator")


# ------------------------------------------------------------------ paths
@pytest.mark.parametrize(
    "content, match",
    [
        ("t,x,y\n0,0,0\n1,1,0\n2,2,0\n3,3,0\n", "missing column(s) theta"),
        ("t,x,y,theta\n0,0,0,0\n1,nan,0,0\n2,2,0,0\n3,3,0,0\n", "row 3, column 'x'"),
        ("t,x,y,theta\n0,0,0,0\n1,1,0,0\n1,2,0,0\n3,3,0,0\n", "strictly increasing (row 4)"),
        ("t,x,y,theta\n0,0,0,0\n1,1,0,0\n2,2,0,0\n", "need at least 4"),
        ("t,x,y,theta\n0,0,0,0\n1,1,0,0\n2,abc,0,0\n3,3,0,0\n", "row 4, column 'x': 'abc' is not"),
        ("t,x,y,theta\n0,0,0,0\n1,1,0\n2,2,0,0\n3,3,0,0\n", "row 3 has 3 cells"),
        ("", "empty file"),
    ],
)
def test_csv_path(runner, tmp_path, content, match):
    f = tmp_path / "p.csv"
    f.write_text(content)
    one_line_error(runner, ["simulate", "--path", str(f)], match)


def test_unknown_path_lists_valid(runner):
    line = one_line_error(runner, ["simulate", "--path", "path7"], "unknown path 'path7'")
    for name in ("path1", "path6", "setpoint1", "setpoint6"):
        assert name in line


def test_csv_missing_file(runner, tmp_path):
    one_line_error(runner, ["simulate", "--path", str(tmp_path / "none.csv")], "file not found")


@pytest.mark.parametrize(
    "dt, match",
    [
        ("0", "--dt: must be > 0"),
        ("-1e-3", "--dt: must be > 0"),
        ("nan", "--dt: must be > 0"),
        ("25", "--dt: 25 s is not shorter than the run"),
    ],
)
def test_dt(runner, dt, match):
    one_line_error(runner, ["simulate", "--path", "path1", "--dt", dt], match)


def test_dt_longer_than_duration(runner):
    one_line_error(
        runner,
        ["simulate", "--path", "path1", "--duration", "0.01", "--dt", "0.02"],
        "not shorter than the run",
    )


def test_click_parse_errors_are_one_line(runner):
    one_line_error(runner, ["simulate", "--path", "path1", "--model", "nope"], "--model")
    one_line_error(runner, ["simulate", "--path", "path1", "--dt", "fast"], "--dt")
    one_line_error(runner, ["simulate"], "--path")
    one_line_error(runner, ["reproduce", "--jobs", "0"], "--jobs")
    one_line_error(runner, ["compare", "--dt", "0"], "--dt")


# ------------------------------------------------------------------ faults
@pytest.mark.parametrize(
    "args, match",
    [
        (["--estimator", "hinf", "--dropout", "1.5"], "--dropout: must be a fraction in [0, 1)"),
        (["--estimator", "hinf", "--outliers", "-0.1"], "--outliers: must be a fraction"),
        (["--estimator", "hinf", "--nonfinite", "nan"], "--nonfinite: must be finite"),
        (["--estimator", "hinf", "--delay", "-2"], "--delay: must be a whole number"),
        (["--dropout", "0.2"], "need an estimator"),
        (["--jitter", "0.001"], "--jitter: 0.001 s must be below dt / 2"),
        (["--jitter", "-1e-4"], "--jitter: must be >= 0"),
        (["--fault", "wheel5-off@3"], "--fault: 'wheel5-off@3' is not a wheel fault"),
        (["--fault", "wheel3-off@soon"], "--fault: time 'soon'"),
        (["--fault", "wheel3-off@-1"], "--fault time: must be >= 0"),
        (["--fault", "wheel3-off@1", "--fault", "wheel1-off@2"], "at most one wheel"),
        (["--fault-aware"], "needs a wheel fault"),
        (["--riccati-fail", "2"], "--riccati-fail: must be a fraction"),
        (["--saturation", "soft"], "--saturation"),
    ],
)
def test_fault_options(runner, args, match):
    one_line_error(runner, sim(*args), match)


def test_fault_config_api():
    with pytest.raises(ConfigError, match="^faults.dropout: "):
        FaultConfig(dropout=1.0)
    with pytest.raises(ConfigError, match="wheel must be 1, 2, 3 or 4"):
        WheelFault(0, 1.0)
    with pytest.raises(ConfigError, match="gate_alpha"):
        FaultConfig(gate_alpha=0.0)
    with pytest.raises(ConfigError, match="faults: expected a FaultConfig"):
        from omnihinf.sim.experiment import RunConfig

        RunConfig(faults={"dropout": 0.1})
