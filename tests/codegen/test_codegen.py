"""``omnihinf codegen``: the exported C folder compiles warning-free as strict C99, equals
the Python controller when loaded with ctypes, and its float32 build tracks the paths."""

import json
import shutil
import subprocess
import sys

import numpy as np
import pytest

from omnihinf.codegen import (
    CORE_FILES,
    DESCRIPTION_FILE,
    FLOAT32_COND_MAX,
    GENERATED,
    LIBRARY_SOURCES,
    TARGET_FILES,
    conditioning,
    generate,
    solve_scaling,
)
from omnihinf.codegen.hostlib import build_host
from omnihinf.control.hinf import HInfController, check_rho
from omnihinf.control.tuning import tune
from omnihinf.errors import ConfigError
from omnihinf.estimation.filters import (
    DEFAULT_NOISE,
    DEFAULT_THETA,
    HInfKalmanFilter,
    default_filter_tuning,
    make_estimator,
)
from omnihinf.model.equations import OmniModel
from omnihinf.model.params import PRESETS
from omnihinf.sim.metrics import rmse
from omnihinf.sim.plants import AnalyticPlant
from omnihinf.sim.references import get_reference

CC = shutil.which("gcc") or shutil.which("cc")
pytestmark = [
    pytest.mark.core,
    pytest.mark.skipif(CC is None, reason="no C compiler (gcc/cc) on PATH"),
]
STRICT = ["-std=c99", "-O2", "-Wall", "-Wextra", "-Werror", "-pedantic"]
LIB_SRC = list(LIBRARY_SOURCES)


def _build(folder, float32=False, **kw):
    generate(folder, float32=float32, **kw)
    return build_host(folder)


def test_generated_folder_builds_strict_c99_and_runs(tmp_path):
    for f32 in (False, True):
        out = tmp_path / ("f32" if f32 else "f64")
        files = generate(out, float32=f32)
        names = sorted(str(p.relative_to(out)) for p in files)
        expected = CORE_FILES + GENERATED + (DESCRIPTION_FILE,)
        assert names == sorted(expected + tuple(f"targets/{f}" for f in TARGET_FILES))
        r = subprocess.run(["make", "-C", str(out), f"CC={CC}"], capture_output=True, text=True)
        assert r.returncode == 0, r.stderr + r.stdout
        assert "warning" not in (r.stderr + r.stdout).lower()
        run = subprocess.run([str(out / "example")], capture_output=True, text=True, timeout=60)
        assert run.returncode == 0, run.stdout + run.stderr
        vals = dict(line.split() for line in run.stdout.splitlines()[1:])
        assert vals["errors"] == "0"
        assert 0 < float(vals["rmse_x_m"]) < 1e-3 and 0 < float(vals["rmse_theta_rad"]) < 1e-2
        assert "float32" in run.stdout if f32 else "float64" in run.stdout


def test_ctypes_loop_equals_python_controller(tmp_path):
    """The generated double build, closed around the NumPy plant from Python, gives the
    Python controller's torques to 1e-12 relative (the same core and constants)."""
    lib = _build(tmp_path)
    m = OmniModel()
    py = HInfController(m, saturate=True)
    ref_np = HInfController(m, saturate=True, backend="numpy")
    plant = AnalyticPlant(m, backend="numpy")
    ref = get_reference("path1")
    t = np.arange(1500) * 1e-3
    xr, _ = ref.sample(t)
    x = plant.reset(ref.initial_state())
    worst = worst_np = 0.0
    for k in range(t.size):
        st, u = lib.step(x, xr[k])
        assert st == 0
        u_py = py.step(t[k], x, xr[k])
        u_np = ref_np.step(t[k], x, xr[k])
        scale = max(np.abs(u_py).max(), 1e-30)
        worst = max(worst, np.abs(u - u_py).max() / scale)
        worst_np = max(worst_np, np.abs(u - u_np).max() / scale)
        x = plant.advance(u, 1e-3)
    assert worst <= 1e-12, worst
    assert worst_np <= 1e-7, worst_np  # and the NumPy reference, to its tolerance


