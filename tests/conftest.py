import contextlib
import importlib.util
import os
import threading
import time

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


#: Tests that start clusters, signal their own subprocesses or run real-time loops over
#: DDS: under pytest-xdist they share one worker (one xdist_group), so that no two of
#: them starve each other of the CPU (two LocalClusters, two DDS node/robot pairs).
STARVATION_SENSITIVE = {"test_dist.py", "test_workers.py", "test_resume.py", "test_ros_dds.py"}


def _xdist_group(item) -> str | None:
    """The xdist_group of a test under ``--dist loadgroup``: the starvation-sensitive
    tests share one; a test using a module-scoped fixture of its own module runs on the
    worker of the module's other such tests, so the fixture is built once, not per worker."""
    if item.path.name in STARVATION_SENSITIVE:
        return "starvation-sensitive"
    info = getattr(item, "_fixtureinfo", None)
    for defs in getattr(info, "name2fixturedefs", {}).values():
        fd = defs[-1]
        if fd.scope in ("module", "package") and str(fd.baseid).endswith(".py"):
            return str(fd.baseid)
    return None


#: Tests that run real-time loops (a 100 Hz node and robot over DDS on the wall clock):
#: under pytest-xdist they run alone, the other workers waiting between their tests.
REALTIME = {"test_ros_dds.py"}


@pytest.fixture(autouse=True)
def _cpu_for_realtime_tests(request, tmp_path_factory):
    """Under pytest-xdist, a :data:`REALTIME` test takes the workers' shared lock
    exclusively (the other workers finish the test they are in, then wait); every other
    test holds it shared. A turnstile lock in front lets the exclusive one in without
    being overtaken. In one process (``-n 0``) nothing is locked."""
    fcntl = None
    if "PYTEST_XDIST_WORKER" in os.environ:
        with contextlib.suppress(ImportError):  # not on Windows
            import fcntl
    if fcntl is None:
        yield
        return
    root = tmp_path_factory.getbasetemp().parent
    exclusive = request.node.path.name in REALTIME
    with contextlib.ExitStack() as stack:
        gate = stack.enter_context(open(root / "omnihinf-realtime.gate", "a"))
        main = stack.enter_context(open(root / "omnihinf-realtime.lock", "a"))
        fcntl.flock(gate, fcntl.LOCK_EX if exclusive else fcntl.LOCK_SH)
        fcntl.flock(main, fcntl.LOCK_EX if exclusive else fcntl.LOCK_SH)
        if not exclusive:
            fcntl.flock(gate, fcntl.LOCK_UN)
        yield


def pytest_collection_modifyitems(config, items):
    """Skip tests whose optional dependency is missing, with the reason shown (-ra); put
    tests into xdist groups (see :func:`_xdist_group`) when pytest-xdist is running."""
    xdist = config.pluginmanager.hasplugin("xdist")
    for item in items:
        group = _xdist_group(item) if xdist else None
        if group is not None:
            item.add_marker(pytest.mark.xdist_group(group))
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


class _Heartbeat:
    """When no test has reported for :attr:`EVERY` s, a line naming the tests still
    running and for how long, so that a slow stretch is never silent."""

    EVERY = 15.0

    def __init__(self, reporter):
        self.reporter = reporter
        self.running: dict[str, float] = {}
        self.last = time.monotonic()
        self.stop = threading.Event()
        self.thread = threading.Thread(target=self._beat, name="heartbeat", daemon=True)
        self.thread.start()

    def pytest_runtest_logstart(self, nodeid, location):
        self.running[nodeid] = time.monotonic()

    def pytest_runtest_logreport(self, report):
        self.last = time.monotonic()
        if report.when == "teardown":
            self.running.pop(report.nodeid, None)

    @pytest.hookimpl(tryfirst=True)
    def pytest_sessionfinish(self, session):
        self.stop.set()

    def pytest_unconfigure(self, config):
        self.stop.set()

    def _beat(self):
        while not self.stop.wait(1.0):
            now = time.monotonic()
            if now - self.last < self.EVERY:
                continue
            self.last = now
            names = ", ".join(f"{n} ({now - t:.0f} s)" for n, t in list(self.running.items()))
            self.reporter.write_line(f"... still running: {names or 'collecting, starting'}")


def pytest_configure(config):
    """``OMNIHINF_REQUIRE_CORE=1`` (CI, wheel tests): a missing C core is an error, not a
    skip, so a failed extension build cannot pass as a green run."""
    if os.environ.get("OMNIHINF_REQUIRE_CORE") == "1" and not _core_built():
        raise pytest.UsageError("OMNIHINF_REQUIRE_CORE=1 but omnihinf._core is not built")


def pytest_sessionstart(session):
    """In the main process (not an xdist worker), register the :class:`_Heartbeat`."""
    config = session.config
    reporter = config.pluginmanager.get_plugin("terminalreporter")
    if reporter is not None and not hasattr(config, "workerinput"):
        config.pluginmanager.register(_Heartbeat(reporter), "omnihinf-heartbeat")


def _core_built() -> bool:
    return importlib.util.find_spec("omnihinf._core") is not None
