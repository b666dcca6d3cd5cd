"""Deprecated alias of :mod:`omnihinf.experiments.montecarlo` (removed in the next release)."""

from omnihinf.studies import alias

alias("montecarlo")
