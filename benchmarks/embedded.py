"""Embedded figures of the exported C core: ``python benchmarks/embedded.py [--json F]``.

- instructions per controller step and per filter period, counted by valgrind's
  callgrind on the generated example's 20 s closed loop (repeatable on a noisy machine,
  unlike seconds; the mean over all steps, the one cold solve of the first step
  included);
- code size (``.text``) and worst-case stack of one step of the ``--float32`` library
  compiled for a Cortex-M4F by ``arm-none-eabi-gcc`` (GCC's ``-fcallgraph-info=su``
  call graph with each function's frame: the largest sum of frames along a call chain
  from the entry point).

- processor-in-the-loop (``--pil``, :func:`omnihinf.codegen.pil.run_pil`): the presets on
  two paths each, on the emulated Cortex-M4F (float32) and Cortex-M7 (double); the
  instructions per step counted by QEMU (``-icount``), the measured stack, the flash of
  the library, the torques against the host build of the same precision, the tracking
  against the host double run. Stored in ``benchmarks/runs/pil.json`` (written as each
  run finishes; a rerun skips the runs already there unless ``--fresh``).

Each part is skipped, with the reason, where its tool is missing.
"""

from __future__ import annotations

import argparse
import json
import re
import shutil
import subprocess
import sys
import tempfile
from pathlib import Path

from omnihinf.codegen import LIBRARY_SOURCES, generate

LIB_SRC = list(LIBRARY_SOURCES)
ARM_FLAGS = [
    "-std=c99",
    "-O2",
    "-mcpu=cortex-m4",
    "-mthumb",
    "-mfloat-abi=hard",
    "-mfpu=fpv4-sp-d16",
    "-Wall",
    "-Wextra",
    "-Werror",
    "-pedantic",
    "-ffunction-sections",
    "-fstack-usage",
    "-fcallgraph-info=su",
]
STEPS = 20000  # the example's 20 s at 1 ms


def _callgraph(folder: Path) -> tuple[dict, dict]:
    """Frames (bytes) and call edges from the ``.ci`` files GCC wrote."""
    frames: dict[str, int] = {}
    edges: dict[str, set] = {}
    for ci in folder.glob("*.ci"):
        text = ci.read_text()
        for title, label in re.findall(r'node: \{ title: "([^"]+)" label: "([^"]*)"', text):
            m = re.search(r"(\d+) bytes \((static|dynamic|bounded)", label)
            name = title.split(":")[-1]
            frames[name] = max(frames.get(name, 0), int(m.group(1)) if m else 0)
        for src, dst in re.findall(r'edge: \{ sourcename: "([^"]+)" targetname: "([^"]+)"', text):
            edges.setdefault(src.split(":")[-1], set()).add(dst.split(":")[-1])
    return frames, edges


def worst_stack(entry: str, frames: dict, edges: dict) -> int:
    """Largest sum of frames along a call chain from ``entry`` (the graph is acyclic)."""
    memo: dict[str, int] = {}

    def go(f: str, seen: frozenset) -> int:
        if f in memo:
            return memo[f]
        if f in seen:
            raise RuntimeError(f"recursion through {f}: stack not bounded")
        below = [go(g, seen | {f}) for g in edges.get(f, ()) if g in frames]
        memo[f] = frames.get(f, 0) + max(below, default=0)
        return memo[f]

    return go(entry, frozenset())


def arm_report(folder: Path) -> dict:
    """Compile the ``--float32`` library for a Cortex-M4F; code size and step stack."""
    arm = shutil.which("arm-none-eabi-gcc")
    if arm is None:
        return {"reason": "arm-none-eabi-gcc not installed (Debian: gcc-arm-none-eabi)"}
    folder = Path(folder)
    generate(folder, float32=True)
    r = subprocess.run(
        [arm, *ARM_FLAGS, "-c", *LIB_SRC], cwd=folder, capture_output=True, text=True
    )
    if r.returncode or r.stderr.strip():
        raise RuntimeError(f"arm-none-eabi-gcc failed or warned:\n{r.stderr}")
    size = subprocess.run(
        [
            shutil.which("arm-none-eabi-size") or "arm-none-eabi-size",
            *[s.replace(".c", ".o") for s in LIB_SRC],
        ],
        cwd=folder,
        capture_output=True,
        text=True,
        check=True,
    )
    text = sum(int(line.split()[0]) for line in size.stdout.splitlines()[1:])
    data = sum(int(line.split()[1]) + int(line.split()[2]) for line in size.stdout.splitlines()[1:])
    frames, edges = _callgraph(folder)
    version = subprocess.run([arm, "--version"], capture_output=True, text=True).stdout
    return {
        "compiler": version.splitlines()[0],
        "flags": " ".join(ARM_FLAGS),
        "text_bytes": text,
        "data_bss_bytes": data,
        "step_stack_bytes": worst_stack("omnihinf_ctrl_step", frames, edges),
        "filter_update_stack_bytes": worst_stack("omnihinf_filter_update", frames, edges),
        "filter_predict_stack_bytes": worst_stack("omnihinf_filter_predict", frames, edges),
    }


