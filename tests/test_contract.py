"""The closed loop's contract: protocols, conformance checkers, capabilities, typed errors."""

import sys
import warnings

import click
import numpy as np
import pytest
from click.testing import CliRunner

import omnihinf
from omnihinf import (
    AnalyticPlant,
    ConfigError,
    ContractWarning,
    Controller,
    DependencyNotInstalled,
    Estimator,
    FilterError,
    HInfController,
    OmniHinfError,
    OmniModel,
    Plant,
    RiccatiError,
    SimulationError,
    check_controller,
    check_estimator,
    check_plant,
    simulate,
)
from omnihinf.control import CONTROLLERS
from omnihinf.errors import require
from omnihinf.estimation.filters import make_estimator
from omnihinf.sim.references import get_reference


# ------------------------------------------------------------- library classes pass
@pytest.mark.parametrize("name", ["hinf", "hinf-ff", "lqr", "ctc", "smc", "pid"])
def test_library_controllers_pass(name):
    c = CONTROLLERS[name](OmniModel(), 1e-3)
    assert isinstance(c, Controller)
    with warnings.catch_warnings():
        warnings.simplefilter("error", ContractWarning)
        check_controller(c)


@pytest.mark.parametrize("backend", ["numpy", pytest.param("c", marks=pytest.mark.core)])
def test_hinf_controller_passes_on_each_backend(backend):
    check_controller(HInfController(OmniModel(), backend=backend))


@pytest.mark.nmpc
def test_nmpc_controller_passes():
    check_controller(CONTROLLERS["nmpc-sqp"](OmniModel(), 1e-3), n_trials=2)


@pytest.mark.parametrize("kind", ["hinf", "ekf"])
def test_library_filters_pass(kind):
    e = make_estimator(kind, OmniModel(), 1e-3)
    assert isinstance(e, Estimator)
    with warnings.catch_warnings():
        warnings.simplefilter("error", ContractWarning)
        check_estimator(e)


@pytest.mark.parametrize(
    "kw",
    [{"backend": "numpy"}, {"integrator": "adaptive"}, pytest.param({}, marks=pytest.mark.core)],
)
def test_analytic_plant_passes(kw):
    p = AnalyticPlant(OmniModel(), **kw)
    assert isinstance(p, Plant)
    with warnings.catch_warnings():
        warnings.simplefilter("error", ContractWarning)
        check_plant(p)


@pytest.mark.mujoco
def test_mujoco_plant_passes_and_refuses_a_disturbance():
    from omnihinf.mujoco.plant import MujocoPlant

    p = MujocoPlant()
    check_plant(p)
    assert p.u_limit == p.params.u_max
    assert MujocoPlant(u_limit=None).u_limit is None
    with pytest.raises(ConfigError, match="^disturbance_std: plant 'mujoco' cannot"):
        simulate(
            get_reference("path1"),
            HInfController(OmniModel()),
            p,
            duration=0.01,
            disturbance_std=[1.0, 1.0, 0.1],
        )


# ------------------------------------------------------------- broken user classes
class GoodController:
    name = "mine"

    def __init__(self):
        self.k = 0

    def reset(self):
        self.k = 0

    def step(self, t, x_hat, x_ref, dx_ref=None):
        self.k += 1
        e = np.asarray(x_ref, float) - np.asarray(x_hat, float)
        return np.array([e[0], e[2], e[4], 0.0]) * 0.1

    def applied(self, u):
        pass


def test_a_good_user_controller_passes():
    check_controller(GoodController())


class NoApplied(GoodController):
    applied = None


class NoName(GoodController):
    name = None


class NumberName(GoodController):
    name = 3


class WrongShape(GoodController):
    def step(self, t, x_hat, x_ref, dx_ref=None):
        return np.zeros(3)


class NanOut(GoodController):
    def step(self, t, x_hat, x_ref, dx_ref=None):
        return np.full(4, np.nan)


