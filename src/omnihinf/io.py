"""File output and input.

Atomic output: write to a temporary file beside the target, then rename. Input: the
small numeric CSV tables (reference paths, routes) with a header and ``#`` comments.
"""

from __future__ import annotations

import json
import math
import os
import tempfile
from collections.abc import Iterator, Sequence
from contextlib import contextmanager
from pathlib import Path

from omnihinf.errors import ConfigError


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


def read_csv_columns(
    path: Path,
    cols: Sequence[str],
    optional: Sequence[str] = (),
    *,
    header_of: str,
    contains: str,
    not_finite: str = "",
) -> tuple[list[str], list[list[float]]]:
    """The numeric columns ``cols`` (and those of ``optional`` present) of a CSV file.

    Blank lines and lines starting with ``#`` are skipped; the first line left is the
    header. Every error is a :class:`~omnihinf.errors.ConfigError` that names the file
    (and the row and column of a bad cell).

    Parameters
    ----------
    path : Path
        The file (its existence is the caller's check).
    cols, optional : sequence of str
        Columns that must be there, and columns read when they are.
    header_of : str
        What an empty file should hold, ending ``"empty file; need a header ..."``.
    contains : str
        The header's required content, ending ``"the header must contain ..."``.
    not_finite : str
        Appended to the message of a non-finite cell (a hint).

    Returns
    -------
    names : list of str
        The columns read, ``cols`` then the ``optional`` ones present.
    rows : list of list of float
        One list of values (in the order of ``names``) per data row.
    """
    lines = path.read_text().splitlines()
    rows = [ln for ln in lines if ln.strip() and not ln.lstrip().startswith("#")]
    if not rows:
        raise ConfigError(f"{path}: empty file; need a header {header_of}")
    header = [h.strip() for h in rows[0].split(",")]
    missing = [c for c in cols if c not in header]
    if missing:
        raise ConfigError(
            f"{path}: missing column(s) {', '.join(missing)}; the header must contain {contains}"
        )
    names = list(cols) + [c for c in optional if c in header]
    idx = [header.index(c) for c in names]
    data = []
    for lineno, ln in enumerate(rows[1:], start=2):
        cells = [c.strip() for c in ln.split(",")]
        if len(cells) < len(header):
            raise ConfigError(
                f"{path}: row {lineno} has {len(cells)} cells, expected {len(header)}"
            )
        vals = []
        for i, name in zip(idx, names):
            try:
                v = float(cells[i])
            except ValueError:
                raise ConfigError(
                    f"{path}: row {lineno}, column {name!r}: {cells[i]!r} is not a number"
                ) from None
            if not math.isfinite(v):
                raise ConfigError(
                    f"{path}: row {lineno}, column {name!r}: {cells[i]} is not finite{not_finite}"
                )
            vals.append(v)
        data.append(vals)
    return names, data
