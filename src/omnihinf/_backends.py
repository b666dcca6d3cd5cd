"""Choosing a backend's class at construction (python-control's ``method=`` pattern).

A public class whose ``__init__`` takes ``backend=`` (the H-infinity controller, the
filters) has one subclass per backend; its ``__new__`` reads the constructor's
arguments with :func:`arguments` and returns an instance of the class that
implements them, so ``HInfController(..., backend="c")`` is a
:class:`~omnihinf.control.hinf.CoreHInfController`.
"""

from __future__ import annotations

import functools
import inspect
from typing import Any


@functools.cache
def _signature(init) -> inspect.Signature:
    return inspect.signature(init)


def arguments(init, args: tuple, kwargs: dict[str, Any]) -> dict[str, Any]:
    """The arguments ``init(self, *args, **kwargs)`` would see, defaults applied, by name."""
    bound = _signature(init).bind(None, *args, **kwargs)
    bound.apply_defaults()
    return bound.arguments