class Buffer(GoodController):
    def __init__(self):
        super().__init__()
        self.u = np.zeros(4)

    def step(self, t, x_hat, x_ref, dx_ref=None):
        self.u[:] = super().step(t, x_hat, x_ref, dx_ref)
        return self.u


class InPlace(GoodController):
    def step(self, t, x_hat, x_ref, dx_ref=None):
        x_hat -= x_ref
        return np.zeros(4)


class NoReset(GoodController):
    def reset(self):
        pass

    def step(self, t, x_hat, x_ref, dx_ref=None):
        return super().step(t, x_hat, x_ref, dx_ref) * self.k


class ReturnsNone(GoodController):
    def step(self, t, x_hat, x_ref, dx_ref=None):
        return None


@pytest.mark.parametrize(
    "cls, match",
    [
        (NoApplied, r"^controller: missing method 'applied'"),
        (NoName, r"^controller.name: missing"),
        (NumberName, r"^controller.name: must be a str, got int"),
        (WrongShape, r"^controller.step: must return shape \(4,\), got \(3,\)"),
        (NanOut, r"^controller.step: returned NaN or infinity"),
        (Buffer, r"^controller.step: returns a view .* return a copy"),
        (InPlace, r"^controller.step \(x_hat\): modified its argument in place"),
        (NoReset, r"^controller.reset: call 1 after reset gave .* reset\(\) must clear"),
        (ReturnsNone, r"^controller.step: returned None"),
    ],
)
def test_broken_controllers_fail_with_the_reason(cls, match):
    with pytest.raises(ConfigError, match=match) as info:
        check_controller(cls())
    assert "\n" not in str(info.value)


def test_soft_controller_issues_warn():
    class ListOut(GoodController):
        def step(self, t, x_hat, x_ref, dx_ref=None):
            return [0.0, 0.0, 0.0, 0.0]

    with pytest.warns(ContractWarning, match="controller.step: returned list"):
        check_controller(ListOut())

    class Empty(GoodController):
        name = ""

    with pytest.warns(ContractWarning, match="controller.name: is empty"):
        check_controller(Empty())


class GoodEstimator:
    name = "mine"

    def reset(self, x0):
        self.x = np.array(x0, dtype=float)

    def update(self, y):
        if y is not None and np.all(np.isfinite(y)):
            self.x = self.x.copy()
            self.x[[0, 2, 4]] += 0.5 * (np.asarray(y) - self.x[[0, 2, 4]])
        return self.x.copy()

    def predict(self, u):
        self.x = self.x + 1e-3 * np.r_[self.x[1], 0, self.x[3], 0, self.x[5], 0]
        return self.x.copy()


def test_a_good_user_estimator_passes():
    with warnings.catch_warnings():
        warnings.simplefilter("error", ContractWarning)
        check_estimator(GoodEstimator())


class AliasEstimator(GoodEstimator):
    def update(self, y):
        self.x[[0, 2, 4]] += 0.5 * (np.asarray(y) - self.x[[0, 2, 4]])  # in place
        return self.x  # the internal state itself

    def predict(self, u):
        self.x[[0, 2, 4]] += 1e-3 * self.x[[1, 3, 5]]  # in place: changes update's result
        return self.x.copy()


class NoMeasurement(GoodEstimator):
    def update(self, y):
        return super().update(np.asarray(y, dtype=float) + 0.0) if y is not None else 1 / 0


class StickyEstimator(GoodEstimator):
    def reset(self, x0):
        if not hasattr(self, "x"):
            super().reset(x0)


class ShortEstimator(GoodEstimator):
    def predict(self, u):
        return np.zeros(5)


@pytest.mark.parametrize(
    "cls, match",
    [
        (AliasEstimator, r"^estimator.update: returns a view of an array it returned"),
        (StickyEstimator, r"^estimator.reset: .* reset\(x0\) must restore"),
        (ShortEstimator, r"^estimator.predict: must return shape \(6,\), got \(5,\)"),
    ],
)
def test_broken_estimators_fail_with_the_reason(cls, match):
    with pytest.raises(ConfigError, match=match):
        check_estimator(cls())


