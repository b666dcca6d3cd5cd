"""Where chunks run: in this process, on a local Dask cluster, or on a Dask scheduler.

:func:`open_client` gives ``None`` (run in this process, the default), a
``dask.distributed.Client`` of a ``LocalCluster`` it starts (``workers`` processes, one
thread each, closed again when the block ends, also on ``SIGINT``/``SIGTERM``), or a
client of an existing scheduler (``scheduler`` address, connected within
:data:`CONNECT_TIMEOUT` s). :func:`run_chunks` runs a function over chunk arguments
there and hands each result to a callback as soon as it arrives (in completion order),
so the caller writes it to disk at once.

Dask reschedules the tasks of a worker that dies (its process killed) on the others,
so a lost worker costs a rerun of its chunks only; the ``LocalCluster``'s nanny
restarts the worker. The local workers end with the command: the scheduler and the
nannies run in the command, and a worker process exits as soon as its pipe to the
command closes (``SIGKILL`` included). Dask is the extra ``dist``
(``pip install 'omnihinf[dist]'``).
"""

from __future__ import annotations

import contextlib
import importlib.util
import logging
import math
from collections.abc import Callable, Iterator, Sequence
from typing import Any

from omnihinf.errors import ConfigError

#: Seconds to reach a scheduler before giving up.
CONNECT_TIMEOUT = 5.0
#: Seconds a local worker may take to start (spawn, imports, registering with the
#: scheduler) or wait for a lost scheduler: Dask's ``death_timeout`` bounds both. Loose,
#: so that a start on a loaded machine does not fail the cluster; the workers of a
#: killed command do not wait for it (they exit when their parent's pipe closes).
DEATH_TIMEOUT = 60.0
#: Environment of the local workers: one BLAS / OpenMP thread per worker.
WORKER_ENV = {
    "OMP_NUM_THREADS": "1",
    "OPENBLAS_NUM_THREADS": "1",
    "MKL_NUM_THREADS": "1",
    "NUMBA_NUM_THREADS": "1",
}


def have_dask() -> bool:
    """Whether ``dask.distributed`` is installed (the ``dist`` extra)."""
    return importlib.util.find_spec("distributed") is not None


def _require() -> None:
    if not have_dask():
        from omnihinf.errors import DependencyNotInstalled

        raise DependencyNotInstalled(
            "dask.distributed", "dist", "scheduler, workers: a Dask cluster"
        )


def check_engine(scheduler: str | None, workers: int | None) -> None:
    """Raise :class:`ConfigError` for an impossible choice of where to run."""
    if scheduler is not None and workers is not None:
        raise ConfigError(
            "scheduler, workers: give one of them (an existing cluster or a local one), not both"
        )
    if workers is not None and (
        isinstance(workers, bool) or not isinstance(workers, int) or workers < 1
    ):
        raise ConfigError(f"workers: need a whole number >= 1, got {workers!r}")
    if scheduler is not None and not str(scheduler).strip():
        raise ConfigError("scheduler: empty address; give e.g. tcp://host:8786")
    if scheduler is not None or workers is not None:
        _require()


@contextlib.contextmanager
def open_client(
    scheduler: str | None = None,
    workers: int | None = None,
    connect_timeout: float = CONNECT_TIMEOUT,
    dashboard: str = ":0",
) -> Iterator[object | None]:
    """The client chunks run on (``None``: this process); see the module docstring.

    Parameters
    ----------
    scheduler : str, optional
        Address of a running scheduler (``tcp://host:8786``).
    workers : int, optional
        Start a ``LocalCluster`` with this many single-threaded worker processes.
    connect_timeout : float
        Seconds to reach ``scheduler``.
    dashboard : str
        Dashboard address of the local cluster (``":0"``: a free port).
    """
    check_engine(scheduler, workers)
    if scheduler is None and workers is None:
        yield None
        return
    from distributed import Client, LocalCluster

    if workers is not None:
        cluster = LocalCluster(
            n_workers=workers,
            threads_per_worker=1,
            processes=True,
            dashboard_address=dashboard,
            silence_logs=logging.CRITICAL,
            env=dict(WORKER_ENV),
            death_timeout=DEATH_TIMEOUT,
        )
        client = Client(cluster)
        try:
            yield client
        finally:
            with contextlib.suppress(Exception):
                client.close(timeout=5)
            with contextlib.suppress(Exception):
                cluster.close(timeout=10)
        return
    try:
        client = Client(str(scheduler), timeout=connect_timeout)
    except (OSError, TimeoutError) as exc:
        raise ConfigError(
            f"scheduler: cannot reach {scheduler!r} within "
            f"{connect_timeout:g} s ({type(exc).__name__}); start one "
            "(dask scheduler) or use workers for a local cluster"
        ) from None
    try:
        yield client
    finally:
        with contextlib.suppress(Exception):
            client.close(timeout=5)


def probe_scheduler(scheduler: str, connect_timeout: float = CONNECT_TIMEOUT) -> None:
    """Raise :class:`ConfigError` unless the scheduler answers within the timeout."""
    with open_client(scheduler=scheduler, connect_timeout=connect_timeout):
        pass


def dashboard_link(client) -> str | None:
    """The Dask dashboard's address of ``client`` (``None`` in this process)."""
    if client is None:
        return None
    with contextlib.suppress(Exception):
        return str(client.dashboard_link)
    return None


def run_chunks(
    fn: Callable,
    items: Sequence,
    client=None,
    on_result: Callable[[Any, Any], None] | None = None,
    keys: Sequence[str] | None = None,
) -> None:
    """``on_result(item, fn(item))`` for every item, as each result arrives.

    In this process (``client is None``) the items run one after the other, in order;
    on a cluster they are submitted at once and handed over in completion order. An
    exception in ``fn`` (after Dask's own retries of lost workers) is raised here; the
    results handed over before it are kept by the caller.
    """
    if client is None:
        for item in items:
            res = fn(item)
            if on_result is not None:
                on_result(item, res)
        return
    from distributed import as_completed

    futs = {}
    for j, item in enumerate(items):
        key = keys[j] if keys is not None else None
        futs[client.submit(fn, item, pure=False, key=key)] = item
    try:
        for fut in as_completed(futs):
            res = fut.result()
            if on_result is not None:
                on_result(futs[fut], res)
            fut.release()
    finally:
        with contextlib.suppress(Exception):
            client.cancel(list(futs))


def eta_s(done: float, total: float, elapsed: float) -> float:
    """Remaining seconds at the average rate so far (``inf`` before any progress)."""
    if done <= 0:
        return math.inf
    return elapsed * (total - done) / done
