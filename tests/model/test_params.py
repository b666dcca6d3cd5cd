import math

import pytest

from omnihinf import PRESETS, ConfigError, RobotParams


def test_defaults_valid_and_frozen():
    p = RobotParams()
    assert p.M > 0 and p.u_max > 0
    with pytest.raises(AttributeError):
        p.M = 3.0


@pytest.mark.parametrize("field", ["M", "J", "r", "d", "I", "u_max"])
@pytest.mark.parametrize("bad", [0.0, -1.0, math.nan, math.inf])
def test_strict_fields_reject_nonpositive_and_nonfinite(field, bad):
    with pytest.raises(ConfigError, match=field):
        RobotParams(**{field: bad})


def test_friction_may_be_zero_not_negative():
    RobotParams(Bv=0.0, Cw=0.0)
    with pytest.raises(ConfigError, match="Bv"):
        RobotParams(Bv=-0.1)


def test_toml_missing_keys_keep_defaults(tmp_path):
    f = tmp_path / "robot.toml"
    f.write_text("M = 12.5\nCw = 0.5\n")
    p = RobotParams.from_toml(f)
    assert p.M == 12.5 and p.Cw == 0.5 and p.J == RobotParams().J


def test_toml_robot_table(tmp_path):
    f = tmp_path / "robot.toml"
    f.write_text("[robot]\nI = 15\n")
    assert RobotParams.from_toml(f).I == 15.0


def test_toml_unknown_key_suggests_nearest(tmp_path):
    f = tmp_path / "robot.toml"
    f.write_text("Bvv = 1.0\n")
    with pytest.raises(ConfigError, match="unknown parameter 'Bvv'.*did you mean 'Bv"):
        RobotParams.from_toml(f)


def test_toml_non_numeric_value(tmp_path):
    f = tmp_path / "robot.toml"
    f.write_text('M = "heavy"\n')
    with pytest.raises(ConfigError, match="'M' must be a number"):
        RobotParams.from_toml(f)


def test_presets_and_scaled():
    assert PRESETS["light"].M == 2.5 and PRESETS["light"].I == 10.0
    p = RobotParams().scaled(Bw=1.6)
    assert p.Bw == pytest.approx(1.6 * RobotParams().Bw)
