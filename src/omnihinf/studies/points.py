"""Deprecated alias of :mod:`omnihinf.experiments.points` (removed in the next release)."""

from omnihinf.studies import alias

alias("points")
