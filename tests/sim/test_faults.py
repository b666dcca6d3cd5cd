"""Faults during a run keep the robot under control."""

from __future__ import annotations

import json

import numpy as np
import pytest
from click.testing import CliRunner

from omnihinf import RobotParams
from omnihinf.cli import main
from omnihinf.control import HInfController
from omnihinf.errors import RiccatiError
from omnihinf.sim.experiment import RunConfig, build, run
from omnihinf.sim.faults import (
    FaultConfig,
    GuardedEstimator,
    MeasurementFaults,
    WheelFault,
    fault_rngs,
    saturate_heading,
)
from omnihinf.sim.metrics import compute_metrics
from omnihinf.sim.simulate import simulate

TOL = 5e-3  # position RMSE that counts as "under control", m


def _run(faults, path="path1", duration=4.0, estimator="hinf", **kw):
    res = run(RunConfig(path=path, duration=duration, estimator=estimator, faults=faults, **kw))
    m = compute_metrics(res)
    assert np.all(np.isfinite(res.x)) and np.all(np.isfinite(res.u))
    return res, m


def test_dropout_and_outliers_gated():
    res, m = _run(FaultConfig(dropout=0.2, outliers=0.02))
    f = m["faults"]
    assert m["rmse_pos"] <= TOL
    assert f["dropouts"] > 0.15 * res.t.size and f["missing"] == f["dropouts"]
    assert f["outliers_injected"] > 0
    assert f["outliers_rejected"] >= 0.9 * f["outliers_injected"]
    assert np.isnan(res.y).any(axis=1).sum() == f["dropouts"]


def test_nonfinite_measurements_are_missing():
    res, m = _run(FaultConfig(nonfinite=0.05), duration=2.0)
    f = m["faults"]
    assert f["nonfinite_injected"] > 0 and f["missing"] == f["nonfinite_injected"]
    assert m["rmse_pos"] <= TOL


def test_inf_measurement_api_does_not_raise():
    ref, ctrl, plant = build(RunConfig(estimator="hinf"))
    from omnihinf.sim.experiment import build_estimator

    _, est = build_estimator(RunConfig(estimator="hinf"))
    g = GuardedEstimator(est)
    g.reset(np.zeros(6))
    x = g.update(np.array([np.inf, 0.0, 0.0]))
    assert np.all(np.isfinite(x)) and g.counts["missing"] == 1


def test_outlier_without_gate_hurts_more():
    _, gated = _run(FaultConfig(outliers=0.05), duration=2.0)
    _, open_ = _run(FaultConfig(outliers=0.05, gate=False), duration=2.0)
    assert gated["estimation_rmse"]["x1"] < open_["estimation_rmse"]["x1"]


def test_injected_riccati_failures_use_last_gain():
    _, m = _run(FaultConfig(riccati_fail=0.2), estimator="none", duration=3.0)
    assert m["faults"]["riccati_failures_injected"] > 0.15 * 3000
    assert m["rmse_pos"] <= TOL


class _Flaky(HInfController):
    """Raises RiccatiError on every 5th step after the first."""

    def step(self, t, x_hat, x_ref, dx_ref=None):
        self.n = getattr(self, "n", 0) + 1
        if self.n > 1 and self.n % 5 == 0:
            raise RiccatiError("injected")
        return super().step(t, x_hat, x_ref, dx_ref)


def test_real_riccati_failures_are_caught_and_counted():
    cfg = RunConfig(duration=2.0)
    ref, _, plant = build(cfg)
    ctrl = _Flaky(build(cfg)[1].model, dt=cfg.dt)
    res = simulate(
        ref, ctrl, plant, dt=cfg.dt, duration=2.0, actuator_limit=0.15, faults=FaultConfig()
    )
    f = res.info["faults"]
    assert f["riccati_failures"] == 2000 // 5
    assert compute_metrics(res)["rmse_pos"] <= TOL


def _split(u):
    null = np.array([1.0, -1.0, 1.0, -1.0])
    a = u.mean()
    n = (u @ null) / 4.0
    return a, u - a - n * null


def test_saturate_heading_keeps_yaw_and_direction():
    rng = np.random.default_rng(1)
    exact = 0
    for _ in range(300):
        u = rng.normal(0, 0.2, 4)
        u -= (u @ [1, -1, 1, -1]) / 4.0 * np.array([1, -1, 1, -1])  # as the controller
        v = saturate_heading(u, 0.15)
        assert np.all(np.abs(v) <= 0.15 + 1e-15)
        (au, tu), (av, tv) = _split(u), _split(v)
        if abs(au) < 0.15:
            assert av == pytest.approx(au, abs=1e-12)  # yaw torque kept
            if np.linalg.norm(tv) > 1e-9:  # translation scaled, same direction
                assert np.dot(tu, tv) == pytest.approx(np.linalg.norm(tu) * np.linalg.norm(tv))
                assert np.linalg.norm(tv) <= np.linalg.norm(tu) * (1 + 1e-12)
            exact += np.allclose(tu, tv, atol=1e-12)
    assert exact > 0  # some saturated commands are realised exactly (internal mode)
    w = np.array([0.01, -0.02, 0.03, 0.0])
    assert np.array_equal(saturate_heading(w, 0.15), w)


