"""The export rendered from one description: the renderer, ``omnihinf_export.json``, the
version stamp, and ``prefix`` (two controllers linked into one program)."""

import json
import os
import shutil
import subprocess
import sys

import numpy as np
import pytest

from omnihinf.codegen import (
    DESCRIPTION_FILE,
    GENERATED,
    LIBRARY_SOURCES,
    TARGET_FILES,
    describe,
    generate,
    load_description,
    render_export,
    write_export,
)
from omnihinf.codegen.export import core_symbols
from omnihinf.codegen.render import TemplateError, render
from omnihinf.control.hinf import HInfController
from omnihinf.control.tuning import tune
from omnihinf.errors import ConfigError
from omnihinf.model.equations import OmniModel
from omnihinf.model.params import PRESETS

CC = shutil.which("gcc") or shutil.which("cc")
NM = shutil.which("nm")
STRICT = ["-std=c99", "-O2", "-Wall", "-Wextra", "-Werror", "-pedantic"]
needs_cc = pytest.mark.skipif(CC is None, reason="no C compiler (gcc/cc) on PATH")


def test_render_substitutes_and_expands_blocks():
    text = "a @x@ b\n@if on@\nyes @x@\n@end@\n@if off@\nno\n@end@\n@for v in vs@\n- @v@\n@end@\n"
    out = render(text, {"x": 1, "on": True, "off": False, "vs": ["p", "q"]})
    assert out == "a 1 b\nyes 1\n- p\n- q\n"
    nested = "@for v in vs@\n@if on@\n@v@@x@\n@end@\n@end@\n"
    assert render(nested, {"vs": "ab", "on": 1, "x": "!"}) == "a!\nb!\n"
    # a Makefile's automatic variable is no placeholder
    assert render("\t$(CC) -o $@ $(OBJ)\n", {}) == "\t$(CC) -o $@ $(OBJ)\n"


@pytest.mark.parametrize(
    ("text", "match"),
    [
        ("@missing@\n", "no value for @missing@"),
        ("@if nope@\nx\n@end@\n", "no value for the block"),
        ("@if on@\nx\n", "has no @end@"),
        ("x\n@end@\n", "closes no block"),
    ],
)
def test_render_refuses_what_it_cannot_fill(text, match):
    with pytest.raises(TemplateError, match=match):
        render(text, {"on": True}, "t.c")


def test_description_is_written_and_renders_the_same_files(tmp_path):
    """omnihinf_export.json holds every baked-in value; rendering it again gives the
    folder's files byte for byte, and each starts with the version stamp."""
    p = PRESETS["heavy"]
    files = generate(tmp_path, p, dt=2e-3, design="discrete", prefix="heavy_bot")
    desc = load_description(tmp_path)
    assert json.loads((tmp_path / DESCRIPTION_FILE).read_text()) == desc
    assert desc["prefix"] == "heavy_bot" and desc["dt"] == 2e-3 and desc["design"] == "discrete"
    assert desc["robot"]["M"] == p.M and desc["robot"]["u_max"] == p.u_max
    assert desc["filter"]["discretisation"] == "zoh" and desc["filter"]["substeps"] >= 1
    w = tune(p, 2e-3, "rigid", design="discrete")
    np.testing.assert_array_equal(desc["weights"]["Q"], w.Q)
    assert desc["weights"]["rho"] == w.rho
    rendered = render_export(desc)
    assert set(rendered) == set(GENERATED) | {f"targets/{n}" for n in TARGET_FILES}
    for name, text in rendered.items():
        assert (tmp_path / name).read_text() == text, name
        head = "\n".join(text.splitlines()[:2])
        assert f"omnihinf {desc['version']}" in head and desc["core_sha256"][:16] in head, name
        assert "@" not in text.replace("$@", ""), name  # no placeholder left
    assert tmp_path / DESCRIPTION_FILE in files
    cfg = (tmp_path / "omnihinf_config.h").read_text()
    assert f"#define HEAVY_BOT_M {p.M!r}" in cfg and "#define HEAVY_BOT_FZOH 1" in cfg


def test_description_options_reach_the_code(tmp_path):
    """Another filter option in the description changes the rendered constant."""
    desc = describe()
    desc["filter"]["discretisation"] = "euler"
    desc["filter"]["substeps"] = 7
    cfg = render_export(desc)["omnihinf_config.h"]
    assert "#define OMNIHINF_FZOH 0" in cfg and "#define OMNIHINF_FSUBSTEPS 7" in cfg
    desc["core_sha256"] = "0" * 64
    with pytest.raises(ConfigError, match="^core_sha256: "):
        write_export(desc, tmp_path / "x")
    (tmp_path / "bad.json").write_text('{"format": 1}')
    with pytest.raises(ConfigError, match="^description: .*lacks"):
        load_description(tmp_path / "bad.json")


