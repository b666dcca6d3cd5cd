"""Deprecated alias of :mod:`omnihinf.experiments.compare_catalogue` (removed next release)."""

from omnihinf.studies import alias

alias("compare_catalogue")
