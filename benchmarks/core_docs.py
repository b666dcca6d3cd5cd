"""The figures of ``docs/core.md`` from the stored runs in ``benchmarks/runs/``.

``python benchmarks/core_docs.py`` rewrites the section between the ``core-figures``
markers; ``python benchmarks/core_docs.py --check`` exits 1 when the page differs from
what the stored results give (``tests/test_core_docs.py`` runs the same check).

Stored runs (each written by the command in its ``"command"`` key):

- ``bench.json``: ``omnihinf bench --json``, this release, both cores;
- ``bench_side.json`` and ``bench_numba.json``: this release and the previous one (numba
  kernels) run at the same time, each pinned to one core;
- ``embedded.json``: ``python benchmarks/embedded.py --json``;
- ``soak.json``: ``python benchmarks/soak.py``;
- ``cold_start.json``: ``python benchmarks/cold_start.py``;
- ``float32_sweep.json``: ``python benchmarks/float32_sweep.py --robots 50``;
- ``pil.json``: ``python benchmarks/embedded.py --pil --duration 5``.
"""

from __future__ import annotations

import json
import sys
from pathlib import Path

from omnihinf.codegen import FLOAT32_COND_MAX

ROOT = Path(__file__).resolve().parents[1]
RESULTS = ROOT / "benchmarks" / "runs"
DOC = ROOT / "docs" / "core.md"
BEGIN, END = "<!-- core-figures:begin -->", "<!-- core-figures:end -->"


def _load(name: str) -> dict | None:
    p = RESULTS / name
    return json.loads(p.read_text()) if p.exists() else None


def _f(v, fmt: str = ".2f") -> str:
    return "-" if v is None else format(v, fmt)


