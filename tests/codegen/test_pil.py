"""``omnihinf pil``: the generated code on emulated Cortex-M4F / Cortex-M7 cores (QEMU),
closed around the host's plant; the board skeletons of ``targets/`` compile."""

import json
import os
import shutil
import subprocess
import sys

import numpy as np
import pytest

from omnihinf.codegen import generate, pil
from omnihinf.codegen.hostlib import ToolMissing
from omnihinf.errors import ConfigError
from omnihinf.model.params import PRESETS

TOOLS = ("qemu-system-arm", "arm-none-eabi-gcc")
MISSING = [t for t in TOOLS if shutil.which(t) is None]
needs_tools = pytest.mark.skipif(
    bool(MISSING),
    reason=f"{', '.join(MISSING)} not installed (Debian: {pil.PACKAGES})",
)
pytestmark = pytest.mark.core


@pytest.fixture(scope="module")
def m4f(tmp_path_factory):
    out = tmp_path_factory.mktemp("m4f")
    return out, pil.run_pil(PRESETS["light"], "path2", 1.0, "cortex-m4f", out)


@pytest.fixture(scope="module")
def m7(tmp_path_factory):
    out = tmp_path_factory.mktemp("m7")
    return out, pil.run_pil(PRESETS["heavy"], "path1", 1.0, "cortex-m7", out)


@needs_tools
def test_pil_cortex_m4f_float32_matches_host(m4f):
    """The float32 build on the emulated Cortex-M4F: no error status, the torques of the
    host float32 build fed the same inputs to 1e-3, the tracking of the host double run
    within 1.2x; instructions, stack and flash within the embedded budget."""
    out, m = m4f
    assert m["target"] == "cortex-m4f" and m["precision"] == "float32" and m["steps"] == 1000
    assert m["error_steps"] == {"ctrl": 0, "filter_update": 0, "filter_predict": 0}
    assert m["torques_vs_host_same_precision"]["max_rel"] <= 1e-3
    assert m["rmse_pos_ratio_to_host_double"] <= 1.2
    assert m["host_double"]["errors"] == 0
    ins = m["instructions_ctrl_step"]
    assert 1000 < ins["warm_mean"] <= 25_000, ins
    assert ins["first"] > ins["warm_mean"]  # the cold solve of the first step
    assert 0 < m["stack_api_bytes"] <= 1024
    assert 0 < m["library_flash_linked_bytes"] <= 20 * 1024
    assert m["library_flash_linked_bytes"] <= m["library_flash_bytes"]
    assert m["image_flash_bytes"] > m["library_flash_bytes"]
    assert 39 < m["instructions_per_tick"] < 41  # 25 MHz SysTick at 1 ns per instruction
    head = (out / "trajectory.csv").read_text().splitlines()
    assert head[0].startswith("t,x1,") and len(head) == 1001
    assert json.loads((out / "metrics.json").read_text())["rmse_pos"] == m["rmse_pos"]
    assert (out / "generated" / "targets" / "pil_m4f.elf").exists()


@needs_tools
def test_pil_cortex_m7_double_equals_host_double(m7):
    _, m = m7
    assert m["target"] == "cortex-m7" and m["precision"] == "float64"
    assert sum(m["error_steps"].values()) == 0
    assert m["torques_vs_host_same_precision"]["max_rel"] <= 1e-9
    assert m["rmse_pos_ratio_to_host_double"] <= 1.2
    assert 1000 < m["instructions_ctrl_step"]["warm_mean"] <= 22_000
    assert 0 < m["stack_api_bytes"] <= 1024
    assert 0 < m["library_flash_linked_bytes"] <= 20 * 1024


@needs_tools
def test_pil_cli(tmp_path):
    out = tmp_path / "run"
    r = subprocess.run(
        [sys.executable, "-m", "omnihinf", "pil", "--target", "cortex-m7", "--precision",
         "float32", "--duration", "0.1", "--path", "path3", "--out", str(out)],
        capture_output=True,
        text=True,
    )  # fmt: skip
    assert r.returncode == 0, r.stderr
    m = json.loads((out / "metrics.json").read_text())
    assert m["precision"] == "float32" and m["steps"] == 100 and m["path"] == "path3"
    bad = subprocess.run(
        [sys.executable, "-m", "omnihinf", "pil", "--target", "cortex-m7", "--duration",
         "-1", "--out", str(out)],
        capture_output=True,
        text=True,
    )  # fmt: skip
    assert bad.returncode == 2 and bad.stderr.startswith("error: --duration")


def test_pil_missing_tools_one_line_exit_4(tmp_path):
    """Without QEMU and the cross compiler: one line naming the Debian packages, exit 4."""
    env = {**os.environ, "PATH": os.path.dirname(sys.executable)}
    r = subprocess.run(
        [sys.executable, "-m", "omnihinf", "pil", "--target", "cortex-m4f", "--out",
         str(tmp_path / "x")],
        capture_output=True,
        text=True,
        env=env,
    )  # fmt: skip
    assert r.returncode == 4, r.stderr
    lines = r.stderr.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("error: ")
    for pkg in ("qemu-system-arm", "gcc-arm-none-eabi", "libnewlib-arm-none-eabi"):
        assert pkg in lines[0]


def test_pil_bad_target():
    with pytest.raises(ConfigError, match="^target: unknown"):
        pil.get_target("cortex-m0")
    assert issubclass(ToolMissing, ImportError)


@pytest.mark.skipif(
    shutil.which("arm-none-eabi-gcc") is None,
    reason="arm-none-eabi-gcc not installed (Debian: gcc-arm-none-eabi, libnewlib-arm-none-eabi)",
)
def test_board_skeletons_compile_warning_free(tmp_path):
    """targets/: the STM32F4 (Cortex-M4F, float32) and Teensy 4 (Cortex-M7, double)
    skeletons and both QEMU images compile and link warning-free (strict C99)."""
    for f32, goals in ((True, ["skeletons", "m4f"]), (False, ["skeletons", "m7"])):
        out = tmp_path / str(f32)
        generate(out, float32=f32)
        r = subprocess.run(["make", "-C", str(out / "targets"), *goals], capture_output=True,
                           text=True)  # fmt: skip
        assert r.returncode == 0, r.stderr
        assert "warning" not in r.stderr.lower(), r.stderr
        for f in ("stm32f4_main.o", "teensy4_main.o"):
            assert (out / "targets" / f).stat().st_size > 0
        nm = shutil.which("arm-none-eabi-nm")
        if nm:
            syms = subprocess.run([nm, str(out / "targets" / "stm32f4_main.o")],
                                  capture_output=True, text=True).stdout  # fmt: skip
            assert "SysTick_Handler" in syms and "omnihinf_ctrl_step" in syms


def test_torque_agreement_and_instruction_summary():
    u_h = np.array([[1.0, -2.0, 0.5, 0.0], [0.0, 0.0, 0.0, 0.0]])
    u_t = u_h + np.array([[0.0, 2e-3, 0.0, 0.0], [0.0, 0.0, 0.0, 0.0]])
    agree = pil._torque_agreement(u_t, u_h, u_max=1.0)
    assert agree["max_rel"] == pytest.approx(1e-3) and agree["max_abs_Nm"] == pytest.approx(2e-3)
    s = pil._instructions([100, 10, 20], 40.0)
    assert s["first"] == 4000 and s["warm_mean"] == 600 and s["warm_max"] == 800
