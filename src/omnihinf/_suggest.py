"""Nearest valid name for a misspelt key (TOML keys, option values).

:func:`nearest` tries, in order: a case-insensitive match (``bw`` -> ``Bw``), one
adjacent transposition (``Bnv`` -> ``Bvn``), the same letters in another order, and
finally :func:`difflib.get_close_matches` (``Bvv`` -> ``Bv``), whose ratio alone ranks a
transposition below a shorter key sharing most letters (``Bnv`` -> ``Bv``).
"""

from __future__ import annotations

import difflib
from collections.abc import Sequence


def _one_swap(a: str, b: str) -> bool:
    """``b`` is ``a`` with two adjacent characters exchanged."""
    if len(a) != len(b) or a == b:
        return False
    diff = [i for i, (x, y) in enumerate(zip(a, b)) if x != y]
    return (
        len(diff) == 2
        and diff[1] == diff[0] + 1
        and a[diff[0]] == b[diff[1]]
        and a[diff[1]] == b[diff[0]]
    )


def nearest(word: str, valid: Sequence[str]) -> str | None:
    """The valid name ``word`` most likely meant (``None`` when ``valid`` is empty)."""
    word = str(word)
    valid = list(valid)
    for test in (
        lambda v: v.lower() == word.lower(),
        lambda v: _one_swap(word, v) or _one_swap(word.lower(), v.lower()),
        lambda v: sorted(v.lower()) == sorted(word.lower()),
    ):
        hits = [v for v in valid if test(v)]
        if hits:
            return hits[0]
    near = difflib.get_close_matches(word, valid, n=1, cutoff=0.0)
    return near[0] if near else None
