"""One class per backend: the constructors select the class, every protocol checker
passes every backend's class, and the classes give the same numbers step by step."""

import pickle

import numpy as np
import pytest

from omnihinf import core as _c
from omnihinf.control.hinf import CoreHInfController, HInfController, NumpyHInfController
from omnihinf.errors import ConfigError
from omnihinf.estimation.filters import (
    CoreExtendedKalmanFilter,
    CoreHInfKalmanFilter,
    ExtendedKalmanFilter,
    HInfKalmanFilter,
    NumpyExtendedKalmanFilter,
    NumpyHInfKalmanFilter,
    default_filter_tuning,
)
from omnihinf.model.equations import OmniModel
from omnihinf.protocols import check_controller, check_estimator

CORE = pytest.mark.skipif(not _c.HAVE_CORE, reason="the compiled core is not built or is off")
CONTROLLERS = [NumpyHInfController, pytest.param(CoreHInfController, marks=CORE)]
FILTERS = [
    NumpyHInfKalmanFilter,
    pytest.param(CoreHInfKalmanFilter, marks=CORE),
    NumpyExtendedKalmanFilter,
    pytest.param(CoreExtendedKalmanFilter, marks=CORE),
]
STATE = ("x", "P", "x_prior", "P_prior", "x_post", "P_post", "K", "y", "F")


@pytest.mark.parametrize("cls", CONTROLLERS)
@pytest.mark.parametrize("design", ["discrete", "continuous"])
def test_check_controller_passes_every_backend_class(cls, design):
    for ff in (False, True):
        c = cls(OmniModel(), 1e-3, design=design, feedforward=ff, saturate=True)
        assert type(c) is cls and isinstance(c, HInfController)
        check_controller(c)


@pytest.mark.parametrize("cls", FILTERS)
def test_check_estimator_passes_every_backend_class(cls):
    for pred in ("linear", "extended"):
        f = cls(OmniModel(), 1e-3, prediction=pred)
        assert type(f) is cls
        check_estimator(f)


@CORE
def test_the_constructors_select_the_backend_class():
    m = OmniModel()
    assert type(HInfController(m)) is CoreHInfController
    assert type(HInfController(m, backend="c")) is CoreHInfController
    assert type(HInfController(m, backend="numpy")) is NumpyHInfController
    assert type(HInfController(m, method="schur")) is NumpyHInfController
    with pytest.raises(
        ConfigError, match=r"^backend: 'c' runs method='newton' only.*backend='numpy'"
    ):
        HInfController(m, method="schur", backend="c")
    with pytest.raises(ConfigError, match=r"^backend: 'c' runs method='newton'"):
        CoreHInfController(m, method="schur")
    with pytest.raises(ConfigError, match="^backend: unknown"):
        HInfController(m, backend="gpu")
    for base, core, py in (
        (HInfKalmanFilter, CoreHInfKalmanFilter, NumpyHInfKalmanFilter),
        (ExtendedKalmanFilter, CoreExtendedKalmanFilter, NumpyExtendedKalmanFilter),
    ):
        assert type(base(m)) is core and type(base(m, backend="c")) is core
        assert type(base(m, backend="numpy")) is py
        assert isinstance(base(m), base) and isinstance(base(m, backend="numpy"), base)
        C2 = np.eye(6)[[0, 2, 5]]  # the core measures x, y, theta only
        assert type(base(m, C=C2, wrap_index=None)) is py
        with pytest.raises(ConfigError, match=r"^backend: 'c' needs .*default C"):
            base(m, C=C2, wrap_index=None, backend="c")
        with pytest.raises(ConfigError, match=r"^backend: 'c' needs"):
            core(m, wrap_index=None)
        with pytest.raises(ConfigError, match="^backend: unknown"):
            base(m, backend="gpu")
    # positional arguments select the class like keywords do
    assert type(HInfKalmanFilter(m, 1e-3, None, None, None, None, "linear", "zoh", 4, 2)) is (
        CoreHInfKalmanFilter
    )


def test_numpy_classes_keep_their_state_in_plain_attributes():
    c = HInfController(OmniModel(), backend="numpy")
    c.step(0.0, np.full(6, 0.01), np.zeros(6))
    for name in ("P", "K", "u_last", "weights"):
        assert name in vars(c) and not isinstance(getattr(type(c), name, None), property)
    f = HInfKalmanFilter(OmniModel(), backend="numpy")
    f.update(np.zeros(3))
    for name in (*STATE, "theta_used", "theta_max"):
        assert name in vars(f)
    # the NumPy classes pickle as themselves
    for obj in (c, f):
        assert type(pickle.loads(pickle.dumps(obj))) is type(obj)


@CORE
def test_core_classes_keep_their_state_in_the_struct():
    c = HInfController(OmniModel(), backend="c")
    assert not {"P", "K", "u_last"} & set(vars(c))
    c.u_last = np.full(4, 0.5)
    assert np.array_equal(c.core_buffer.u_last, np.full(4, 0.5))
    f = HInfKalmanFilter(OmniModel(), backend="c")
    assert not set(STATE) & set(vars(f))
    x = np.arange(6.0) * 0.01
    f.x = x
    fb = f.core_filter()
    assert fb is not None and np.array_equal(fb.v["x"], x)
    got = f.x
    got[0] = 9.0  # a copy: the struct is unchanged
    assert f.x[0] == 0.0
    # the one option the core does not implement runs the NumPy update on the struct
    r = HInfKalmanFilter(OmniModel(), backend="c", on_infeasible="raise")
    assert type(r) is CoreHInfKalmanFilter and r.core_filter() is None