@pytest.mark.parametrize("prefix", ["1robot", "robot-a", "", "int", "x" * 25, None, "_r"])
def test_prefix_must_be_a_c_name(tmp_path, prefix):
    with pytest.raises(ConfigError, match=r"^prefix: .* letter"):
        generate(tmp_path / "out", prefix=prefix)
    assert not (tmp_path / "out").exists()


def test_codegen_cli_prefix(tmp_path):
    out = tmp_path / "c"
    cmd = [sys.executable, "-m", "omnihinf", "codegen", "--dt", "0.002", "--out", str(out)]
    r = subprocess.run([*cmd, "--prefix", "left_arm"], capture_output=True, text=True)
    assert r.returncode == 0, r.stderr
    assert load_description(out)["prefix"] == "left_arm"
    assert "int left_arm_ctrl_step(" in (out / "omnihinf.h").read_text()
    bad = subprocess.run([*cmd, "--prefix", "9x"], capture_output=True, text=True)
    assert bad.returncode == 2 and bad.stderr.startswith("error: --prefix")


MAIN = r"""
#include <stdio.h>
#include "a/omnihinf.h"
#include "b/omnihinf.h"

static robot_a_ctrl ca;
static robot_b_ctrl cb;

int main(void)
{
    robot_a_real xa[6] = {0, 0, 0, 0, 0, 0}, ua[4];
    robot_b_real xb[6] = {0, 0, 0, 0, 0, 0}, ub[4];
    const robot_a_real ra[6] = {0.2, 0, -0.1, 0, 0.3, 0};
    const robot_b_real rb[6] = {-0.15, 0, 0.25, 0, -0.2, 0};
    int k, i;
    if (robot_a_ctrl_init(&ca) != ROBOT_A_OK || robot_b_ctrl_init(&cb) != ROBOT_B_OK)
        return 1;
    for (k = 0; k < 400; k++) {
        int sa = robot_a_ctrl_step(&ca, xa, ra, ua);
        int sb = robot_b_ctrl_step(&cb, xb, rb, ub);
        printf("a %d", sa);
        for (i = 0; i < 6; i++) printf(" %.17g", xa[i]);
        for (i = 0; i < 4; i++) printf(" %.17g", ua[i]);
        printf("\nb %d", sb);
        for (i = 0; i < 6; i++) printf(" %.17g", xb[i]);
        for (i = 0; i < 4; i++) printf(" %.17g", ub[i]);
        printf("\n");
        robot_a_plant_step(xa, ua, ROBOT_A_DT);
        robot_b_plant_step(xb, ub, ROBOT_B_DT);
    }
    return 0;
}
"""


def _objects(folder) -> list[str]:
    subprocess.run([CC, *STRICT, "-c", *LIBRARY_SOURCES], cwd=folder, check=True)
    return [str(folder / s.replace(".c", ".o")) for s in LIBRARY_SOURCES]


@needs_cc
@pytest.mark.core
def test_two_prefixed_controllers_link_into_one_program(tmp_path):
    """Two robots (other parameters and periods) exported with prefixes robot_a and
    robot_b compile warning-free into one program, step side by side, and each gives its
    own Python controller's torques to 1e-12 relative; two default-prefix exports do not
    link (the comparison can fail)."""
    robots = {"a": (PRESETS["default"], 1e-3), "b": (PRESETS["heavy"], 2e-3)}
    objs = []
    for key, (p, dt) in robots.items():
        generate(tmp_path / key, p, dt=dt, prefix=f"robot_{key}")
        assert (
            load_description(tmp_path / key)["scaling"] == [1.0] * 6
        )  # no scaling: same arithmetic
        objs += _objects(tmp_path / key)
    (tmp_path / "main.c").write_text(MAIN)
    r = subprocess.run(
        [CC, *STRICT, "-o", "prog", "main.c", *objs, "-lm"],
        cwd=tmp_path,
        capture_output=True,
        text=True,
    )
    assert r.returncode == 0 and not r.stderr.strip(), r.stderr
    if NM is not None:  # every external name of each library carries its prefix
        for key in robots:
            lib = [o for o in objs if f"/{key}/" in o]
            nm = subprocess.run([NM, "-g", "--defined-only", *lib], capture_output=True, text=True)
            names = [ln.split()[-1] for ln in nm.stdout.splitlines() if len(ln.split()) == 3]
            assert names and all(n.startswith(f"robot_{key}_") for n in names), names
    run = subprocess.run([str(tmp_path / "prog")], capture_output=True, text=True, timeout=60)
    assert run.returncode == 0, run.stderr
    rows = {"a": [], "b": []}
    for line in run.stdout.splitlines():
        key, st, *vals = line.split()
        assert st == "0", line
        rows[key].append([float(v) for v in vals])
    refs = {"a": [0.2, 0, -0.1, 0, 0.3, 0], "b": [-0.15, 0, 0.25, 0, -0.2, 0]}
    for key, (p, dt) in robots.items():
        data = np.array(rows[key])
        ctrl = HInfController(OmniModel(p), dt, weights=tune(p, dt, "rigid"), saturate=True)
        worst = 0.0
        for k, row in enumerate(data):
            u_py = ctrl.step(k * dt, row[:6], np.array(refs[key], float))
            worst = max(worst, np.abs(row[6:] - u_py).max() / max(np.abs(u_py).max(), 1e-30))
        assert worst <= 1e-12, (key, worst)
        # a real closed loop: the position errors have at least halved
        err = np.abs(data[[0, -1]][:, [0, 2]] - np.array(refs[key])[[0, 2]])
        assert np.all(err[1] < 0.5 * err[0]), err
    # the same two robots without prefixes clash at link time
    clash = []
    for key, (p, dt) in robots.items():
        generate(tmp_path / f"plain_{key}", p, dt=dt)
        clash += _objects(tmp_path / f"plain_{key}")
    (tmp_path / "m2.c").write_text("int main(void) { return 0; }\n")
    r = subprocess.run([CC, "-o", "p2", "m2.c", *clash, "-lm"], cwd=tmp_path, capture_output=True)
    assert r.returncode != 0 and b"multiple definition" in r.stderr


