"""``omnihinf codegen``: the exported C folder compiles warning-free as strict C99, equals
the Python controller when loaded with ctypes, and its float32 build tracks the paths."""

import ctypes
import shutil
import subprocess
import sys

import numpy as np
import pytest

from omnihinf.control.hinf import HInfController
from omnihinf.core.codegen import CORE_FILES, GENERATED, LIBRARY_SOURCES, generate
from omnihinf.errors import ConfigError
from omnihinf.model.equations import OmniModel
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
    lib = folder / "libomnihinf.so"
    subprocess.run(
        [CC, *STRICT, "-fPIC", "-shared", "-o", str(lib), *LIB_SRC, "-lm"],
        cwd=folder,
        check=True,
        capture_output=True,
        text=True,
    )
    return _Lib(lib, np.float32 if float32 else np.float64)


class _Lib:
    """The generated API through ctypes, on numpy arrays."""

    def __init__(self, path, dtype):
        self.dll = ctypes.CDLL(str(path))
        self.dtype = dtype
        for name in ("omnihinf_ctrl_size", "omnihinf_filter_size"):
            getattr(self.dll, name).restype = ctypes.c_size_t
        real = ctypes.c_float if dtype == np.float32 else ctypes.c_double
        vp = ctypes.c_void_p
        self.dll.omnihinf_plant_step.argtypes = [vp, vp, real]
        self.dll.omnihinf_ctrl_init.argtypes = [vp]
        self.dll.omnihinf_ctrl_step.argtypes = [vp, vp, vp, vp]
        self.dll.omnihinf_ctrl_applied.argtypes = [vp, vp]
        self.ctrl = ctypes.create_string_buffer(self.dll.omnihinf_ctrl_size())
        self.filt = ctypes.create_string_buffer(self.dll.omnihinf_filter_size())
        assert self.dll.omnihinf_ctrl_init(self.ctrl) == 0

    def arr(self, a):
        return np.ascontiguousarray(a, dtype=self.dtype)

    def step(self, x_hat, x_ref):
        xh, xr, u = self.arr(x_hat), self.arr(x_ref), np.zeros(4, self.dtype)
        st = self.dll.omnihinf_ctrl_step(self.ctrl, xh.ctypes.data, xr.ctypes.data, u.ctypes.data)
        return st, u.astype(float)

    def applied(self, u):
        self.dll.omnihinf_ctrl_applied(self.ctrl, self.arr(u).ctypes.data)


def test_generated_folder_builds_strict_c99_and_runs(tmp_path):
    for f32 in (False, True):
        out = tmp_path / ("f32" if f32 else "f64")
        files = generate(out, float32=f32)
        assert sorted(p.name for p in files) == sorted(CORE_FILES + GENERATED)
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
    sys.path.insert(0, str(__import__("pathlib").Path(__file__).parents[1] / "benchmarks"))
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
