"""Deprecated alias of :mod:`omnihinf.experiments.certify` (removed in the next release)."""

from omnihinf.studies import alias

alias("certify")
