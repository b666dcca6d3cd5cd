"""Deprecated alias of :mod:`omnihinf.codegen.hostlib` (removed in the next release)."""

import warnings

from omnihinf.codegen.hostlib import *  # noqa: F403

warnings.warn(
    "omnihinf.core.hostlib is deprecated and will be removed in the next release; "
    "import omnihinf.codegen.hostlib instead",
    DeprecationWarning,
    stacklevel=2,
)