def callgrind_report(folder: Path) -> dict:
    """Instructions per controller step and per filter period (host gcc, -O2)."""
    vg, cc = shutil.which("valgrind"), shutil.which("gcc") or shutil.which("cc")
    if vg is None or cc is None:
        return {"reason": "valgrind or a C compiler is not installed"}
    folder = Path(folder)
    generate(folder)
    subprocess.run(
        ["make", "-C", str(folder), f"CC={cc}", "example"], check=True, capture_output=True
    )
    out = {
        "compiler": subprocess.run(
            [cc, "--version"], capture_output=True, text=True
        ).stdout.splitlines()[0],
        "steps": STEPS,
    }
    for key, fns in (
        ("controller_step", ["omnihinf_ctrl_step"]),
        ("filter_update_predict", ["omnihinf_filter_update", "omnihinf_filter_predict"]),
    ):
        cg = folder / f"callgrind.{key}.out"
        cmd = [vg, "--tool=callgrind", f"--callgrind-out-file={cg}"]
        cmd += [f"--toggle-collect={f}" for f in fns] + ["./example"]
        subprocess.run(cmd, cwd=folder, check=True, capture_output=True)
        total = None
        for line in cg.read_text().splitlines():
            if line.startswith(("summary:", "totals:")):
                total = int(line.split()[1])
        out[f"{key}_instructions_per_call"] = total / STEPS if total else None
    return out


PIL_OUT = Path(__file__).resolve().parent / "runs" / "pil.json"
PIL_ROBOTS = ("default", "light", "heavy")
PIL_PATHS = ("path1", "path4")
PIL_KEYS = (
    "precision",
    "steps",
    "rmse_pos",
    "rmse_heading",
    "error_steps",
    "instructions_per_tick",
    "instructions_ctrl_step",
    "instructions_filter_step",
    "stack_high_water_bytes",
    "stack_api_bytes",
    "image_flash_bytes",
    "image_ram_bytes",
    "library_flash_bytes",
    "library_flash_linked_bytes",
    "library_ram_static_bytes",
    "torques_vs_host_same_precision",
    "host_double",
    "rmse_pos_ratio_to_host_double",
)


def pil_report(
    duration: float,
    out: Path = PIL_OUT,
    fresh: bool = False,
    targets: tuple[str, ...] = ("cortex-m4f", "cortex-m7"),
) -> dict:
    """The emulated ``targets`` on the presets and :data:`PIL_PATHS` (``duration`` s each)."""
    from omnihinf.codegen.hostlib import ToolMissing
    from omnihinf.codegen.pil import run_pil
    from omnihinf.model.params import PRESETS

    doc = json.loads(out.read_text()) if out.exists() and not fresh else {}
    runs = doc.get("runs", {})
    cmd = f"python benchmarks/embedded.py --pil --duration {duration:g}"
    for target in targets:
        for robot in PIL_ROBOTS:
            for path in PIL_PATHS:
                key = f"{target}/{robot}/{path}"
                if key in runs:
                    continue
                with tempfile.TemporaryDirectory() as tmp:
                    try:
                        m = run_pil(PRESETS[robot], path, duration, target, tmp)
                    except ToolMissing as exc:
                        return {"reason": str(exc)}
                runs[key] = {k: m[k] for k in PIL_KEYS}
                doc = {"command": cmd, "duration_s": duration, "runs": runs}
                out.write_text(json.dumps(doc, indent=1) + "\n")
                print(key, m["instructions_ctrl_step"]["warm_mean"], flush=True)
    # stored in one order (the cores, then the robots and paths), whatever order ran
    order = [
        f"{t}/{r}/{p}" for t in ("cortex-m4f", "cortex-m7") for r in PIL_ROBOTS for p in PIL_PATHS
    ]
    runs = {
        k: runs[k] for k in sorted(runs, key=lambda k: order.index(k) if k in order else len(order))
    }
    doc = {
        "command": doc.get("command", cmd),
        "duration_s": doc.get("duration_s", duration),
        "runs": runs,
    }
    out.write_text(json.dumps(doc, indent=1) + "\n")
    return doc


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(prog="benchmarks/embedded.py")
    ap.add_argument("--json", default=None)
    ap.add_argument("--pil", action="store_true", help="only the processor-in-the-loop runs")
    ap.add_argument("--duration", type=float, default=5.0, help="simulated s of each PIL run")
    ap.add_argument("--fresh", action="store_true")
    ap.add_argument(
        "--targets",
        default="cortex-m4f,cortex-m7",
        help="the cores to run, in this order (comma-separated)",
    )
    a = ap.parse_args(argv)
    if a.pil:
        doc = pil_report(a.duration, fresh=a.fresh, targets=tuple(a.targets.split(",")))
        print(json.dumps(doc.get("reason", "done")))
        return 0
    with tempfile.TemporaryDirectory() as tmp:
        doc = {
            "callgrind": callgrind_report(Path(tmp) / "host"),
            "cortex_m4": arm_report(Path(tmp) / "arm"),
        }
    print(json.dumps(doc, indent=2))
    if a.json:
        Path(a.json).write_text(json.dumps(doc, indent=2) + "\n")
    return 0


if __name__ == "__main__":
    sys.exit(main())
