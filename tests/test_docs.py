"""The documentation stays true: the site builds with ``--strict``, every page is in
its navigation, every source path docs/ARCHITECTURE.md names exists, every package is
in its tree, and the API pages name importable modules."""

from __future__ import annotations

import importlib
import re
import subprocess
import sys
from pathlib import Path

import pytest

from omnihinf.errors import DependencyNotInstalled

ROOT = Path(__file__).resolve().parents[1]
DOCS = ROOT / "docs"
PKG = ROOT / "src" / "omnihinf"
ARCH = (DOCS / "ARCHITECTURE.md").read_text(encoding="utf-8")


def _tree_paths(text: str) -> list[str]:
    """Paths of the ``src/omnihinf/`` tree drawing (``├── name``), joined by depth."""
    block = re.search(r"```\nsrc/omnihinf/\n(.*?)```", text, re.S)
    assert block, "ARCHITECTURE.md has no tree of src/omnihinf/"
    stack: list[str] = []
    out = []
    for line in block.group(1).splitlines():
        m = re.match(r"^([│ ]*)[├└]── (\S+(?:, \S+)*)", line)
        if not m:
            continue
        depth = len(m.group(1)) // 4
        names = [n.strip().rstrip("/") for n in m.group(2).split(",")]
        stack[depth:] = [names[0]]
        for n in names:
            out.append("/".join([*stack[:depth], n]))
    return out


def test_architecture_tree_names_existing_files():
    paths = _tree_paths(ARCH)
    assert len(paths) > 40
    missing = [p for p in paths if not (PKG / p.rstrip("/")).exists()]
    assert not missing, f"docs/ARCHITECTURE.md names paths that do not exist: {missing}"


def test_architecture_tree_has_every_package():
    named = {p.rstrip("/") for p in _tree_paths(ARCH)}
    packages = sorted(
        str(d.relative_to(PKG))
        for d in PKG.rglob("*")
        if d.is_dir() and (d / "__init__.py").exists()
    )
    absent = [p for p in packages if p not in named]
    assert not absent, f"docs/ARCHITECTURE.md's tree lacks the packages {absent}"


def test_every_src_path_in_docs_exists():
    for page in [*DOCS.glob("*.md"), ROOT / "README.md"]:
        text = page.read_text(encoding="utf-8")
        for p in sorted(set(re.findall(r"src/omnihinf/[\w./-]*\w", text))):
            assert (ROOT / p).exists(), f"{page.name} names {p}, which does not exist"


def test_every_page_is_in_the_nav():
    nav = (ROOT / "mkdocs.yml").read_text(encoding="utf-8")
    listed = set(re.findall(r"([\w/]+\.md)\s*$", nav, re.M))
    pages = {str(p.relative_to(DOCS)) for p in DOCS.rglob("*.md")}
    assert pages - listed == set(), f"pages missing from mkdocs.yml's nav: {pages - listed}"
    assert listed - pages == set(), f"mkdocs.yml lists missing pages: {listed - pages}"


def test_api_pages_name_importable_modules():
    mods = []
    for page in (DOCS / "api").glob("*.md"):
        mods += re.findall(r"^::: ([\w.]+)", page.read_text(encoding="utf-8"), re.M)
    assert "omnihinf" in mods and "omnihinf.protocols" in mods
    missing = []
    for m in mods:
        try:
            importlib.import_module(m)
        except DependencyNotInstalled:  # a page of an optional extra that is not installed
            missing.append(m)
    assert len(missing) < len(mods), "no API module imported"


def test_no_issue_numbers_in_docs():
    for page in [*DOCS.rglob("*.md"), ROOT / "README.md"]:
        text = page.read_text(encoding="utf-8")
        hit = re.search(r"\b[Ii]ssue\s*#?\d+|(?<![\w&])#\d+\b", text)
        assert not hit, f"{page.name}: {hit.group(0)!r} (no issue numbers in docs)"


@pytest.mark.docs
def test_site_builds_strict(tmp_path):
    pytest.importorskip("material", reason="mkdocs-material not installed (the 'docs' extra)")
    r = subprocess.run(
        [sys.executable, "-m", "mkdocs", "build", "--strict", "--site-dir", str(tmp_path)],
        cwd=ROOT,
        capture_output=True,
        text=True,
        env={**__import__("os").environ, "NO_MKDOCS_2_WARNING": "1"},
    )
    assert r.returncode == 0, r.stderr[-4000:]
    assert (tmp_path / "api" / "protocols" / "index.html").exists()
    html = (tmp_path / "api" / "index.html").read_text(encoding="utf-8")
    assert 'id="omnihinf.simulate"' in html  # the exports are rendered from docstrings
