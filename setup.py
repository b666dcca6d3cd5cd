"""Build of the C core's Python binding (``omnihinf._core``); metadata is in pyproject.toml.

The extension is optional at build time: where no C compiler is available the package
installs without it and runs on the NumPy reference path (with one warning at import).
"""

import runpy
from glob import glob

from setuptools import Extension, setup

SOURCES = runpy.run_path("src/omnihinf/core/sources.py")
CORE = [*SOURCES["LIBRARY"], *SOURCES["BINDING"]]

setup(
    ext_modules=[
        Extension(
            "omnihinf._core",
            sources=[f"src/omnihinf/core/csrc/{name}" for name in CORE],
            include_dirs=["src/omnihinf/core/csrc"],
            depends=sorted(glob("src/omnihinf/core/csrc/*.h")),
            optional=True,
        )
    ]
)
