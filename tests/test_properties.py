"""Property-based tests (hypothesis) of the controller, the filter and the simulator
over random states, parameters and references: outputs finite, within ``u_max`` when
saturating. Every drawn example is asserted on: the draws below are all valid input, so
no error is tolerated; invalid input is drawn on purpose in
``test_invalid_robot_is_a_config_error_naming_the_field``."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import HealthCheck, assume, given, settings
from hypothesis import strategies as st

from omnihinf import RobotParams
from omnihinf.control import HInfController
from omnihinf.errors import ConfigError
from omnihinf.estimation.filters import HInfKalmanFilter
from omnihinf.model.equations import OmniModel
from omnihinf.sim.faults import FaultConfig, saturate_heading
from omnihinf.sim.plants import AnalyticPlant
from omnihinf.sim.references import CSVPath
from omnihinf.sim.simulate import simulate

SETTINGS = settings(max_examples=30, deadline=None, suppress_health_check=[HealthCheck.too_slow])
fin = st.floats(-1e3, 1e3, allow_nan=False, allow_infinity=False)
small = st.floats(-2.0, 2.0, allow_nan=False, allow_infinity=False)
state = st.lists(small, min_size=6, max_size=6).map(np.array)


@st.composite
def robots(draw):
    """Robots within a factor of ~3 of the default, in every parameter."""
    base = RobotParams()
    f = {k: draw(st.floats(0.4, 2.5)) for k in ("M", "J", "r", "d", "I", "Bv", "Bw", "Cv", "u_max")}
    return base.scaled(**f)


@SETTINGS
@given(
    p=robots(), x=state, xr=state, saturate=st.booleans(), backend=st.sampled_from(["c", "numpy"])
)
def test_controller_step_finite_and_bounded(p, x, xr, saturate, backend):
    c = HInfController(OmniModel(p), dt=1e-3, saturate=saturate, backend=backend)
    for _ in range(3):
        u = c.step(0.0, x, xr, np.zeros(6))
        assert u.shape == (4,) and np.all(np.isfinite(u))
        if saturate:
            assert np.all(np.abs(u) <= p.u_max * (1 + 1e-12))
        c.applied(u)


@SETTINGS
@given(u=st.lists(fin, min_size=4, max_size=4).map(np.array), lim=st.floats(1e-4, 10.0))
def test_saturate_heading_bounded(u, lim):
    v = saturate_heading(u, lim)
    assert np.all(np.isfinite(v)) and np.all(np.abs(v) <= lim * (1 + 1e-12))


@SETTINGS
@given(
    x0=state,
    ys=st.lists(
        st.lists(st.one_of(small, st.just(np.nan)), min_size=3, max_size=3), min_size=1, max_size=8
    ),
    us=st.lists(small, min_size=4, max_size=4).map(lambda v: 0.1 * np.array(v)),
    theta=st.sampled_from([0.0, 0.002, 0.5, 5.0]),
)
def test_filter_finite(x0, ys, us, theta):
    """Missing components (NaN) and an infeasible ``theta`` (5.0: reduced, counted) are
    handled without an error."""
    f = HInfKalmanFilter(OmniModel(), 1e-3, theta=theta)
    f.reset(x0)
    for y in ys:
        xp = f.update(np.array(y, dtype=float))
        assert np.all(np.isfinite(xp))
        xq = f.predict(us)
        assert np.all(np.isfinite(xq)) and np.all(np.isfinite(f.P))


@st.composite
def csv_refs(draw):
    n = draw(st.integers(4, 7))
    dts = draw(st.lists(st.floats(0.2, 1.0), min_size=n - 1, max_size=n - 1))
    t = np.concatenate([[0.0], np.cumsum(dts)])
    xs = [draw(st.lists(st.floats(-0.3, 0.3), min_size=n, max_size=n)) for _ in range(3)]
    return CSVPath(t, *xs)


@settings(max_examples=25, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(
    ref=csv_refs(),
    p=robots(),
    seed=st.integers(0, 2**31 - 1),
    dropout=st.sampled_from([0.0, 0.3]),
    outliers=st.sampled_from([0.0, 0.05]),
    wheel=st.sampled_from([None, 1, 2, 3, 4]),
    aware=st.booleans(),
    saturation=st.sampled_from(["clip", "heading"]),
    estimator=st.booleans(),
)
def test_simulator_finite_within_limit(
    ref, p, seed, dropout, outliers, wheel, aware, saturation, estimator
):
    from omnihinf.sim.experiment import RunConfig, build_estimator

    faults = FaultConfig(
        dropout=dropout if estimator else 0.0,
        outliers=outliers if estimator else 0.0,
        wheel_faults=((f"wheel{wheel}-off@0.1",) if wheel else ()),
        fault_aware=aware and wheel is not None,
        saturation=saturation,
    )
    sensor = est = None
    if estimator:
        sensor, est = build_estimator(RunConfig(params=p, estimator="hinf", seed=seed))
    res = simulate(
        ref,
        HInfController(OmniModel(p), dt=2e-3),
        AnalyticPlant(OmniModel(p)),
        dt=2e-3,
        duration=0.3,
        sensor=sensor,
        estimator=est,
        actuator_limit=p.u_max,
        seed=seed,
        faults=faults,
    )
    assert np.all(np.isfinite(res.x)) and np.all(np.isfinite(res.x_hat))
    assert np.all(np.abs(res.u) <= p.u_max * (1 + 1e-12))
    if wheel:
        assert np.all(res.u[res.t >= 0.1, wheel - 1] == 0.0)
    assert set(res.info["faults"]) >= {"dropouts", "wheel_off_steps", "riccati_failures"}


@SETTINGS
@given(
    ys=st.lists(
        st.lists(
            st.one_of(st.floats(-1e6, 1e6), st.just(np.nan), st.just(np.inf), st.just(-np.inf)),
            min_size=3,
            max_size=3,
        ),
        min_size=1,
        max_size=10,
    )
)
def test_guarded_filter_survives_any_measurement(ys):
    from omnihinf.sim.faults import GuardedEstimator

    g = GuardedEstimator(HInfKalmanFilter(OmniModel(), 1e-3))
    g.reset(np.zeros(6))
    for y in ys:
        assert np.all(np.isfinite(g.update(np.array(y, dtype=float))))
        assert np.all(np.isfinite(g.predict(np.zeros(4))))
    c = g.counts
    assert c["missing"] == sum(not np.all(np.isfinite(y)) for y in ys)


@SETTINGS
@given(
    field=st.sampled_from(["M", "J", "r", "d", "I", "u_max", "Bv", "Bw", "Cv"]),
    value=st.one_of(st.floats(-1e3, 0.0), st.just(np.nan), st.just(np.inf)),
)
def test_invalid_robot_is_a_config_error_naming_the_field(field, value):
    """Every invalid draw raises :class:`ConfigError` with a one-line message that names
    the field (friction may be 0, so only negative friction is invalid)."""
    assume(not (field.startswith(("B", "C")) and value == 0.0))
    with pytest.raises(ConfigError) as info:
        RobotParams(**{field: value})
    msg = str(info.value)
    assert msg.startswith(f"params.{field}:") and "\n" not in msg
