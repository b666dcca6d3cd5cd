"""``SimResult`` unpacks and converts like python-control's ``TimeResponseData``."""

import sys

import numpy as np
import pytest

from omnihinf import RunConfig, run
from omnihinf.errors import DependencyNotInstalled


@pytest.fixture(scope="module")
def result():
    return run(RunConfig(path="path1", duration=0.05, estimator="hinf"))


def test_unpacks_into_time_states_torques(result):
    t, x, u = result
    assert t is result.t and x is result.x and u is result.u
    assert t.shape == (50,) and x.shape == (50, 6) and u.shape == (50, 4)


def test_to_pandas_holds_every_signal(result):
    pytest.importorskip("pandas")
    df = result.to_pandas()
    assert len(df) == len(result.t)
    assert list(df.columns[: len(result.HEADER)]) == result.HEADER
    np.testing.assert_array_equal(df["t"].to_numpy(), result.t)
    np.testing.assert_array_equal(df[[f"x{i}" for i in range(1, 7)]].to_numpy(), result.x)
    np.testing.assert_array_equal(df[[f"u{i}" for i in range(1, 5)]].to_numpy(), result.u)
    np.testing.assert_array_equal(df[[f"ucmd{i}" for i in range(1, 5)]].to_numpy(), result.u_cmd)
    np.testing.assert_array_equal(df[[f"y{i}" for i in range(1, 4)]].to_numpy(), result.y)
    np.testing.assert_array_equal(df[[f"dxd{i}" for i in range(1, 7)]].to_numpy(), result.dx_ref)
    np.testing.assert_array_equal(df["step_time"].to_numpy(), result.step_time)
    np.testing.assert_array_equal(df.iloc[:, : len(result.HEADER)].to_numpy(), result.table())


def test_to_pandas_without_pandas_names_the_extra(result, monkeypatch):
    monkeypatch.setitem(sys.modules, "pandas", None)  # import pandas now raises ImportError
    with pytest.raises(DependencyNotInstalled, match=r"pandas.*omnihinf\[dist\]"):
        result.to_pandas()
