"""The package's layers: every import (top-level and inside functions) goes down or sideways.

Each module of ``src/omnihinf`` is parsed with :mod:`ast`; every ``import`` and
``from ... import`` naming ``omnihinf`` (relative imports resolved) is checked against
one table, :data:`LAYERS`: a module may import modules of its own layer or lower ones,
never a higher one, and no two units import each other (no cycle, function-level
imports included). The library (everything below :data:`LIBRARY_TOP`) never imports the
experiments, the presentation, the benchmarks or the command line.

Known violations owned by other work in progress are in :data:`ALLOWED`, one line each
with the reason; an entry that no longer matches any import fails the test, so the list
only shrinks.
"""

from __future__ import annotations

import ast
from collections import defaultdict
from pathlib import Path

PKG = Path(__file__).resolve().parents[1] / "src" / "omnihinf"

#: Units (a package, a module, or a module inside a package) and their layer, low to high.
#: The longest matching name decides a module's unit.
LAYERS: dict[str, int] = {
    # foundations: errors, validation, file writes, provenance, the protocols
    "omnihinf.errors": 0,
    "omnihinf._suggest": 0,
    "omnihinf._validation": 0,
    "omnihinf._backends": 0,  # the class-per-backend dispatch (imports nothing of omnihinf)
    "omnihinf.io": 0,
    "omnihinf.provenance": 0,
    "omnihinf.protocols": 0,
    "omnihinf._core": 0,  # the compiled extension (no .py file)
    # the robot and the compiled core's binding
    "omnihinf.model": 1,
    "omnihinf.core": 1,
    "omnihinf.riccati": 2,
    # controllers and estimators
    "omnihinf.control": 3,
    "omnihinf.estimation": 3,
    # the closed loop
    "omnihinf.sim": 4,
    "omnihinf.mujoco": 5,
    # built on the loop
    "omnihinf.planning": 6,
    "omnihinf.identification": 6,
    "omnihinf.gym": 6,
    "omnihinf.ros": 6,
    "omnihinf.interop": 6,
    "omnihinf.codegen": 6,  # the export (it reads core/, control/ and estimation/)
    # the public names (``import omnihinf``)
    "omnihinf": 7,
    # above the library
    "omnihinf.plotting": 8,
    "omnihinf.runtime": 9,
    "omnihinf.experiments": 10,
    "omnihinf.presentation": 11,
    "omnihinf.bench": 12,
    "omnihinf.cli": 13,
    "omnihinf.__main__": 13,
    # the deprecated aliases of the old studies/ package and of the export's old home
    "omnihinf.studies": 14,
    "omnihinf.core.codegen": 14,
    "omnihinf.core.pil": 14,
    "omnihinf.core.hostlib": 14,
}

#: The highest layer of the library proper.
LIBRARY_TOP = 7

#: (importing module, imported module or package, reason). The lead empties this list as
#: the branches that own these modules land.
ALLOWED: list[tuple[str, str, str]] = [
    # RunConfig builds the MuJoCo plant, and mujoco/ uses sim's plant helpers (loop work)
    ("omnihinf.sim.experiment", "omnihinf.mujoco", "sim -> mujoco (loop work)"),
]


def module_name(path: Path) -> str:
    """``omnihinf.x.y`` of a source file (a package's ``__init__`` is the package)."""
    parts = list(path.relative_to(PKG.parent).with_suffix("").parts)
    if parts[-1] == "__init__":
        parts.pop()
    return ".".join(parts)


def _exists(mod: str) -> bool:
    p = PKG.parent / mod.replace(".", "/")
    return p.is_dir() or p.with_suffix(".py").exists()


def imports_of(path: Path) -> list[tuple[str, int]]:
    """Every ``omnihinf`` module ``path`` imports, anywhere in the file, with its line."""
    me = module_name(path)
    here = me.split(".") if path.name == "__init__.py" else me.split(".")[:-1]
    out = []
    for node in ast.walk(ast.parse(path.read_text(encoding="utf-8"))):
        if isinstance(node, ast.Import):
            out += [(a.name, node.lineno) for a in node.names if a.name.split(".")[0] == "omnihinf"]
        elif isinstance(node, ast.ImportFrom):
            if node.level:
                base = here[: len(here) - node.level + 1]
                mod = ".".join(base + ([node.module] if node.module else []))
            else:
                mod = node.module or ""
            if mod.split(".")[0] != "omnihinf":
                continue
            for a in node.names:  # ``from omnihinf import core`` imports a module
                sub = f"{mod}.{a.name}"
                out.append((sub if sub in LAYERS or _exists(sub) else mod, node.lineno))
    return out


def unit_of(mod: str) -> str:
    """The :data:`LAYERS` entry deciding ``mod``'s layer (longest matching name)."""
    parts = mod.split(".")
    for n in range(len(parts), 0, -1):
        name = ".".join(parts[:n])
        if name in LAYERS:
            return name
    raise AssertionError(f"{mod} is in no layer: add it to LAYERS in tests/test_layers.py")


def _allowed(src: str, dst: str) -> tuple[str, str, str] | None:
    for entry in ALLOWED:
        a, b, _ = entry
        if src == a and (dst == b or dst.startswith(b + ".")):
            return entry
    return None


