"""Atomic file output: write to a temporary file beside the target, then rename."""

from __future__ import annotations

import json
import os
import tempfile
from collections.abc import Iterator
from contextlib import contextmanager
from pathlib import Path


def _umask() -> int:
    """The process's umask (read without changing it where ``/proc`` allows)."""
    try:
        with open("/proc/self/status") as fh:
            for line in fh:
                if line.startswith("Umask:"):
                    return int(line.split()[1], 8)
    except (OSError, ValueError):
        pass
    old = os.umask(0o022)  # elsewhere: set and restore (not thread-safe, but brief)
    os.umask(old)
    return old


def _public_mode(tmp: str) -> None:
    """Give a ``mkstemp`` file the mode a plain ``open()`` would give it.

    Give a ``mkstemp`` file (created 0600) the mode a plain ``open()`` would give it, ``0o666 &
    ~umask``, before it is renamed into place.
    """
    os.chmod(tmp, 0o666 & ~_umask())


@contextmanager
def atomic_output(path: str | Path) -> Iterator[str]:
    """A temporary file beside ``path`` to write; it replaces ``path`` when the block ends.

    The folder is created when missing. The block writes the (empty, existing) file
    named by the value; on success it gets the mode a plain ``open()`` would give and
    is renamed onto ``path`` (readers see the old or the new file), on any exception
    it is removed and the exception goes on.
    """
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(dir=path.parent, prefix=f".{path.name}.", suffix=".tmp")
    os.close(fd)
    try:
        yield tmp
        _public_mode(tmp)
        os.replace(tmp, path)
    except BaseException:
        if os.path.exists(tmp):
            os.unlink(tmp)
        raise


def atomic_write_text(path: str | Path, text: str) -> None:
    """Write ``text`` to ``path`` atomically (readers see the old or the new file)."""
    with atomic_output(path) as tmp, open(tmp, "w") as fh:
        fh.write(text)
        fh.flush()
        os.fsync(fh.fileno())


def atomic_write_json(path: str | Path, data) -> None:
    """Write ``data`` as indented JSON, atomically."""
    atomic_write_text(path, json.dumps(data, indent=2, sort_keys=False) + "\n")


def atomic_savefig(fig, path: str | Path, **kwargs) -> None:
    """``fig.savefig(path, **kwargs)`` atomically (the format from ``path``'s suffix)."""
    path = Path(path)
    with atomic_output(path) as tmp:
        kwargs.setdefault("format", path.suffix.lstrip(".") or None)
        fig.savefig(tmp, **kwargs)
