"""Deprecated alias of :mod:`omnihinf.codegen.export` (removed in the next release)."""

import warnings

from omnihinf.codegen.export import *  # noqa: F403
from omnihinf.codegen.scaling import *  # noqa: F403

warnings.warn(
    "omnihinf.core.codegen is deprecated and will be removed in the next release; "
    "import omnihinf.codegen.export instead",
    DeprecationWarning,
    stacklevel=2,
)
