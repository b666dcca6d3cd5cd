"""Build of the C core's Python binding (``omnihinf._core``); metadata is in pyproject.toml.

The extension is optional at build time: where no C compiler is available the package
installs without it and runs on the NumPy reference path (with one warning at import).
"""

from setuptools import Extension, setup

CORE = [
    "oh_model.c",
    "oh_linalg.c",
    "oh_ctrl.c",
    "oh_dare.c",
    "oh_filter.c",
    "oh_latency.c",
    "oh_loop.c",
    "_coremodule.c",
]

setup(
    ext_modules=[
        Extension(
            "omnihinf._core",
            sources=[f"src/omnihinf/core/csrc/{name}" for name in CORE],
            include_dirs=["src/omnihinf/core/csrc"],
            optional=True,
        )
    ]
)
