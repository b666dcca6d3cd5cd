"""Deprecated alias of :mod:`omnihinf.runtime.workers` (removed in the next release)."""

from omnihinf.studies import alias

alias("workers")
