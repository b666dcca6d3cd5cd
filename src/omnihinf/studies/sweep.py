"""Deprecated alias of :mod:`omnihinf.experiments.sweep` (removed in the next release)."""

from omnihinf.studies import alias

alias("sweep")
