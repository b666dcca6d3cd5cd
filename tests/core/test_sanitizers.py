"""The exported core built under AddressSanitizer and UndefinedBehaviorSanitizer: a
closed loop and a fuzz of the controller and filter (random, NaN, infinite, huge and
denormal inputs) run with no report, every torque finite."""

import shutil
import subprocess
from pathlib import Path

import pytest

from omnihinf.codegen import LIBRARY_SOURCES, generate

CC = shutil.which("gcc") or shutil.which("cc")
pytestmark = [
    pytest.mark.core,
    pytest.mark.skipif(CC is None, reason="no C compiler (gcc/cc) on PATH"),
]
LIB_SRC = list(LIBRARY_SOURCES)
FUZZ = Path(__file__).parents[1] / "c" / "fuzz_main.c"


def _sanitizer_build(folder, float32=False, **kw):
    generate(folder, float32=float32, **kw)
    shutil.copy(FUZZ, folder / "fuzz_main.c")
    flags = [
        "-std=c99",
        "-O1",
        "-g",
        "-Wall",
        "-Wextra",
        "-Werror",
        "-pedantic",
        "-fsanitize=address,undefined",
        "-fno-sanitize-recover=all",
        "-fno-omit-frame-pointer",
    ]
    r = subprocess.run(
        [CC, *flags, "-o", "fuzz", "fuzz_main.c", *LIB_SRC, "-lm"],
        cwd=folder,
        capture_output=True,
        text=True,
    )
    if r.returncode and "sanitize" in r.stderr:
        pytest.skip(f"the compiler cannot build with sanitizers: {r.stderr[:200]}")
    assert r.returncode == 0, r.stderr
    return folder / "fuzz"


@pytest.mark.parametrize("float32", [False, True])
def test_loop_and_fuzz_clean_under_asan_ubsan(tmp_path, float32):
    exe = _sanitizer_build(tmp_path, float32)
    env = {
        "ASAN_OPTIONS": "detect_leaks=1:abort_on_error=0",
        "UBSAN_OPTIONS": "print_stacktrace=1:halt_on_error=1",
    }
    r = subprocess.run([str(exe), "20000"], capture_output=True, text=True, timeout=300, env=env)
    assert r.returncode == 0, r.stdout + r.stderr
    assert "runtime error" not in r.stderr and "AddressSanitizer" not in r.stderr
    assert "every torque finite" in r.stdout


def test_scaled_double_solve_clean_under_asan_ubsan(tmp_path):
    """The light robot at 20 ms: its double build runs the scaled Riccati solve (the
    unscaled problem's condition number is above 1e8); the same loop and fuzz, clean."""
    from omnihinf.model.params import PRESETS

    # rho: twice the rho_min that check_rho states for this period
    exe = _sanitizer_build(tmp_path, params=PRESETS["light"], dt=0.02, rho=0.19)
    cfg = (tmp_path / "omnihinf_config.h").read_text()
    assert "#define OMNIHINF_SCALE {1.0, 1.0, 1.0, 1.0, 1.0, 1.0}" not in cfg
    r = subprocess.run([str(exe), "2000"], capture_output=True, text=True, timeout=300)
    assert r.returncode == 0, r.stdout + r.stderr
    assert "runtime error" not in r.stderr and "AddressSanitizer" not in r.stderr
    assert "every torque finite" in r.stdout
