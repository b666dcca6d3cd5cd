"""Deprecated alias of :mod:`omnihinf.presentation.report` (removed in the next release)."""

from omnihinf.studies import alias

alias("report")
