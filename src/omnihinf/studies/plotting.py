"""Deprecated alias of :mod:`omnihinf.plotting` (removed in the next release)."""

from omnihinf.studies import alias

alias("plotting")
