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
