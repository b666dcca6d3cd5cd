"""Nearest valid name for a misspelt key (TOML keys, option values).

:func:`nearest` tries, in order: a case-insensitive match (``bw`` -> ``Bw``), one
adjacent transposition (``Bnv`` -> ``Bvn``), the same letters in another order, and
finally :func:`difflib.get_close_matches` (``Bvv`` -> ``Bv``), whose ratio alone ranks a
transposition below a shorter key sharing most letters (``Bnv`` -> ``Bv``).

Where the valid names are symbols of physical quantities, spelling says little (``mass``
is closer to ``u_max`` than to ``M`` letter by letter): ``meanings`` maps the words a user
writes for a quantity (``mass``, ``inertia``, ``wheel_radius``, ``gear_ratio``) to its
symbol and is tried first. A word matches when it, or one of its parts (split at ``_``,
``-``, spaces and case changes, units such as ``kg`` dropped), is a key of ``meanings``.
"""

from __future__ import annotations

import difflib
import re
from collections.abc import Mapping, Sequence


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


def _parts(word: str) -> list[str]:
    """``word`` normalised, then its adjacent pairs of parts, then its parts.

    ``wheel_radius_m`` -> ``wheelradiusm``, ``wheelradius``, ``radiusm``, ``wheel``,
    ``radius``, ``m``.
    """
    spaced = re.sub(r"([a-z])([A-Z])", r"\1 \2", word)
    parts = [p for p in re.split(r"[\s_\-./\[\]()]+|\d+", spaced.lower()) if p]
    pairs = ["".join(parts[i : i + 2]) for i in range(len(parts) - 1)]
    return ["".join(parts), *pairs, *parts]


def by_meaning(word: str, valid: Sequence[str], meanings: Mapping[str, str]) -> str | None:
    """The valid symbol whose meaning ``word`` names (``mass`` -> ``M``), or ``None``."""
    table = {re.sub(r"[\s_\-]+", "", k.lower()): v for k, v in meanings.items()}
    for part in _parts(str(word)):
        hit = table.get(part)
        if hit is not None and hit in valid:
            return hit
    return None


def nearest(
    word: str, valid: Sequence[str], meanings: Mapping[str, str] | None = None
) -> str | None:
    """The valid name ``word`` most likely meant (``None`` when ``valid`` is empty).

    ``meanings`` (word -> symbol, optional) is tried first (module docstring).
    """
    word = str(word)
    valid = list(valid)
    if meanings:
        hit = by_meaning(word, valid, meanings)
        if hit is not None:
            return hit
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
