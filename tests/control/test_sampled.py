"""The sampled-data design (``design="discrete"``): the discretisation, the sampled game's
Riccati equation and rho_min, the tuning across rates, the compiled core against the
NumPy reference, the CLI and codegen, and the stored rate figures."""

import importlib.util
import json
import shutil
import subprocess
from pathlib import Path

import numpy as np
import pytest
import scipy.linalg as sla
from click.testing import CliRunner

from omnihinf import core as C
from omnihinf.control.hinf import HInfController, check_rho
from omnihinf.control.sampled import (
    rho_min_sampled,
    sampled_feasible,
    sampled_game,
    solve_sampled,
    zoh,
)
from omnihinf.control.tuning import HInfWeights, closed_loop_poles, design_rho_min, tune
from omnihinf.errors import ConfigError, RiccatiError
from omnihinf.model.equations import OmniModel
from omnihinf.model.linearisation import linearise
from omnihinf.model.params import PRESETS, RobotParams
from omnihinf.riccati import (
    check_dare_solution,
    dare_residual,
    solve_hinf_care,
    solve_hinf_dare,
)

ROOT = Path(__file__).resolve().parents[2]
DTS = (1e-3, 1e-2, 2e-2)
core = pytest.mark.skipif(not C.HAVE_CORE, reason="compiled core not built")


def _rest(model=None):
    return linearise(model or OmniModel(), np.zeros(6), np.zeros(4))


def _moving():
    x = np.array([0.3, 0.4, -0.2, 0.3, 0.7, 0.6])
    return linearise(OmniModel(), x, np.array([0.01, -0.02, 0.015, 0.005]))


@pytest.mark.parametrize("dt", DTS)
def test_zoh_is_the_exact_hold(dt):
    A, B = _moving()
    F, Gam = zoh(A, dt)
    M = sla.expm(np.block([[A, np.eye(6)], [np.zeros((6, 12))]]) * dt)
    np.testing.assert_allclose(F, sla.expm(A * dt), rtol=1e-13, atol=1e-15)
    np.testing.assert_allclose(Gam, M[:6, 6:], rtol=1e-13, atol=1e-16)


@pytest.mark.parametrize("dt", DTS)
def test_dare_backends_agree_and_solution_checks(dt):
    A, B = _moving()
    w = tune(RobotParams(), dt, design="discrete")
    g = sampled_game(A, B, w.Q, w.r, w.rho, dt)
    P = solve_hinf_dare(g.F, g.Sd, g.Qd, w.rho, g.Ld, method="sda")
    # scipy's DARE on the stacked input [G, Gamma] with the indefinite weight
    E = np.hstack([g.Gamma @ B, g.Gamma])
    Rbar = sla.block_diag((w.r / 2) * dt * np.eye(4), -(w.rho**2) * dt * np.eye(6))
    P2 = solve_hinf_dare(g.F, g.Sd, g.Qd, w.rho, g.Ld, method="scipy", E=E, Rbar=Rbar)
    np.testing.assert_allclose(P2, P, rtol=1e-7, atol=1e-9 * np.abs(P).max())
    # Newton-Hewer from a perturbed start converges to the same solution
    P3 = solve_hinf_dare(g.F, g.Sd, g.Qd, w.rho, g.Ld, method="newton", P0=P * 1.05)
    np.testing.assert_allclose(P3, P, rtol=1e-10)
    assert np.abs(dare_residual(g.F, g.Sd, g.Qd, P)).max() < 1e-10 * np.abs(P).max()
    with pytest.raises(RiccatiError, match="positive definite"):
        check_dare_solution(g.F, g.Sd, g.Qd, -P)


def test_discrete_tends_to_the_continuous_game():
    """As dt -> 0 the sampled game's P tends to eq. (52)'s and K to its saddle point
    (2/r) B'P, twice the paper's printed gain; the gap shrinks like dt."""
    A, B = _moving()
    w = tune(RobotParams(), 1e-3)
    Pc = solve_hinf_care(A, B, w.Q, w.r, w.rho)
    Kc = 2.0 * B.T @ Pc / w.r
    gaps = []
    for dt in (1e-3, 1e-4):
        P, K = solve_sampled(A, B, w.Q, w.r, w.rho, dt, method="sda")
        gaps.append(np.abs(K - Kc).max() / np.abs(Kc).max())
        assert np.abs(P - Pc).max() / np.abs(Pc).max() < 50 * dt
    assert gaps[1] < 0.2 * gaps[0] and gaps[1] < 1e-2


