"""Baseline controllers of ``omnihinf compare``."""
