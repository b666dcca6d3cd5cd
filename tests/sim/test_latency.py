"""Latency: late measurements, drive dead time and lag, jitter, and their compensation."""

import math

import numpy as np
import pytest
from click.testing import CliRunner

from omnihinf import core as _c
from omnihinf.cli import main
from omnihinf.errors import ConfigError
from omnihinf.estimation.filters import ExtendedKalmanFilter, HInfKalmanFilter, make_estimator
from omnihinf.model.equations import OmniModel
from omnihinf.sim.experiment import RunConfig, build, build_estimator, run
from omnihinf.sim.latency import Actuator, LatencyConfig, StateHistory, hermite
from omnihinf.sim.metrics import rmse
from omnihinf.sim.simulate import simulate

DT = 0.01
needs_core = pytest.mark.skipif(not _c.HAVE_CORE, reason="needs the compiled core")
LAT = LatencyConfig(
    measurement_delay=0.0137, actuator_lag=0.005, actuator_delay=0.003, jitter=0.001
)


def _run(lat, loop="auto", path="path3", duration=4.0, feedforward=False, dt=DT):
    cfg = RunConfig(path=path, dt=dt, estimator="hinf", duration=duration, feedforward=feedforward)
    ref, ctrl, plant = build(cfg)
    sensor, est = build_estimator(cfg)
    return simulate(
        ref,
        ctrl,
        plant,
        dt=dt,
        duration=duration,
        sensor=sensor,
        estimator=est,
        actuator_limit=cfg.params.u_max,
        latency=lat,
        loop=loop,
    )


# ------------------------------------------------------------------ plant stages
def test_actuator_mean_torque_is_the_closed_form():
    d, tau, h = 0.0023, 0.005, 0.01
    a = Actuator(d, tau)
    a.command(0.0, np.ones(4))
    m = a.advance(0.0, h)
    s = h - d
    exact = (s - tau * (1 - math.exp(-s / tau))) / h  # (1/h) int_d^h 1 - e^{-(t-d)/tau} dt
    assert m == pytest.approx(np.full(4, exact), rel=1e-12)
    assert a.ua == pytest.approx(np.full(4, 1 - math.exp(-s / tau)), rel=1e-12)


def test_actuator_without_delay_or_lag_passes_the_command():
    a = Actuator()
    a.command(0.0, [1.0, -2.0, 3.0, 0.5])
    assert a.advance(0.0, DT) == pytest.approx([1.0, -2.0, 3.0, 0.5])


def test_hermite_is_exact_for_a_cubic():
    def state(t):
        p = 1 + 2 * t - 3 * t**2 + 0.5 * t**3
        v = 2 - 6 * t + 1.5 * t**2
        return np.array([p, v, 2 * p, 2 * v, -p, -v])

    out = hermite(0.1, state(0.1), 0.13, state(0.13), 0.117)
    assert out[[0, 2, 4]] == pytest.approx(state(0.117)[[0, 2, 4]], rel=1e-13)
    hist = StateHistory()
    for k in range(5):
        hist.push(0.01 * k, state(0.01 * k))
    assert hist.at(0.0235)[0] == pytest.approx(state(0.0235)[0], rel=1e-13)
    assert hist.at(-1.0)[0] == state(0.0)[0]  # before the start: the first state


# ------------------------------------------------------------------ late updates
def _pairs(n=30, seed=1):
    rng = np.random.default_rng(seed)
    ys = [
        np.array([0.01 * k, 0.002 * k, 0.001 * k]) + 1e-3 * rng.standard_normal(3) for k in range(n)
    ]
    us = [0.01 * rng.standard_normal(4) for _ in range(n)]
    return ys, us


@pytest.mark.parametrize("cls", [HInfKalmanFilter, ExtendedKalmanFilter])
@pytest.mark.parametrize("backend", ["numpy", "auto"])
def test_late_measurement_equals_the_timely_one(cls, backend):
    """y_{k-1} arriving at step k with age dt gives the timely filter's prior at k."""
    ys, us = _pairs()
    a = cls(OmniModel(), DT, backend=backend)
    b = cls(OmniModel(), DT, backend=backend)
    a.reset(np.zeros(6))
    b.reset(np.zeros(6))
    for k in range(len(ys)):
        if k > 0:
            xb = b.update(ys[k - 1], age=DT)
            assert xb == pytest.approx(a.x, abs=1e-12)
            assert b.P == pytest.approx(a.P, abs=1e-14)
        a.update(ys[k])
        a.predict(us[k])
        b.predict(us[k])
    assert b.stats.late_updates == len(ys) - 1
    assert b.stats.predicts == a.stats.predicts  # re-predictions are counted apart