@pytest.mark.parametrize("dt", DTS)
def test_rho_min_sampled_is_the_feasibility_boundary(dt):
    A, B = _rest()
    w = tune(RobotParams(), dt, design="discrete")
    rmin = rho_min_sampled(A, B, w.Q, w.r, dt, rtol=1e-4)
    assert sampled_feasible(A, B, w.Q, w.r, 1.001 * rmin, dt)
    assert not sampled_feasible(A, B, w.Q, w.r, 0.99 * rmin, dt)
    assert w.rho_min == pytest.approx(design_rho_min(A, B, w.Q, w.r, "discrete", dt), rel=2e-3)
    with pytest.raises(RiccatiError):
        g = sampled_game(A, B, w.Q, w.r, 0.9 * rmin, dt)
        solve_hinf_dare(g.F, g.Sd, g.Qd, 0.9 * rmin, g.Ld, method="sda")


@pytest.mark.parametrize("design", ["continuous", "discrete"])
@pytest.mark.parametrize("dt", [1e-3, 8e-3, 1e-2, 2e-2])
def test_one_rho_min_for_tune_controller_and_codegen(design, dt):
    """The default tuning's rho passes the controller's and codegen's check at every dt
    (codegen used to refuse its own default rho from dt = 8 ms up)."""
    w = tune(RobotParams(), dt, design=design)
    rmin = check_rho(OmniModel(), w, design, dt)
    assert rmin == pytest.approx(w.rho_min, rel=1e-9)
    assert w.rho == pytest.approx(2 * rmin)
    HInfController(OmniModel(), dt, weights=w, design=design, backend="numpy")
    with pytest.raises(ConfigError, match=f"rho_min = .* of the {design} design"):
        HInfController(OmniModel(), dt, weights=HInfWeights(w.Q, w.r, 0.9 * rmin), design=design)


@pytest.mark.parametrize("preset", sorted(PRESETS))
def test_discrete_tuning_keeps_the_bandwidth(preset):
    """The discrete design keeps omega_c = 60 rad/s at 100 and 50 Hz (the continuous
    rule drops it to 0.06/dt) and its sampled closed loop's fastest pole is omega_c."""
    p = PRESETS[preset]
    A, B = _rest(OmniModel(p))
    for dt in DTS:
        w = tune(p, dt, design="discrete")
        assert w.omega_c == 60.0 and w.design == "discrete"
        lam = np.abs(closed_loop_poles(A, B, w.Q, w.r, w.rho, "discrete", dt)).max()
        assert lam == pytest.approx(60.0, rel=2e-3)
    assert tune(p, 1e-2).omega_c == pytest.approx(6.0)
    with pytest.raises(ConfigError, match="omega_c: .* infeasible at dt = 0.02"):
        tune(p, 2e-2, design="discrete", omega_c=100.0)


def test_design_is_checked():
    with pytest.raises(ConfigError, match="design: unknown 'zoh'"):
        HInfController(OmniModel(), 1e-2, design="zoh")


def _states(n, seed=0):
    rng = np.random.default_rng(seed)
    X = rng.normal(size=(n, 6)) * [0.5, 0.3, 0.5, 0.3, 2.0, 0.5]
    return X, rng.normal(size=(n, 4)) * 0.01


@core
@pytest.mark.parametrize("smooth", [False, True])
@pytest.mark.parametrize("dt", DTS)
def test_c_backend_equals_numpy_reference(dt, smooth):
    """The compiled step (oh_dare.c) gives the NumPy reference's P, K and torque to 1e-9
    (5e-9 with the stiff tanh friction slope) along a slowly moving sequence of states
    (the warm Newton-Hewer path; the core accepts at 1e-11 relative error of P)."""
    m = OmniModel()
    kw = dict(dt=dt, design="discrete", smooth_friction=smooth, saturate=True)
    cc = HInfController(m, backend="c", **kw)
    cn = HInfController(m, backend="numpy", **kw)
    X, U = _states(2)
    worst = 0.0
    for k in range(60):
        x = X[0] + (X[1] - X[0]) * k / 60
        xr = x + 0.01 * np.sin(k + np.arange(6))
        uc, un = cc.step(k * dt, x, xr), cn.step(k * dt, x, xr)
        for a, b in ((cc.P, cn.P), (cc.K, cn.K), (uc, un)):
            worst = max(worst, np.abs(a - b).max() / np.abs(b).max())
    assert worst < (5e-9 if smooth else 1e-9), worst
    assert cc.stats.newton.fallbacks == 1  # only the first step's cold solve
    assert cc.stats.newton.iterations > 0


