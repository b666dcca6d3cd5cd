"""The sampled-data design with latency: simulate, the compiled loop, batch, sweeps, export."""

import numpy as np
import pytest

from omnihinf import core as _c
from omnihinf.control import HInfController
from omnihinf.control.tuning import tune
from omnihinf.estimation.filters import make_estimator
from omnihinf.model.equations import OmniModel
from omnihinf.sim.experiment import RunConfig, build, build_estimator
from omnihinf.sim.latency import LatencyConfig
from omnihinf.sim.simulate import simulate

DT = 0.01
needs_core = pytest.mark.skipif(not _c.HAVE_CORE, reason="needs the compiled core")
LAT = LatencyConfig(
    measurement_delay=0.0137, actuator_lag=0.005, actuator_delay=0.003, jitter=0.001
)


def _run(lat, design, loop="auto", duration=4.0):
    cfg = RunConfig(path="path3", dt=DT, estimator="hinf", duration=duration, design=design)
    ref, ctrl, plant = build(cfg)
    sensor, est = build_estimator(cfg)
    res = simulate(
        ref,
        ctrl,
        plant,
        dt=DT,
        duration=duration,
        sensor=sensor,
        estimator=est,
        actuator_limit=cfg.params.u_max,
        latency=lat,
        loop=loop,
    )
    return res, ctrl


@pytest.mark.core
@needs_core
@pytest.mark.parametrize("lat", [None, LAT])
def test_discrete_design_compiled_loop_equals_python_loop(lat):
    a, ca = _run(lat, "discrete", loop="python")
    b, cb = _run(lat, "discrete", loop="auto")
    assert ca.design == cb.design == "discrete"
    assert b.info["loop"] == "compiled" and a.info["loop"] == "python"
    assert np.abs(a.x - b.x).max() < 1e-9
    assert np.abs(a.u - b.u).max() < 1e-9
    c, _ = _run(lat, "continuous", loop="auto")
    assert np.abs(c.u - b.u).max() > 1e-6  # the designs differ: the loop ran the discrete one


@pytest.mark.core
@needs_core
@pytest.mark.parametrize("design", ["discrete", "continuous"])
def test_batch_runs_the_design_of_its_weights(design):
    from omnihinf.sim.batch import simulate_batch
    from omnihinf.sim.plants import AnalyticPlant
    from omnihinf.sim.references import get_reference
    from omnihinf.sim.sensors import Sensor

    ref, m = get_reference("path2"), OmniModel()
    w = tune(m.params, DT, m.form, design=design)
    assert w.design == design
    kw = dict(n=2, dt=DT, duration=3.0, estimator="hinf", latency=LAT, seeds=[4, 5])
    b = simulate_batch(ref, m, m, weights=w, **kw)
    b2 = simulate_batch(ref, m, m, design=design, **kw)  # the default tuning of the design
    assert np.array_equal(b.x, b2.x)
    for i in range(2):
        r = simulate(
            ref,
            HInfController(m, DT, weights=w),
            AnalyticPlant(m),
            DT,
            3.0,
            sensor=Sensor(0.002, 0.002, seed=1000 + i),
            estimator=make_estimator("hinf", m, DT),
            actuator_limit=False,
            seed=4 + i,
            latency=LAT,
            loop="python",
        )
        assert np.abs(r.x - b.x[i]).max() < 1e-9


CC = __import__("shutil").which("gcc") or __import__("shutil").which("cc")


