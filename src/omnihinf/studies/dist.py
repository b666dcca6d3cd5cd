"""Deprecated alias of :mod:`omnihinf.runtime.dist` (removed in the next release)."""

from omnihinf.studies import alias

alias("dist")