def _all_imports() -> list[tuple[str, str, int, Path]]:
    rows = []
    for path in sorted(PKG.rglob("*.py")):
        src = module_name(path)
        rows += [(src, dst, line, path) for dst, line in imports_of(path)]
    return rows


def test_every_module_is_in_a_layer():
    missing = sorted(
        {module_name(p) for p in PKG.rglob("*.py") if _unit_or_none(module_name(p)) is None}
    )
    assert not missing, f"modules in no layer (add them to LAYERS): {missing}"


def _unit_or_none(mod: str) -> str | None:
    try:
        return unit_of(mod)
    except AssertionError:
        return None


def test_no_import_from_a_higher_layer():
    bad, used = [], set()
    for src, dst, line, path in _all_imports():
        su, du = unit_of(src), unit_of(dst)
        if LAYERS[du] <= LAYERS[su]:
            continue
        entry = _allowed(src, dst)
        if entry:
            used.add(entry)
            continue
        bad.append(
            f"{path.relative_to(PKG.parent)}:{line} {src} (layer {LAYERS[su]}) "
            f"imports {dst} (layer {LAYERS[du]})"
        )
    assert not bad, "imports from a higher layer:\n" + "\n".join(bad)
    stale = [e for e in ALLOWED if e not in used]
    assert not stale, f"ALLOWED entries that no longer match an import (remove them): {stale}"


def test_library_never_imports_the_studies_or_the_cli():
    above = {
        "omnihinf.experiments",
        "omnihinf.presentation",
        "omnihinf.bench",
        "omnihinf.cli",
        "omnihinf.studies",
        "omnihinf.runtime",
        "omnihinf.plotting",
    }
    bad = [
        f"{path.relative_to(PKG.parent)}:{line} imports {dst}"
        for src, dst, line, path in _all_imports()
        if LAYERS[unit_of(src)] <= LIBRARY_TOP and unit_of(dst) in above
    ]
    assert not bad, "the library imports what is built on it:\n" + "\n".join(bad)


def test_no_import_cycle_between_units():
    graph: dict[str, set[str]] = defaultdict(set)
    where: dict[tuple[str, str], str] = {}
    for src, dst, line, path in _all_imports():
        su, du = unit_of(src), unit_of(dst)
        if su != du and not _allowed(src, dst):
            graph[su].add(du)
            where.setdefault((su, du), f"{path.relative_to(PKG.parent)}:{line}")
    cycles = []
    for a, out in list(graph.items()):
        for b in out:
            if a < b and a in graph.get(b, ()):
                cycles.append(f"{a} <-> {b} ({where[(a, b)]}, {where[(b, a)]})")
    assert not cycles, "units importing each other:\n" + "\n".join(cycles)


def test_no_import_cycle_between_modules_of_the_studies():
    """Within experiments/presentation/runtime: no two modules import each other."""
    graph: dict[str, set[str]] = defaultdict(set)
    for src, dst, _, _ in _all_imports():
        if src.split(".")[1:2] and src.split(".")[1] in ("experiments", "presentation", "runtime"):
            graph[src].add(dst)
    pairs = sorted(
        f"{a} <-> {b}" for a, out in graph.items() for b in out if a < b and a in graph.get(b, ())
    )
    assert not pairs, f"modules importing each other: {pairs}"


def test_the_checker_sees_function_level_and_relative_imports(tmp_path):
    """A pinned example: an upward import inside a function is found and resolved."""
    pkg = tmp_path / "omnihinf"
    (pkg / "model").mkdir(parents=True)
    (pkg / "cli").mkdir()
    (pkg / "__init__.py").write_text("")
    (pkg / "cli" / "__init__.py").write_text("")
    (pkg / "model" / "__init__.py").write_text("from . import equations\n")
    (pkg / "model" / "equations.py").write_text("def f():\n    from omnihinf.cli import app\n")
    global PKG
    old, PKG = PKG, pkg
    try:
        found = imports_of(pkg / "model" / "equations.py")
        rel = imports_of(pkg / "model" / "__init__.py")
    finally:
        PKG = old
    assert found == [("omnihinf.cli", 2)]
    assert rel == [("omnihinf.model.equations", 1)]
    assert LAYERS[unit_of("omnihinf.cli")] > LAYERS[unit_of("omnihinf.model.equations")]


def test_old_studies_paths_are_deprecated_aliases_of_the_moved_modules():
    """``omnihinf.studies.X`` warns once per import and is the module that moved."""
    import importlib
    import sys
    import warnings

    from omnihinf.studies import MOVED

    assert {p.stem for p in (PKG / "studies").glob("*.py")} - {"__init__"} == set(MOVED)
    for old, new in MOVED.items():
        sys.modules.pop(f"omnihinf.studies.{old}", None)
        with warnings.catch_warnings(record=True) as caught:
            warnings.simplefilter("always")
            mod = importlib.import_module(f"omnihinf.studies.{old}")
        assert mod is importlib.import_module(new), old
        assert any(
            issubclass(w.category, DeprecationWarning) and new in str(w.message) for w in caught
        ), old
