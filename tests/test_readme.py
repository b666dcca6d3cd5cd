"""The README: its Python example runs, its two commands are the ones CI runs, its CLI
table lists every command, and it stays a README (under 8 KB)."""

from __future__ import annotations

import contextlib
import io
import re
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
README = (ROOT / "README.md").read_text(encoding="utf-8")

MAIN_JOB = "python -m venv .venv && . .venv/bin/activate && pip install . && omnihinf reproduce"
TESTS = (
    'python -m venv .venv && . .venv/bin/activate && pip install -e ".[all,test]" '
    "&& python -m pytest"
)


def _first_python_block(text: str) -> str:
    m = re.search(r"^```python\n(.*?)^```", text, re.S | re.M)
    assert m, "README.md has no ```python block"
    return m.group(1)


def test_readme_example_runs_and_prints_its_figures(monkeypatch):
    code = _first_python_block(README)
    n = len(code.strip().splitlines())
    assert 10 <= n <= 20, f"the README example has {n} lines; keep it at 10-20"
    monkeypatch.chdir(ROOT)
    out = io.StringIO()
    with contextlib.redirect_stdout(out):
        exec(compile(code, "README.md", "exec"), {"__name__": "__readme__"})
    text = out.getvalue()
    m = re.search(r"position RMSE ([0-9.e+-]+) m", text)
    assert m, f"the example did not print its position RMSE: {text!r}"
    # the H-inf KF loop tracks to well under a millimetre at 2 mm sensor noise
    assert 0 < float(m.group(1)) < 2e-3


def test_readme_commands_are_the_ones_ci_runs():
    lines = README.splitlines()
    assert MAIN_JOB in lines
    assert TESTS in lines
    ci = (ROOT / ".ci" / "run").read_text(encoding="utf-8").splitlines()
    assert TESTS in ci, ".ci/run must run the README's test command verbatim"


def test_readme_cli_table_lists_every_command():
    from omnihinf.cli.app import main

    commands = sorted(main.commands)
    assert len(commands) >= 12
    missing = [c for c in commands if f"| `omnihinf {c}` |" not in README]
    assert not missing, f"README's command table lacks {missing}"


def test_readme_is_short_and_links_resolve():
    size = len(README.encode("utf-8"))
    assert size < 8192, f"README.md is {size} bytes; results belong in docs/"
    targets = re.findall(r"\]\(([^)#\s]+)\)", README)
    assert targets
    broken = [t for t in targets if not t.startswith("http") and not (ROOT / t).exists()]
    assert not broken, f"README links to missing files: {broken}"


@pytest.mark.parametrize("word", ["Install", "Example", "Command line", "Documentation"])
def test_readme_sections(word):
    assert re.search(rf"^## {word}", README, re.M)
