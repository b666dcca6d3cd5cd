"""Deprecated alias of :mod:`omnihinf.codegen.pil` (removed in the next release)."""

import warnings

from omnihinf.codegen.pil import *  # noqa: F403

warnings.warn(
    "omnihinf.core.pil is deprecated and will be removed in the next release; "
    "import omnihinf.codegen.pil instead",
    DeprecationWarning,
    stacklevel=2,
)