def test_an_estimator_refusing_no_measurement_warns():
    with pytest.warns(ContractWarning, match="estimator.update: fails for y = None"):
        check_estimator(NoMeasurement())


class WrappedPlant:
    """A user plant: the analytic plant behind the two protocol methods only."""

    name = "wrapped"

    def __init__(self):
        self._p = AnalyticPlant(OmniModel(), backend="numpy")

    def reset(self, x0):
        return self._p.reset(x0)

    def advance(self, u, dt):
        return self._p.advance(u, dt)


class FixedStepPlant(WrappedPlant):
    def advance(self, u, dt):
        return self._p.advance(u, 1e-3)  # ignores dt


class BufferPlant(WrappedPlant):
    def __init__(self):
        super().__init__()
        self.buf = np.zeros(6)

    def advance(self, u, dt):
        self.buf[:] = self._p.advance(u, dt)
        return self.buf  # one buffer, overwritten each call


class ResetAliasPlant(WrappedPlant):
    def reset(self, x0):
        self.x = np.array(x0, dtype=float)
        return self.x  # its state, which advance changes in place

    def advance(self, u, dt):
        self.x += 1e-3 * np.r_[self.x[1], 0.0, self.x[3], 0.0, self.x[5], 0.0] + 1e-6
        return self.x.copy()


class StuckPlant(WrappedPlant):
    def advance(self, u, dt):
        return self._p.x.copy()


class BadLimit(WrappedPlant):
    u_limit = -1.0


def test_a_user_plant_passes():
    check_plant(WrappedPlant())


@pytest.mark.parametrize(
    "cls, match",
    [
        (FixedStepPlant, r"^plant.advance: advance\(u, 0.002\) gives .* must hold u for dt"),
        (BufferPlant, r"^plant.advance: returns a view"),
        (ResetAliasPlant, r"^plant.reset: an array it returned changed on a later call"),
        (BadLimit, r"^plant.u_limit: must be a torque > 0 in N m or None"),
    ],
)
def test_broken_plants_fail_with_the_reason(cls, match):
    with pytest.raises(ConfigError, match=match):
        check_plant(cls())


def test_a_plant_that_does_not_move_warns():
    with pytest.warns(ContractWarning, match="plant.advance: the state did not change"):
        check_plant(StuckPlant())


# ------------------------------------------------------------- simulate's capabilities
REF = get_reference("path1")


def test_a_user_plant_runs_in_simulate_and_matches_the_analytic_plant():
    kw = {"duration": 0.2, "actuator_limit": 1.0}
    a = simulate(REF, HInfController(OmniModel()), WrappedPlant(), **kw)
    b = simulate(
        REF, HInfController(OmniModel()), AnalyticPlant(OmniModel(), backend="numpy"), **kw
    )
    assert a.info["plant"] == "wrapped" and a.info["loop"] == "python"
    np.testing.assert_allclose(a.x, b.x, rtol=1e-12, atol=1e-14)
    assert a.u_max == 1.0  # a limit given applies to any plant


def test_disturbance_needs_the_capability():
    with pytest.raises(ConfigError, match=r"^disturbance_std: plant 'wrapped' cannot take"):
        simulate(
            REF,
            HInfController(OmniModel()),
            WrappedPlant(),
            duration=0.05,
            disturbance_std=[1.0, 1.0, 0.1],
        )

    class Disturbed(WrappedPlant):
        def set_disturbance(self, force):
            self._p.set_disturbance(force)

    kw = {"duration": 0.2, "disturbance_std": [2.0, 2.0, 0.1], "seed": 3, "loop": "python"}
    a = simulate(REF, HInfController(OmniModel()), Disturbed(), **kw)
    b = simulate(
        REF, HInfController(OmniModel()), AnalyticPlant(OmniModel(), backend="numpy"), **kw
    )
    c = simulate(
        REF,
        HInfController(OmniModel()),
        AnalyticPlant(OmniModel(), backend="numpy"),
        **{**kw, "disturbance_std": None},
    )
    np.testing.assert_allclose(a.x, b.x, rtol=1e-12, atol=1e-14)
    assert np.max(np.abs(a.x - c.x)) > 1e-6  # the force acted


