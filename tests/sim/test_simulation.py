import numpy as np
import pytest

from omnihinf import RunConfig, run
from omnihinf.model.equations import OmniModel
from omnihinf.model.params import RobotParams
from omnihinf.sim.metrics import compute_metrics
from omnihinf.sim.plants import integrate


@pytest.fixture(scope="module")
def short_run():
    return run(RunConfig(path="path3", duration=1.5))


def test_tracks_short_run(short_run):
    m = compute_metrics(short_run)
    assert m["rmse_pos"] < 1e-3 and m["rmse_heading"] < 1e-3
    assert m["peak_torque_cmd"] <= RobotParams().u_max


def test_log_is_consistent_with_the_model(short_run):
    """Integrating the plant from each logged state with the logged input over one
    period reproduces the next logged state: exactly with the plant's own integrator
    (RK4, 4 substeps), and to 1e-8 with 16x finer steps wherever no Coulomb term
    switches sign inside the period (at a switch, fixed-step RK4 is first order)."""
    res = short_run
    m = OmniModel()
    v, vn = m.body_velocities(res.x)
    w = res.x[:, 5]
    # a sign switch is impossible inside the period when |velocity| stays above what one
    # period of acceleration (< 2 m/s^2 here) can change
    away = (np.abs(v) > 5e-3) & (np.abs(vn) > 5e-3) & (np.abs(w) > 5e-3)
    smooth = away[:-1] & away[1:]
    idx = np.linspace(0, len(res.t) - 2, 60).astype(int)
    checked = 0
    for k in idx:
        x_same = integrate(m, res.x[k], res.u[k], res.dt, substeps=4)
        np.testing.assert_allclose(x_same, res.x[k + 1], rtol=0, atol=1e-12)
        if smooth[k]:
            x_fine = integrate(m, res.x[k], res.u[k], res.dt, substeps=64)
            np.testing.assert_allclose(x_fine, res.x[k + 1], rtol=0, atol=1e-8)
            checked += 1
    assert checked > 20


def test_same_seed_same_numbers_with_disturbance():
    from omnihinf.sim.experiment import build
    from omnihinf.sim.simulate import simulate

    cfg = RunConfig(path="path1", duration=0.3)
    out = []
    for _ in range(2):
        ref, c, p = build(cfg)
        out.append(simulate(ref, c, p, duration=0.3, disturbance_std=[1.0, 1.0, 0.1], seed=7))
    np.testing.assert_array_equal(out[0].x, out[1].x)
    ref, c, p = build(cfg)
    other = simulate(ref, c, p, duration=0.3, disturbance_std=[1.0, 1.0, 0.1], seed=8)
    assert not np.array_equal(other.x, out[0].x)


def test_csv_header_and_rows(short_run, tmp_path):
    f = tmp_path / "trajectory.csv"
    short_run.to_csv(f)
    lines = f.read_text().splitlines()
    assert lines[0] == (
        "t,x1,x2,x3,x4,x5,x6,xd1,xd2,xd3,xd4,xd5,xd6,"
        "xhat1,xhat2,xhat3,xhat4,xhat5,xhat6,u1,u2,u3,u4"
    )
    assert len(lines) == len(short_run.t) + 1
    row = np.array(lines[10].split(","), dtype=float)
    # 9 significant digits (omnihinf.sim.trajio): relative rounding <= 5e-9
    np.testing.assert_allclose(row[1:7], short_run.x[9], rtol=5e-9, atol=0)


def test_paper_model_on_rigid_plant_still_tracks():
    m = compute_metrics(run(RunConfig(path="path3", duration=1.5, model="paper")))
    assert m["rmse_pos"] < 1e-3