@pytest.mark.core
@needs_core
@pytest.mark.skipif(CC is None, reason="no C compiler (gcc/cc) on PATH")
def test_exported_discrete_design_with_late_measurements_equals_simulate(tmp_path):
    """The generated folder (dt 0.01, discrete design) run as its README says, fed the
    measurements of a simulated late robot, commands the torques of ``simulate``."""
    import ctypes
    import subprocess

    from omnihinf.codegen import LIBRARY_SOURCES, generate

    lat = LatencyConfig(measurement_delay=0.0137, actuator_lag=0.005, actuator_delay=0.003)
    res, _ = _run(lat, "discrete", loop="python", duration=1.5)
    generate(tmp_path, dt=DT, design="discrete")
    lib = tmp_path / "libdd.so"
    subprocess.run(
        [CC, "-std=c99", "-O2", "-Wall", "-Wextra", "-Werror", "-pedantic", "-fPIC", "-shared"]
        + ["-o", str(lib), *LIBRARY_SOURCES, "-lm"],
        cwd=tmp_path,
        check=True,
        capture_output=True,
    )
    dll = ctypes.CDLL(str(lib))
    vp, real = ctypes.c_void_p, ctypes.c_double
    for name in ("ctrl", "filter", "late"):
        getattr(dll, f"omnihinf_{name}_size").restype = ctypes.c_size_t
    dll.omnihinf_actuator_init.argtypes = [vp, real, real]
    dll.omnihinf_actuator_command.argtypes = [vp, real, vp, vp]
    dll.omnihinf_late_update.argtypes = [vp, vp, vp, real]
    dll.omnihinf_predict_ahead.argtypes = [vp, vp, vp, vp, real, real, vp]
    dll.omnihinf_ctrl_init.argtypes = [vp]
    for name in ("filter_init", "filter_state", "late_init"):
        getattr(dll, f"omnihinf_{name}").argtypes = [vp, vp]
    dll.omnihinf_late_predict.argtypes = [vp, vp, vp]
    dll.omnihinf_ctrl_step.argtypes = [vp, vp, vp, vp]
    buf = {
        n: ctypes.create_string_buffer(getattr(dll, f"omnihinf_{n}_size")())
        for n in ("ctrl", "filter", "late")
    }
    drive, work = ctypes.create_string_buffer(1 << 16), ctypes.create_string_buffer(1 << 16)
    ctrl, filt, hist = buf["ctrl"], buf["filter"], buf["late"]
    x0 = np.ascontiguousarray(res.x[0])
    assert dll.omnihinf_ctrl_init(ctrl) == 0
    assert dll.omnihinf_filter_init(filt, x0.ctypes.data) == 0
    assert dll.omnihinf_late_init(hist, filt) == 0
    assert dll.omnihinf_actuator_init(drive, lat.assumed_delay, lat.assumed_lag) == 0
    from omnihinf.sim.references import get_reference

    x_ref_c, _ = get_reference("path3").sample(res.t + lat.horizon)
    x_hat, x_ahead, u, mean = (np.zeros(n) for n in (6, 6, 4, 4))
    for k, t in enumerate(res.t):
        y = np.ascontiguousarray(res.y[k])
        dll.omnihinf_late_update(hist, filt, y.ctypes.data, lat.age)
        dll.omnihinf_filter_state(filt, x_hat.ctypes.data)
        assert x_hat == pytest.approx(res.x_hat[k], abs=1e-9)
        assert (
            dll.omnihinf_predict_ahead(
                ctrl, drive, work, x_hat.ctypes.data, t, lat.horizon, x_ahead.ctypes.data
            )
            == 0
        )
        xr = np.ascontiguousarray(x_ref_c[k])
        assert dll.omnihinf_ctrl_step(ctrl, x_ahead.ctypes.data, xr.ctypes.data, u.ctypes.data) >= 0
        assert u == pytest.approx(res.u_cmd[k], abs=1e-9)
        assert dll.omnihinf_actuator_command(drive, t, u.ctypes.data, mean.ctypes.data) == 0
        assert dll.omnihinf_late_predict(hist, filt, mean.ctypes.data) == 0


# ------------------------------------------------------------------ sweeps
def test_sweep_weights_carry_the_design_and_its_rho_min():
    from omnihinf.experiments.points import Point, weights_for
    from omnihinf.model.params import RobotParams

    p, q = RobotParams(), Point(rate=100, q_scale=2.0)
    for design in ("continuous", "discrete"):
        base = tune(p, DT, design=design)
        w = weights_for(Point(rate=100), p, DT, design)
        assert w.design == design and w.rho_min == base.rho_min and w.rho == 2 * base.rho_min
        w2 = weights_for(q, p, DT, design)
        assert w2.design == design and np.allclose(w2.Q, 2 * base.Q)
    assert weights_for(Point(), p, 1e-3).design == "continuous"  # the default is unchanged
    a, b = weights_for(q, p, DT, "continuous"), weights_for(q, p, DT, "discrete")
    assert a.rho_min != b.rho_min


