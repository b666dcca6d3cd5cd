"""Deprecated alias of :mod:`omnihinf.presentation.identify_report` (removed next release)."""

from omnihinf.studies import alias

alias("identify_report")
