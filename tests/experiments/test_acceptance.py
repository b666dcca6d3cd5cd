"""Issue-2 acceptance: the faithful law on the six built-in paths, full length.

State feedback, no noise, default parameters and tuning.
"""

import json
from pathlib import Path

import numpy as np
import pytest

from omnihinf import PATHS, PRESETS, CSVPath, RunConfig, run
from omnihinf.sim.metrics import compute_metrics

_GOLDEN = json.loads((Path(__file__).parents[1] / "golden" / "acceptance.json").read_text())


def _matches_golden(law: str, name: str, m: dict) -> None:
    """The run equals ``tests/golden/acceptance.json`` to 1e-6 relative (regenerate with
    ``python tests/golden/update.py --only acceptance``)."""
    want = _GOLDEN[law][name]
    got = [m["rmse"][f"x{i}"] for i in range(1, 7)]
    assert got == pytest.approx(want["rmse"], rel=1e-6, abs=1e-15)
    for k in ("rmse_pos", "rmse_heading", "max_position_error", "energy", "peak_torque_cmd"):
        assert m[k] == pytest.approx(want[k], rel=1e-6), k


@pytest.mark.slow
@pytest.mark.parametrize("name", list(PATHS))
def test_faithful_law_tracks_builtin_paths(name):
    m = compute_metrics(run(RunConfig(path=name)))
    assert m["rmse"]["x1"] <= 1e-3 and m["rmse"]["x3"] <= 1e-3
    assert m["rmse"]["x5"] <= 1e-3
    assert m["peak_torque_cmd"] <= m["u_max"]
    _matches_golden("faithful", name, m)


@pytest.mark.slow
@pytest.mark.parametrize("name", list(PATHS))
def test_feedforward_tracks_to_1e4(name):
    m = compute_metrics(run(RunConfig(path=name, feedforward=True)))
    assert m["rmse"]["x1"] <= 1e-4 and m["rmse"]["x3"] <= 1e-4
    assert m["peak_torque_cmd"] <= m["u_max"]
    _matches_golden("feedforward", name, m)


def random_smooth_path(seed: int, duration: float = 12.0) -> CSVPath:
    """A seeded smooth path of similar speed, never seen by the tuning."""
    rng = np.random.default_rng(seed)
    t = np.linspace(0, duration, 61)
    ramp = np.clip(t / 3.0, 0, 1) ** 3
    coords = []
    for scale in (0.6, 0.6, 0.8):
        w = rng.uniform(0.2, 0.5, size=2)
        ph = rng.uniform(0, 2 * np.pi, size=2)
        c = sum(scale * np.sin(wk * t + pk) - scale * np.sin(pk) for wk, pk in zip(w, ph))
        coords.append(c * ramp)
    return CSVPath(t, *coords, name=f"random{seed}")


@pytest.mark.slow
@pytest.mark.parametrize("robot", ["light", "heavy"])
@pytest.mark.parametrize("seed", [11, 12])
def test_other_robots_and_user_paths_without_retuning(robot, seed):
    ref = random_smooth_path(seed)
    m = compute_metrics(run(RunConfig(path="user", params=PRESETS[robot]), reference=ref))
    assert m["rmse"]["x1"] <= 1e-3 and m["rmse"]["x3"] <= 1e-3 and m["rmse"]["x5"] <= 1e-3
    assert m["peak_torque_cmd"] <= m["u_max"]
