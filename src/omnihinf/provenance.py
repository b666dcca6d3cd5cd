"""Where a result came from: package version, a hash of the code, reuse keys.

Resumable studies (``reproduce``, ``compare``, ``montecarlo``) skip work whose result is
already on disk. A result is reused only when it was computed with the same settings
*and* the same code: :func:`code_hash` is a SHA-256 over every ``.py`` file of the
installed package and every C source (``.c``, ``.h``) under ``src/omnihinf``, computed
once per process, so after any edit of the code (or an upgrade) old results are
recomputed instead of being reused silently.
"""

from __future__ import annotations

import dataclasses
import functools
import hashlib
import json
from pathlib import Path

#: File suffixes whose contents define the code that computes a result.
CODE_SUFFIXES = (".py", ".c", ".h")


@functools.lru_cache(maxsize=1)
def package_version() -> str:
    """The installed ``omnihinf`` version (``"unknown"`` when not installed)."""
    try:
        from importlib.metadata import PackageNotFoundError, version
    except ImportError:  # pragma: no cover - Python < 3.8
        return "unknown"
    try:
        return version("omnihinf")
    except PackageNotFoundError:
        return "unknown"


@functools.lru_cache(maxsize=1)
def code_hash() -> str:
    """SHA-256 (hex, 16 digits) over the package's source files.

    SHA-256 (hex, 16 digits) over the package's source files (:data:`CODE_SUFFIXES`), relative path
    and contents in sorted order; computed once per process.
    """
    root = Path(__file__).resolve().parent
    h = hashlib.sha256()
    files = sorted(
        p
        for p in root.rglob("*")
        if p.suffix in CODE_SUFFIXES and p.is_file() and "__pycache__" not in p.parts
    )
    for p in files:
        h.update(p.relative_to(root).as_posix().encode())
        h.update(b"\0")
        h.update(p.read_bytes())
        h.update(b"\0")
    return h.hexdigest()[:16]


def code_stamp() -> dict:
    """``{"version": ..., "code_hash": ...}`` of the running code."""
    return {"version": package_version(), "code_hash": code_hash()}


def _jsonable(obj):
    if dataclasses.is_dataclass(obj) and not isinstance(obj, type):
        return {f.name: _jsonable(getattr(obj, f.name)) for f in dataclasses.fields(obj)}
    if isinstance(obj, dict):
        return {str(k): _jsonable(v) for k, v in obj.items()}
    if isinstance(obj, (list, tuple)):
        return [_jsonable(v) for v in obj]
    if hasattr(obj, "tolist"):  # numpy arrays and scalars
        return obj.tolist()
    if isinstance(obj, float) and obj != obj:
        return "nan"
    if obj is None or isinstance(obj, (bool, int, float, str)):
        return obj
    return repr(obj)


def result_key(settings) -> str:
    """Hash (hex, 16 digits) of ``settings`` together with :func:`code_stamp`.

    ``settings`` is a dataclass, mapping or JSON-able value. Two results share a key only
    if the same settings were computed by the same code.
    """
    blob = json.dumps(
        {"settings": _jsonable(settings), "code": code_stamp()}, sort_keys=True, default=repr
    )
    return hashlib.sha256(blob.encode()).hexdigest()[:16]


def reuse_message(reused: int, total: int, where, unit: str = "cases") -> str:
    """The one line a resumable study prints when it reuses results on disk."""
    return f"reused {reused} of {total} {unit} from {where} (use --fresh to recompute)"