def test_ctypes_status_codes_and_last_good_torque(tmp_path):
    lib = _build(tmp_path)
    x = np.array([0.01, 0.0, 0.0, 0.0, 0.1, 0.0])
    st, u0 = lib.step(x, np.zeros(6))
    assert st == 0 and np.all(np.isfinite(u0))
    st, u = lib.step(np.full(6, np.nan), np.zeros(6))
    assert st == -1
    np.testing.assert_array_equal(u, u0)
    assert lib.dll.omnihinf_ctrl_step(None, None, None, None) == -9


def _track(lib, path, seconds):
    ref = get_reference(path)
    t = np.arange(int(round(seconds / 1e-3))) * 1e-3
    xr, _ = ref.sample(t)
    x = lib.arr(ref.initial_state())
    X = np.empty((t.size, 6))
    for k in range(t.size):
        X[k] = x
        st, u = lib.step(x, xr[k])
        assert st == 0, (path, k, st)
        ua = lib.arr(u)
        lib.dll.omnihinf_plant_step(x.ctypes.data, ua.ctypes.data, 1e-3)
    return rmse(X, xr)


@pytest.mark.slow
def test_float32_build_tracks_paths_within_twice_double(tmp_path):
    """Each of the six paths (20 s): the float32 build's position and heading RMSE stay
    within 2x the double build's."""
    d = _build(tmp_path / "d")
    f = _build(tmp_path / "f", float32=True)
    for path in ("path1", "path2", "path3", "path4", "path5", "path6"):
        rd, rf = _track(d, path, 20.0), _track(f, path, 20.0)
        for i in (0, 2, 4):
            assert rf[i] <= 2.0 * rd[i], (path, i, rf[i], rd[i])


def test_codegen_bad_input(tmp_path):
    with pytest.raises(ConfigError, match="dt"):
        generate(tmp_path / "a", dt=-1.0)
    with pytest.raises(ConfigError, match="form"):
        generate(tmp_path / "b", form="curved")
    with pytest.raises(ConfigError, match="rho"):
        generate(tmp_path / "c", rho=1e-9)


def test_codegen_cli(tmp_path):
    out = tmp_path / "robot_c"
    toml = tmp_path / "robot.toml"
    toml.write_text("M = 12.0\nJ = 0.5\n")
    r = subprocess.run(
        [
            sys.executable,
            "-m",
            "omnihinf",
            "codegen",
            "--params",
            str(toml),
            "--dt",
            "0.002",
            "--float32",
            "--out",
            str(out),
        ],
        capture_output=True,
        text=True,
    )
    assert r.returncode == 0, r.stderr
    cfg = (out / "omnihinf_config.h").read_text()
    assert "#define OMNIHINF_M OH_R(12.0)" in cfg and "#define OMNIHINF_DT OH_R(0.002)" in cfg
    bad = subprocess.run(
        [sys.executable, "-m", "omnihinf", "codegen", "--dt", "0", "--out", str(out)],
        capture_output=True,
        text=True,
    )
    assert bad.returncode == 2 and bad.stderr.startswith("error:")


ARM = shutil.which("arm-none-eabi-gcc")


@pytest.mark.skipif(
    ARM is None, reason="arm-none-eabi-gcc not installed (Debian: gcc-arm-none-eabi)"
)
def test_float32_build_compiles_for_cortex_m4(tmp_path):
    """The --float32 library compiles warning-free for a Cortex-M4F; the code size and
    the worst-case stack of one controller step are reported (benchmarks/embedded.py)."""
    sys.path.insert(0, str(__import__("pathlib").Path(__file__).parents[2] / "benchmarks"))
    from embedded import arm_report

    rep = arm_report(tmp_path)
    print(f"cortex-m4 float32: text {rep['text_bytes']} B, step stack {rep['step_stack_bytes']} B")
    assert rep["text_bytes"] > 0 and 0 < rep["step_stack_bytes"] < 4096


NM = shutil.which("nm")
LIBM = {"sin", "cos", "sincos", "tanh", "sqrt", "fabs", "fmod", "log", "exp"}