def render() -> str:
    """The Markdown of the figures section."""
    b, old, side = _load("bench.json"), _load("bench_numba.json"), _load("bench_side.json")
    emb, soak, cold = _load("embedded.json"), _load("soak.json"), _load("cold_start.json")
    out = []
    if b:
        cs = b["controller_step_in_loop_us"] or {}
        core = b["details"].get("core_step", {})
        fc = b.get("filter_in_c_us") or {}
        rows = [
            (
                "C controller step in the loop, 20 s run: median / p99 / max (us)",
                f"{_f(cs.get('median'))} / {_f(cs.get('p99'))} / {_f(cs.get('max'))}",
                "median <= 2, p99 <= 1.5x, max <= 5x median",
            ),
            (
                "p99 / median, max / median (that run)",
                f"{_f(b.get('controller_step_in_loop_p99_over_median'))}, "
                f"{_f(b.get('controller_step_in_loop_max_over_median'))}",
                "<= 1.5, <= 5",
            ),
            (
                "steps above 5x the median in that run",
                f"{core.get('steps_over_5x_median')} of {core.get('steps')}",
                "",
            ),
            (
                f"max over the steps of each step's fastest of {core.get('repeats')} "
                "repetitions / median",
                _f(b.get("controller_step_in_loop_max_of_step_min_over_median")),
                "<= 5",
            ),
            (
                "controller step called from Python: median / p99 (us)",
                f"{_f(b['controller_step_us']['median'])} / {_f(b['controller_step_us']['p99'])}",
                "<= 3",
            ),
            (
                "controller vs scipy's ARE per step",
                f"{_f(b['controller_speedup_vs_scipy'], '.0f')}x",
                "",
            ),
            (
                "H-inf KF update + predict, timed in C: median / p99 (us)",
                f"{_f(fc.get('median'))} / {_f(fc.get('p99'))}",
                "<= 1.5",
            ),
            (
                "filterpy HInfinityFilter / our filter in C",
                f"{_f(b.get('filter_in_c_speedup_vs_filterpy'), '.1f')}x",
                ">= 10x",
            ),
            (
                "H-inf KF update() + predict(), public API (us)",
                _f((b.get("filter_api_step_us") or {}).get("median")),
                "",
            ),
            (
                "closed loop, RK4 plant + controller + H-inf KF, 1 ms (x real time)",
                _f(b["realtime_factor"], ".0f"),
                ">= 300",
            ),
            (
                "closed loop without the filter (x real time)",
                _f(b["realtime_factor_no_filter"], ".0f"),
                "",
            ),
            (
                "simulate_batch, plant + controller, 2 threads (robot-steps/s)",
                _f(b["batch_robot_steps_per_s"], ".3g"),
                ">= 2e6",
            ),
            (
                "simulate_batch with sensor + H-inf KF (robot-steps/s)",
                _f(b["batch_with_filter_robot_steps_per_s"], ".3g"),
                "",
            ),
        ]
        out += [
            f"`{b.get('command', 'omnihinf bench --json')}` "
            f"({b['environment']['cpus']} CPUs, Python {b['environment']['python']}):",
            "",
            "| measure | this release | target |",
            "|---|---|---|",
        ]
        out += [f"| {a} | {v} | {t} |" for a, v, t in rows]
        anch = b.get("reference_anchors", {})
        if anch:
            s = ", ".join(
                f"{k.replace('_', ' ')} {_f(v.get('slowdown'))}x"
                for k, v in anch.items()
                if v.get("slowdown")
            )
            out += [
                "",
                f"Machine speed during the run against the reference anchors: {s} "
                "(above 1: slower than the anchor machine).",
            ]
    if emb:
        cg, arm = emb.get("callgrind", {}), emb.get("cortex_m4", {})
        out += [
            "",
            "Embedded (`python benchmarks/embedded.py`):",
            "",
            "| measure | value | target |",
            "|---|---|---|",
            f"| instructions per controller step (callgrind, {cg.get('compiler', '?')}, "
            f"-O2, mean of {cg.get('steps', '?')} steps) | "
            f"{_f(cg.get('controller_step_instructions_per_call'), '.0f')} | <= 20,000 |",
            f"| instructions per filter update + predict | "
            f"{_f(cg.get('filter_update_predict_instructions_per_call'), '.0f')} | |",
        ]
        disc = _load("embedded_discrete.json")
        dcg = (disc or {}).get("callgrind", {})
        if dcg.get("controller_step_instructions_per_call"):
            out += [
                f"| instructions per controller step, `--design discrete` "
                f"(`python benchmarks/embedded_discrete.py`) | "
                f"{_f(dcg['controller_step_instructions_per_call'], '.0f')} | <= 20,000 |",
            ]
        if "text_bytes" in arm:
            out += [
                f"| Cortex-M4F float32 library: code (.text) | {arm['text_bytes']} B | |",
                f"| worst-case stack of one controller step | {arm['step_stack_bytes']} B | |",
                f"| worst-case stack of filter update / predict | "
                f"{arm['filter_update_stack_bytes']} / {arm['filter_predict_stack_bytes']}"
                " B | |",
            ]
            out += [
                "",
                f"({arm['compiler']}; the stack is the largest sum of GCC's "
                "`-fcallgraph-info=su` frames along a call chain.)",
            ]
    out += _float32_section(_load("float32_sweep.json"))
    out += _pil_section(_load("pil.json"))
    if soak:
        out += [
            "",
            f"One simulated hour (`python benchmarks/soak.py`, "
            f"{int(soak['steps'])} steps of estimation-based control with sensor noise, "
            f"a path that keeps turning): {int(soak['errors'])} error statuses, "
            f"{int(soak['not_posdef'])} checks where a covariance or Riccati solution was "
            f"not positive definite, {int(soak['nonfinite'])} non-finite torques or states, "
            f"resident memory {int(soak['rss_start_kb'])} kB after the first second and "
            f"{int(soak['rss_end_kb'])} kB at the end, "
            f"{_f(soak['realtime_factor'], '.0f')}x real time.",
        ]
    if cold:
        out += [
            "",
            f"Cold start (`python benchmarks/cold_start.py`: a fresh clone and venv, "
            f"`{cold['install']}`): first `omnihinf simulate --path path1` "
            f"{_f(cold['first_simulate_s'], '.1f')} s (target <= 3 s), second "
            f"{_f(cold['second_simulate_s'], '.1f')} s; first `omnihinf reproduce` "
            f"{_f(cold['first_reproduce_s'], '.1f')} s (target <= 20 s); the install "
            f"itself {_f(cold['install_s'], '.0f')} s. "
            + _cold_machine(cold)
            + " Re-measure with `python benchmarks/cold_start.py --json "
            "benchmarks/runs/cold_start.json`; CI (`.ci/run`) runs it with `--check` and fails "
            "when a first run takes more than twice the stored figure.",
        ]
    if side and old:
        b = side
        out += [
            "",
            "Side by side with the previous release (numba kernels), both installed "
            "and run at the same time, each pinned to one core (the batch rows are one "
            "core each):",
            "",
            "| measure | numba (previous) | C core (this) |",
            "|---|---|---|",
        ]
        pairs = [
            (
                "controller step from Python, median (us)",
                old["controller_step_us"]["median"],
                b["controller_step_us"]["median"],
            ),
            (
                "controller step inside the loop, median (us)",
                (old.get("controller_step_in_loop_us") or {}).get("median"),
                (b.get("controller_step_in_loop_us") or {}).get("median"),
            ),
            (
                "H-inf KF update+predict, one call per period (us)",
                (old.get("filter_step_us") or {}).get("median"),
                (b.get("filter_step_us") or {}).get("median"),
            ),
            (
                "H-inf KF public API (us)",
                (old.get("filter_api_step_us") or {}).get("median"),
                (b.get("filter_api_step_us") or {}).get("median"),
            ),
            ("closed loop with filter (x real time)", old["realtime_factor"], b["realtime_factor"]),
            (
                "closed loop without filter (x real time)",
                old["realtime_factor_no_filter"],
                b["realtime_factor_no_filter"],
            ),
            (
                "batch, plant + controller (robot-steps/s)",
                old["batch_robot_steps_per_s"],
                b["batch_robot_steps_per_s"],
            ),
            (
                "batch with filter (robot-steps/s)",
                old["batch_with_filter_robot_steps_per_s"],
                b["batch_with_filter_robot_steps_per_s"],
            ),
        ]
        for name, a, c in pairs:
            fmt = ".3g" if "robot-steps" in name else (".0f" if "real time" in name else ".2f")
            out.append(f"| {name} | {_f(a, fmt)} | {_f(c, fmt)} |")
        if cold and cold.get("numba_first_simulate_s"):
            out.append(
                f"| first `omnihinf simulate --path path1` after install (s) | "
                f"{_f(cold['numba_first_simulate_s'], '.1f')} | "
                f"{_f(cold['first_simulate_s'], '.1f')} |"
            )
    return "\n".join(out) + "\n"


