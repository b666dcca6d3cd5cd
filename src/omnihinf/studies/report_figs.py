"""Deprecated alias of :mod:`omnihinf.presentation.report_figs` (removed in the next release)."""

from omnihinf.studies import alias

alias("report_figs")