def test_the_plants_u_limit_applies_unless_told_otherwise():
    tiny = 1e-3  # N m: path1's start needs more, so the limit is active
    model = OmniModel()
    runs = {}
    for key, plant_kw, sim_kw in [
        ("default", {"u_limit": tiny}, {}),
        ("given", {"u_limit": None}, {"actuator_limit": tiny}),
        ("none", {"u_limit": tiny}, {"actuator_limit": False}),
        ("inf", {"u_limit": tiny}, {"actuator_limit": np.inf}),
    ]:
        runs[key] = simulate(
            REF,
            HInfController(model),
            AnalyticPlant(model, **plant_kw),
            duration=0.2,
            loop="python",
            **sim_kw,
        )
    assert np.max(np.abs(runs["default"].u)) <= tiny
    assert np.max(np.abs(runs["default"].u_cmd)) > tiny
    np.testing.assert_array_equal(runs["default"].x, runs["given"].x)
    assert runs["default"].u_max == tiny
    assert np.max(np.abs(runs["none"].u)) > tiny
    np.testing.assert_array_equal(runs["none"].x, runs["inf"].x)
    assert runs["none"].u_max == model.params.u_max  # the rating, no limit applied
    assert AnalyticPlant(model).u_limit == model.params.u_max


@pytest.mark.core
def test_the_compiled_loop_applies_the_plants_u_limit_as_the_python_loop():
    model = OmniModel()
    a, b = (
        simulate(
            REF, HInfController(model), AnalyticPlant(model, u_limit=1e-3), duration=0.2, loop=loop
        )
        for loop in ("python", "compiled")
    )
    assert b.info["loop"] == "compiled"
    np.testing.assert_array_equal(a.x, b.x)
    np.testing.assert_array_equal(a.u, b.u)


@pytest.mark.parametrize("bad", [0.0, -1.0, "much", True])
def test_a_bad_actuator_limit_is_refused(bad):
    with pytest.raises(ConfigError, match="^actuator_limit: "):
        simulate(
            REF, HInfController(OmniModel()), WrappedPlant(), duration=0.01, actuator_limit=bad
        )


# ------------------------------------------------------------- typed errors
def test_error_hierarchy_and_exit_codes():
    assert issubclass(RiccatiError, SimulationError) and issubclass(FilterError, SimulationError)
    assert issubclass(SimulationError, OmniHinfError) and not issubclass(
        SimulationError, ConfigError
    )
    assert issubclass(DependencyNotInstalled, ImportError)
    assert issubclass(DependencyNotInstalled, OmniHinfError)
    assert (ConfigError.exit_code, SimulationError.exit_code, DependencyNotInstalled.exit_code) == (
        2,
        3,
        4,
    )
    assert {"SimulationError", "DependencyNotInstalled", "check_plant"} <= set(omnihinf.__all__)


def test_require_names_the_extra_and_the_command(monkeypatch):
    monkeypatch.setitem(sys.modules, "casadi", None)
    with pytest.raises(DependencyNotInstalled) as info:
        require("casadi", "nmpc", "NMPC")
    msg = str(info.value)
    assert msg == (
        "NMPC needs casadi, which is not installed; install the extra: pip install 'omnihinf[nmpc]'"
    )
    assert info.value.extra == "nmpc" and info.value.name == "casadi"
    assert require("math", "none").sqrt(4.0) == 2.0


def test_missing_extras_raise_dependency_not_installed(monkeypatch):
    from omnihinf.control.baselines.nmpc import _casadi
    from omnihinf.planning.plan import _toppra
    from omnihinf.presentation.report import _plotly

    for mod, fn, extra in (
        ("casadi", _casadi, "nmpc"),
        ("toppra", _toppra, "plan"),
        ("plotly", _plotly, "report"),
    ):
        monkeypatch.setitem(sys.modules, mod, None)
        with pytest.raises(DependencyNotInstalled, match=rf"pip install 'omnihinf\[{extra}\]'"):
            fn()


