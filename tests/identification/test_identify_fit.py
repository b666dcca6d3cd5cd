"""Output-error identification on logs of the project's plants (robots other than the default).

The logs are closed-loop runs along an excitation reference (``excite``) with the
pose measured with 1 mm / 1 mrad noise and the applied torques; only ``r, d, I`` (and
``u_max``) are given. The full targets (40 s at 500 Hz) are the ``slow`` tests.
"""

import numpy as np
import pytest

from omnihinf.identification import PoseLog, check_log, excitation_reference, fit, validate
from omnihinf.identification.shooting import Windows, params_row
from omnihinf.model.params import PRESETS, RobotParams
from omnihinf.sim.experiment import RunConfig, run
from omnihinf.sim.metrics import compute_metrics

# the fits integrate in the compiled core (the NumPy path is much slower; checked below)
pytestmark = pytest.mark.core

KNOWN = ("r", "d", "I", "u_max")
VISCOUS, COULOMB = ("Bv", "Bvn", "Bw"), ("Cv", "Cvn", "Cw")


def drawn_robot(seed: int) -> RobotParams:
    """A robot drawn across the range between the light and the heavy preset."""
    rng = np.random.default_rng(seed)
    lo, hi = PRESETS["light"].as_dict(), PRESETS["heavy"].as_dict()
    return RobotParams(**{k: float(np.exp(rng.uniform(np.log(lo[k]), np.log(hi[k])))) for k in lo})


def make_log(true, tmp_path, duration=40.0, dt=2e-3, seed=0, noise=1e-3, path=None, ex_seed=1):
    """Closed-loop log on ``true`` (pose + noise, applied torques) and its reference file."""
    if path is None:
        path = str(tmp_path / f"excite{ex_seed}.csv")
        excitation_reference(true, duration=duration, seed=ex_seed).to_csv(path)
    res = run(RunConfig(path=path, params=true, dt=dt, duration=duration))
    rng = np.random.default_rng(seed)
    pose = res.x[:, [0, 2, 4]] + rng.normal(0.0, noise, (res.t.size, 3))
    return check_log(PoseLog(res.t, pose, res.u, None, f"sim{seed}"))


def known_of(true):
    return {k: getattr(true, k) for k in KNOWN}


def assert_targets(f, true, mj=0.02, viscous=0.10, coulomb=0.15):
    for keys, tol in ((("M", "J"), mj), (VISCOUS, viscous), (COULOMB, coulomb)):
        for k in keys:
            assert f.excited[k], k
            assert f.params.as_dict()[k] == pytest.approx(getattr(true, k), rel=tol), k


def test_short_log_of_a_drawn_robot(tmp_path):
    true = drawn_robot(3)
    log = make_log(true, tmp_path, duration=12.0, dt=4e-3)
    f = fit([log], known_of(true))
    assert_targets(f, true)
    assert np.all(f.sigma < 1.3e-3)  # residual at the noise level
    assert f.to_toml().count("M =") == 1
    back = RobotParams.from_toml(_write(tmp_path / "fit.toml", f.to_toml()))
    assert back == f.params


def _write(path, text):
    path.write_text(text)
    return path


def test_unexcited_parameters_are_reported_and_keep_nominal(tmp_path):
    true = PRESETS["heavy"]
    t = np.arange(0, 8.0, 0.01)
    ref = tmp_path / "line.csv"  # translation only: the heading stays at 0
    xs = 0.5 * np.sin(2 * np.pi * t / 4.0) * np.minimum(1, t / 2)
    ys = 0.4 * np.sin(2 * np.pi * t / 2.7) * np.minimum(1, t / 2)
    rows = "\n".join(f"{a:.3f},{b:.6f},{c:.6f},0" for a, b, c in zip(t, xs, ys, strict=True))
    ref.write_text("t,x,y,theta\n" + rows + "\n")
    log = make_log(true, tmp_path, duration=8.0, dt=4e-3, path=str(ref))
    nominal = RobotParams()
    f = fit([log], known_of(true), nominal)
    assert not f.excited["Cw"]
    assert f.params.Cw == nominal.Cw
    assert "not excited" in f.to_toml()
    assert "Cw" in f.summary()["not_excited"]
    assert f.excited["M"] and f.params.M == pytest.approx(true.M, rel=0.02)


def test_validation_prefers_the_fitted_model(tmp_path):
    true = PRESETS["light"]
    log = make_log(true, tmp_path, duration=10.0, dt=4e-3)
    held = make_log(true, tmp_path, duration=6.0, dt=4e-3, seed=5, path="path2")
    f = fit([log], known_of(true))
    v_fit = validate(f.params, [held])
    v_nom = validate(RobotParams(**{**RobotParams().as_dict(), **known_of(true)}), [held])
    assert np.all(v_fit.open_loop_rms < 0.2 * v_nom.open_loop_rms)
    assert np.all(v_fit.one_step_rms < 2e-3)


def test_numpy_and_core_predictions_agree(tmp_path, monkeypatch):
    from omnihinf import core

    if not core.HAVE_CORE:
        pytest.skip("the compiled core is disabled here")
    true = PRESETS["light"]
    log = make_log(true, tmp_path, duration=3.0, dt=4e-3, path="path1")
    win = Windows([log], 1.0, "rigid", 0.0, 100.0)
    rows = params_row(true)[None]
    a = win.predict(rows, win.x0[None])
    monkeypatch.setattr(core, "HAVE_CORE", False)
    b = win.predict(rows, win.x0[None])
    assert np.max(np.abs(a - b)) < 1e-9


@pytest.mark.slow
@pytest.mark.parametrize("robot", ["heavy", "light", "drawn"])
def test_targets_on_40s_500hz_logs(robot, tmp_path):
    true = drawn_robot(11) if robot == "drawn" else PRESETS[robot]
    log = make_log(true, tmp_path)
    f = fit([log], known_of(true))
    assert_targets(f, true)
    if robot != "drawn":
        return
    # a controller built on the fitted robot tracks the true robot like one built on it
    rmse = {}
    for name, ctrl in (("fitted", f.params), ("true", true)):
        res = run(RunConfig(path="path3", params=ctrl, plant_params=true, dt=2e-3))
        rmse[name] = compute_metrics(res)["rmse_pos"]
    assert rmse["fitted"] <= 1.2 * rmse["true"]