@pytest.mark.skipif(NM is None, reason="nm (binutils) not installed")
def test_library_needs_only_libm_and_no_heap(tmp_path):
    """The exported objects reference nothing outside libm (plus the memset / memmove the
    compiler emits for its own loops): no malloc, no stdio, no globals of a C library."""
    for f32 in (False, True):
        out = tmp_path / str(f32)
        generate(out, float32=f32)
        subprocess.run([CC, *STRICT, "-c", *LIB_SRC], cwd=out, check=True)
        r = subprocess.run(
            [NM, "-u", *[s.replace(".c", ".o") for s in LIB_SRC]],
            cwd=out,
            capture_output=True,
            text=True,
            check=True,
        )
        undefined = {
            line.split()[-1] for line in r.stdout.splitlines() if line.strip().startswith("U ")
        }
        external = {s for s in undefined if not s.startswith(("oh_", "omnihinf_"))}
        allowed = LIBM | {f + "f" for f in LIBM} | {"memset", "memmove", "memcpy"}
        assert external <= allowed, external - allowed


def _filter_loop(lib, model, steps, seed=3):
    """The generated filter and the Python H-inf KF fed the same y and u, step by step.

    The inputs come from a closed loop of the Python controller on the NumPy plant with
    seeded sensor noise; returns the worst relative differences of the estimates against
    the Python filter on the C path and on the NumPy reference path."""
    from omnihinf.sim.sensors import Sensor

    dt = 1e-3
    kf = make_estimator("hinf", model, dt, DEFAULT_NOISE, theta=DEFAULT_THETA)
    Q, R = default_filter_tuning(model.params, dt, DEFAULT_NOISE)
    kf_np = HInfKalmanFilter(model, dt, Q, R, theta=DEFAULT_THETA, backend="numpy")
    ctrl = HInfController(model, saturate=True)
    plant = AnalyticPlant(model, backend="numpy")
    sensor = Sensor(*DEFAULT_NOISE, seed=seed)
    ref = get_reference("path2")
    xr, _ = ref.sample(np.arange(steps) * dt)
    x = plant.reset(ref.initial_state())
    for f in (kf, kf_np):
        f.reset(x)
    lib.reset(x)
    worst = worst_np = 0.0
    for k in range(steps):
        y = sensor.measure(x)
        assert lib.update(y) == 0
        kf.update(y)
        kf_np.update(y)
        xh = lib.state()
        scale = np.abs(kf.x).max() + 1e-3
        worst = max(worst, np.abs(xh - kf.x).max() / scale)
        worst_np = max(worst_np, np.abs(xh - kf_np.x).max() / scale)
        u = ctrl.step(k * dt, kf.x, xr[k])
        assert lib.predict(u) == 0
        kf.predict(u)
        kf_np.predict(u)
        x = plant.advance(u, dt)
    return worst, worst_np


def test_ctypes_filter_equals_python_filter(tmp_path):
    """The generated double filter's estimate equals the Python H-inf KF's at every step
    (update and predict), with sensor noise: a filter with other baked-in matrices (a
    scaled R^-1, another theta or P0) fails this."""
    m = OmniModel()
    worst, worst_np = _filter_loop(_build(tmp_path), m, 1500)
    assert worst <= 1e-10, worst
    assert worst_np <= 1e-7, worst_np


def test_ctypes_filter_comparison_catches_a_scaled_rinv(tmp_path):
    """The comparison can fail: the same folder with the baked-in R^-1 scaled by 1.1
    differs from the Python filter."""
    generate(tmp_path, OmniModel().params)
    cfg = tmp_path / "omnihinf_config.h"
    lines = cfg.read_text().splitlines()
    for i, line in enumerate(lines):
        if line.startswith("#define OMNIHINF_FRINV {"):
            vals = [float(v) * 1.1 for v in line.split("{")[1].rstrip("}").split(",")]
            lines[i] = "#define OMNIHINF_FRINV {" + ", ".join(f"{v:.17g}" for v in vals) + "}"
    cfg.write_text("\n".join(lines) + "\n")
    worst, _ = _filter_loop(build_host(tmp_path), OmniModel(), 300)
    assert worst > 1e-4, worst