def test_partial_period_age_is_applied_between_samples():
    ys, us = _pairs(10)
    f = HInfKalmanFilter(OmniModel(), DT)
    g = HInfKalmanFilter(OmniModel(), DT)
    for k in range(10):
        f.predict(us[k])
        g.predict(us[k])
    xf = f.update(ys[9], age=0.4 * DT)
    xg = g.update(ys[9], age=DT)
    assert np.all(np.isfinite(xf)) and not np.allclose(xf, xg)
    # from the start (the anchor): 9 periods and 0.6 of one to t_m, then 0.4 to now
    assert f.stats.repredicts == 11
    assert f.stats.late_updates == 1


def test_out_of_order_too_old_and_missing_are_dropped_and_counted():
    ys, us = _pairs(5)
    f = HInfKalmanFilter(OmniModel(), DT)
    for k in range(5):
        f.predict(us[k])
    f.update(ys[0], age=DT)
    x = f.x.copy()
    f.update(ys[1], age=3 * DT)  # older than the one just applied
    assert f.stats.dropped_order == 1 and f.x == pytest.approx(x)
    f.update(ys[1], age=10 * DT)  # before the filter's start: no inputs stored
    f.update(ys[1], age=1e3)  # far beyond the history
    assert f.stats.dropped_old == 2
    f.update([np.nan, 0.0, 0.0], age=DT)
    assert f.stats.skipped_updates == 1
    with pytest.raises(ConfigError, match="^age:"):
        f.update(ys[2], age=-0.01)


def test_a_long_gap_moves_the_anchor_and_keeps_working():
    ys, us = _pairs(3)
    f = HInfKalmanFilter(OmniModel(), DT)
    for _ in range(f.history + 20):
        f.predict(us[0])
    assert f.stats.repredicts == 20  # the anchor followed the history
    f.update(ys[0], age=2 * DT)
    assert f.stats.late_updates == 1 and np.all(np.isfinite(f.x))


# ------------------------------------------------------------------ loops
@pytest.mark.core
@needs_core
def test_compiled_loop_equals_python_loop_with_latency():
    a = _run(LAT, loop="python")
    b = _run(LAT, loop="compiled")
    assert b.info["loop"] == "compiled"
    assert np.abs(a.x - b.x).max() < 1e-9
    assert np.abs(a.x_hat - b.x_hat).max() < 1e-9
    assert a.info["latency"]["late_updates"] == b.info["latency"]["late_updates"] > 0


