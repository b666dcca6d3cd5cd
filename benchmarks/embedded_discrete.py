"""``benchmarks/embedded.py``'s figures with the discrete design baked in.

``python benchmarks/embedded_discrete.py [--json F]`` runs the same measurement
(callgrind instructions per controller step on the generated example's 20 s closed loop
at 1 kHz, Cortex-M4F code size and stack) on a folder generated with
``design="discrete"`` (:mod:`omnihinf.control.sampled`, ``oh_dare.c``) instead of the
paper's continuous-time law. Writes ``benchmarks/runs/embedded_discrete.json`` by default.
"""

from __future__ import annotations

import functools
import importlib.util
import sys
from pathlib import Path

from omnihinf import codegen

HERE = Path(__file__).resolve().parent


def main(argv: list[str] | None = None) -> int:
    spec = importlib.util.spec_from_file_location("omnihinf_embedded", HERE / "embedded.py")
    assert spec is not None and spec.loader is not None
    emb = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(emb)
    emb.generate = functools.partial(codegen.generate, design="discrete")  # type: ignore[attr-defined]
    args = list(sys.argv[1:] if argv is None else argv)
    if "--json" not in args:
        args += ["--json", str(HERE / "runs" / "embedded_discrete.json")]
    return int(emb.main(args) or 0)


if __name__ == "__main__":
    sys.exit(main())
