import numpy as np
import pytest

from omnihinf import PRESETS, HInfController, HInfWeights, OmniModel
from omnihinf.control.tuning import TuningWarning, closed_loop_poles, target_bandwidth, tune
from omnihinf.model.linearisation import linearise
from omnihinf.riccati import rho_min


@pytest.mark.parametrize("name", list(PRESETS))
def test_fastest_pole_at_target_for_every_preset(name):
    p = PRESETS[name]
    w = tune(p, 1e-3)
    A, B = linearise(OmniModel(p), np.zeros(6), np.zeros(4))
    lam = closed_loop_poles(A, B, w.Q, w.r, w.rho)
    assert np.all(lam.real < 0)
    assert np.abs(lam).max() == pytest.approx(target_bandwidth(1e-3), rel=2e-3)
    assert w.rho == pytest.approx(2 * w.rho_min)


def test_bandwidth_follows_dt():
    assert target_bandwidth(1e-3) == 60.0
    assert target_bandwidth(0.01) == pytest.approx(6.0)
    p = PRESETS["default"]
    w = tune(p, 0.01)
    A, B = linearise(OmniModel(p), np.zeros(6), np.zeros(4))
    assert np.abs(closed_loop_poles(A, B, w.Q, w.r, w.rho)).max() * 0.01 < 0.07


def test_warns_when_user_gain_too_fast_for_dt():
    p = PRESETS["default"]
    w = tune(p, 1e-3)
    A, B = linearise(OmniModel(p), np.zeros(6), np.zeros(4))
    Q = w.Q * 1e4
    fast = HInfWeights(Q, w.r, 2 * rho_min(A, B, Q, w.r))
    with pytest.warns(TuningWarning, match="too fast"):
        HInfController(OmniModel(p), dt=0.01, weights=fast)
