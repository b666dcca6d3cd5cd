import json

import pytest
from click.testing import CliRunner

from omnihinf.cli import main


@pytest.fixture
def runner():
    return CliRunner()


def test_simulate_writes_contract_files(runner, tmp_path):
    out = tmp_path / "o"
    r = runner.invoke(
        main, ["simulate", "--path", "path1", "--duration", "0.5", "--out", str(out), "--plot"]
    )
    assert r.exit_code == 0, r.output
    m = json.loads((out / "metrics.json").read_text())
    assert set(m["rmse"]) == {f"x{i}" for i in range(1, 7)}
    for k in ("energy", "peak_torque"):
        assert isinstance(m[k], float)
    assert {"median", "p95"} <= set(m["step_time_us"])
    header = (out / "trajectory.csv").read_text().splitlines()[0]
    assert header.startswith("t,x1,") and header.endswith("u1,u2,u3,u4")
    assert (out / "path1_xy.png").stat().st_size > 1000


@pytest.mark.parametrize(
    "args, match",
    [
        (["--path", "nope"], "unknown path"),
        (["--path", "path1", "--dt", "0"], "--dt"),
        (["--path", "path1", "--dt", "-1"], "--dt"),
        (["--path", "path1", "--dt", "50"], "--dt"),
        (["--path", "path1", "--params", "missing.toml"], "not found"),
    ],
)
def test_bad_input_exit_code_2(runner, args, match):
    r = runner.invoke(main, ["simulate", *args])
    assert r.exit_code == 2
    assert match in r.output
    assert "Traceback" not in r.output


def test_bad_toml_key(runner, tmp_path):
    f = tmp_path / "r.toml"
    f.write_text("mass = 3\n")
    r = runner.invoke(main, ["simulate", "--path", "path1", "--params", str(f)])
    assert r.exit_code == 2 and "unknown parameter 'mass'" in r.output