def test_core_symbols_cover_the_core_headers():
    """The renamed names are the core's functions (the nm check above catches a miss)."""
    names = core_symbols()
    assert {"oh_ctrl_step", "oh_filter_update", "oh_model_derive", "oh_late_update"} <= set(names)
    assert all(n.startswith("oh_") and n == n.lower() for n in names)


@needs_cc
def test_mixed_precision_headers_in_one_unit_are_refused(tmp_path):
    """oh_core.h is read once per translation unit: a float32 export's header after a
    double one's would silently get the wrong struct sizes, so it stops the build."""
    generate(tmp_path / "a", prefix="dbl")
    generate(tmp_path / "b", prefix="flt", float32=True)
    (tmp_path / "m.c").write_text('#include "a/omnihinf.h"\n#include "b/omnihinf.h"\n')
    r = subprocess.run([CC, *STRICT, "-c", "m.c"], cwd=tmp_path, capture_output=True, text=True)
    assert r.returncode != 0 and "separate translation units" in r.stderr
    (tmp_path / "n.c").write_text('#include "b/omnihinf.h"\nint n(void) { return 0; }\n')
    r = subprocess.run([CC, *STRICT, "-c", "n.c"], cwd=tmp_path, capture_output=True, text=True)
    assert r.returncode == 0, r.stderr


@pytest.mark.parametrize(
    ("old", "new", "name"),
    [
        ("omnihinf.core.codegen", "omnihinf.codegen.export", "generate"),
        ("omnihinf.core.codegen", "omnihinf.codegen.scaling", "solve_scaling"),
        ("omnihinf.core.hostlib", "omnihinf.codegen.hostlib", "build_host"),
        ("omnihinf.core.pil", "omnihinf.codegen.pil", "run_pil"),
    ],
)
def test_old_import_paths_warn_and_alias(old, new, name):
    """The modules moved out of the core keep their old paths for one release."""
    import importlib

    sys.modules.pop(old, None)
    with pytest.warns(DeprecationWarning, match=f"{old} is deprecated"):
        mod = importlib.import_module(old)
    assert getattr(mod, name) is getattr(importlib.import_module(new), name)


CMAKE = shutil.which("cmake")


@needs_cc
@pytest.mark.parametrize("tool", ["make", "cmake"])
def test_prefixed_export_builds_and_runs(tmp_path, tool):
    """The rendered Makefile and CMakeLists (source lists from core/sources.py) build a
    prefixed export warning-free; its example closes the loop without an error status."""
    if tool == "cmake" and CMAKE is None:
        pytest.skip("cmake not installed")
    out = tmp_path / "c"
    generate(out, prefix="robot_x")
    listed = f"SRC = {' '.join(LIBRARY_SOURCES)}\n"
    assert listed in (out / "Makefile").read_text()
    assert (
        f"add_library(robot_x STATIC {' '.join(LIBRARY_SOURCES)})"
        in (out / "CMakeLists.txt").read_text()
    )
    if tool == "make":
        r = subprocess.run(["make", "-C", str(out), f"CC={CC}"], capture_output=True, text=True)
        exe, lib = out / "example", out / "librobot_x.a"
    else:
        env = {**os.environ, "CC": CC, "CFLAGS": " ".join(STRICT)}
        b = out / "build"
        r = subprocess.run(
            [CMAKE, "-S", str(out), "-B", str(b)], capture_output=True, text=True, env=env
        )
        assert r.returncode == 0, r.stderr
        r = subprocess.run([CMAKE, "--build", str(b)], capture_output=True, text=True, env=env)
        exe, lib = b / "robot_x_example", b / "librobot_x.a"
    assert r.returncode == 0 and "warning" not in (r.stdout + r.stderr).lower(), r.stdout
    assert lib.exists()
    run = subprocess.run([str(exe)], capture_output=True, text=True, timeout=60)
    assert run.returncode == 0, run.stdout + run.stderr
    assert dict(line.split() for line in run.stdout.splitlines()[1:])["errors"] == "0"
