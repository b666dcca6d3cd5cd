"""Export the C core for one robot (``omnihinf codegen``) and run it on a target (``pil``).

- :mod:`~omnihinf.codegen.description`: the export as one dict (robot, period, design,
  weights, filter, precision, scaling, prefix, version, core hash), written beside the
  code as ``omnihinf_export.json``;
- :mod:`~omnihinf.codegen.render`: the dependency-free ``@NAME@`` template renderer;
- :mod:`~omnihinf.codegen.export`: the folder rendered from the description;
- :mod:`~omnihinf.codegen.scaling`: the state scaling and the single-precision check;
- :mod:`~omnihinf.codegen.hostlib`: the generated library on the host through ctypes;
- :mod:`~omnihinf.codegen.pil`: processor-in-the-loop runs in QEMU.
"""

from omnihinf.codegen.description import (
    CORE_FILES,
    DEFAULT_PREFIX,
    DESCRIPTION_FILE,
    check_prefix,
    describe,
    load_description,
)
from omnihinf.codegen.export import (
    GENERATED,
    LIBRARY_SOURCES,
    TARGET_FILES,
    generate,
    render_export,
    write_export,
)
from omnihinf.codegen.scaling import (
    DOUBLE_COND_MAX,
    FLOAT32_COND_MAX,
    check_float32,
    conditioning,
    solve_scaling,
)

__all__ = [
    "CORE_FILES",
    "DEFAULT_PREFIX",
    "DOUBLE_COND_MAX",
    "FLOAT32_COND_MAX",
    "GENERATED",
    "TARGET_FILES",
    "check_float32",
    "conditioning",
    "solve_scaling",
    "DESCRIPTION_FILE",
    "LIBRARY_SOURCES",
    "check_prefix",
    "describe",
    "generate",
    "load_description",
    "render_export",
    "write_export",
]