@pytest.mark.parametrize("u_max", [0.0075, 0.0065])
def test_saturation_heading_allocation_closed_loop(u_max):
    p = RobotParams().replace(u_max=u_max)  # around the path's peak need (8.5e-3 N m)
    out = {}
    for mode in ("clip", "heading"):
        res, m = _run(
            FaultConfig(saturation=mode), path="path2", duration=8.0, estimator="none", params=p
        )
        assert np.abs(res.u).max() <= u_max + 1e-15
        out[mode] = m
    assert out["heading"]["faults"]["saturated_steps"] > 0
    assert out["heading"]["rmse_heading"] <= out["clip"]["rmse_heading"]
    assert out["heading"]["rmse_heading"] <= 1e-3
    if u_max == 0.0075:
        assert out["heading"]["rmse_pos"] <= out["clip"]["rmse_pos"] <= TOL
    else:  # heading kept at the cost of position (README)
        assert out["heading"]["rmse_pos"] <= 2e-2


@pytest.mark.parametrize("aware", [True, False])
def test_wheel_off(aware):
    fc = FaultConfig(wheel_faults=(WheelFault(3, 1.0),), fault_aware=aware)
    res, m = _run(fc, estimator="none", duration=3.0)
    after = res.t >= 1.0
    assert np.all(res.u[after, 2] == 0.0) and np.any(res.u[~after, 2] != 0.0)
    assert m["faults"]["wheel_off_steps"] == after.sum()
    assert m["rmse_pos"] <= TOL
    if aware:
        assert np.all(res.u_cmd[after, 2] == 0.0)  # the controller re-allocated
    else:
        assert np.any(res.u_cmd[after, 2] != 0.0)


def test_wheel_mask_api():
    c = HInfController(dt=1e-3)
    c.set_wheel_mask([1, 1, 0, 1])
    u = c.step(0.0, np.zeros(6), np.array([0.01, 0, 0.01, 0, 0.01, 0]))
    assert u[2] == 0.0 and np.any(u != 0.0)
    c.set_wheel_mask(None)
    assert c.wheel_mask is None


def test_delay_and_jitter():
    _, m = _run(FaultConfig(delay=3, jitter=2e-4), duration=3.0)
    assert m["faults"]["delayed_missing"] == 3
    assert m["rmse_pos"] <= TOL


def test_measurement_streams_independent_and_seeded():
    a = MeasurementFaults(FaultConfig(dropout=0.3), fault_rngs(5)[0])
    b = MeasurementFaults(FaultConfig(dropout=0.3, outliers=0.1), fault_rngs(5)[0])
    ya = [np.isnan(a.apply(np.zeros(3))).all() for _ in range(500)]
    yb = [np.isnan(b.apply(np.zeros(3))).all() for _ in range(500)]
    assert ya == yb  # the dropout pattern does not depend on the outlier rate
    r1, _ = _run(FaultConfig(dropout=0.2, outliers=0.02), duration=0.5)
    r2, _ = _run(FaultConfig(dropout=0.2, outliers=0.02), duration=0.5)
    assert np.array_equal(r1.x, r2.x)


def test_cli_faults_section(tmp_path):
    out = tmp_path / "o"
    r = CliRunner().invoke(
        main,
        [
            "simulate",
            "--path",
            "path3",
            "--duration",
            "1.5",
            "--estimator",
            "hinf",
            "--dropout",
            "0.2",
            "--outliers",
            "0.02",
            "--nonfinite",
            "0.01",
            "--fault",
            "wheel3-off@0.5",
            "--fault-aware",
            "--saturation",
            "heading",
            "--out",
            str(out),
        ],
    )
    assert r.exit_code == 0, r.output
    f = json.loads((out / "metrics.json").read_text())["faults"]
    assert f["config"]["wheel_faults"] == ["wheel3-off@0.5"]
    for key in (
        "dropouts",
        "outliers_rejected",
        "missing",
        "riccati_failures",
        "filter_failures",
        "wheel_off_steps",
        "saturated_steps",
    ):
        assert key in f
    assert f["wheel_off_steps"] == 1000


def test_guard_first_step_nonfinite_is_a_riccati_error():
    """A guarded controller whose very first step gives a non-finite torque has no good
    gain to fall back on: a RiccatiError naming the time, not a TypeError."""
    import numpy as np
    import pytest

    from omnihinf.control.guard import GuardedController
    from omnihinf.errors import RiccatiError

    class Bad:
        name = "bad"
        K = None

        def reset(self):
            pass

        def applied(self, u):
            pass

        def step(self, t, x_hat, x_ref, dx_ref=None):
            return np.full(4, np.nan)

    g = GuardedController(Bad(), rng=np.random.default_rng(0))
    with pytest.raises(RiccatiError, match="non-finite torque"):
        g.step(0.0, np.zeros(6), np.zeros(6))
