"""Deprecated alias of :mod:`omnihinf.presentation.sweep_report` (removed in the next release)."""

from omnihinf.studies import alias

alias("sweep_report")