def _float32_section(sw: dict | None) -> list[str]:
    """The float32 sweep: robots, error statuses, RMSE ratios, conditioning."""
    if not sw:
        return []
    s = sw["summary"]
    ran = [r for r in sw["robots"] if "paths" in r]
    ratios = [c["ratio"] for r in ran for c in r["paths"].values()]
    drawn = sum(r["name"].startswith("drawn") for r in sw["robots"])
    lo, hi = s["cond_unscaled_range"]
    return [
        "",
        f"float32 across the robot range (`{sw['command']}`): the light and heavy presets "
        f"at 1, 5 and 20 ms and {drawn} robots drawn across the ranges (masses "
        f"{s['mass_range_kg'][0]:.1f}-{s['mass_range_kg'][1]:.1f} kg, periods "
        f"{s['dt_range_s'][0] * 1e3:g}-{s['dt_range_s'][1] * 1e3:g} ms), the six built-in "
        f"paths for {sw['duration_s']:g} s each with the generated filter in the loop:",
        "",
        "| measure | value | target |",
        "|---|---|---|",
        f"| robots refused by `codegen --float32` | {len(s['refused_float32'])} | |",
        f"| path runs with an error status, float32 / double build | "
        f"{s['float32_runs_with_error_status']} / {s['double_runs_with_error_status']} "
        f"of {s['path_runs']} | 0 |",
        f"| position RMSE float32 / double: median, worst | "
        f"{sorted(ratios)[len(ratios) // 2]:.5f}, {s['worst_rmse_ratio']:.5f} | <= 2 |",
        f"| condition number of the Riccati problem unscaled (min-max) | {lo:.2g}-{hi:.2g} | |",
        f"| the same, scaled (the float32 solve), worst | {s['cond_scaled_max']:.3g} | "
        f"<= {FLOAT32_COND_MAX:g} (refused above) |",
        f"| robots whose double build scales too (unscaled above 1e8) | "
        f"{s['robots_double_scaled']} | |",
    ]


