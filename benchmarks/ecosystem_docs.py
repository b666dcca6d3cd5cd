"""Generate the measured figures of docs/ecosystem.md from stored results.

``--run``: certify path1..6 (full paths, every 100th step) into
``docs/ecosystem_data/certify/<path>/`` and, with ``--bench``, run ``gym_vector.py`` into
``docs/ecosystem_data/gym_vector.json``. Always: rewrite the tables of ``docs/ecosystem.md``
between its ``<!-- certify-table -->`` / ``<!-- bench-table -->`` markers from the stored
files (``tests/experiments/test_certify.py`` checks the stored certificates against the code).

    python benchmarks/ecosystem_docs.py --run --bench
    python benchmarks/ecosystem_docs.py            # tables only, from the stored files
"""

from __future__ import annotations

import argparse
import json
import re
import subprocess
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
RESULTS = ROOT / "docs" / "ecosystem_data"
DOC = ROOT / "docs" / "ecosystem.md"
PATHS = [f"path{i}" for i in range(1, 7)]


def run_certificates(every: int) -> None:
    from omnihinf.experiments.certify import certify, report_lines, write
    from omnihinf.sim.experiment import RunConfig

    for p in PATHS:
        cert = certify(RunConfig(path=p), every=every)
        write(cert, RESULTS / "certify" / p)
        print("\n".join(report_lines(cert.summary)))


def certify_table() -> str:
    lines = [
        "| path | samples | rho | worst gamma/rho (t) | min margin (1/s) | "
        "max ZOH spectral radius | plant loop: worst gamma/rho, min margin | claim |",
        "|---|---|---|---|---|---|---|---|",
    ]
    for p in PATHS:
        f = RESULTS / "certify" / p / "certificate.json"
        if not f.exists():
            continue
        s = json.loads(f.read_text())
        w, wp = s["worst"], s["worst_plant"]
        claim = (
            "holds"
            if s["holds"] and s["holds_plant"]
            else f"FAILS at {s['fails_at'] or s['fails_plant_at']}"
        )
        lines.append(
            f"| {p} | {s['samples']} | {s['rho']:.4f} | {w['gamma_over_rho']:.6f} "
            f"({w['t']:.1f} s) | {s['min_margin']:.2f} | "
            f"{s['max_spectral_radius']:.6f} | {wp['gamma_plant_over_rho']:.6f}, "
            f"{s['min_margin_plant']:.2f} | {claim} |"
        )
    return "\n".join(lines)


def bench_table() -> str:
    f = RESULTS / "gym_vector.json"
    if not f.exists():
        return "(not measured yet)"
    b = json.loads(f.read_text())
    lines = [
        "| copies N | vector env (env-steps/s) | SyncVectorEnv (env-steps/s) | ratio |",
        "|---|---|---|---|",
    ]
    for r in b["rows"]:
        lines.append(
            f"| {r['copies']} | {r['vector_steps_per_s']:.0f} | "
            f"{r['sync_steps_per_s']:.0f} | {r['ratio']:.2f} |"
        )
    lines.append(
        f"\n(median of {b['rounds']} alternating rounds of "
        f"{b['seconds_per_round']:g} s each; Python {b['python']}, {b['machine']})"
    )
    return "\n".join(lines)


def render() -> None:
    text = DOC.read_text()
    for tag, body in (("certify-table", certify_table()), ("bench-table", bench_table())):
        pat = re.compile(rf"(<!-- {tag} -->\n).*?(<!-- /{tag} -->)", re.S)
        if not pat.search(text):
            raise SystemExit(f"{DOC}: marker <!-- {tag} --> missing")
        text = pat.sub(lambda m, body=body: m.group(1) + body + "\n" + m.group(2), text)
    DOC.write_text(text)
    print(f"updated {DOC}")


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--run", action="store_true", help="recompute the certificates")
    ap.add_argument("--bench", action="store_true", help="rerun the vector-env benchmark")
    ap.add_argument("--every", type=int, default=100)
    args = ap.parse_args()
    if args.run:
        run_certificates(args.every)
    if args.bench:
        subprocess.check_call(
            [
                sys.executable,
                str(ROOT / "benchmarks" / "gym_vector.py"),
                "--copies",
                "16,64,256,1024",
                "--json",
                str(RESULTS / "gym_vector.json"),
            ]
        )
    render()


if __name__ == "__main__":
    main()
