"""Deprecated alias of :mod:`omnihinf.presentation.animate` (removed in the next release)."""

from omnihinf.studies import alias

alias("animate")
