"""Render the reStructuredText bits of the numpydoc docstrings as Markdown for mkdocstrings.

The docstrings follow numpydoc, which allows Sphinx roles (``:class:`x```), ``.. math::``
directives and ``::`` literal blocks; mkdocstrings renders docstrings as Markdown. This
griffe extension (``mkdocs.yml``: ``extensions: [tools/griffe_rst.py:RstToMarkdown]``)
rewrites, in the text given to the renderer only (the code is untouched):

- a role ``:class:`~a.b.C``` to the code span ``C`` (``a.b.C`` without the ``~``);
- ``:math:`...``` to inline math ``$...$``;
- a ``.. math::`` block to a display-math block ``$$ ... $$`` (pymdownx.arithmatex);
- a paragraph ending in ``::`` to one ending in ``:`` (its indented block stays a code
  block).
"""

from __future__ import annotations

import re
import textwrap

import griffe

_ROLE = re.compile(
    r":(?:py:)?(?:class|func|meth|mod|data|attr|exc|obj|const|ref|term|envvar|file)"
    r":`([^`]+)`"
)
_MATH_ROLE = re.compile(r":math:`([^`]+)`")


def _role(m: re.Match) -> str:
    text = m.group(1).strip()
    named = re.fullmatch(r"(.+?)\s*<(.+)>", text)
    if named:
        return f"`{named.group(1)}`"
    if text.startswith("~"):
        text = text[1:].rsplit(".", 1)[-1]
    return f"`{text}`"


def _math_blocks(text: str) -> str:
    lines = text.split("\n")
    out: list[str] = []
    i = 0
    while i < len(lines):
        line = lines[i]
        m = re.match(r"^(\s*)\.\. math::\s*(.*)$", line)
        if not m:
            out.append(re.sub(r"(\S)::\s*$", r"\1:", line))
            i += 1
            continue
        indent = len(m.group(1))
        body = [m.group(2)] if m.group(2) else []
        i += 1
        while i < len(lines) and (
            not lines[i].strip() or len(lines[i]) - len(lines[i].lstrip()) > indent
        ):
            body.append(lines[i])
            i += 1
        tex = textwrap.dedent("\n".join(body)).strip("\n")
        pad = " " * indent
        eqs = [e for e in re.split(r"\n\s*\n", tex) if e.strip()]
        for eq in eqs:
            out += ["", pad + "$$", *[pad + ln for ln in eq.split("\n")], pad + "$$"]
        out.append("")
    return "\n".join(out)


def rst_to_markdown(text: str) -> str:
    """The docstring ``text`` with roles, math and literal markers in Markdown."""
    text = _MATH_ROLE.sub(lambda m: f"${m.group(1)}$", text)
    text = _ROLE.sub(_role, text)
    return _math_blocks(text)


class RstToMarkdown(griffe.Extension):
    """Rewrite every docstring's reStructuredText markup once the tree is loaded."""

    def on_object(self, *, obj, **kwargs) -> None:  # noqa: D102
        doc = obj.docstring
        if doc is not None and not getattr(doc, "_omnihinf_md", False):
            doc.value = rst_to_markdown(doc.value)
            doc._omnihinf_md = True