@pytest.mark.core
@needs_core
def test_sweep_chunk_runs_the_discrete_design_in_the_batch():
    from omnihinf.experiments.points import Chunk, Point, run_chunk

    p = Point(rate=100, measurement_delay=0.0123, actuator_lag=0.005, spread=0.1)
    dis = Chunk(0, p, 0, 2, 0, p.dt(1e-3), 2.0, design="discrete")
    fast, slow = run_chunk(dis), run_chunk(dis, engine="loop")
    assert fast["rmse_pos"] == pytest.approx(slow["rmse_pos"], rel=1e-9)
    cont = run_chunk(Chunk(0, p, 0, 2, 0, p.dt(1e-3), 2.0))
    assert cont["rmse_pos"] != pytest.approx(fast["rmse_pos"], rel=1e-3)
    assert fast["rho"][0] != cont["rho"][0]


@pytest.mark.core
@needs_core
def test_sweep_plant_params_move_the_plants_not_the_controller():
    from omnihinf.experiments.points import Chunk, Point, run_chunk
    from omnihinf.model.params import PRESETS, RobotParams

    p = Point(rate=100, spread=0.0)
    a = run_chunk(Chunk(0, p, 0, 1, 0, DT, 1.0))
    b = run_chunk(Chunk(0, p, 0, 1, 0, DT, 1.0, plant_params=PRESETS["heavy"]))
    assert b["M"][0] == pytest.approx(PRESETS["heavy"].M) and a["M"][0] == RobotParams().M
    assert b["rho"] == a["rho"]  # the controller keeps the nominal robot's tuning
    assert b["rmse_x1"] != a["rmse_x1"]


@pytest.mark.dist
def test_sweep_cli_design_and_plant_params_are_settings_and_resume_keys(tmp_path):
    from click.testing import CliRunner

    from omnihinf.cli import main

    plant = tmp_path / "plant.toml"
    plant.write_text("M = 12.0\n")
    out = tmp_path / "s"
    base = ["sweep", "--grid", "rate=100", "--robots", "1", "--chunk", "1", "--spread", "0"]
    base += ["--duration", "0.5", "--out", str(out), "--no-plots"]
    r = CliRunner().invoke(main, [*base, "--design", "discrete", "--plant-params", str(plant)])
    assert r.exit_code == 0, r.output
    s = __import__("json").loads((out / "settings.json").read_text())
    assert s["design"] == "discrete" and s["plant_params"]["M"] == 12.0
    import pandas as pd

    (part,) = sorted((out / "dataset").glob("part-*.parquet"))
    assert pd.read_parquet(part)["M"].iloc[0] == 12.0
    r = CliRunner().invoke(main, base)  # the same folder with the continuous law: refused
    assert r.exit_code == 2 and "other settings" in r.output
    plain = tmp_path / "p"
    r = CliRunner().invoke(main, [*base[:-3], "--out", str(plain), "--no-plots"])
    assert r.exit_code == 0, r.output
    s = __import__("json").loads((plain / "settings.json").read_text())
    assert "design" not in s and "plant_params" not in s  # a default study's keys as before


@pytest.mark.gym
def test_gym_policy_with_the_discrete_design_and_latency_reproduces_simulate():
    """The env's late plant under HInfPolicy(design="discrete") is simulate's (a late
    measurement only: the env predicts no state ahead for its agent)."""
    gymnasium = pytest.importorskip("gymnasium")
    import omnihinf.gym as og
    from omnihinf.sim.experiment import run

    lat = LatencyConfig(measurement_delay=0.0137, jitter=0.001)

    env = gymnasium.make(
        og.ENV_ID, path="path2", dt=DT, duration=2.0, estimator="hinf", latency=lat
    )
    policy = og.HInfPolicy(env, design="discrete")
    obs, _ = env.reset(seed=5)
    xs, trunc = [env.unwrapped.x.copy()], False
    while not trunc:
        obs, _, term, trunc, _ = env.step(policy(obs))
        assert not term
        xs.append(env.unwrapped.x.copy())
    cfg = RunConfig(
        path="path2", dt=DT, duration=2.0, estimator="hinf", seed=5, latency=lat, design="discrete"
    )
    assert np.abs(np.array(xs[:-1]) - run(cfg).x).max() < 1e-9
