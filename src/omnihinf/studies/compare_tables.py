"""Deprecated alias of :mod:`omnihinf.experiments.compare_tables` (removed in the next release)."""

from omnihinf.studies import alias

alias("compare_tables")
