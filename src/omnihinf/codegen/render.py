"""A small dependency-free template renderer (CMake's ``@NAME@`` plus blocks).

A template is text with

- ``@name@``: replaced by ``str(context[name])`` (``name`` a Python identifier; a name
  missing from the context is an error, never an empty string);
- block lines, each alone on its line (surrounding blanks allowed)::

      @if name@            the lines up to the matching @end@, when context[name] is true
      @for item in name@   those lines once per element of context[name], item bound to it
      @end@

  Blocks nest; the block lines themselves are not written.

Anything else is written as it is: a Makefile's ``$@`` or an e-mail address stays (only
``@identifier@`` is a placeholder).
"""

from __future__ import annotations

import re
from collections.abc import Mapping
from importlib import resources

#: A placeholder: ``@identifier@``.
PLACEHOLDER = re.compile(r"@([A-Za-z_][A-Za-z0-9_]*)@")
_IF = re.compile(r"^\s*@if ([A-Za-z_][A-Za-z0-9_]*)@\s*$")
_FOR = re.compile(r"^\s*@for ([A-Za-z_][A-Za-z0-9_]*) in ([A-Za-z_][A-Za-z0-9_]*)@\s*$")
_END = re.compile(r"^\s*@end@\s*$")


class TemplateError(ValueError):
    """A template names a value the context lacks, or its blocks do not match."""


def _substitute(line: str, ctx: Mapping, where: str) -> str:
    def one(m: re.Match) -> str:
        if m.group(1) not in ctx:
            raise TemplateError(f"{where}: no value for @{m.group(1)}@")
        return str(ctx[m.group(1)])

    return PLACEHOLDER.sub(one, line)


def _block_end(lines: list[str], start: int, where: str) -> int:
    """Index of the ``@end@`` closing the block opened at ``lines[start]``."""
    depth = 0
    for i in range(start, len(lines)):
        if _IF.match(lines[i]) or _FOR.match(lines[i]):
            depth += 1
        elif _END.match(lines[i]):
            depth -= 1
            if depth == 0:
                return i
    raise TemplateError(f"{where}: the block at line {start + 1} has no @end@")


def _block(lines: list[str], i: int, m_if, m_for, ctx: Mapping, where: str):
    """The rendered lines of the block opened at ``lines[i]`` and the index after it."""
    end = _block_end(lines, i, where)
    body = lines[i + 1 : end]
    key = m_if.group(1) if m_if else m_for.group(2)
    if key not in ctx:
        raise TemplateError(f"{where}: no value for the block's {key!r}")
    out: list[str] = []
    if m_if:
        if ctx[key]:
            out = _render_lines(body, ctx, where)
    else:
        for item in ctx[key]:
            out += _render_lines(body, {**ctx, m_for.group(1): item}, where)
    return out, end + 1


def _render_lines(lines: list[str], ctx: Mapping, where: str) -> list[str]:
    out: list[str] = []
    i = 0
    while i < len(lines):
        line = lines[i]
        m_if, m_for = _IF.match(line), _FOR.match(line)
        if m_if or m_for:
            block, i = _block(lines, i, m_if, m_for, ctx, where)
            out += block
            continue
        if _END.match(line):
            raise TemplateError(f"{where}: @end@ at line {i + 1} closes no block")
        out.append(_substitute(line, ctx, where))
        i += 1
    return out


def render(text: str, context: Mapping, where: str = "template") -> str:
    """``text`` with its placeholders and blocks expanded from ``context``.

    Parameters
    ----------
    text : str
        The template.
    context : mapping
        Values of the placeholders (written with ``str``) and of the blocks (``@if``:
        any truth value; ``@for``: an iterable).
    where : str
        The template's name, for the error messages.

    Returns
    -------
    str
        The rendered text (line endings kept).
    """
    lines = text.splitlines(keepends=True)
    return "".join(_render_lines(lines, context, where))


def template(name: str) -> str:
    """The text of the packaged template ``name`` (e.g. ``"targets/pil_main.c"``)."""
    return (
        resources.files("omnihinf.codegen")
        .joinpath("templates")
        .joinpath(*name.split("/"))
        .read_text()
    )


def render_file(name: str, context: Mapping) -> str:
    """The packaged template ``name`` rendered with ``context``."""
    return render(template(name), context, name)
