"""Every ``omnihinf ... --help`` text stays byte-identical to the stored snapshot.

``tests/cli/cli_help.txt`` holds the help text of the group and of every command and
sub-command (hidden ones included), at a fixed 80-column terminal. A change of an
option's name, default or help shows here as a diff. When a change is deliberate (a new
option), rewrite the snapshot and review its diff::

    python tests/cli/test_cli_help.py --write
"""

from __future__ import annotations

import sys
from pathlib import Path

import click
from click.testing import CliRunner

SNAPSHOT = Path(__file__).with_name("cli_help.txt")


def _commands(group: click.Group, prefix: tuple[str, ...] = ()):
    """Every command path under ``group``, in name order, sub-groups descended."""
    ctx = click.Context(group)
    for name in sorted(group.list_commands(ctx)):
        cmd = group.get_command(ctx, name)
        assert cmd is not None
        yield (*prefix, name)
        if isinstance(cmd, click.Group):
            yield from _commands(cmd, (*prefix, name))


def help_texts() -> str:
    """All help texts, each under a ``==== omnihinf ARGS --help`` line."""
    from omnihinf.cli import main

    runner = CliRunner()
    out = []
    for path in [(), *_commands(main)]:
        res = runner.invoke(
            main, [*path, "--help"], env={"COLUMNS": "80"}, prog_name="omnihinf", terminal_width=80
        )
        assert res.exit_code == 0, (path, res.output)
        out.append(f"==== omnihinf {' '.join((*path, '--help'))}\n{res.output}")
    return "".join(out)


def test_help_texts_are_unchanged():
    now = help_texts()
    stored = SNAPSHOT.read_text(encoding="utf-8")
    if now != stored:
        import difflib

        diff = "".join(
            difflib.unified_diff(
                stored.splitlines(True), now.splitlines(True), "stored", "now", n=1
            )
        )
        raise AssertionError(
            "an omnihinf --help text changed (python tests/cli/test_cli_help.py --write "
            "if on purpose):\n" + diff[:4000]
        )


def test_snapshot_covers_every_command():
    from omnihinf.cli import main

    stored = SNAPSHOT.read_text(encoding="utf-8")
    for path in _commands(main):
        assert f"==== omnihinf {' '.join(path)} --help\n" in stored, path


def test_commands_come_from_the_one_table():
    from omnihinf.cli import COMMANDS, main

    assert set(main.commands) == set(COMMANDS), "register a command in cli/__init__.py COMMANDS"
    assert all(main.commands[n] is c for n, c in COMMANDS.items())


if __name__ == "__main__":  # pragma: no cover - maintenance
    if sys.argv[1:] == ["--write"]:
        SNAPSHOT.write_text(help_texts(), encoding="utf-8")
        print(f"wrote {SNAPSHOT}")
    else:
        sys.stdout.write(help_texts())
