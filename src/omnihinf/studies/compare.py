"""Deprecated alias of :mod:`omnihinf.experiments.compare` (removed in the next release)."""

from omnihinf.studies import alias

alias("compare")