@CORE
@pytest.mark.parametrize("design", ["discrete", "continuous"])
def test_controller_classes_give_the_same_numbers_step_by_step(design):
    m = OmniModel()
    cs = [
        cls(m, 1e-3, design=design, saturate=True)
        for cls in (CoreHInfController, NumpyHInfController)
    ]
    rng = np.random.default_rng(3)
    x = np.array([0.05, 0.1, -0.04, 0.0, 0.3, 0.2])
    xr = np.zeros(6)
    for k in range(50):
        x = x + 1e-3 * rng.normal(size=6)
        u = [c.step(k * 1e-3, x, xr) for c in cs]
        np.testing.assert_allclose(u[0], u[1], rtol=1e-7, atol=1e-10)
        for name in ("P", "K"):  # iterative solves: equal to 1e-7 of the largest entry
            a, b = getattr(cs[0], name), getattr(cs[1], name)
            assert np.abs(a - b).max() <= 1e-7 * np.abs(b).max(), name
        np.testing.assert_allclose(cs[0].u_last, cs[1].u_last, rtol=1e-7, atol=1e-10)
    assert cs[0].stats.steps == cs[1].stats.steps == 50


@CORE
@pytest.mark.parametrize("kind", ["hinf", "ekf"])
def test_filter_classes_give_the_same_numbers_step_by_step(kind):
    m = OmniModel()
    Q, R = default_filter_tuning(m.params, 1e-3)
    classes = (
        (CoreHInfKalmanFilter, NumpyHInfKalmanFilter)
        if kind == "hinf"
        else (CoreExtendedKalmanFilter, NumpyExtendedKalmanFilter)
    )
    fs = [cls(m, 1e-3, Q, R) for cls in classes]
    rng = np.random.default_rng(11)
    x0 = np.array([0.0, 0.4, 0.0, -0.3, 1.0, 0.6])
    for f in fs:
        f.reset(x0)
    for k in range(80):
        y = x0[[0, 2, 4]] + rng.standard_normal(3) * 2e-3
        if k % 9 == 4:
            y[0] = np.nan
        age = 2.5e-3 if k >= 40 else 0.0  # then a sensor 2.5 periods late
        out = [f.update(y, age) for f in fs]
        np.testing.assert_allclose(out[0], out[1], rtol=1e-10, atol=1e-12)
        u = rng.standard_normal(4) * 0.02
        out = [f.predict(u) for f in fs]
        np.testing.assert_allclose(out[0], out[1], rtol=1e-10, atol=1e-12)
        a, b = fs
        for name in ("x", "x_prior"):
            np.testing.assert_allclose(getattr(a, name), getattr(b, name), rtol=1e-10, atol=1e-12)
        for name in ("P", "P_prior"):
            np.testing.assert_allclose(getattr(a, name), getattr(b, name), rtol=1e-8, atol=1e-16)
    assert fs[0].stats == fs[1].stats
    assert fs[0].stats.late_updates > 30 and fs[0].stats.repredicts > 0


def test_a_users_subclass_runs_the_numpy_path():
    class Mine(HInfController):
        pass

    class MyFilter(HInfKalmanFilter):
        pass

    c, f = Mine(OmniModel()), MyFilter(OmniModel())
    assert type(c) is Mine and c.backend == "numpy" and c.core_buffer is None
    assert type(f) is MyFilter and f.backend == "numpy" and f.core_filter() is None
    check_controller(c)
    check_estimator(f)
    ref = HInfController(OmniModel(), backend="numpy")
    x = np.full(6, 0.02)
    assert np.array_equal(c.step(0.0, x, np.zeros(6)), ref.step(0.0, x, np.zeros(6)))
    # a NumPy subclass asked for the C backend says so instead of running NumPy silently
    if _c.HAVE_CORE:
        with pytest.raises(ConfigError, match="^backend: 'c' is CoreHInfController's; Mine"):
            Mine(OmniModel(), backend="c")
    with pytest.raises(ConfigError, match="^backend: 'c' is the C classes'; MyFilter"):
        MyFilter(OmniModel(), backend="c")


def test_no_core_build_refuses_the_c_classes(monkeypatch):
    monkeypatch.setattr(_c, "HAVE_CORE", False)
    assert type(HInfController(OmniModel())) is NumpyHInfController
    assert type(HInfKalmanFilter(OmniModel())) is NumpyHInfKalmanFilter
    with pytest.raises(ConfigError, match="^backend: 'c' needs the compiled core"):
        HInfController(OmniModel(), backend="c")
    with pytest.raises(ConfigError, match="^backend: 'c' needs the compiled core"):
        ExtendedKalmanFilter(OmniModel(), backend="c")