@core
def test_c_backend_extrapolated_warm_start_survives_jumps():
    """The core's warm start extrapolated along its last two solutions: along a moving
    sequence at 1 kHz, then after a jump of the state (the extrapolation far off, the
    retry from the last solution), the NumPy reference's P, K and torque to 1e-9."""
    m = OmniModel()
    kw = dict(dt=1e-3, design="discrete", saturate=True)
    cc = HInfController(m, backend="c", **kw)
    cn = HInfController(m, backend="numpy", **kw)
    X, _ = _states(3, seed=4)
    worst, n = 0.0, 200
    for k in range(n):
        x = X[0] + (X[1] - X[0]) * k / n if k < n - 5 else X[2]  # the last 5: a jump
        xr = x + 0.01 * np.sin(0.01 * k + np.arange(6))
        uc, un = cc.step(k * 1e-3, x, xr), cn.step(k * 1e-3, x, xr)
        for a, b in ((cc.P, cn.P), (cc.K, cn.K), (uc, un)):
            worst = max(worst, np.abs(a - b).max() / np.abs(b).max())
    assert worst < 1e-9, worst
    assert cc.stats.fallbacks == 0


@core
def test_c_backend_wheel_mask_and_first_solve_failure():
    m = OmniModel()
    cc = HInfController(m, 1e-2, design="discrete", backend="c")
    cn = HInfController(m, 1e-2, design="discrete", backend="numpy")
    for c in (cc, cn):
        c.set_wheel_mask([1, 0, 1, 1])
    x = np.array([0.1, 0.2, -0.1, 0.0, 0.3, 0.1])
    np.testing.assert_allclose(cc.gain(x), cn.gain(x), rtol=1e-9, atol=1e-12)
    assert np.all(cc.K[1] == 0)
    # a rho below the sampled game's rho_min: no solution, a typed error
    w = tune(RobotParams(), 1e-2, design="discrete")
    bad = HInfController(m, 1e-2, design="discrete", backend="c")
    bad.weights = HInfWeights(w.Q, w.r, 0.5 * w.rho_min)
    with pytest.raises(RiccatiError, match="discrete design"):
        bad.step(0.0, x, np.zeros(6))
    assert C.STATUS[C.ERR_CONCAVE].startswith("rho^2")


def test_cli_simulate_and_codegen_bake_the_design(tmp_path):
    from omnihinf.cli import main

    runner = CliRunner()
    out = tmp_path / "run"
    r = runner.invoke(
        main,
        ["simulate", "--path", "path3", "--dt", "0.01", "--duration", "2"]
        + ["--design", "discrete", "--out", str(out)],
    )
    assert r.exit_code == 0, r.output
    m = json.loads((out / "metrics.json").read_text())
    assert m["design"] == "discrete" and m["omega_c"] == 60.0
    gen = tmp_path / "gen"
    r = runner.invoke(main, ["codegen", "--dt", "0.01", "--design", "discrete", "--out", str(gen)])
    assert r.exit_code == 0, r.output
    cfg = (gen / "omnihinf_config.h").read_text()
    assert "#define OMNIHINF_DESIGN 1.0" in cfg and "#define OMNIHINF_DT 0.01" in cfg
    r = runner.invoke(main, ["codegen", "--dt", "0.01", "--out", str(tmp_path / "g2")])
    assert r.exit_code == 0, r.output  # its own default rho is accepted at 100 Hz
    r = runner.invoke(main, ["simulate", "--path", "path1", "--design", "zoh"])
    assert r.exit_code == 2
    r = runner.invoke(main, ["simulate", "--path", "path1", "--dt", "0.01", "--duration", "1"])
    assert r.exit_code == 0 and "omega_c = 6 rad/s" in r.output and "--design discrete" in r.output


CC = shutil.which("gcc") or shutil.which("cc")


@core
@pytest.mark.skipif(CC is None, reason="no C compiler")
def test_generated_discrete_controller_equals_python(tmp_path):
    """The exported library with the discrete design baked in gives the Python
    controller's torques (ctypes, 100 Hz, closed around the NumPy plant)."""
    import ctypes

    from omnihinf.codegen import LIBRARY_SOURCES, generate
    from omnihinf.sim.plants import AnalyticPlant
    from omnihinf.sim.references import get_reference

    dt = 1e-2
    generate(tmp_path, dt=dt, design="discrete")
    lib = tmp_path / "lib.so"
    subprocess.run(
        [CC, "-std=c99", "-O2", "-Wall", "-Wextra", "-Werror", "-pedantic", "-fPIC", "-shared"]
        + ["-o", str(lib), *LIBRARY_SOURCES, "-lm"],
        cwd=tmp_path,
        check=True,
        capture_output=True,
    )
    dll = ctypes.CDLL(str(lib))
    dll.omnihinf_ctrl_size.restype = ctypes.c_size_t
    vp = ctypes.c_void_p
    dll.omnihinf_ctrl_init.argtypes = [vp]
    dll.omnihinf_ctrl_step.argtypes = [vp, vp, vp, vp]
    buf = ctypes.create_string_buffer(dll.omnihinf_ctrl_size())
    assert dll.omnihinf_ctrl_init(buf) == 0
    m = OmniModel()
    py = HInfController(m, dt, saturate=True, design="discrete", backend="numpy")
    plant = AnalyticPlant(m, backend="numpy")
    ref = get_reference("path1")
    xr, _ = ref.sample(np.arange(300) * dt)
    x = plant.reset(ref.initial_state())
    worst = 0.0
    for k in range(300):
        u = np.zeros(4)
        xa, xra = np.ascontiguousarray(x), np.ascontiguousarray(xr[k])
        assert dll.omnihinf_ctrl_step(buf, xa.ctypes.data, xra.ctypes.data, u.ctypes.data) == 0
        u_py = py.step(k * dt, x, xr[k])
        worst = max(worst, np.abs(u - u_py).max() / max(np.abs(u_py).max(), 1e-30))
        x = plant.advance(u, dt)
    assert worst < 1e-8, worst


