"""The one list of the C core's files.

``setup.py`` (the binding), :mod:`omnihinf.codegen.export` (the exported folder, its
Makefile and CMakeLists) and the processor-in-the-loop build all read their file lists
from here. The module imports nothing, so ``setup.py`` can load it by path before the
package is installed.
"""

#: The core's translation units, in link order (shared by the binding and the export).
LIBRARY = (
    "oh_model.c",
    "oh_linalg.c",
    "oh_ctrl.c",
    "oh_dare.c",
    "oh_filter.c",
    "oh_latency.c",
)
#: The core's headers (``oh_config.h`` is the build's configuration: the package ships a
#: default one, an exported folder gets its own).
HEADERS = ("oh_config.h", "oh_fields.h", "oh_core.h", "oh_latency.h")
#: What only the Python binding compiles: the closed loop and the module itself.
BINDING = ("oh_loop.c", "_coremodule.c")
#: What only an exported folder compiles: the robot-level API around the core.
EXPORT = ("omnihinf.c",)
