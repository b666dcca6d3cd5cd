import importlib.util

import pytest


def _has(mod: str) -> bool:
    return importlib.util.find_spec(mod) is not None


OPTIONAL = {
    "control": "slycot",
    "nmpc": "casadi",
    "mujoco": "mujoco",
    "filterpy": "filterpy",
    "gym": "gymnasium",
    "plan": "toppra",
    "dist": "distributed",
    "docs": "mkdocstrings",
}


def pytest_collection_modifyitems(config, items):
    """Skip tests whose optional dependency is missing, with the reason shown (-ra)."""
    for item in items:
        for marker, mod in OPTIONAL.items():
            if marker in item.keywords and not _has(mod):
                item.add_marker(
                    pytest.mark.skip(
                        reason=f"optional dependency {mod!r} not installed "
                        f"(pip install 'omnihinf[{marker}]')"
                    )
                )
        # the marker itself, not a keyword: a checkout in a folder named "ros" has that keyword
        missing = [m for m in ("rosbags", "cyclonedds") if not _has(m)]
        if item.get_closest_marker("ros") is not None and missing:
            item.add_marker(
                pytest.mark.skip(
                    reason=f"optional dependency {missing[0]!r} not installed "
                    "(pip install 'omnihinf[ros]')"
                )
            )
        if "core" in item.keywords and not _core_built():
            item.add_marker(
                pytest.mark.skip(reason="the compiled C core (omnihinf._core) is not built here")
            )


def pytest_configure(config):
    """``OMNIHINF_REQUIRE_CORE=1`` (CI, wheel tests): a missing C core is an error, not a
    skip, so a failed extension build cannot pass as a green run."""
    import os

    if os.environ.get("OMNIHINF_REQUIRE_CORE") == "1" and not _core_built():
        raise pytest.UsageError("OMNIHINF_REQUIRE_CORE=1 but omnihinf._core is not built")


def _core_built() -> bool:
    return importlib.util.find_spec("omnihinf._core") is not None
