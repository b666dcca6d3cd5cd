"""The MuJoCo plant: model build, wheel signs, ripple, friction map, a short closed loop."""

import numpy as np
import pytest

from omnihinf.model.params import RobotParams

pytestmark = pytest.mark.mujoco


@pytest.fixture(scope="module")
def plant():
    from omnihinf.mujoco.plant import MujocoPlant

    return MujocoPlant()


def test_model_builds_with_effective_inertias(plant):
    from omnihinf.mujoco.mjcf import _effective_inertias

    m = plant.model
    assert m.nu == 4 and m.nbody == 1 + 1 + 4 * (2 + plant.opts.n_rollers)
    assert np.allclose(m.actuator_gear[:, 0], plant.params.I)
    assert np.allclose(m.actuator_ctrlrange, [[-0.15, 0.15]] * 4)
    M_eff, J_eff = _effective_inertias(m, plant.data, plant.params, plant.opts, plant.ids)
    assert M_eff == pytest.approx(plant.params.M, rel=1e-9)
    assert J_eff == pytest.approx(plant.params.J, rel=1e-9)
    x = plant.reset(np.zeros(6))
    assert np.allclose(x, 0.0)
    assert plant.normal_loads() == pytest.approx([plant.params.M * 9.81 / 4] * 4, rel=0.03)


@pytest.mark.parametrize("wheel, axis, sign", [(0, 3, 1), (1, 1, -1), (2, 3, -1), (3, 1, 1)])
def test_wheel_signs_match_model(plant, wheel, axis, sign):
    """Wheel 1 pushes +y, 2 -x, 3 -y, 4 +x (at theta = 0), all four counter-clockwise."""
    u = np.zeros(4)
    u[wheel] = 0.03
    plant.reset(np.zeros(6))
    for _ in range(50):
        x = plant.advance(u, 1e-3)
    assert sign * x[axis] > 0.01
    assert x[5] > 0.05
    other = 1 if axis == 3 else 3
    assert abs(x[other]) < 0.2 * abs(x[axis])


def test_pair_and_spin_match_rigid_model(plant):
    from omnihinf.model.equations import OmniModel
    from omnihinf.mujoco.validation import Scenario, run_open_loop
    from omnihinf.sim.plants import AnalyticPlant

    rigid = AnalyticPlant(OmniModel(plant.params, "rigid"))
    for u, j in (((0.0, -0.005, 0.0, 0.005), 1), ((0.005, 0.005, 0.005, 0.005), 5)):
        sc = Scenario("s", u, duration=0.5)
        xm, xr = run_open_loop(plant, sc)[-1], run_open_loop(rigid, sc)[-1]
        assert xm[j] == pytest.approx(xr[j], rel=0.08)


def test_ripple_bound():
    from omnihinf.mujoco.plant import MujocoOptions, measure_ripple, predicted_ripple

    p = RobotParams()
    rep = measure_ripple(p, duration=0.4)
    assert rep.geometric == pytest.approx(predicted_ripple(p, MujocoOptions()), rel=1e-3)
    assert rep.geometric < 0.005 * p.r
    assert rep.rolling < 0.01 * p.r
    assert rep.rolling_mean == pytest.approx(p.r, rel=0.01)


def test_friction_map_reproduces_viscous_coefficients():
    from omnihinf.mujoco.plant import MujocoOptions, friction_map

    for p in (RobotParams(), RobotParams(Bw=0.05, Cw=0.1)):
        o = MujocoOptions()
        rho = o.roller_ratio * p.r
        fm = friction_map(p, o)
        wd, rd = fm.wheel_damping, fm.roller_damping
        assert 2 * wd[1] / p.r**2 + 2 * rd[0] / rho**2 == pytest.approx(p.Bv)
        assert 2 * wd[0] / p.r**2 + 2 * rd[1] / rho**2 == pytest.approx(p.Bvn)
        assert 2 * p.d**2 * (wd[0] + wd[1]) / p.r**2 + fm.yaw_damping == pytest.approx(p.Bw)
        wf, rf = fm.wheel_frictionloss, fm.roller_frictionloss
        assert 2 * wf[1] / p.r + 2 * rf[0] / rho == pytest.approx(p.Cv)
        assert 2 * p.d * (wf[0] + wf[1]) / p.r + fm.yaw_frictionloss == pytest.approx(p.Cw)


def test_short_closed_loop_with_mujoco_plant():
    from omnihinf.sim.experiment import RunConfig, run
    from omnihinf.sim.metrics import compute_metrics

    res = run(RunConfig(path="path1", plant="mujoco", duration=1.0))
    m = compute_metrics(res)
    assert res.info["plant"] == "mujoco"
    assert m["rmse_pos"] < 5e-3 and m["rmse_heading"] < 5e-3


def test_cli_accepts_plant_mujoco():
    from click.testing import CliRunner

    from omnihinf.cli import main

    r = CliRunner().invoke(
        main, ["simulate", "--path", "path3", "--plant", "mujoco", "--duration", "0.3"]
    )
    assert r.exit_code == 0, r.output
