"""Deprecated alias of :mod:`omnihinf.experiments.reproduce` (removed in the next release)."""

from omnihinf.studies import alias

alias("reproduce")