def _pil_section(pl: dict | None) -> list[str]:
    """The processor-in-the-loop runs: one row per target, robot and path."""
    if not pl or "runs" not in pl:
        return []
    out = [
        "",
        f"Processor in the loop (`{pl['command']}`: QEMU `mps2-an386` Cortex-M4F with the "
        "float32 build, `mps2-an500` Cortex-M7 with the double build, "
        f"{pl['duration_s']:g} s per run, plant and sensor noise on the host; instructions "
        "counted with `-icount shift=0` and SysTick, see the text above):",
        "",
        "| target / robot / path | controller step: instructions, mean (first) | "
        "filter update + predict | error steps | torques vs host build, max rel. | "
        "RMSE / host double | stack (B) | library flash: linked / all objects (B) |",
        "|---|---|---|---|---|---|---|---|",
    ]
    for key, r in pl["runs"].items():
        ic, fi = r["instructions_ctrl_step"], r["instructions_filter_step"]
        out.append(
            f"| {key} ({r['precision']}) | {ic['warm_mean']:,.0f} ({ic['first']:,.0f}) | "
            f"{fi['warm_mean']:,.0f} | {sum(r['error_steps'].values())} | "
            f"{r['torques_vs_host_same_precision']['max_rel']:.1e} | "
            f"{r['rmse_pos_ratio_to_host_double']:.4f} | {r['stack_api_bytes']} | "
            f"{r.get('library_flash_linked_bytes', '-')} / {r['library_flash_bytes']} |"
        )
    out += [
        "",
        "Targets: controller step <= 25,000 instructions (Cortex-M4F float32) and "
        "<= 22,000 (Cortex-M7 double), stack <= 1 KiB, library flash (linked) <= 20 KiB, torques "
        "equal to the host build of the same precision to 1e-3 (float32) and 1e-9 (double), "
        "RMSE within 1.2x of the host double run.",
    ]
    return out


def page(text: str, section: str) -> str:
    head, rest = text.split(BEGIN, 1)
    _, tail = rest.split(END, 1)
    return f"{head}{BEGIN}\n{section}{END}{tail}"


def _cold_machine(cold: dict) -> str:
    """The sentence naming the machine of the cold-start run (stored with the run)."""
    m = cold.get("machine")
    if not m:
        return (
            "Measured on the project's shared 2-core development machine (this stored run "
            "predates recording the machine)."
        )
    load = m.get("load_average_1_5_15_min", ["?"])[0]
    return (
        f"Measured on {m.get('cpus')} CPUs ({m.get('processor')}, Python {m.get('python')}), "
        f"load average {load} at the start."
    )


def main(argv: list[str] | None = None) -> int:
    argv = sys.argv[1:] if argv is None else argv
    text = DOC.read_text()
    new = page(text, render())
    if "--check" in argv:
        if new != text:
            print("docs/core.md differs from benchmarks/runs/ (run benchmarks/core_docs.py)")
            return 1
        return 0
    DOC.write_text(new)
    return 0


if __name__ == "__main__":
    sys.exit(main())