# ------------------------------------------------------------------ stored figures
def _rates():
    spec = importlib.util.spec_from_file_location(
        "omnihinf_sampled_rates", ROOT / "benchmarks" / "sampled_rates.py"
    )
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    return mod


STORED = json.loads((ROOT / "benchmarks" / "runs" / "sampled_rates.json").read_text())["cases"]


@core
def test_stored_rate_figures_recompute():
    """One stored case (full length, 100 Hz, discrete) recomputed to 1e-6."""
    mod = _rates()
    got = mod.case("path3", "default", 1e-2, "discrete")
    want = STORED[mod.key("path3", "default", 1e-2, "discrete")]
    for k in ("rmse_pos", "rmse_heading", "peak_torque", "rho"):
        assert got[k] == pytest.approx(want[k], rel=1e-6), k


def test_stored_rate_figures_meet_the_targets():
    """On every path and preset of the stored runs: 100 Hz with the discrete design
    within 3x of the 1 kHz default (continuous) position RMSE, and the discrete design
    at 1 kHz at least as accurate in position as the continuous one."""
    mod = _rates()
    for path in mod.PATHS:
        for preset in mod.PRESET_NAMES:
            base = STORED[mod.key(path, preset, 1e-3, "continuous")]["rmse_pos"]
            d1k = STORED[mod.key(path, preset, 1e-3, "discrete")]["rmse_pos"]
            d100 = STORED[mod.key(path, preset, 1e-2, "discrete")]["rmse_pos"]
            assert d100 <= 3.0 * base, (path, preset, d100 / base)
            assert d1k <= base, (path, preset)
            for dt in mod.DTS:
                assert STORED[mod.key(path, preset, dt, "discrete")]["controller_fallbacks"] == 0


def test_docs_table_is_rendered_from_the_stored_runs():
    import sys

    r = subprocess.run(
        [sys.executable, str(ROOT / "benchmarks" / "sampled_rates.py"), "--check"],
        capture_output=True,
        text=True,
    )
    assert r.returncode == 0, "run python benchmarks/sampled_rates.py --render"


@pytest.mark.skipif(CC is None, reason="no C compiler")
@pytest.mark.parametrize("dt", [1e-2, 1e-3])
def test_generated_float32_discrete_example_runs_clean(tmp_path, dt):
    """The exported example with --float32 --design discrete at 100 Hz and 1 kHz: no error
    status (no fallback to the last good P) on any step and the double build's tracking
    (to 1e-4 relative at 100 Hz, 1e-3 at 1 kHz)."""
    from omnihinf.codegen import generate

    vals = {}
    for f32 in (False, True):
        out = tmp_path / ("f32" if f32 else "f64")
        generate(out, dt=dt, design="discrete", float32=f32)
        r = subprocess.run(["make", "-C", str(out), f"CC={CC}"], capture_output=True, text=True)
        assert r.returncode == 0 and "warning" not in (r.stdout + r.stderr).lower(), r.stderr
        run = subprocess.run([str(out / "example")], capture_output=True, text=True, timeout=60)
        assert run.returncode == 0, run.stdout + run.stderr
        vals[f32] = dict(line.split() for line in run.stdout.splitlines()[1:])
        assert vals[f32]["errors"] == "0"
    # at 1 kHz the float32 filter's rounding alone moves the RMSE by a few 1e-4
    rel = 1e-4 if dt >= 1e-2 else 1e-3
    for k in ("rmse_x_m", "rmse_y_m", "rmse_theta_rad"):
        assert float(vals[True][k]) == pytest.approx(float(vals[False][k]), rel=rel)