@pytest.mark.core
@needs_core
def test_batch_with_latency_equals_simulate():
    from omnihinf.control import HInfController
    from omnihinf.sim.batch import simulate_batch
    from omnihinf.sim.plants import AnalyticPlant
    from omnihinf.sim.references import get_reference
    from omnihinf.sim.sensors import Sensor

    ref, m = get_reference("path2"), OmniModel()
    b = simulate_batch(
        ref, m, m, n=2, dt=DT, duration=3.0, estimator="hinf", latency=LAT, seeds=[4, 5]
    )
    for i in range(2):
        r = simulate(
            ref,
            HInfController(m, DT),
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


def test_inactive_latency_changes_nothing():
    a = _run(None, duration=1.0)
    b = _run(LatencyConfig(), duration=1.0)
    assert np.array_equal(a.x, b.x) and "latency" not in b.info


def test_compensation_beats_the_plain_law_with_feedforward():
    lat = LatencyConfig(0.02, 0.005, 0.0, 0.001)
    off = LatencyConfig(0.02, 0.005, 0.0, 0.001, compensate=False)
    on_r = rmse(*(lambda r: (r.x, r.x_ref))(_run(lat, feedforward=True, duration=6.0)))
    off_r = rmse(*(lambda r: (r.x, r.x_ref))(_run(off, feedforward=True, duration=6.0)))
    assert math.hypot(on_r[0], on_r[2]) < 0.7 * math.hypot(off_r[0], off_r[2])


# ------------------------------------------------------------------ bad input
@pytest.mark.parametrize(
    ("kw", "field"),
    [
        ({"measurement_delay": -0.01}, "latency.measurement_delay"),
        ({"actuator_lag": float("nan")}, "latency.actuator_lag"),
        ({"actuator_delay": float("inf")}, "latency.actuator_delay"),
        ({"assumed_actuator_lag": 0.005}, "latency.assumed_actuator_lag"),
    ],
)
def test_bad_latency_is_a_config_error(kw, field):
    with pytest.raises(ConfigError, match=f"^{field}:"):
        LatencyConfig(**kw)


def test_assumed_lag_without_plant_lag_needs_mismatch():
    assert LatencyConfig(assumed_actuator_lag=0.005, mismatch=True).assumed_lag == 0.005


@pytest.mark.parametrize(
    ("lat", "field"),
    [
        (LatencyConfig(jitter=0.005), "latency.jitter"),
        (LatencyConfig(actuator_lag=5.0), "latency.actuator_lag"),
        (LatencyConfig(measurement_delay=0.9), "latency.measurement_delay"),
    ],
)
def test_latency_that_cannot_run_is_a_config_error(lat, field):
    with pytest.raises(ConfigError, match=f"^{field}:"):
        _run(lat, duration=2.0)


def test_measurement_delay_needs_an_estimator():
    cfg = RunConfig(path="path1", dt=DT, duration=1.0, latency=LatencyConfig(0.01))
    with pytest.raises(ConfigError, match="^latency.measurement_delay:"):
        run(cfg)


@pytest.mark.parametrize(
    ("args", "flag"),
    [
        (["--measurement-delay", "-0.01"], "--measurement-delay"),
        (["--actuator-lag", "nan"], "--actuator-lag"),
        (["--actuator-lag", "50"], "--actuator-lag"),
        (["--measurement-delay", "0.01", "--jitter", "0.006"], "--jitter"),
        (["--assumed-actuator-lag", "0.005"], "--assumed-actuator-lag"),
    ],
)
def test_cli_bad_latency_exits_2_naming_the_flag(args, flag):
    res = CliRunner().invoke(
        main,
        ["simulate", "--path", "path1", "--dt", "0.01", "--duration", "2", "--estimator", "hinf"]
        + args,
    )
    assert res.exit_code == 2, res.output
    line = res.output.strip().splitlines()[-1]
    assert line.startswith(f"error: {flag}:"), line


@needs_core
def test_cli_latency_run_writes_the_counts(tmp_path):
    res = CliRunner().invoke(
        main,
        [
            "simulate",
            "--path",
            "path1",
            "--dt",
            "0.01",
            "--duration",
            "2",
            "--estimator",
            "hinf",
            "--measurement-delay",
            "0.01",
            "--actuator-lag",
            "0.005",
            "--jitter",
            "0.001",
            "--out",
            str(tmp_path),
        ],
    )
    assert res.exit_code == 0, res.output
    import json

    m = json.loads((tmp_path / "metrics.json").read_text())
    assert m["loop"] == "compiled"
    assert m["latency"]["jitter"] == 0.001 and m["latency"]["late_updates"] > 190


# ------------------------------------------------------------------ the exported C API
CC = __import__("shutil").which("gcc") or __import__("shutil").which("cc")


@pytest.mark.core
@needs_core
@pytest.mark.skipif(CC is None, reason="no C compiler (gcc/cc) on PATH")
def test_exported_late_update_equals_python(tmp_path):
    """omnihinf_late_* of the generated folder gives the Python filter's late updates."""
    import ctypes
    import subprocess

    from omnihinf.codegen import LIBRARY_SOURCES, generate

    dt = 0.005  # codegen bakes the period in
    generate(tmp_path, dt=dt)
    lib = tmp_path / "liblat.so"
    subprocess.run(
        [CC, "-std=c99", "-O2", "-Wall", "-Wextra", "-Werror", "-pedantic", "-fPIC", "-shared"]
        + ["-o", str(lib), *LIBRARY_SOURCES, "-lm"],
        cwd=tmp_path,
        check=True,
        capture_output=True,
    )
    dll = ctypes.CDLL(str(lib))
    vp, real = ctypes.c_void_p, ctypes.c_double
    for name in ("omnihinf_filter_size", "omnihinf_late_size"):
        getattr(dll, name).restype = ctypes.c_size_t
    dll.omnihinf_late_update.argtypes = [vp, vp, vp, real]
    dll.omnihinf_filter_init.argtypes = [vp, vp]
    dll.omnihinf_late_init.argtypes = [vp, vp]
    dll.omnihinf_late_predict.argtypes = [vp, vp, vp]
    dll.omnihinf_filter_state.argtypes = [vp, vp]
    filt = ctypes.create_string_buffer(dll.omnihinf_filter_size())
    hist = ctypes.create_string_buffer(dll.omnihinf_late_size())
    zero = np.zeros(6)
    assert dll.omnihinf_filter_init(filt, zero.ctypes.data) == 0
    assert dll.omnihinf_late_init(hist, filt) == 0
    py = make_estimator("hinf", OmniModel(), dt)
    py.reset(zero)
    ys, us = _pairs(20)
    age = 0.0137
    x = np.zeros(6)
    for k in range(20):
        u = np.ascontiguousarray(us[k])
        assert dll.omnihinf_late_predict(hist, filt, u.ctypes.data) == 0
        py.predict(u)
        y = np.ascontiguousarray(ys[k])
        st = dll.omnihinf_late_update(hist, filt, y.ctypes.data, age)
        xp = py.update(y, age=age)
        dll.omnihinf_filter_state(filt, x.ctypes.data)
        assert st == (2 if (k + 1) * dt < age else 0)  # taken before the start: dropped
        assert x == pytest.approx(xp, abs=1e-12)
    assert py.stats.late_updates == 18 and py.stats.dropped_old == 2


# ------------------------------------------------------------------ Gymnasium
@pytest.mark.gym
@pytest.mark.parametrize(
    "lat",
    [
        LatencyConfig(measurement_delay=0.0137, jitter=0.001),
        LatencyConfig(0.0137, 0.005, 0.003, 0.001, compensate=False),
    ],
)
def test_gym_env_with_latency_reproduces_simulate(lat):
    """The env's plant has the latency of simulate (the H-inf policy acting on x_hat)."""
    gymnasium = pytest.importorskip("gymnasium")
    import omnihinf.gym as og

    env = gymnasium.make(
        og.ENV_ID, path="path2", dt=DT, duration=3.0, estimator="hinf", latency=lat
    )
    policy = og.HInfPolicy(env)
    obs, _ = env.reset(seed=5)
    xs, trunc = [env.unwrapped.x.copy()], False
    while not trunc:
        obs, _, term, trunc, _ = env.step(policy(obs))
        assert not term
        xs.append(env.unwrapped.x.copy())
    ref = run(RunConfig(path="path2", dt=DT, duration=3.0, estimator="hinf", seed=5, latency=lat))
    assert np.abs(np.array(xs[:-1]) - ref.x).max() < 1e-9


# ------------------------------------------------------------------ sweep keys
def test_sweep_points_take_rate_and_latency():
    from omnihinf.experiments.points import Point, chunks_of

    p = Point(rate=100, measurement_delay=0.01, actuator_lag=0.005)
    assert p.dt(1e-3) == pytest.approx(0.01)
    assert p.latency() == LatencyConfig(0.01, 0.005)
    assert Point().latency() is None and Point().dt(1e-3) == 1e-3
    (c,) = chunks_of([p], 2, 2, 0, 1e-3, None)
    assert c.dt == pytest.approx(0.01)
    with pytest.raises(ConfigError, match="^measurement_delay:"):
        Point(measurement_delay=-0.01)
    with pytest.raises(ConfigError, match="^compensate:"):
        Point(compensate=0.5)
    with pytest.raises(ConfigError, match="^delay, measurement_delay:"):
        Point(delay=2, measurement_delay=0.01)


@pytest.mark.core
@needs_core
def test_sweep_chunk_with_latency_runs_in_the_batch():
    from omnihinf.experiments.points import Chunk, Point, run_chunk

    p = Point(rate=200, measurement_delay=0.0123, actuator_lag=0.005, spread=0.1)
    fast = run_chunk(Chunk(0, p, 0, 2, 0, p.dt(1e-3), 2.0))
    slow = run_chunk(Chunk(0, p, 0, 2, 0, p.dt(1e-3), 2.0), engine="loop")
    assert fast["rmse_pos"] == pytest.approx(slow["rmse_pos"], rel=1e-9)


def test_late_after_timely_updates_starts_its_anchor():
    ys, us = _pairs(6)
    f = HInfKalmanFilter(OmniModel(), DT)
    for k in range(3):
        f.update(ys[k])
        f.predict(us[k])
    f.update(ys[2], age=DT)  # the estimate already holds it: out of order
    assert f.stats.dropped_order == 1
    f.predict(us[3])
    f.predict(us[4])
    f.update(ys[3], age=1.5 * DT)
    assert f.stats.late_updates == 1 and np.all(np.isfinite(f.x))
