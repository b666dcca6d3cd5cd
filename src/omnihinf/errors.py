"""Typed errors raised by omnihinf.

Every error a user can trigger through bad input derives from :class:`OmniHinfError`,
so scripts can catch one type; the CLI turns these into a one-line message and exit
code 2.
"""

from __future__ import annotations


class OmniHinfError(Exception):
    """Base class of every error omnihinf raises on purpose."""


class ConfigError(OmniHinfError, ValueError):
    """A parameter, setting, file or array given by the user is invalid.

    The message names the field and says how to fix it.
    """


class RiccatiError(OmniHinfError, ArithmeticError):
    """No stabilising, symmetric positive definite solution of the Riccati equation."""


class FilterError(OmniHinfError, ArithmeticError):
    """The H-infinity filter's feasibility condition failed and could not be restored."""