class NaNPlant(WrappedPlant):
    """Its state stops being finite in the 51st period (k = 50, t = 0.050 s)."""

    def reset(self, x0):
        self.n = 0
        return super().reset(x0)

    def advance(self, u, dt):
        self.n += 1
        x = super().advance(u, dt)
        return x * np.nan if self.n == 51 else x


def test_divergence_is_a_simulation_error_with_its_time():
    with pytest.raises(SimulationError, match=r"^simulation diverged at t = 0.050 s") as info:
        simulate(REF, HInfController(OmniModel()), NaNPlant(), duration=0.2)
    assert info.value.t == pytest.approx(0.05)
    assert not isinstance(info.value, ConfigError)


def test_batch_without_core_records_a_divergence(monkeypatch):
    from omnihinf.sim import batch
    from omnihinf.sim import simulate as sim_module

    real, calls = sim_module.simulate, []

    def second_diverges(*args, **kw):
        calls.append(kw["actuator_limit"])
        if len(calls) == 2:
            raise SimulationError("simulation diverged at t = 0.020 s (state not finite)", t=0.02)
        return real(*args, **kw)

    monkeypatch.setattr(batch._c, "HAVE_CORE", False)
    monkeypatch.setattr(sim_module, "simulate", second_diverges)
    res = batch.simulate_batch(REF, OmniModel(), n=3, duration=0.05, on_diverge="record")
    assert res.diverged_at.tolist() == [-1, 20, -1]
    assert calls == [False] * 3  # the batch applies no limit unless given one
    calls.clear()
    with pytest.raises(SimulationError, match="diverged"):
        batch.simulate_batch(REF, OmniModel(), n=2, duration=0.05)


# ------------------------------------------------------------- the CLI's one handler
def _cli(exc, *options):
    from omnihinf.cli.app import friendly_errors

    @click.command()
    @friendly_errors
    def cmd(**kw):
        raise exc

    for opt in options:
        cmd = opt(cmd)
    return CliRunner().invoke(cmd, [])


@pytest.mark.parametrize(
    "exc, code",
    [
        (ConfigError("dt: must be > 0"), 2),
        (SimulationError("simulation diverged at t = 1.000 s (state not finite)", t=1.0), 3),
        (RiccatiError("first Riccati solve failed"), 3),
        (DependencyNotInstalled("casadi", "nmpc", "NMPC"), 4),
    ],
)
def test_cli_exit_codes(exc, code):
    r = _cli(exc)
    assert r.exit_code == code
    assert r.output.startswith("error: ") and r.output.count("\n") == 1


@pytest.mark.parametrize(
    "message, shown",
    [
        ("dt: must be > 0", "--dt: must be > 0"),
        ("faults.delay: must be a whole number", "--delay: must be a whole number"),
        ("params: file not found: x.toml", "--params: file not found: x.toml"),
        ("noise position std: must be >= 0", "--noise position std: must be >= 0"),
        ("faults.dropout/delay: need an estimator", "--dropout/--delay: need an estimator"),
        ("x0: expected shape (6,)", "x0: expected shape (6,)"),  # no such flag: as it is
        ("--dt: already a flag", "--dt: already a flag"),
    ],
)
def test_cli_spells_fields_as_flags(message, shown):
    opts = [
        click.option("--dt", type=float),
        click.option("--delay", type=int),
        click.option("--dropout", type=float),
        click.option("--noise"),
        click.option("--params", "params_file"),
    ]
    r = _cli(ConfigError(message), *opts)
    assert r.exit_code == 2
    assert r.output == f"error: {shown}\n"


def test_cli_real_command_keeps_naming_flags(tmp_path):
    from omnihinf.cli import main

    r = CliRunner().invoke(main, ["simulate", "--path", "path1", "--dt", "5", "--duration", "1"])
    assert r.exit_code == 2 and "error: --dt:" in r.output