def test_float32_filter_follows_python_filter(tmp_path):
    m = OmniModel()
    worst, _ = _filter_loop(_build(tmp_path, float32=True), m, 1500)
    assert worst <= 1e-3, worst


def _sweep_module():
    sys.path.insert(0, str(__import__("pathlib").Path(__file__).parents[2] / "benchmarks"))
    import float32_sweep

    return float32_sweep


@pytest.mark.slow
def test_float32_robot_sample_tracks_like_double(tmp_path):
    """A sample of the float32 sweep (benchmarks/float32_sweep.py): the light and heavy
    presets at slow rates and two drawn robots; filter and controller in the loop, no
    error status on any step, position RMSE within 2x the double build's."""
    fs = _sweep_module()
    sample = [r for r in fs.robots(8) if r[0] in ("light@20ms", "heavy@5ms", "drawn4", "drawn7")]
    assert len(sample) == 4
    for name, p, dt in sample:
        rho, _ = fs.weights_rho(p, dt)
        d = _build(tmp_path / f"{name}d", params=p, dt=dt, rho=rho)
        f = _build(tmp_path / f"{name}f", float32=True, params=p, dt=dt, rho=rho)
        for path in ("path1", "path4"):
            rd, rf = fs.track(d, d, path, dt, 4.0), fs.track(f, d, path, dt, 4.0)
            assert rd["ctrl_errors"] == rd["filter_errors"] == 0, (name, path, rd)
            assert rf["ctrl_errors"] == rf["filter_errors"] == 0, (name, path, rf)
            assert rf["rmse_pos"] <= 2.0 * rd["rmse_pos"], (name, path, rf, rd)


def test_float32_scaling_balances_the_solve():
    """The scaling is powers of two, and the scaled problem of every preset is well
    conditioned where the unscaled one is not (the light robot's: 4e7)."""
    for name in ("default", "light", "heavy"):
        p = PRESETS[name]
        m, w = OmniModel(p), tune(p, 1e-3, "rigid")
        D = solve_scaling(m, w)
        np.testing.assert_array_equal(np.exp2(np.round(np.log2(D))), D)
        assert conditioning(m, w, D)["worst"] < 100
    p = PRESETS["light"]
    assert conditioning(OmniModel(p), tune(p, 1e-3, "rigid"), np.ones(6))["worst"] > 1e6


def test_float32_refused_at_generation_time_with_the_reason(tmp_path):
    """rho at 1.01 rho_min makes the closed loop nearly marginal: the float32 build would
    return error statuses (benchmarks show it), so codegen --float32 refuses it, naming
    the condition number; the double build is written."""
    p = PRESETS["default"]
    rmin = check_rho(OmniModel(p), tune(p, 1e-3, "rigid"))
    with pytest.raises(ConfigError, match=r"^float32: .*condition number .*double build"):
        generate(tmp_path / "f", p, rho=1.01 * rmin, float32=True)
    assert not (tmp_path / "f" / "omnihinf_config.h").exists()
    generate(tmp_path / "d", p, rho=1.01 * rmin)
    assert FLOAT32_COND_MAX >= 100


def test_stored_float32_sweep_meets_targets():
    """The stored sweep (benchmarks/runs/float32_sweep.json, the figures of docs/core.md):
    50 drawn robots and the presets, six paths each; recomputed from the per-path records."""
    fs = _sweep_module()
    doc = json.loads(fs.OUT.read_text())
    recs = doc["robots"]
    assert sum(r["name"].startswith("drawn") for r in recs) >= 50
    assert {r["name"] for r in recs} >= {"light@1ms", "heavy@1ms", "light@20ms", "heavy@20ms"}
    for r in recs:
        if "refused" in r:
            assert r["refused"].startswith("float32:")
            continue
        assert set(r["paths"]) == set(fs.PATHS), r["name"]
        for path, c in r["paths"].items():
            assert c["float32"]["ctrl_errors"] == c["float32"]["filter_errors"] == 0, (r, path)
            assert c["float32"]["rmse_pos"] <= 2.0 * c["double"]["rmse_pos"], (r["name"], path)
    assert doc["summary"] == fs.summary(recs)
