"""Typed errors raised by omnihinf.

Every error omnihinf raises on purpose derives from :class:`OmniHinfError`, so a script
can catch one type. Three kinds, each with its own exit code on the command line:

- :class:`ConfigError` (exit 2): bad input, a parameter, setting, file or array.
- :class:`SimulationError` (exit 3): a run diverged or a numerical step failed
  (its subclasses :class:`RiccatiError` and :class:`FilterError`).
- :class:`DependencyNotInstalled` (exit 4): an optional dependency (an extra) is
  missing; it is also an :class:`ImportError`.

Messages name the library's field (``dt: ...``), never a command-line flag; the CLI
spells the field as its flag when it prints the message.
"""

from __future__ import annotations

import importlib
from types import ModuleType


class OmniHinfError(Exception):
    """Base class of every error omnihinf raises on purpose."""

    #: Exit status of the command line for this error type.
    exit_code: int = 2


class ConfigError(OmniHinfError, ValueError):
    """A parameter, setting, file or array given by the user is invalid.

    The message names the field and says how to fix it.
    """

    exit_code = 2


class SimulationError(OmniHinfError, ArithmeticError):
    """A simulation diverged (state not finite) or a numerical step failed.

    Parameters
    ----------
    message : str
        One line: what failed and where.
    t : float, optional
        Time of the failure in the run, s (``None`` when it has no time).
    """

    exit_code = 3

    def __init__(self, message: str, t: float | None = None) -> None:
        super().__init__(message)
        self.t = t


class RiccatiError(SimulationError):
    """No stabilising, symmetric positive definite solution of the Riccati equation."""


class FilterError(SimulationError):
    """The H-infinity filter's feasibility condition failed and could not be restored."""


class DependencyNotInstalled(OmniHinfError, ImportError):
    """An optional dependency is missing; the message names the extra and the command.

    Parameters
    ----------
    module : str
        The module that could not be imported (``"casadi"``).
    extra : str
        The omnihinf extra that installs it (``"nmpc"``).
    what : str, optional
        What needs it (``"NMPC"``); default: ``module``'s user.
    """

    exit_code = 4

    def __init__(self, module: str, extra: str, what: str | None = None) -> None:
        self.module, self.extra = module, extra
        need = (
            f"{what} needs {module}, which is not installed"
            if what
            else (f"{module} is not installed")
        )
        super().__init__(f"{need}; install the extra: pip install 'omnihinf[{extra}]'", name=module)


def require(module: str, extra: str, what: str | None = None) -> ModuleType:
    """Import and return ``module``, or raise :class:`DependencyNotInstalled`.

    Parameters
    ----------
    module : str
        Dotted module name (``"casadi"``, ``"dask.distributed"``).
    extra : str
        The omnihinf extra that provides it.
    what : str, optional
        The feature that needs it, for the message.
    """
    try:
        return importlib.import_module(module)
    except ImportError:
        raise DependencyNotInstalled(module, extra, what) from None
